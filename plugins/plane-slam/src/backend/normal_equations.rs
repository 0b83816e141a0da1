//! The Gauss-Newton normal equations `H dx = -g`, `H = J^T W J`,
//! `g = J^T W r`, assembled block by block from each factor's
//! [`FixedLinearized`] output: only the blocks of variable pairs a factor couples
//! are touched, and only the lower triangle of `H` (what a Cholesky reads).
//!
//! The assembly knows nothing about factor kinds: a new kind only has to
//! return its Jacobian blocks from [`crate::backend::factor::Factor::linearize_into`].

use crate::backend::factor::{FixedLinearized, JacobianBlock, MAX_RESIDUAL_ROWS, Values, VarKey};
use crate::backend::factor_graph::FactorGraph;
use faer::Mat;
use nalgebra::{SMatrix, SVector};

/// Where each variable's tangent coordinates sit in the stacked step:
/// all poses first (6 each), then all planes (3 each).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct VariableLayout {
    /// Number of poses.
    pub poses: usize,
    /// Number of planes.
    pub planes: usize,
}

impl VariableLayout {
    /// The layout of `values`.
    pub fn of(values: &Values) -> VariableLayout {
        VariableLayout {
            poses: values.poses.len(),
            planes: values.planes.len(),
        }
    }

    /// Length of the stacked tangent vector.
    pub fn dim(&self) -> usize {
        6 * self.poses + 3 * self.planes
    }

    /// First stacked coordinate of `key`.
    pub fn offset(&self, key: VarKey) -> usize {
        match key {
            VarKey::Pose(i) => 6 * i,
            VarKey::Plane(j) => 6 * self.poses + 3 * j,
        }
    }
}

/// `H` (lower triangle valid) and `g` of a graph at some values.
#[derive(Clone, Debug)]
pub struct NormalEquations {
    /// `J^T W J`; only entries on or below the diagonal are valid (above
    /// it, zeros or leftovers of earlier assemblies).
    pub hessian: Mat<f64>,
    /// `J^T W r`.
    pub gradient: Vec<f64>,
}

impl NormalEquations {
    /// Zeroed equations for `layout`.
    pub fn zeros(layout: VariableLayout) -> NormalEquations {
        let n = layout.dim();
        NormalEquations {
            hessian: Mat::zeros(n, n),
            gradient: vec![0.0; n],
        }
    }

    /// Re-assembles `self` for `graph` linearised at `values` (IRLS weight of
    /// each factor's robust kernel at its whitened residual norm). `self`
    /// must have been made for `values`' layout. Every factor is linearised
    /// into one fixed-size buffer ([`FixedLinearized`]): no allocation.
    pub fn assemble(&mut self, graph: &FactorGraph, values: &Values) {
        let layout = VariableLayout::of(values);
        debug_assert_eq!(self.gradient.len(), layout.dim());
        // Only the lower triangle is read (by the Cholesky): zero just that.
        for c in 0..self.hessian.ncols() {
            self.hessian.col_as_slice_mut(c)[c..].fill(0.0);
        }
        self.gradient.fill(0.0);
        let mut lin = FixedLinearized::default();
        for factor in &graph.factors {
            factor.linearize_into(values, &mut lin);
            let norm = lin.residual().iter().map(|x| x * x).sum::<f64>().sqrt();
            let w = factor.kernel.weight(norm);
            // Residual lengths of the factor kinds, unrolled at compile time.
            match lin.rows() {
                1 => self.accumulate::<1>(&layout, &lin, w),
                3 => self.accumulate::<3>(&layout, &lin, w),
                _ => self.accumulate::<MAX_RESIDUAL_ROWS>(&layout, &lin, w),
            }
        }
    }

    /// Adds `w J^T J` and `w J^T r` of a factor with `R` residual rows: per
    /// pair of its variables one fixed-size block product (sizes known at
    /// compile time, so unrolled and vectorised), lower triangle only.
    fn accumulate<const R: usize>(
        &mut self,
        layout: &VariableLayout,
        lin: &FixedLinearized,
        w: f64,
    ) {
        debug_assert!(lin.rows() <= R);
        let r = SVector::<f64, R>::from_fn(|i, _| lin.residual().get(i).copied().unwrap_or(0.0));
        for (ka, ja) in lin.blocks() {
            let oa = layout.offset(ka);
            match ka.dim() {
                6 => self.add_gradient::<R, 6>(oa, ja, &r, w),
                _ => self.add_gradient::<R, 3>(oa, ja, &r, w),
            }
            for (kb, jb) in lin.blocks() {
                let ob = layout.offset(kb);
                if ob > oa {
                    // Upper triangle: the Cholesky never reads it.
                    continue;
                }
                match (ka.dim(), kb.dim()) {
                    (6, 6) => self.add_block_product::<R, 6, 6>(oa, ob, ja, jb, w),
                    (6, _) => self.add_block_product::<R, 6, 3>(oa, ob, ja, jb, w),
                    (_, 6) => self.add_block_product::<R, 3, 6>(oa, ob, ja, jb, w),
                    _ => self.add_block_product::<R, 3, 3>(oa, ob, ja, jb, w),
                }
            }
        }
    }

    /// `g[oa..oa + DA] += w J_a^T r` (`J_a`: the first `R` rows, `DA`
    /// columns of `ja`).
    fn add_gradient<const R: usize, const DA: usize>(
        &mut self,
        oa: usize,
        ja: &JacobianBlock,
        r: &SVector<f64, R>,
        w: f64,
    ) {
        let g: SVector<f64, DA> = ja.fixed_view::<R, DA>(0, 0).tr_mul(r);
        for (d, x) in self.gradient[oa..oa + DA].iter_mut().zip(g.iter()) {
            *d += w * x;
        }
    }

    /// `H[oa.., ob..] += w J_a^T J_b` for the `DA x DB` block at rows `oa`,
    /// columns `ob` (`oa >= ob`: on or below the diagonal).
    fn add_block_product<const R: usize, const DA: usize, const DB: usize>(
        &mut self,
        oa: usize,
        ob: usize,
        ja: &JacobianBlock,
        jb: &JacobianBlock,
        w: f64,
    ) {
        let p: SMatrix<f64, DA, DB> = ja
            .fixed_view::<R, DA>(0, 0)
            .tr_mul(&jb.fixed_view::<R, DB>(0, 0));
        for (q, col) in p.column_iter().enumerate() {
            let dest = &mut self.hessian.col_as_slice_mut(ob + q)[oa..oa + DA];
            for (d, x) in dest.iter_mut().zip(col.iter()) {
                *d += w * x;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::factor::{Factor, FactorKind};
    use crate::backend::plane::Plane;
    use crate::backend::robust_kernel::RobustKernel;
    use nalgebra::{DMatrix, DVector, Isometry3, Translation3, UnitQuaternion, Vector3};

    fn pose(x: f64, yaw: f64) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(x, 0.1 * x, 0.5),
            UnitQuaternion::from_scaled_axis(Vector3::new(0.02, -0.01, yaw)),
        )
    }

    /// The dense `J^T W J` and `J^T W r` from stacking every factor's rows.
    fn stacked(graph: &FactorGraph, values: &Values) -> (DMatrix<f64>, DVector<f64>) {
        let layout = VariableLayout::of(values);
        let n = layout.dim();
        let mut h = DMatrix::zeros(n, n);
        let mut g = DVector::zeros(n);
        for f in &graph.factors {
            let lin = f.linearize(values);
            let mut j = DMatrix::zeros(lin.residual.len(), n);
            for (k, b) in &lin.blocks {
                j.view_mut((0, layout.offset(*k)), b.shape()).copy_from(b);
            }
            let w = f.kernel.weight(lin.residual.norm());
            h += w * j.transpose() * &j;
            g += w * j.transpose() * &lin.residual;
        }
        (h, g)
    }

    #[test]
    fn block_assembly_equals_the_stacked_jacobian_products() {
        let values = Values {
            poses: vec![pose(0.0, 0.1), pose(1.0, 0.3), pose(2.1, 0.2)],
            planes: vec![
                Plane::from_normal_distance(&Vector3::new(0.0, 1.0, 0.1), 1.2).unwrap(),
                Plane::from_normal_distance(&Vector3::new(1.0, 0.05, 0.0), -4.0).unwrap(),
            ],
        };
        let seen = |j: usize, from: usize, tilt: f64| {
            let world = values.planes[j].transformed(&values.poses[0]);
            let local = world.transformed(&values.poses[from].inverse());
            local.retract(&Vector3::new(tilt, -tilt, 0.5 * tilt))
        };
        let mut graph = FactorGraph::default();
        let mut add = |kind: FactorKind, dim: usize, kernel: RobustKernel| {
            graph.add(Factor {
                kind,
                sigmas: (0..dim).map(|i| 0.05 + 0.01 * i as f64).collect(),
                kernel,
            })
        };
        add(
            FactorKind::PosePrior {
                pose: 0,
                prior: pose(0.1, 0.0),
            },
            6,
            RobustKernel::None,
        );
        for i in 1..3 {
            add(
                FactorKind::Odometry {
                    from: i - 1,
                    to: i,
                    measured: pose(0.9, 0.15),
                },
                6,
                RobustKernel::Huber(1.345),
            );
        }
        for (plane, from) in [(0, 0), (0, 2), (1, 1), (1, 2)] {
            add(
                FactorKind::PlaneObservation {
                    base: 0,
                    pose: from,
                    plane,
                    measured: seen(plane, from, 0.02 * (from + 1) as f64),
                },
                3,
                RobustKernel::Huber(0.5),
            );
        }
        add(
            FactorKind::Perpendicular {
                a: (0, 0),
                b: (1, 0),
            },
            1,
            RobustKernel::Cauchy(1.0),
        );
        add(
            FactorKind::Parallel {
                a: (1, 0),
                b: (0, 0),
            },
            3,
            RobustKernel::None,
        );

        let (h, g) = stacked(&graph, &values);
        let mut ne = NormalEquations::zeros(VariableLayout::of(&values));
        ne.assemble(&graph, &values);
        let n = h.nrows();
        let scale = h.amax();
        assert!(scale > 1.0, "the test graph is not trivial");
        for c in 0..n {
            for r in c..n {
                assert!(
                    (ne.hessian[(r, c)] - h[(r, c)]).abs() < 1e-9 * scale,
                    "H[{r}, {c}]: {} vs {}",
                    ne.hessian[(r, c)],
                    h[(r, c)]
                );
            }
        }
        for (i, (a, b)) in ne.gradient.iter().zip(g.iter()).enumerate() {
            assert!((a - b).abs() < 1e-9 * (1.0 + g.amax()), "g[{i}]");
        }
        // Re-assembly starts from zero.
        ne.assemble(&graph, &values);
        assert!((ne.hessian[(0, 0)] - h[(0, 0)]).abs() < 1e-9 * scale);
    }
}
