//! One Levenberg-Marquardt trial step: solve `(H + lambda D) dx = -g` by a
//! dense Cholesky, `D = diag(max(H_ii, 1e-6))` (diagonal damping, as
//! GTSAM's `diagonalDamping` and factrs do).
//!
//! The factorisation is faer's blocked, SIMD `L L^T` (pure Rust, the linear
//! algebra factrs is built on), in place in a buffer kept between trials,
//! so a rejected step costs one copy of the lower triangle and one
//! factorisation, with no allocation. On the exported hallway graphs (up to
//! ~200 unknowns) it takes about 2.4x less time than nalgebra's unblocked
//! Cholesky did (profile of the `solve_exported` bench); a sparse
//! factorisation was not tried (benches/README.md says why).

use crate::backend::normal_equations::NormalEquations;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt;
use faer::{Conj, Mat, Par};

/// Reusable workspace for damped solves of one size.
pub struct DampedCholesky {
    factor: Mat<f64>,
    step: Mat<f64>,
    scratch: MemBuffer,
}

impl std::fmt::Debug for DampedCholesky {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DampedCholesky")
            .field("dim", &self.factor.nrows())
            .finish_non_exhaustive()
    }
}

impl DampedCholesky {
    /// A workspace for `dim` unknowns.
    pub fn new(dim: usize) -> DampedCholesky {
        let req = llt::factor::cholesky_in_place_scratch::<f64>(dim, Par::Seq, Default::default())
            .or(llt::solve::solve_in_place_scratch::<f64>(dim, 1, Par::Seq));
        DampedCholesky {
            factor: Mat::zeros(dim, dim),
            step: Mat::zeros(dim, 1),
            scratch: MemBuffer::new(req),
        }
    }

    /// The step `dx = -(H + lambda D)^-1 g`, or `None` when the damped
    /// matrix is not positive definite (the caller raises `lambda`).
    pub fn solve(&mut self, equations: &NormalEquations, lambda: f64) -> Option<&[f64]> {
        let h = &equations.hessian;
        let n = h.nrows();
        debug_assert_eq!(self.factor.nrows(), n);
        for c in 0..n {
            let src = &h.col_as_slice(c)[c..];
            let dst = &mut self.factor.col_as_slice_mut(c)[c..];
            dst.copy_from_slice(src);
            dst[0] += lambda * src[0].max(1e-6);
        }
        let stack = MemStack::new(&mut self.scratch);
        llt::factor::cholesky_in_place(
            self.factor.as_mut(),
            Default::default(),
            Par::Seq,
            stack,
            Default::default(),
        )
        .ok()?;
        for (s, g) in self
            .step
            .col_as_slice_mut(0)
            .iter_mut()
            .zip(&equations.gradient)
        {
            *s = -g;
        }
        llt::solve::solve_in_place_with_conj(
            self.factor.as_ref(),
            Conj::No,
            self.step.as_mut(),
            Par::Seq,
            MemStack::new(&mut self.scratch),
        );
        Some(self.step.col_as_slice(0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::normal_equations::VariableLayout;

    #[test]
    fn the_damped_step_solves_the_damped_system() {
        // One pose and one plane: 9 unknowns, H = A^T A + I.
        let layout = VariableLayout {
            poses: 1,
            planes: 1,
        };
        let n = layout.dim();
        let a = Mat::<f64>::from_fn(n + 3, n, |i, j| ((i * 7 + j * 3) % 11) as f64 / 5.0 - 1.0);
        let full = a.transpose() * &a + Mat::<f64>::identity(n, n);
        let mut eq = NormalEquations::zeros(layout);
        for c in 0..n {
            for r in c..n {
                // Only the lower triangle is given.
                eq.hessian[(r, c)] = full[(r, c)];
            }
        }
        eq.gradient = (0..n).map(|i| (i as f64 * 0.37).sin()).collect();
        let lambda = 0.1;
        let mut damped = full.clone();
        for i in 0..n {
            damped[(i, i)] += lambda * full[(i, i)];
        }
        let mut solver = DampedCholesky::new(n);
        let dx = solver.solve(&eq, lambda).map(<[f64]>::to_vec);
        let Some(dx) = dx else {
            panic!("H + lambda D is positive definite here");
        };
        for i in 0..n {
            let row: f64 = (0..n).map(|j| damped[(i, j)] * dx[j]).sum();
            assert!((row + eq.gradient[i]).abs() < 1e-10, "row {i}");
        }
        // Reuse of the workspace gives the same answer.
        let again = solver.solve(&eq, lambda).map(<[f64]>::to_vec);
        assert_eq!(again.as_deref(), Some(dx.as_slice()));
    }

    #[test]
    fn an_indefinite_system_is_refused() {
        let layout = VariableLayout {
            poses: 0,
            planes: 1,
        };
        let mut eq = NormalEquations::zeros(layout);
        eq.hessian[(0, 0)] = 1.0;
        eq.hessian[(1, 1)] = -4.0;
        eq.hessian[(2, 2)] = 1.0;
        eq.gradient = vec![1.0; 3];
        assert!(DampedCholesky::new(3).solve(&eq, 1e-3).is_none());
    }
}
