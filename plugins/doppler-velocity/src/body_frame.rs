//! The radar-frame velocity moved to the body (base) frame.
//!
//! With the radar mounted at `T_body<-radar = (R, t)` on a rigid body turning
//! at `omega` (body frame, the IMU gyro), the radar's origin moves at
//! `v_radar_in_body = v_body + omega x t`, so
//! `v_body = R v_radar - omega x t` (REFERENCE.md section 6). The
//! covariance rotates, `R Sigma R^T` (the gyro's noise is neglected: at
//! 0.005 rad/s and a lever arm of 0.1 m it adds 5e-4 m/s). Flags and inlier
//! counts carry over unchanged.

use crate::linalg::{Mat3, Vec3, cross, mul, mul_vec, transpose};
use radarflow_kinds::Velocity;
use std::fmt;

/// T_body<-radar: where the radar sits on the body.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Extrinsics {
    rotation: Mat3,
    translation: Vec3,
}

/// Why extrinsics were refused.
#[derive(Clone, Debug, PartialEq)]
pub enum ExtrinsicsError {
    /// Not 7 values `tx ty tz qx qy qz qw`.
    WrongLength(usize),
    /// A value is not finite, or the quaternion is (nearly) zero.
    NotARotation,
}

impl fmt::Display for ExtrinsicsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ExtrinsicsError::WrongLength(n) => write!(
                f,
                "extrinsics must be 7 numbers [tx, ty, tz, qx, qy, qz, qw], found {n}"
            ),
            ExtrinsicsError::NotARotation => {
                write!(
                    f,
                    "extrinsics: values must be finite and the quaternion non-zero"
                )
            }
        }
    }
}

impl std::error::Error for ExtrinsicsError {}

impl Extrinsics {
    /// The radar at the body's origin, axes aligned.
    pub fn identity() -> Extrinsics {
        Extrinsics {
            rotation: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            translation: [0.0; 3],
        }
    }

    /// From `[tx, ty, tz, qx, qy, qz, qw]` (ColoRadar's `base_to_cascade`
    /// order); the quaternion is normalised.
    pub fn from_values(v: &[f64]) -> Result<Extrinsics, ExtrinsicsError> {
        let [tx, ty, tz, x, y, z, w] = v[..] else {
            return Err(ExtrinsicsError::WrongLength(v.len()));
        };
        let n = (x * x + y * y + z * z + w * w).sqrt();
        if !v.iter().all(|a| a.is_finite()) || n < 1e-9 {
            return Err(ExtrinsicsError::NotARotation);
        }
        let (x, y, z, w) = (x / n, y / n, z / n, w / n);
        let rotation = [
            [
                1.0 - 2.0 * (y * y + z * z),
                2.0 * (x * y - z * w),
                2.0 * (x * z + y * w),
            ],
            [
                2.0 * (x * y + z * w),
                1.0 - 2.0 * (x * x + z * z),
                2.0 * (y * z - x * w),
            ],
            [
                2.0 * (x * z - y * w),
                2.0 * (y * z + x * w),
                1.0 - 2.0 * (x * x + y * y),
            ],
        ];
        Ok(Extrinsics {
            rotation,
            translation: [tx, ty, tz],
        })
    }

    /// The body-frame velocity of a radar-frame estimate, with the body's
    /// angular velocity `omega` (rad/s, body frame; zero without a gyro).
    pub fn to_body(&self, radar: &Velocity, omega: Vec3) -> Velocity {
        let rv = mul_vec(&self.rotation, radar.velocity);
        let lever = cross(omega, self.translation);
        let covariance = mul(
            &mul(&self.rotation, &radar.covariance),
            &transpose(&self.rotation),
        );
        Velocity {
            velocity: [rv[0] - lever[0], rv[1] - lever[1], rv[2] - lever[2]],
            covariance,
            ..*radar
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use radarflow_kinds::VelocityQuality;

    #[test]
    fn a_turning_body_sees_the_lever_arm_at_the_radar() {
        // Radar 0.5 m ahead of the body origin, yawed by 90 deg (its x axis
        // is the body's y); the body stands still and turns at 1 rad/s
        // about z: the radar's origin moves at omega x t = (0, 0.5, 0) in
        // the body frame, i.e. (0.5, 0, 0) along its own x.
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let e = Extrinsics::from_values(&[0.5, 0.0, 0.0, 0.0, 0.0, h, h]).unwrap();
        let mut cov = [[0.0; 3]; 3];
        cov[0][0] = 0.04;
        let radar = Velocity {
            velocity: [0.5, 0.0, 0.0],
            covariance: cov,
            inliers: 9,
            quality: VelocityQuality::Good,
        };
        let body = e.to_body(&radar, [0.0, 0.0, 1.0]);
        for x in body.velocity {
            assert!(x.abs() < 1e-12, "{:?}", body.velocity);
        }
        // The radar's x variance is the body's y variance.
        assert!((body.covariance[1][1] - 0.04).abs() < 1e-12);
        assert!(body.covariance[0][0].abs() < 1e-12);
        assert_eq!((body.inliers, body.quality), (9, VelocityQuality::Good));
        assert_eq!(Extrinsics::identity().to_body(&radar, [0.0; 3]), radar);
        assert_eq!(
            Extrinsics::from_values(&[1.0; 3]),
            Err(ExtrinsicsError::WrongLength(3))
        );
        assert!(Extrinsics::from_values(&[0.0; 7]).is_err());
    }
}
