//! The odometry error model: per-step relative motion from ground truth,
//! corrupted by systematic biases (scale per metre, heading per metre,
//! rotation scale per radian), a random walk of the heading bias, and white
//! per-step noise, then integrated. This is how the thesis (section 6.3.3)
//! simulated odometry on ColoRadar, which has none.

use crate::gaussian::Gaussian;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

/// How wrong the odometry is. All values are per step of the input stream
/// (one ground-truth pose each) or per metre / radian actually moved.
#[derive(Clone, Debug, PartialEq)]
pub struct DriftParams {
    /// Translation scale error: the measured step is `(1 + scale_bias)` times
    /// the true one (m per m).
    pub scale_bias: f64,
    /// Heading drift: an extra rotation about the body z axis of this many
    /// radians per metre travelled (the initial value of the heading bias).
    pub yaw_bias_per_metre: f64,
    /// Rotation scale error: each step's rotation angle is off by this
    /// fraction (rad per rad).
    pub rotation_scale_bias: f64,
    /// Random walk of the heading bias, rad/m per sqrt(m) travelled.
    pub bias_random_walk: f64,
    /// White translation noise per step and axis, m.
    pub translation_noise: f64,
    /// White rotation noise per step and axis, rad.
    pub rotation_noise: f64,
    /// Seed of every random draw.
    pub seed: u64,
}

impl Default for DriftParams {
    fn default() -> Self {
        DriftParams {
            scale_bias: 0.03,
            yaw_bias_per_metre: 0.015,
            rotation_scale_bias: 0.02,
            bias_random_walk: 0.003,
            translation_noise: 0.01,
            rotation_noise: 0.002,
            seed: 0,
        }
    }
}

/// Integrates corrupted relative motions of a ground-truth pose stream.
pub struct DriftingOdometry {
    params: DriftParams,
    noise: Gaussian,
    yaw_bias: f64,
    last_truth: Option<Isometry3<f64>>,
    estimate: Isometry3<f64>,
}

impl DriftingOdometry {
    /// A fresh integrator; its first output equals the first ground-truth
    /// pose (odometry starts aligned with the world).
    pub fn new(params: DriftParams) -> DriftingOdometry {
        DriftingOdometry {
            noise: Gaussian::new(params.seed),
            yaw_bias: params.yaw_bias_per_metre,
            params,
            last_truth: None,
            estimate: Isometry3::identity(),
        }
    }

    /// The odometry pose for the next ground-truth pose `truth`
    /// (T_world<-body).
    pub fn step(&mut self, truth: Isometry3<f64>) -> Isometry3<f64> {
        let Some(last) = self.last_truth.replace(truth) else {
            self.estimate = truth;
            return truth;
        };
        let p = &self.params;
        let delta = last.inverse() * truth;
        let dist = delta.translation.vector.norm();
        let t = delta.translation.vector * (1.0 + p.scale_bias)
            + Vector3::from(self.noise.vector3(p.translation_noise));
        let scaled = UnitQuaternion::from_scaled_axis(
            delta.rotation.scaled_axis() * (1.0 + p.rotation_scale_bias),
        );
        let heading = UnitQuaternion::from_scaled_axis(Vector3::z() * (self.yaw_bias * dist));
        let jitter =
            UnitQuaternion::from_scaled_axis(Vector3::from(self.noise.vector3(p.rotation_noise)));
        let measured = Isometry3::from_parts(Translation3::from(t), scaled * heading * jitter);
        self.yaw_bias += p.bias_random_walk * dist.sqrt() * self.noise.sample();
        self.estimate *= measured;
        self.estimate
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn straight_line(n: usize, step: f64) -> Vec<Isometry3<f64>> {
        (0..n)
            .map(|k| Isometry3::translation(step * k as f64, 1.0, 0.5))
            .collect()
    }

    fn quiet() -> DriftParams {
        DriftParams {
            scale_bias: 0.0,
            yaw_bias_per_metre: 0.0,
            rotation_scale_bias: 0.0,
            bias_random_walk: 0.0,
            translation_noise: 0.0,
            rotation_noise: 0.0,
            seed: 1,
        }
    }

    #[test]
    fn without_errors_odometry_is_the_truth() {
        let mut odo = DriftingOdometry::new(quiet());
        for t in straight_line(30, 0.2) {
            let e = odo.step(t);
            assert!((e.translation.vector - t.translation.vector).norm() < 1e-12);
        }
    }

    #[test]
    fn scale_and_heading_biases_drift_as_configured() {
        let truth = straight_line(51, 0.2); // 10 m along x
        let mut odo = DriftingOdometry::new(DriftParams {
            scale_bias: 0.05,
            ..quiet()
        });
        let last = truth.iter().map(|&t| odo.step(t)).last().unwrap();
        assert!((last.translation.x - 10.5).abs() < 1e-9, "{last}");
        let mut odo = DriftingOdometry::new(DriftParams {
            yaw_bias_per_metre: 0.01,
            ..quiet()
        });
        let last = truth.iter().map(|&t| odo.step(t)).last().unwrap();
        let yaw = last.rotation.euler_angles().2;
        assert!((yaw - 0.1).abs() < 1e-9, "heading after 10 m: {yaw}");
        assert!(
            last.translation.y > 1.0 + 0.3,
            "heading error bends the path"
        );
    }

    #[test]
    fn noise_is_seeded() {
        let run = |seed| {
            let mut odo = DriftingOdometry::new(DriftParams {
                seed,
                ..DriftParams::default()
            });
            straight_line(20, 0.2)
                .into_iter()
                .map(|t| odo.step(t))
                .last()
                .unwrap()
        };
        assert_eq!(run(3), run(3));
        assert_ne!(run(3), run(4));
    }
}
