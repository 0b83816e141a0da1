//! Between the `pose` message kind (x y z qx qy qz qw) and nalgebra
//! isometries, for the plugins that do geometry with nalgebra (feature
//! `nalgebra`).

use crate::Pose;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};

/// Why a pose message cannot be used.
#[derive(Clone, Debug, PartialEq)]
pub enum PoseConversionError {
    /// A value is NaN or infinite.
    NotFinite,
    /// The quaternion has (near) zero norm.
    ZeroQuaternion,
}

impl std::fmt::Display for PoseConversionError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::NotFinite => f.write_str("pose has a NaN or infinite value"),
            Self::ZeroQuaternion => f.write_str("pose quaternion has zero norm"),
        }
    }
}

impl std::error::Error for PoseConversionError {}

/// The isometry of a pose (its quaternion normalised).
pub fn isometry_of(pose: &Pose) -> Result<Isometry3<f64>, PoseConversionError> {
    let v = pose.to_array();
    if v.iter().any(|x| !x.is_finite()) {
        return Err(PoseConversionError::NotFinite);
    }
    let [x, y, z, qx, qy, qz, qw] = v;
    let q = Quaternion::new(qw, qx, qy, qz);
    // Finite components whose norm overflows would normalise to NaN.
    if !q.norm().is_finite() {
        return Err(PoseConversionError::NotFinite);
    }
    if q.norm() < 1e-9 {
        return Err(PoseConversionError::ZeroQuaternion);
    }
    Ok(Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_quaternion(q),
    ))
}

/// The pose of an isometry.
pub fn pose_of(iso: &Isometry3<f64>) -> Pose {
    let t = iso.translation.vector;
    let q = iso.rotation.quaternion();
    Pose {
        translation: [t.x, t.y, t.z],
        rotation: [q.i, q.j, q.k, q.w],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn poses_round_trip_and_bad_ones_are_refused() {
        let p = Pose {
            translation: [1.0, -2.0, 0.5],
            rotation: [0.0, 0.0, 0.6, 0.8],
        };
        let back = pose_of(&isometry_of(&p).unwrap());
        for (a, b) in back.to_array().iter().zip(p.to_array()) {
            assert!((a - b).abs() < 1e-12);
        }
        let zero = Pose {
            rotation: [0.0; 4],
            ..p
        };
        assert_eq!(isometry_of(&zero), Err(PoseConversionError::ZeroQuaternion));
        let nan = Pose {
            translation: [f64::NAN, 0.0, 0.0],
            ..p
        };
        assert_eq!(isometry_of(&nan), Err(PoseConversionError::NotFinite));
        // Finite components, a norm that overflows: refused, not NaN.
        let huge = Pose {
            rotation: [0.0, 0.0, 2.0, 8e304],
            ..p
        };
        assert_eq!(isometry_of(&huge), Err(PoseConversionError::NotFinite));
    }
}
