//! 3x3 linear algebra for the velocity fits: normal equations, inverse,
//! eigenvalues of symmetric matrices (for the condition number).
//!
//! Everything is closed form: the matrices are 3x3, so a dependency on a
//! general linear-algebra crate would cost more than it saves.

/// A 3-vector.
pub type Vec3 = [f64; 3];
/// A 3x3 matrix, row-major.
pub type Mat3 = [[f64; 3]; 3];

/// The zero matrix.
pub const ZERO3: Mat3 = [[0.0; 3]; 3];

/// Dot product.
#[inline]
pub fn dot(a: Vec3, b: Vec3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Cross product `a x b`.
#[inline]
pub fn cross(a: Vec3, b: Vec3) -> Vec3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// Matrix times vector.
#[inline]
pub fn mul_vec(m: &Mat3, v: Vec3) -> Vec3 {
    [dot(m[0], v), dot(m[1], v), dot(m[2], v)]
}

/// Matrix product `a b`.
pub fn mul(a: &Mat3, b: &Mat3) -> Mat3 {
    let mut out = ZERO3;
    for (i, row) in out.iter_mut().enumerate() {
        for (j, x) in row.iter_mut().enumerate() {
            *x = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    out
}

/// Transpose.
pub fn transpose(m: &Mat3) -> Mat3 {
    let mut out = ZERO3;
    for (i, row) in m.iter().enumerate() {
        for (j, &x) in row.iter().enumerate() {
            out[j][i] = x;
        }
    }
    out
}

/// Every entry times `s`.
pub fn scaled(m: &Mat3, s: f64) -> Mat3 {
    m.map(|row| row.map(|x| x * s))
}

/// Adds `w u u^T` to the symmetric accumulator `m`.
#[inline]
pub fn add_outer(m: &mut Mat3, u: Vec3, w: f64) {
    for i in 0..3 {
        for j in 0..3 {
            m[i][j] += w * u[i] * u[j];
        }
    }
}

/// Determinant.
pub fn det(m: &Mat3) -> f64 {
    dot(m[0], cross(m[1], m[2]))
}

/// Inverse, or `None` when the matrix is singular or not finite.
pub fn inverse(m: &Mat3) -> Option<Mat3> {
    let d = det(m);
    if !d.is_finite() || d == 0.0 {
        return None;
    }
    // Rows of the inverse are the cross products of the columns (adjugate).
    let c = transpose(m);
    let adj = [cross(c[1], c[2]), cross(c[2], c[0]), cross(c[0], c[1])];
    let inv = scaled(&adj, 1.0 / d);
    inv.iter().flatten().all(|x| x.is_finite()).then_some(inv)
}

/// Eigenvalues of a symmetric matrix, ascending (the trigonometric closed
/// form of Smith, 1961).
pub fn symmetric_eigenvalues(m: &Mat3) -> [f64; 3] {
    let p1 = m[0][1] * m[0][1] + m[0][2] * m[0][2] + m[1][2] * m[1][2];
    let q = (m[0][0] + m[1][1] + m[2][2]) / 3.0;
    if p1 == 0.0 {
        let mut d = [m[0][0], m[1][1], m[2][2]];
        d.sort_by(f64::total_cmp);
        return d;
    }
    let p2 = (m[0][0] - q).powi(2) + (m[1][1] - q).powi(2) + (m[2][2] - q).powi(2) + 2.0 * p1;
    let p = (p2 / 6.0).sqrt();
    let mut b = *m;
    for (i, row) in b.iter_mut().enumerate() {
        row[i] -= q;
    }
    let r = (det(&scaled(&b, 1.0 / p)) / 2.0).clamp(-1.0, 1.0);
    let phi = r.acos() / 3.0;
    let hi = q + 2.0 * p * phi.cos();
    let lo = q + 2.0 * p * (phi + 2.0 * std::f64::consts::PI / 3.0).cos();
    let mid = 3.0 * q - hi - lo;
    [lo, mid, hi]
}

/// Condition number of a symmetric positive semi-definite matrix (largest
/// over smallest eigenvalue); infinite when it is singular or not finite.
pub fn condition_number(m: &Mat3) -> f64 {
    if m.iter().flatten().any(|x| !x.is_finite()) {
        return f64::INFINITY;
    }
    let [lo, _, hi] = symmetric_eigenvalues(m);
    if lo <= hi * 1e-15 || lo <= 0.0 {
        f64::INFINITY
    } else {
        hi / lo
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inverse_times_matrix_is_identity() {
        let m = [[4.0, 1.0, 0.5], [1.0, 3.0, -0.2], [0.5, -0.2, 2.0]];
        let p = mul(&m, &inverse(&m).unwrap());
        for (i, row) in p.iter().enumerate() {
            for (j, &x) in row.iter().enumerate() {
                assert!((x - f64::from(u8::from(i == j))).abs() < 1e-12, "{p:?}");
            }
        }
        assert!(inverse(&[[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.0, 0.0, 1.0]]).is_none());
    }

    #[test]
    fn eigenvalues_match_a_rotated_diagonal_matrix() {
        // R diag(1, 5, 20) R^T for a rotation about (1, 1, 1).
        let (s, c) = 0.7f64.sin_cos();
        let k = 1.0 / 3f64.sqrt();
        let u = [k, k, k];
        let mut r = ZERO3;
        for i in 0..3 {
            for j in 0..3 {
                let eye = f64::from(u8::from(i == j));
                let skew = match (i, j) {
                    (0, 1) => -u[2],
                    (0, 2) => u[1],
                    (1, 0) => u[2],
                    (1, 2) => -u[0],
                    (2, 0) => -u[1],
                    (2, 1) => u[0],
                    _ => 0.0,
                };
                r[i][j] = c * eye + s * skew + (1.0 - c) * u[i] * u[j];
            }
        }
        let d = [[1.0, 0.0, 0.0], [0.0, 5.0, 0.0], [0.0, 0.0, 20.0]];
        let m = mul(&mul(&r, &d), &transpose(&r));
        let e = symmetric_eigenvalues(&m);
        for (got, want) in e.iter().zip([1.0, 5.0, 20.0]) {
            assert!((got - want).abs() < 1e-9, "{e:?}");
        }
        assert!((condition_number(&m) - 20.0).abs() < 1e-8);
        let singular = [[1.0, 1.0, 0.0], [1.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        assert!(condition_number(&singular) > 1e12);
    }
}
