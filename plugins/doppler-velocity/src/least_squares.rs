//! The linear least-squares velocity fit of thesis eq. 6.2.
//!
//! A static target's range rate is `m_i = -u_i . v`, so the model is
//! `H v = m` with rows `H_i = -u_i^T`. The fit solves the normal equations
//! `(H^T H) v = H^T m`, with `H^T H = sum u_i u_i^T` (3x3) and
//! `H^T m = -sum u_i m_i`: one pass over the measurements, no allocation.

use crate::linalg::{Mat3, Vec3, ZERO3, add_outer, condition_number, dot, inverse, mul_vec};
use crate::measurement::Measurement;

/// A least-squares solution with the quantities its covariance needs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LeastSquaresFit {
    /// The velocity, m/s.
    pub velocity: Vec3,
    /// `H^T H`.
    pub normal: Mat3,
    /// `(H^T H)^-1`.
    pub normal_inverse: Mat3,
    /// Condition number of `H^T H`.
    pub condition: f64,
    /// Measurements used.
    pub count: usize,
}

/// The residual of a measurement under velocity `v`: `m + u . v` (zero for
/// a static target and the true velocity).
#[inline]
pub fn residual(m: &Measurement, v: Vec3) -> f64 {
    m.range_rate + dot(m.direction, v)
}

/// Fits all `measurements` (or only those at `subset`, when given); `None`
/// when `H^T H` is singular.
pub fn fit(measurements: &[Measurement], subset: Option<&[usize]>) -> Option<LeastSquaresFit> {
    let mut normal = ZERO3;
    let mut rhs = [0.0; 3];
    let mut count = 0;
    let mut add = |m: &Measurement| {
        add_outer(&mut normal, m.direction, 1.0);
        for (r, u) in rhs.iter_mut().zip(m.direction) {
            *r -= u * m.range_rate;
        }
        count += 1;
    };
    match subset {
        Some(idx) => idx.iter().for_each(|&i| add(&measurements[i])),
        None => measurements.iter().for_each(add),
    }
    let normal_inverse = inverse(&normal)?;
    Some(LeastSquaresFit {
        velocity: mul_vec(&normal_inverse, rhs),
        normal,
        normal_inverse,
        condition: condition_number(&normal),
        count,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn three_independent_directions_determine_the_velocity() {
        let v = [0.3, -1.1, 0.2];
        let m: Vec<Measurement> = [[1.0, 0.2, 0.0], [0.5, -1.0, 0.1], [0.7, 0.1, 0.6]]
            .into_iter()
            .map(|d| Measurement::of_static_target(d, v))
            .collect();
        let f = fit(&m, None).unwrap();
        for (g, w) in f.velocity.iter().zip(v) {
            assert!((g - w).abs() < 1e-12);
        }
        assert!(m.iter().all(|x| residual(x, f.velocity).abs() < 1e-12));
        let g = fit(&m, Some(&[0, 1])).map(|f| f.condition);
        assert!(
            g.is_none() || g.unwrap() > 1e12,
            "two directions are singular"
        );
    }
}
