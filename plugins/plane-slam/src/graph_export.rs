//! A plain JSON form of one factor graph with its starting values, so other
//! solvers (benches/gtsam_plane_slam.py runs GTSAM on it) can solve the very
//! problem our plugin solved after a submap update.
//!
//! One object per update (JSON lines): `poses` [[x, y, z, qx, qy, qz, qw]],
//! `planes` [[a, b, c, d]] (each in its base pose's frame), and `factors`,
//! each with `type` (prior, odometry, plane, perpendicular, parallel), its
//! variables, measurement, `sigmas` and `kernel` ({"kind": "huber", "k": 1.345}),
//! plus `ours`: our solver's report on it.

use crate::factor::{FactorKind, Values};
use crate::factor_graph::FactorGraph;
use crate::solver::SolveReport;
use nalgebra::Isometry3;
use serde_json::{Value, json};

fn pose_array(p: &Isometry3<f64>) -> [f64; 7] {
    let t = p.translation.vector;
    let q = p.rotation.quaternion();
    [t.x, t.y, t.z, q.i, q.j, q.k, q.w]
}

/// The JSON object of `graph` starting from `values`, solved by us as
/// `report`.
pub fn export_graph(
    update: usize,
    graph: &FactorGraph,
    values: &Values,
    report: &SolveReport,
) -> Value {
    let factors: Vec<Value> = graph
        .factors
        .iter()
        .map(|f| {
            let mut v = match &f.kind {
                FactorKind::PosePrior { pose, prior } => {
                    json!({"type": "prior", "pose": pose, "prior": pose_array(prior)})
                }
                FactorKind::Odometry { from, to, measured } => {
                    json!({"type": "odometry", "from": from, "to": to, "measured": pose_array(measured)})
                }
                FactorKind::PlaneObservation {
                    base,
                    pose,
                    plane,
                    measured,
                } => json!({"type": "plane", "base": base, "pose": pose, "plane": plane,
                            "measured": measured.coords().as_slice()}),
                FactorKind::Perpendicular { a, b } => {
                    json!({"type": "perpendicular", "a": [a.0, a.1], "b": [b.0, b.1]})
                }
                FactorKind::Parallel { a, b } => {
                    json!({"type": "parallel", "a": [a.0, a.1], "b": [b.0, b.1]})
                }
            };
            v["sigmas"] = json!(f.sigmas);
            v["kernel"] = json!(f.kernel);
            v
        })
        .collect();
    json!({
        "update": update,
        "poses": values.poses.iter().map(pose_array).collect::<Vec<_>>(),
        "planes": values.planes.iter().map(|p| p.coords().as_slice().to_vec()).collect::<Vec<_>>(),
        "factors": factors,
        "ours": report,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::factor::Factor;
    use crate::plane::Plane;
    use crate::robust_kernel::RobustKernel;
    use nalgebra::Vector3;

    #[test]
    fn every_factor_kind_is_exported_with_its_noise() {
        let mut g = FactorGraph::default();
        let id = Isometry3::identity();
        let plane = Plane::from_normal_distance(&Vector3::y(), -1.0).unwrap();
        for kind in [
            FactorKind::PosePrior { pose: 0, prior: id },
            FactorKind::Odometry {
                from: 0,
                to: 1,
                measured: id,
            },
            FactorKind::PlaneObservation {
                base: 0,
                pose: 1,
                plane: 0,
                measured: plane,
            },
            FactorKind::Perpendicular {
                a: (0, 0),
                b: (1, 1),
            },
            FactorKind::Parallel {
                a: (0, 0),
                b: (1, 1),
            },
        ] {
            g.add(Factor {
                kind,
                sigmas: vec![0.1],
                kernel: RobustKernel::Huber(1.345),
            });
        }
        let values = Values {
            poses: vec![id, id],
            planes: vec![plane, plane],
        };
        let v = export_graph(3, &g, &values, &SolveReport::default());
        let types: Vec<&str> = v["factors"]
            .as_array()
            .unwrap()
            .iter()
            .map(|f| f["type"].as_str().unwrap())
            .collect();
        assert_eq!(
            types,
            ["prior", "odometry", "plane", "perpendicular", "parallel"]
        );
        assert_eq!(v["factors"][2]["kernel"]["kind"], "huber");
        assert_eq!(
            v["factors"][2]["measured"][3].as_f64().unwrap(),
            plane.coords()[3]
        );
        assert_eq!(v["poses"][1][6], 1.0);
        assert_eq!(v["update"], 3);
    }
}
