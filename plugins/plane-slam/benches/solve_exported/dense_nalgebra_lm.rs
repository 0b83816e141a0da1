//! The solver as it was before the block assembly and faer's Cholesky
//! (commit bc9ecad): dense `J^T W J` built with nalgebra `gemm_tr` per
//! block pair, a full copy of `H` per trial, nalgebra's Cholesky. Kept in
//! the bench only, so old and new are timed side by side in one run; same
//! LM schedule, so the same iterations and final errors.

use nalgebra::{DMatrix, DVector, Vector3, Vector6};
use radarflow_plugin_plane_slam::backend::factor::{Values, VarKey};
use radarflow_plugin_plane_slam::backend::factor_graph::FactorGraph;
use radarflow_plugin_plane_slam::backend::levenberg_marquardt::LevenbergMarquardt;
use radarflow_plugin_plane_slam::backend::lie::retract_pose;
use radarflow_plugin_plane_slam::backend::solver::{GraphSolver, SolveError, SolveReport};
use std::time::Instant;

/// The previous dense Levenberg-Marquardt, same settings as ours.
pub struct DenseNalgebraLm(pub LevenbergMarquardt);

fn offset(values: &Values, key: VarKey) -> usize {
    match key {
        VarKey::Pose(i) => 6 * i,
        VarKey::Plane(j) => 6 * values.poses.len() + 3 * j,
    }
}

fn normal_equations(graph: &FactorGraph, values: &Values) -> (DMatrix<f64>, DVector<f64>) {
    let n = 6 * values.poses.len() + 3 * values.planes.len();
    let mut h = DMatrix::zeros(n, n);
    let mut g = DVector::zeros(n);
    for f in &graph.factors {
        let lin = f.linearize(values);
        let w = f.kernel.weight(lin.residual.norm());
        for (ka, ja) in &lin.blocks {
            let oa = offset(values, *ka);
            g.rows_mut(oa, ja.ncols())
                .gemv_tr(w, ja, &lin.residual, 1.0);
            for (kb, jb) in &lin.blocks {
                let ob = offset(values, *kb);
                h.view_mut((oa, ob), (ja.ncols(), jb.ncols()))
                    .gemm_tr(w, ja, jb, 1.0);
            }
        }
    }
    (h, g)
}

fn retract(values: &Values, dx: &DVector<f64>) -> Values {
    let np = values.poses.len();
    Values {
        poses: values
            .poses
            .iter()
            .enumerate()
            .map(|(i, p)| {
                retract_pose(
                    p,
                    &Vector6::from_column_slice(&dx.as_slice()[6 * i..6 * i + 6]),
                )
            })
            .collect(),
        planes: values
            .planes
            .iter()
            .enumerate()
            .map(|(j, p)| {
                let o = 6 * np + 3 * j;
                p.retract(&Vector3::from_column_slice(&dx.as_slice()[o..o + 3]))
            })
            .collect(),
    }
}

impl GraphSolver for DenseNalgebraLm {
    fn solve(
        &mut self,
        graph: &FactorGraph,
        values: &mut Values,
    ) -> Result<SolveReport, SolveError> {
        let start = Instant::now();
        let s = &self.0;
        if graph.factors.is_empty() {
            return Err(SolveError::EmptyGraph);
        }
        if let Some(k) = graph.unconstrained(values) {
            return Err(SolveError::Unconstrained(k));
        }
        let mut error = graph.error(values);
        let initial_error = error;
        let mut lambda = s.initial_lambda;
        let mut iterations = 0;
        while iterations < s.max_iterations && error > s.absolute_tolerance {
            iterations += 1;
            let (h, g) = normal_equations(graph, values);
            let mut improved = false;
            while lambda < 1e10 {
                let mut a = h.clone();
                for i in 0..a.nrows() {
                    a[(i, i)] += lambda * h[(i, i)].max(1e-6);
                }
                let Some(chol) = a.cholesky() else {
                    lambda *= 10.0;
                    continue;
                };
                let dx = -chol.solve(&g);
                let candidate = retract(values, &dx);
                let new_error = graph.error(&candidate);
                if new_error.is_finite() && new_error < error {
                    let decrease = (error - new_error) / error.max(1e-300);
                    *values = candidate;
                    error = new_error;
                    lambda = (lambda / 10.0).max(1e-12);
                    improved = decrease >= s.relative_tolerance;
                    break;
                }
                lambda *= 10.0;
            }
            if !improved {
                break;
            }
        }
        Ok(SolveReport {
            iterations,
            initial_error,
            final_error: error,
            seconds: start.elapsed().as_secs_f64(),
        })
    }
}
