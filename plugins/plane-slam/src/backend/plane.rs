//! Infinite planes as unit homogeneous 4-vectors on S^3 (Kaess 2015, thesis
//! eq. 6.4-6.11).
//!
//! A plane `pi = (a, b, c, d)`, `||pi|| = 1`, holds the points `x` with
//! `(a, b, c) . x + d = 0` (the `plane-set` kind's convention). It is
//! treated as a unit quaternion `(x, y, z, w) = (a, b, c, d)`: the solver
//! updates it by `pi (+) delta = pi * Exp(delta)` with the quaternion
//! exponential `Exp(delta) = (sin|delta| delta/|delta|, cos|delta|)`, so it
//! stays normalised, and compares two planes by `Log(conj(pi1) * pi2)`.
//! `pi` and `-pi` are the same plane (the double cover): comparisons align
//! the signs first, and [`Plane::canonical`] picks `d >= 0`.

use nalgebra::{Isometry3, Matrix3, Matrix3x4, Matrix4, Matrix4x3, Quaternion, Vector3, Vector4};

/// A plane on S^3.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Plane {
    coords: Vector4<f64>,
}

/// Why a plane cannot be built.
#[derive(Clone, Debug, PartialEq)]
pub enum PlaneError {
    /// The normal has (near) zero length or a value is not finite.
    Degenerate,
}

impl std::fmt::Display for PlaneError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("plane has a zero or non-finite normal")
    }
}

impl std::error::Error for PlaneError {}

/// Quaternion left-multiplication matrix, (x, y, z, w) order:
/// `q * p == left_matrix(q) * p`.
pub fn left_matrix(q: &Vector4<f64>) -> Matrix4<f64> {
    let (x, y, z, w) = (q[0], q[1], q[2], q[3]);
    Matrix4::new(
        w, -z, y, x, //
        z, w, -x, y, //
        -y, x, w, z, //
        -x, -y, -z, w,
    )
}

/// Quaternion right-multiplication matrix, (x, y, z, w) order:
/// `q * p == right_matrix(p) * q`.
pub fn right_matrix(p: &Vector4<f64>) -> Matrix4<f64> {
    let (x, y, z, w) = (p[0], p[1], p[2], p[3]);
    Matrix4::new(
        w, z, -y, x, //
        -z, w, x, y, //
        y, -x, w, z, //
        -x, -y, -z, w,
    )
}

/// The S^3 exponential of a tangent vector, (x, y, z, w) order.
pub fn s3_exp(delta: &Vector3<f64>) -> Vector4<f64> {
    let theta = delta.norm();
    let k = if theta < 1e-12 {
        1.0
    } else {
        theta.sin() / theta
    };
    Vector4::new(k * delta.x, k * delta.y, k * delta.z, theta.cos())
}

/// The S^3 logarithm of a unit quaternion with `w >= 0` (the caller aligns
/// signs): the residual part of [`s3_log_with_jacobian`], without the
/// Jacobian (same value, bit for bit), for error-only evaluations.
pub fn s3_log(e: &Vector4<f64>) -> Vector3<f64> {
    let v = Vector3::new(e[0], e[1], e[2]);
    let w = e[3];
    let s = v.norm();
    let k = if s < 1e-9 { 1.0 / w } else { s.atan2(w) / s };
    k * v
}

/// The S^3 logarithm of a unit quaternion with `w >= 0` (the caller aligns
/// signs), and its 3x4 Jacobian.
pub fn s3_log_with_jacobian(e: &Vector4<f64>) -> (Vector3<f64>, Matrix3x4<f64>) {
    let v = Vector3::new(e[0], e[1], e[2]);
    let w = e[3];
    let s = v.norm();
    let q2 = s * s + w * w;
    let (k, dk_ds_over_s) = if s < 1e-9 {
        // theta/s -> 1/w, and its derivative in s is O(s).
        (1.0 / w, -2.0 / (3.0 * w * w * w))
    } else {
        let theta = s.atan2(w);
        let dtheta_ds = w / q2;
        (theta / s, (dtheta_ds * s - theta) / (s * s * s))
    };
    let r = k * v;
    let mut j = Matrix3x4::zeros();
    let dv = Matrix3::identity() * k + v * v.transpose() * dk_ds_over_s;
    j.fixed_view_mut::<3, 3>(0, 0).copy_from(&dv);
    j.set_column(3, &(-v / q2));
    (r, j)
}

impl Plane {
    /// The plane `n . x + d = 0` (n need not be unit).
    pub fn from_normal_distance(n: &Vector3<f64>, d: f64) -> Result<Plane, PlaneError> {
        Plane::from_coords(&Vector4::new(n.x, n.y, n.z, d))
    }

    /// The plane of homogeneous coordinates `pi` (normalised here).
    pub fn from_coords(pi: &Vector4<f64>) -> Result<Plane, PlaneError> {
        let nn = pi.fixed_rows::<3>(0).norm();
        if !nn.is_finite() || nn <= 1e-12 || !pi[3].is_finite() {
            return Err(PlaneError::Degenerate);
        }
        Ok(Plane {
            coords: pi / pi.norm(),
        })
    }

    /// The unit 4-vector (a, b, c, d).
    pub fn coords(&self) -> &Vector4<f64> {
        &self.coords
    }

    /// The unit normal.
    pub fn normal(&self) -> Vector3<f64> {
        self.coords.fixed_rows::<3>(0).normalize()
    }

    /// `d` of `n . x + d = 0` with unit `n`: minus the distance of the plane
    /// from the origin along `n`.
    pub fn offset(&self) -> f64 {
        self.coords[3] / self.coords.fixed_rows::<3>(0).norm()
    }

    /// Signed distance of point `p` from the plane, along the normal.
    pub fn signed_distance(&self, p: &Vector3<f64>) -> f64 {
        self.normal().dot(p) + self.offset()
    }

    /// The same plane with the sign that makes `d >= 0` (the normal points
    /// towards the origin's side).
    pub fn canonical(&self) -> Plane {
        if self.coords[3] < 0.0 {
            Plane {
                coords: -self.coords,
            }
        } else {
            *self
        }
    }

    /// Applies the tangent step `delta`: `pi * Exp(delta)`.
    pub fn retract(&self, delta: &Vector3<f64>) -> Plane {
        let q = Quaternion::from(self.coords) * Quaternion::from(s3_exp(delta));
        Plane {
            coords: q.coords.normalize(),
        }
    }

    /// d(pi * Exp(delta)) / d delta at delta = 0 (4x3).
    pub fn retract_jacobian(&self) -> Matrix4x3<f64> {
        left_matrix(&self.coords).fixed_columns::<3>(0).into_owned()
    }

    /// The tangent vector from `self` to `other` on S^3:
    /// `Log(conj(self) * other)`, signs aligned so that `pi` and `-pi`
    /// compare equal. Zero for the same plane.
    pub fn local(&self, other: &Plane) -> Vector3<f64> {
        let o = if self.coords.dot(&other.coords) < 0.0 {
            -other.coords
        } else {
            other.coords
        };
        let e = Quaternion::from(self.coords).conjugate() * Quaternion::from(o);
        s3_log_with_jacobian(&e.coords).0
    }

    /// The plane in frame `g` given `self` in frame `x` and `t_gx`
    /// (T_g<-x): `pi_g = T_gx^-T pi_x` (eq. 6.9).
    pub fn transformed(&self, t_gx: &Isometry3<f64>) -> Plane {
        let n = t_gx.rotation * self.coords.fixed_rows::<3>(0).into_owned();
        let d = self.coords[3] - t_gx.translation.vector.dot(&n);
        Plane {
            coords: Vector4::new(n.x, n.y, n.z, d).normalize(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    fn wall() -> Plane {
        Plane::from_normal_distance(&Vector3::new(0.0, 1.0, 0.0), 1.5).unwrap()
    }

    #[test]
    fn retraction_keeps_planes_normalised() {
        let mut p = wall();
        for k in 0..50 {
            let step = Vector3::new(0.3 * (k as f64).sin(), 0.2, -0.25 * (k as f64 * 0.7).cos());
            p = p.retract(&step);
            assert!((p.coords().norm() - 1.0).abs() < 1e-12, "step {k}");
        }
        let big = wall().retract(&Vector3::new(2.0, -1.0, 3.0));
        assert!((big.coords().norm() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn a_plane_and_its_negation_are_the_same_plane() {
        let p = wall();
        let neg = Plane::from_coords(&-p.coords()).unwrap();
        assert!(p.local(&neg).norm() < 1e-12);
        assert!(neg.local(&p).norm() < 1e-12);
        assert_eq!(neg.canonical(), p.canonical());
        let pt = Vector3::new(3.0, -1.5, 0.2);
        assert!(p.signed_distance(&pt).abs() < 1e-12);
        assert!(neg.signed_distance(&pt).abs() < 1e-12);
        // A small step is seen the same from either sign.
        let q = p.retract(&Vector3::new(0.01, 0.0, 0.02));
        assert!((p.local(&q) - neg.local(&q)).norm() < 1e-12);
    }

    #[test]
    fn local_inverts_retract() {
        let p = wall();
        let d = Vector3::new(0.05, -0.02, 0.1);
        assert!((p.local(&p.retract(&d)) - d).norm() < 1e-12);
    }

    #[test]
    fn transformed_planes_keep_their_points() {
        let p = wall();
        let t = Isometry3::from_parts(
            Translation3::new(0.5, -2.0, 1.0),
            UnitQuaternion::from_scaled_axis(Vector3::new(0.1, -0.3, 0.8)),
        );
        let pt = Vector3::new(2.0, -1.5, 4.0);
        let moved = p.transformed(&t);
        assert!(
            moved
                .signed_distance(&(t * nalgebra::Point3::from(pt)).coords)
                .abs()
                < 1e-12
        );
        let back = moved.transformed(&t.inverse());
        assert!(back.local(&p).norm() < 1e-12);
    }

    #[test]
    fn log_jacobian_matches_differences() {
        let e = Vector4::new(0.1, -0.2, 0.3, 0.9).normalize();
        let (r, j) = s3_log_with_jacobian(&e);
        let h = 1e-7;
        for k in 0..4 {
            let mut de = e;
            de[k] += h;
            let col = (s3_log_with_jacobian(&de).0 - r) / h;
            assert!((col - j.column(k)).norm() < 1e-5, "column {k}");
        }
        let near_identity = Vector4::new(1e-11, 0.0, 0.0, 1.0);
        let (_, j) = s3_log_with_jacobian(&near_identity);
        assert!((j.fixed_view::<3, 3>(0, 0) - Matrix3::identity()).norm() < 1e-6);
    }
}
