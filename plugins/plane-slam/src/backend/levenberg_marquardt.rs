//! A compact Levenberg-Marquardt over dense normal equations: the graphs of
//! keyframe plane SLAM have tens of poses and planes, where a dense Cholesky
//! of `J^T W J + lambda diag` takes microseconds to a millisecond.
//!
//! Per iteration: linearise every factor (analytic Jacobians, IRLS weights
//! of the robust kernels) and assemble the normal equations block by block
//! ([`crate::backend::normal_equations`]), then try damped steps
//! ([`crate::backend::damped_cholesky`]), raising `lambda` tenfold
//! on a rejected step and lowering it tenfold on an accepted one (GTSAM's
//! default schedule), until the relative decrease of the error falls below
//! `relative_tolerance`.
//!
//! Step extrapolation: after an accepted step `dx`, the steps `2 dx`,
//! `4 dx`, ... up to `max_step_extrapolation` times `dx` are tried (one
//! error evaluation each, no new linearisation or factorisation) while the
//! error keeps falling, and the best is kept. On the exported hallway
//! graphs the LM runs as Gauss-Newton (lambda falls to its floor) and
//! converges linearly, the error shrinking by a near-constant factor per
//! iteration (IRLS of the Huber kernel); the longer step cuts the
//! iterations from 166 to 119 in total at the same or a lower final error
//! (benches/README.md). Set it to 1 for the plain LM.

use crate::backend::damped_cholesky::DampedCholesky;
use crate::backend::factor::{Values, VarKey};
use crate::backend::factor_graph::FactorGraph;
use crate::backend::lie::retract_pose;
use crate::backend::normal_equations::{NormalEquations, VariableLayout};
use crate::backend::solver::{GraphSolver, SolveError, SolveReport};
use nalgebra::{Vector3, Vector6};
use std::time::Instant;

/// Settings of the optimiser.
#[derive(Clone, Debug, PartialEq)]
pub struct LevenbergMarquardt {
    /// Most outer iterations.
    pub max_iterations: usize,
    /// Stop when the error falls by less than this fraction.
    pub relative_tolerance: f64,
    /// Stop when the error is below this.
    pub absolute_tolerance: f64,
    /// Initial damping.
    pub initial_lambda: f64,
    /// Longest extrapolated step tried after an accepted one, as a multiple
    /// of it (doubling from 2; 1 or less: no extrapolation).
    pub max_step_extrapolation: f64,
}

impl Default for LevenbergMarquardt {
    fn default() -> Self {
        LevenbergMarquardt {
            max_iterations: 50,
            relative_tolerance: 1e-6,
            absolute_tolerance: 1e-10,
            initial_lambda: 1e-5,
            max_step_extrapolation: 8.0,
        }
    }
}

/// `values` moved by the stacked tangent step `dx` (layout:
/// [`VariableLayout`]), written into `out` (same sizes as `values`: its
/// storage is reused across trial steps).
fn retract_into(values: &Values, dx: &[f64], out: &mut Values) {
    let layout = VariableLayout::of(values);
    out.poses.clear();
    out.poses
        .extend(values.poses.iter().enumerate().map(|(i, p)| {
            let o = layout.offset(VarKey::Pose(i));
            retract_pose(p, &Vector6::from_column_slice(&dx[o..o + 6]))
        }));
    out.planes.clear();
    out.planes
        .extend(values.planes.iter().enumerate().map(|(j, p)| {
            let o = layout.offset(VarKey::Plane(j));
            p.retract(&Vector3::from_column_slice(&dx[o..o + 3]))
        }));
}

impl GraphSolver for LevenbergMarquardt {
    fn solve(
        &mut self,
        graph: &FactorGraph,
        values: &mut Values,
    ) -> Result<SolveReport, SolveError> {
        let start = Instant::now();
        if graph.factors.is_empty() {
            return Err(SolveError::EmptyGraph);
        }
        if let Some(i) = graph.dangling(values) {
            return Err(SolveError::DanglingFactor(i));
        }
        if let Some(k) = graph.unconstrained(values) {
            return Err(SolveError::Unconstrained(k));
        }
        let mut error = graph.error(values);
        if !error.is_finite() {
            return Err(SolveError::NotFinite);
        }
        let initial_error = error;
        let layout = VariableLayout::of(values);
        let mut equations = NormalEquations::zeros(layout);
        let mut cholesky = DampedCholesky::new(layout.dim());
        let mut candidate = values.clone();
        let mut extrapolated = values.clone();
        let mut longer_step = vec![0.0; layout.dim()];
        let mut lambda = self.initial_lambda;
        let mut iterations = 0;
        while iterations < self.max_iterations && error > self.absolute_tolerance {
            iterations += 1;
            equations.assemble(graph, values);
            let mut improved = false;
            while lambda < 1e10 {
                let Some(dx) = cholesky.solve(&equations, lambda) else {
                    lambda *= 10.0;
                    continue;
                };
                retract_into(values, dx, &mut candidate);
                let mut new_error = graph.error(&candidate);
                if new_error.is_finite() && new_error < error {
                    let mut scale = 2.0;
                    while scale <= self.max_step_extrapolation {
                        for (l, d) in longer_step.iter_mut().zip(dx) {
                            *l = scale * d;
                        }
                        retract_into(values, &longer_step, &mut extrapolated);
                        let longer_error = graph.error(&extrapolated);
                        if !(longer_error.is_finite() && longer_error < new_error) {
                            break;
                        }
                        new_error = longer_error;
                        std::mem::swap(&mut candidate, &mut extrapolated);
                        scale *= 2.0;
                    }
                    let decrease = (error - new_error) / error.max(1e-300);
                    std::mem::swap(values, &mut candidate);
                    error = new_error;
                    lambda = (lambda / 10.0).max(1e-12);
                    improved = decrease >= self.relative_tolerance;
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::factor::{Factor, FactorKind};
    use crate::backend::plane::Plane;
    use crate::backend::robust_kernel::RobustKernel;
    use nalgebra::{Isometry3, Translation3, UnitQuaternion};

    fn pose(x: f64, y: f64, yaw: f64) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(x, y, 0.8),
            UnitQuaternion::from_scaled_axis(Vector3::z() * yaw),
        )
    }

    /// A corridor: walls at y = +-1, floor, ceiling at 2.5 m, end wall at
    /// x = 12; poses every metre with a slow turn.
    fn truth() -> (Vec<Isometry3<f64>>, Vec<Plane>) {
        let poses = (0..10)
            .map(|k| pose(k as f64, 0.05 * (k as f64).sin(), 0.03 * (k as f64).cos()))
            .collect();
        let planes = [
            (Vector3::y(), -1.0),
            (-Vector3::y(), -1.0),
            (Vector3::z(), 0.0),
            (-Vector3::z(), 2.5),
            (-Vector3::x(), 12.0),
        ]
        .iter()
        .map(|(n, d)| Plane::from_normal_distance(n, *d).unwrap())
        .collect();
        (poses, planes)
    }

    fn factor(kind: FactorKind, sigma: f64, dim: usize) -> Factor {
        Factor {
            kind,
            sigmas: vec![sigma; dim],
            kernel: RobustKernel::Huber(1.345),
        }
    }

    #[test]
    fn a_graph_with_known_planes_and_perturbed_poses_converges_to_the_truth() {
        let (poses, planes) = truth();
        let base = [0, 0, 0, 1, 2];
        let mut g = FactorGraph::default();
        g.add(factor(
            FactorKind::PosePrior {
                pose: 0,
                prior: poses[0],
            },
            1e-3,
            6,
        ));
        for i in 1..poses.len() {
            g.add(factor(
                FactorKind::Odometry {
                    from: i - 1,
                    to: i,
                    measured: poses[i - 1].inverse() * poses[i],
                },
                0.1,
                6,
            ));
        }
        for (j, plane) in planes.iter().enumerate() {
            for (i, p) in poses.iter().enumerate().skip(base[j]) {
                g.add(factor(
                    FactorKind::PlaneObservation {
                        base: base[j],
                        pose: i,
                        plane: j,
                        measured: plane.transformed(&p.inverse()),
                    },
                    0.01,
                    3,
                ));
            }
        }
        g.add(factor(
            FactorKind::Parallel {
                a: (0, 0),
                b: (1, 0),
            },
            0.01,
            3,
        ));
        g.add(factor(
            FactorKind::Perpendicular {
                a: (0, 0),
                b: (2, 0),
            },
            0.01,
            1,
        ));
        g.add(factor(
            FactorKind::Perpendicular {
                a: (4, 2),
                b: (3, 1),
            },
            0.01,
            1,
        ));

        // Drifted start: errors growing along the trajectory (up to 0.3 m
        // and 6 deg), all poses inside the corridor (seen from the wrong
        // side of a wall, a plane looks like its mirror image on S^3).
        let start: Vec<Isometry3<f64>> = poses
            .iter()
            .enumerate()
            .map(|(k, p)| {
                let e = k as f64;
                p * Isometry3::from_parts(
                    Translation3::new(0.03 * e, 0.03 * e, -0.01 * e),
                    UnitQuaternion::from_scaled_axis(Vector3::new(0.004, -0.004, 0.012) * e),
                )
            })
            .collect();
        let init_planes: Vec<Plane> = planes
            .iter()
            .enumerate()
            .map(|(j, pl)| pl.transformed(&poses[base[j]].inverse()))
            .collect();
        let exact = Values {
            poses: poses.clone(),
            planes: init_planes.clone(),
        };
        for (i, f) in g.factors.iter().enumerate() {
            assert!(
                f.error(&exact) < 1e-12,
                "factor {i} {:?} at the truth: {}",
                f.kind,
                f.error(&exact)
            );
        }
        let exact = Values {
            poses: poses.clone(),
            planes: init_planes.clone(),
        };
        assert!(g.error(&exact) < 1e-20, "the truth has zero error");
        let drifted = Values {
            poses: start,
            planes: init_planes,
        };
        let before = drifted.poses.last().unwrap().translation.vector - poses[9].translation.vector;
        assert!(before.norm() > 0.3);
        // With the default step extrapolation and without it.
        for max_step_extrapolation in [8.0, 1.0] {
            let mut values = drifted.clone();
            let report = LevenbergMarquardt {
                max_step_extrapolation,
                ..LevenbergMarquardt::default()
            }
            .solve(&g, &mut values)
            .unwrap();
            assert!(
                report.final_error < 1e-6 * report.initial_error,
                "{max_step_extrapolation}: {report:?}"
            );
            for (est, tru) in values.poses.iter().zip(&poses) {
                let d = est.inverse() * tru;
                assert!(d.translation.vector.norm() < 1e-4, "{d}");
                assert!(d.rotation.angle() < 1e-5);
            }
            for (j, (est, tru)) in values.planes.iter().zip(&planes).enumerate() {
                let world = est.transformed(&values.poses[base[j]]);
                assert!(world.local(tru).norm() < 1e-5, "plane {j}");
            }
        }
    }

    #[test]
    fn unconstrained_and_dangling_variables_are_refused() {
        let (poses, _) = truth();
        let mut g = FactorGraph::default();
        let mut v = Values {
            poses: poses[..2].to_vec(),
            planes: Vec::new(),
        };
        assert_eq!(
            LevenbergMarquardt::default().solve(&g, &mut v),
            Err(SolveError::EmptyGraph)
        );
        g.add(factor(
            FactorKind::PosePrior {
                pose: 0,
                prior: poses[0],
            },
            1e-3,
            6,
        ));
        assert_eq!(
            LevenbergMarquardt::default().solve(&g, &mut v),
            Err(SolveError::Unconstrained(VarKey::Pose(1)))
        );
        g.add(factor(
            FactorKind::Odometry {
                from: 1,
                to: 2,
                measured: poses[0],
            },
            0.1,
            6,
        ));
        assert_eq!(
            LevenbergMarquardt::default().solve(&g, &mut v),
            Err(SolveError::DanglingFactor(1))
        );
    }
}
