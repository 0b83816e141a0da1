//! 3-point RANSAC over Doppler measurements (after the "reve" estimator of
//! Doer and Trommer): hypotheses from three measurements solved exactly,
//! scored by the number of measurements with `|residual| < threshold`.
//!
//! Samples come from a seeded [`SplitMix64`], so an estimate is a pure
//! function of its input and seed. Samples whose three directions are
//! (nearly) coplanar with the origin do not determine a velocity and are
//! skipped. Ties keep the first hypothesis found.

use crate::least_squares::residual;
use crate::linalg::{Mat3, Vec3, det, inverse, mul_vec};
use crate::measurement::Measurement;
use crate::sampling::SplitMix64;

/// Smallest `|det|` of a sample's three unit directions accepted (a volume
/// of 1e-3: directions a few degrees out of one plane).
pub const MIN_SAMPLE_DETERMINANT: f64 = 1e-3;

/// The velocity through three measurements, if their directions are
/// independent enough.
pub fn solve_sample(m: [&Measurement; 3]) -> Option<Vec3> {
    // H v = b with rows -u_i: v = -U^-1 b.
    let u: Mat3 = [m[0].direction, m[1].direction, m[2].direction];
    if det(&u).abs() < MIN_SAMPLE_DETERMINANT {
        return None;
    }
    let inv = inverse(&u)?;
    let v = mul_vec(&inv, [m[0].range_rate, m[1].range_rate, m[2].range_rate]);
    Some(v.map(|x| -x))
}

/// Indices of the measurements within `threshold` of `v`, into `out`.
pub fn inliers_of(measurements: &[Measurement], v: Vec3, threshold: f64, out: &mut Vec<usize>) {
    out.clear();
    out.extend(
        measurements
            .iter()
            .enumerate()
            .filter(|(_, m)| residual(m, v).abs() < threshold)
            .map(|(i, _)| i),
    );
}

/// Azimuth sectors of [`sector_of`]: 64 over [-90, 90] deg, one bit each.
pub const SECTORS: usize = 64;

/// The azimuth sector (0..[`SECTORS`]) of a direction, for the `coverage`
/// score: azimuth clamped to [-90, 90] deg in 64 equal sectors (2.8 deg).
pub fn sector_of(direction: Vec3) -> u8 {
    let az = direction[1].atan2(direction[0]);
    let x = (az / std::f64::consts::PI + 0.5).clamp(0.0, 1.0);
    ((x * SECTORS as f64) as usize).min(SECTORS - 1) as u8
}

/// How hypotheses are ranked.
#[derive(Clone, Copy, Debug)]
pub enum Score<'a> {
    /// By inlier count (classic RANSAC).
    Count,
    /// By the number of azimuth sectors holding an inlier, then by count:
    /// the static world surrounds the sensor, a moving object is compact,
    /// so a large but narrow consensus (people filling the view ahead)
    /// loses to a wide one. `sectors[i]` is measurement i's [`sector_of`].
    Coverage(&'a [u8]),
}

/// Runs `iterations` hypotheses; writes the best consensus set under
/// `score` into `best` (empty when no sample was usable). `scratch` is
/// working memory. Needs at least three measurements (fewer: `best` stays
/// empty).
pub fn consensus(
    measurements: &[Measurement],
    threshold: f64,
    iterations: usize,
    rng: &mut SplitMix64,
    score: Score,
    best: &mut Vec<usize>,
    scratch: &mut Vec<usize>,
) {
    best.clear();
    let n = measurements.len();
    if n < 3 {
        return;
    }
    let mut best_score = (0u32, 0usize);
    for _ in 0..iterations {
        let [a, b, c] = rng.distinct_triple(n);
        let Some(v) = solve_sample([&measurements[a], &measurements[b], &measurements[c]]) else {
            continue;
        };
        // Score first; collect only when it beats the best.
        let (mut count, mut mask) = (0usize, 0u64);
        for (i, m) in measurements.iter().enumerate() {
            if residual(m, v).abs() < threshold {
                count += 1;
                if let Score::Coverage(sectors) = score {
                    mask |= 1u64 << sectors[i];
                }
            }
        }
        let s = (mask.count_ones(), count);
        if s > best_score {
            best_score = s;
            inliers_of(measurements, v, threshold, scratch);
            std::mem::swap(best, scratch);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coplanar_samples_are_refused() {
        let v = [1.0, 0.0, 0.0];
        let flat = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.7, 0.7, 0.0]]
            .map(|d| Measurement::of_static_target(d, v));
        assert!(solve_sample([&flat[0], &flat[1], &flat[2]]).is_none());
    }

    #[test]
    fn the_consensus_is_the_static_majority() {
        let v = [0.2, 1.2, 0.0];
        let mut m = Vec::new();
        for i in 0..60 {
            let az = -1.2 + 0.04 * i as f64;
            let el = 0.25 * ((i % 5) as f64 - 2.0) / 2.0;
            let d = [el.cos() * az.cos(), el.cos() * az.sin(), el.sin()];
            // A third moves 1 m/s slower along x: |u_x| > 0.35 here, so they
            // are all well outside the threshold.
            let mover = i % 3 == 0;
            m.push(Measurement::of_static_target(
                d,
                if mover { [-0.8, 1.2, 0.0] } else { v },
            ));
        }
        let (mut best, mut scratch) = (Vec::new(), Vec::new());
        consensus(
            &m,
            0.15,
            37,
            &mut SplitMix64::new(3),
            Score::Count,
            &mut best,
            &mut scratch,
        );
        assert_eq!(best.len(), 40);
        assert!(best.iter().all(|&i| i % 3 != 0));
    }

    #[test]
    fn coverage_prefers_the_wide_static_consensus_over_a_large_compact_one() {
        // 40 static measurements spread over +-60 deg of azimuth and 60 on a
        // person within 7 deg of straight ahead: the count follows the
        // person, the coverage the static world.
        let v = [1.0, 0.0, 0.0];
        let person = [0.4, 0.0, 0.0];
        let mut m = Vec::new();
        for i in 0..40 {
            let az = -1.05 + 2.1 * i as f64 / 39.0;
            let el = 0.2 * ((i % 3) as f64 - 1.0);
            m.push(Measurement::of_static_target(
                [el.cos() * az.cos(), el.cos() * az.sin(), el.sin()],
                v,
            ));
        }
        for i in 0..60 {
            let az = -0.12 + 0.24 * (i % 10) as f64 / 9.0;
            let el = -0.25 + 0.5 * (i / 10) as f64 / 5.0;
            let d = [el.cos() * az.cos(), el.cos() * az.sin(), el.sin()];
            let rel = [v[0] - person[0], v[1] - person[1], v[2] - person[2]];
            m.push(Measurement::of_static_target(d, rel));
        }
        let sectors: Vec<u8> = m.iter().map(|x| sector_of(x.direction)).collect();
        let run = |score| {
            let (mut best, mut scratch) = (Vec::new(), Vec::new());
            consensus(
                &m,
                0.15,
                200,
                &mut SplitMix64::new(1),
                score,
                &mut best,
                &mut scratch,
            );
            best
        };
        // Count: the person's velocity wins (with some static measurements
        // on one side that its ill-determined lateral velocity also fits).
        let narrow = run(Score::Count);
        assert!((40..100).all(|i| narrow.contains(&i)), "count: the person");
        let wide = run(Score::Coverage(&sectors));
        assert_eq!(
            wide,
            (0..40).collect::<Vec<_>>(),
            "coverage: the static world"
        );
        assert_eq!(sector_of([1.0, 0.0, 0.0]), 32);
        assert_eq!(sector_of([0.0, -1.0, 0.0]), 0);
        assert_eq!(sector_of([-1.0, 1e-9, 0.0]), 63);
    }
}
