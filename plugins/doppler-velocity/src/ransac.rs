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

/// Runs `iterations` hypotheses; writes the largest consensus set into
/// `best` (empty when no sample was usable). `scratch` is working memory.
/// Needs at least three measurements (fewer: `best` stays empty).
pub fn consensus(
    measurements: &[Measurement],
    threshold: f64,
    iterations: usize,
    rng: &mut SplitMix64,
    best: &mut Vec<usize>,
    scratch: &mut Vec<usize>,
) {
    best.clear();
    let n = measurements.len();
    if n < 3 {
        return;
    }
    for _ in 0..iterations {
        let [a, b, c] = rng.distinct_triple(n);
        let Some(v) = solve_sample([&measurements[a], &measurements[b], &measurements[c]]) else {
            continue;
        };
        // Count first; collect only when it beats the best.
        let count = measurements
            .iter()
            .filter(|m| residual(m, v).abs() < threshold)
            .count();
        if count > best.len() {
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
            &mut best,
            &mut scratch,
        );
        assert_eq!(best.len(), 40);
        assert!(best.iter().all(|&i| i % 3 != 0));
    }
}
