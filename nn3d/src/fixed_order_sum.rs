//! Parallel sums whose rounding does not depend on the thread count or on rayon's scheduling:
//! the weight gradient of a convolution is a sum over every output position, and a
//! work-stealing `fold` / `reduce` adds the partial sums in a different order every run, so a
//! training run could not be repeated bit for bit. Here the jobs are cut into a fixed number of
//! groups (a function of the problem size only), each group adds its jobs in order into its own
//! buffer, and the groups' buffers are added in group order.

use rayon::prelude::*;

/// At most this many bytes of partial-sum buffers at once.
const PARTIALS_BUDGET_BYTES: usize = 32 << 20;
/// At most this many groups: enough to keep a 16-core machine busy.
const MAX_GROUPS: usize = 16;

/// The number of groups for `jobs` jobs with partial sums of `len` values.
fn groups(jobs: usize, len: usize) -> usize {
    let by_memory = PARTIALS_BUDGET_BYTES / (len * std::mem::size_of::<f32>()).max(1);
    by_memory.clamp(1, MAX_GROUPS).min(jobs.max(1))
}

/// `sum over job in 0..jobs of f(job)`, where `f(job)` adds its contribution into a `len`-value
/// buffer, with a fixed summation order.
pub(crate) fn fixed_order_sum<F>(jobs: usize, len: usize, f: F) -> Vec<f32>
where
    F: Fn(&mut [f32], usize) + Sync,
{
    fixed_order_sum_with(jobs, len, || (), |acc, _, job| f(acc, job))
}

/// [`fixed_order_sum`] with per-group scratch space made by `scratch`.
pub(crate) fn fixed_order_sum_with<S, M, F>(jobs: usize, len: usize, scratch: M, f: F) -> Vec<f32>
where
    M: Fn() -> S + Sync,
    F: Fn(&mut [f32], &mut S, usize) + Sync,
{
    let n = groups(jobs, len);
    let per = jobs.div_ceil(n);
    let partials: Vec<Vec<f32>> = (0..n)
        .into_par_iter()
        .map(|gi| {
            let mut acc = vec![0.0f32; len];
            let mut s = scratch();
            for job in gi * per..((gi + 1) * per).min(jobs) {
                f(&mut acc, &mut s, job);
            }
            acc
        })
        .collect();
    let mut parts = partials.into_iter();
    let mut total = parts.next().unwrap_or_else(|| vec![0.0f32; len]);
    for p in parts {
        for (t, v) in total.iter_mut().zip(&p) {
            *t += *v;
        }
    }
    total
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_sum_is_bitwise_the_same_on_any_thread_count() {
        // Values whose sum depends on the order of addition in f32.
        let add = |acc: &mut [f32], job: usize| {
            for (i, a) in acc.iter_mut().enumerate() {
                *a += ((job * 7919 + i * 104_729) % 1000) as f32 * 1e-3 + 1e7 * (job % 3) as f32;
            }
        };
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap()
            .install(|| fixed_order_sum(1000, 64, add));
        for threads in [2, 3, 8] {
            let many = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| fixed_order_sum(1000, 64, add));
            assert_eq!(one, many, "{threads} threads");
        }
        // And it is the sum.
        let mut plain = vec![0.0f64; 64];
        for job in 0..1000 {
            for (i, p) in plain.iter_mut().enumerate() {
                *p += ((job * 7919 + i * 104_729) % 1000) as f64 * 1e-3 + 1e7 * (job % 3) as f64;
            }
        }
        for (a, b) in one.iter().zip(&plain) {
            assert!((*a as f64 - b).abs() <= 1e-6 * b.abs(), "{a} vs {b}");
        }
    }

    #[test]
    fn no_jobs_sum_to_zero() {
        assert_eq!(fixed_order_sum(0, 3, |_, _| {}), vec![0.0; 3]);
    }
}
