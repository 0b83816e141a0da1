//! Trajectory error metrics (Sturm et al. 2012, the TUM RGB-D benchmark):
//! - ATE: RMSE of position after aligning the estimate to the ground truth
//!   with the best rigid transform (SE(3) Umeyama, no scale);
//! - RPE: RMSE of the translation and rotation of the relative-motion error
//!   `(G_i^-1 G_{i+d})^-1 (E_i^-1 E_{i+d})` over pose pairs `d` apart.

use crate::alignment::umeyama_se3;
use nalgebra::Isometry3;
use serde::Serialize;

/// Errors of one estimated trajectory against ground truth.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct TrajectoryErrors {
    /// Poses compared.
    pub poses: usize,
    /// ATE RMSE, m.
    pub ate_rmse: f64,
    /// Largest aligned position error, m.
    pub ate_max: f64,
    /// RPE translation RMSE over `rpe_delta` steps, m.
    pub rpe_translation_rmse: f64,
    /// RPE rotation RMSE over `rpe_delta` steps, degrees.
    pub rpe_rotation_rmse_deg: f64,
    /// Step of the RPE pairs.
    pub rpe_delta: usize,
    /// Final position error without alignment, m (drift at the end).
    pub final_drift: f64,
}

fn rmse(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x * x, n + 1));
    if n == 0 { 0.0 } else { (s / n as f64).sqrt() }
}

/// ATE and RPE of `estimate` against `truth` (paired by index; the shorter
/// length is used).
pub fn trajectory_errors(
    estimate: &[Isometry3<f64>],
    truth: &[Isometry3<f64>],
    rpe_delta: usize,
) -> TrajectoryErrors {
    let n = estimate.len().min(truth.len());
    let e: Vec<_> = estimate[..n].iter().map(|p| p.translation.vector).collect();
    let g: Vec<_> = truth[..n].iter().map(|p| p.translation.vector).collect();
    let align = umeyama_se3(&e, &g);
    let errs: Vec<f64> = e
        .iter()
        .zip(&g)
        .map(|(a, b)| (align.rotation * a + align.translation.vector - b).norm())
        .collect();
    let d = rpe_delta.max(1);
    let rel: Vec<Isometry3<f64>> = (0..n.saturating_sub(d))
        .map(|i| {
            let dg = truth[i].inverse() * truth[i + d];
            let de = estimate[i].inverse() * estimate[i + d];
            dg.inverse() * de
        })
        .collect();
    TrajectoryErrors {
        poses: n,
        ate_rmse: rmse(errs.iter().copied()),
        ate_max: errs.iter().copied().fold(0.0, f64::max),
        rpe_translation_rmse: rmse(rel.iter().map(|r| r.translation.vector.norm())),
        rpe_rotation_rmse_deg: rmse(rel.iter().map(|r| r.rotation.angle().to_degrees())),
        rpe_delta: d,
        final_drift: if n == 0 {
            0.0
        } else {
            (e[n - 1] - g[n - 1]).norm()
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    fn path() -> Vec<Isometry3<f64>> {
        (0..40)
            .map(|i| {
                let s = i as f64 * 0.25;
                Isometry3::from_parts(
                    Translation3::new(s, 0.5 * (s * 0.4).sin(), 0.8),
                    UnitQuaternion::from_scaled_axis(Vector3::z() * 0.2 * (s * 0.4).cos()),
                )
            })
            .collect()
    }

    #[test]
    fn a_rigidly_moved_copy_has_no_ate_and_no_rpe() {
        let truth = path();
        let t = Isometry3::from_parts(
            Translation3::new(3.0, -1.0, 0.2),
            UnitQuaternion::from_scaled_axis(Vector3::new(0.0, 0.1, 0.7)),
        );
        let est: Vec<_> = truth.iter().map(|p| t * p).collect();
        let e = trajectory_errors(&est, &truth, 1);
        assert!(
            e.ate_rmse < 1e-9 && e.rpe_translation_rmse < 1e-9 && e.rpe_rotation_rmse_deg < 1e-6
        );
        assert!(e.final_drift > 1.0, "unaligned drift is reported as it is");
    }

    #[test]
    fn a_constant_offset_per_step_shows_in_rpe_and_a_bend_in_ate() {
        let truth = path();
        // Each step 1 cm longer in x: RPE translation 1 cm per step.
        let est: Vec<_> = truth
            .iter()
            .enumerate()
            .map(|(i, p)| {
                Isometry3::from_parts(
                    Translation3::new(0.01 * i as f64, 0.0, 0.0),
                    UnitQuaternion::identity(),
                ) * p
            })
            .collect();
        let e = trajectory_errors(&est, &truth, 1);
        assert!(
            e.rpe_translation_rmse > 0.009 && e.rpe_translation_rmse < 0.011,
            "{e:?}"
        );
        // A kink: the second half displaced sideways by 0.5 m.
        let est: Vec<_> = truth
            .iter()
            .enumerate()
            .map(|(i, p)| {
                if i < 20 {
                    *p
                } else {
                    Isometry3::translation(0.0, 0.5, 0.0) * p
                }
            })
            .collect();
        let e = trajectory_errors(&est, &truth, 1);
        // One of 39 pairs is off by 0.5 m; alignment spreads the kink.
        assert!(
            (e.rpe_translation_rmse - 0.5 / 39f64.sqrt()).abs() < 1e-9,
            "{e:?}"
        );
        assert!(e.ate_rmse > 0.05 && e.ate_rmse < 0.25, "{e:?}");
        assert!(e.ate_max >= e.ate_rmse);
    }
}
