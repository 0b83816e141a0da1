//! The few Lie-group pieces the factors need: SO(3) exponential and
//! logarithm, the inverse right Jacobian, and the pose retraction.
//!
//! Pose perturbation (the solver's tangent space) is `xi = [rho; phi]` with
//! `R' = R Exp(phi)` and `t' = t + R rho`: to first order the same as the
//! right perturbation `T Exp(xi)` of SE(3), but simpler to differentiate.

use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3, Vector6};

/// The cross-product matrix: `skew(a) * b == a.cross(&b)`.
pub fn skew(a: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0)
}

/// SO(3) exponential of a rotation vector.
pub fn so3_exp(phi: &Vector3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::from_scaled_axis(*phi)
}

/// SO(3) logarithm: the rotation vector with angle in [0, pi].
pub fn so3_log(r: &UnitQuaternion<f64>) -> Vector3<f64> {
    r.scaled_axis()
}

/// Inverse of the right Jacobian of SO(3) at `phi`:
/// `Log(Exp(phi) Exp(d)) ~ phi + Jr^-1(phi) d` for small `d`.
pub fn right_jacobian_inverse(phi: &Vector3<f64>) -> Matrix3<f64> {
    let theta = phi.norm();
    let k = skew(phi);
    let c = if theta < 1e-5 {
        1.0 / 12.0 + theta * theta / 720.0
    } else {
        1.0 / (theta * theta) - (1.0 + theta.cos()) / (2.0 * theta * theta.sin())
    };
    Matrix3::identity() + 0.5 * k + c * k * k
}

/// Applies the tangent step `xi = [rho; phi]` to a pose.
pub fn retract_pose(pose: &Isometry3<f64>, xi: &Vector6<f64>) -> Isometry3<f64> {
    let rho = xi.fixed_rows::<3>(0).into_owned();
    let phi = xi.fixed_rows::<3>(3).into_owned();
    let t = pose.translation.vector + pose.rotation * rho;
    Isometry3::from_parts(Translation3::from(t), pose.rotation * so3_exp(&phi))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_inverts_exp_and_the_jacobian_matches_differences() {
        let phi = Vector3::new(0.3, -0.7, 1.1);
        assert!((so3_log(&so3_exp(&phi)) - phi).norm() < 1e-12);
        let j = right_jacobian_inverse(&phi);
        let h = 1e-6;
        for k in 0..3 {
            let mut d = Vector3::zeros();
            d[k] = h;
            let moved = so3_log(&(so3_exp(&phi) * so3_exp(&d)));
            let col = (moved - phi) / h;
            assert!((col - j.column(k)).norm() < 1e-5, "column {k}");
        }
        let small = Vector3::new(1e-7, 0.0, 0.0);
        assert!((right_jacobian_inverse(&small) - Matrix3::identity()).norm() < 1e-6);
    }

    #[test]
    fn retraction_moves_in_the_body_frame() {
        let pose = Isometry3::from_parts(
            Translation3::new(1.0, 2.0, 3.0),
            UnitQuaternion::from_scaled_axis(Vector3::z() * std::f64::consts::FRAC_PI_2),
        );
        let moved = retract_pose(&pose, &Vector6::new(1.0, 0.0, 0.0, 0.0, 0.0, 0.0));
        assert!((moved.translation.vector - Vector3::new(1.0, 3.0, 3.0)).norm() < 1e-12);
        assert_eq!(retract_pose(&pose, &Vector6::zeros()), pose);
    }
}
