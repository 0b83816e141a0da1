//! Rigid (SE(3), no scale) least-squares alignment of two point sequences
//! (Umeyama 1991): the transform `T` minimising `sum |T a_i - b_i|^2`.

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};

/// The rigid transform taking `from` onto `to` (paired by index), or
/// identity for fewer than 3 pairs.
pub fn umeyama_se3(from: &[Vector3<f64>], to: &[Vector3<f64>]) -> Isometry3<f64> {
    let n = from.len().min(to.len());
    if n < 3 {
        return Isometry3::identity();
    }
    let mean = |v: &[Vector3<f64>]| v[..n].iter().fold(Vector3::zeros(), |a, x| a + x) / n as f64;
    let (ma, mb) = (mean(from), mean(to));
    let mut cov = Matrix3::zeros();
    for (a, b) in from[..n].iter().zip(&to[..n]) {
        cov += (b - mb) * (a - ma).transpose();
    }
    cov /= n as f64;
    let svd = cov.svd(true, true);
    let (Some(u), Some(vt)) = (svd.u, svd.v_t) else {
        return Isometry3::identity();
    };
    let mut s = Matrix3::identity();
    if (u * vt).determinant() < 0.0 {
        s[(2, 2)] = -1.0;
    }
    let r = u * s * vt;
    let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    let t = mb - rot * ma;
    Isometry3::from_parts(Translation3::from(t), rot)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_a_known_transform() {
        let pts: Vec<Vector3<f64>> = (0..20)
            .map(|i| {
                let f = i as f64;
                Vector3::new(f * 0.3, (f * 0.7).sin(), 0.1 * f * f % 1.3)
            })
            .collect();
        let t = Isometry3::from_parts(
            Translation3::new(1.0, -2.0, 0.5),
            UnitQuaternion::from_scaled_axis(Vector3::new(0.2, -0.1, 1.4)),
        );
        let moved: Vec<Vector3<f64>> = pts
            .iter()
            .map(|p| t.transform_vector(p) + t.translation.vector)
            .collect();
        let est = umeyama_se3(&pts, &moved);
        assert!((est.translation.vector - t.translation.vector).norm() < 1e-9);
        assert!(est.rotation.angle_to(&t.rotation) < 1e-9);
        assert_eq!(umeyama_se3(&pts[..2], &moved[..2]), Isometry3::identity());
    }
}
