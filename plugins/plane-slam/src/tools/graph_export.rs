//! A plain JSON form of one factor graph with its starting values, so other
//! solvers (benches/gtsam_plane_slam.py runs GTSAM on it) can solve the very
//! problem our plugin solved after a submap update.
//!
//! One object per update (JSON lines): `poses` [[x, y, z, qx, qy, qz, qw]],
//! `planes` [[a, b, c, d]] (each in its base pose's frame), and `factors`,
//! each with `type` (prior, odometry, plane, perpendicular, parallel,
//! doppler: `measured` [x, y, z] and `sqrt_information` 3x3 row-major), its
//! variables, measurement, `sigmas` and `kernel` ({"kind": "huber", "k": 1.345}),
//! plus `ours`: our solver's report on it.

use crate::backend::factor::Factor;
use crate::backend::factor::{FactorKind, Values};
use crate::backend::factor_graph::FactorGraph;
use crate::backend::plane::Plane;
use crate::backend::robust_kernel::RobustKernel;
use crate::backend::solver::SolveReport;
use nalgebra::{Isometry3, Matrix3, Quaternion, Translation3, UnitQuaternion, Vector3, Vector4};
use serde_json::{Value, json};

/// Why an exported graph cannot be read back.
#[derive(Clone, Debug, PartialEq)]
pub enum GraphImportError {
    /// A field is missing or has the wrong type; the path names it.
    Field(String),
    /// A factor type is unknown.
    UnknownFactor(String),
    /// A plane or pose value is degenerate.
    Degenerate(String),
}

impl std::fmt::Display for GraphImportError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Field(p) => write!(f, "missing or mistyped field `{p}`"),
            Self::UnknownFactor(t) => write!(f, "unknown factor type `{t}`"),
            Self::Degenerate(p) => write!(f, "degenerate value at `{p}`"),
        }
    }
}

impl std::error::Error for GraphImportError {}

fn floats(v: &Value, path: &str, n: usize) -> Result<Vec<f64>, GraphImportError> {
    let a = v
        .as_array()
        .filter(|a| a.len() == n)
        .ok_or_else(|| GraphImportError::Field(path.to_string()))?;
    a.iter()
        .map(|x| {
            x.as_f64()
                .ok_or_else(|| GraphImportError::Field(path.to_string()))
        })
        .collect()
}

fn index(v: &Value, path: &str) -> Result<usize, GraphImportError> {
    v.as_u64()
        .map(|x| x as usize)
        .ok_or_else(|| GraphImportError::Field(path.to_string()))
}

fn pose_from(v: &Value, path: &str) -> Result<Isometry3<f64>, GraphImportError> {
    let p = floats(v, path, 7)?;
    let q = Quaternion::new(p[6], p[3], p[4], p[5]);
    if q.norm() < 1e-9 {
        return Err(GraphImportError::Degenerate(path.to_string()));
    }
    Ok(Isometry3::from_parts(
        Translation3::new(p[0], p[1], p[2]),
        UnitQuaternion::from_quaternion(q),
    ))
}

fn plane_from(v: &Value, path: &str) -> Result<Plane, GraphImportError> {
    let p = floats(v, path, 4)?;
    Plane::from_coords(&Vector4::new(p[0], p[1], p[2], p[3]))
        .map_err(|_| GraphImportError::Degenerate(path.to_string()))
}

fn pair(v: &Value, path: &str) -> Result<(usize, usize), GraphImportError> {
    let a = floats(v, path, 2)?;
    Ok((a[0] as usize, a[1] as usize))
}

/// Reads back an object written by [`export_graph`]: the graph and its
/// starting values.
pub fn import_graph(v: &Value) -> Result<(FactorGraph, Values), GraphImportError> {
    let list = |k: &str| {
        v[k].as_array()
            .ok_or_else(|| GraphImportError::Field(k.to_string()))
    };
    let poses = list("poses")?
        .iter()
        .enumerate()
        .map(|(i, p)| pose_from(p, &format!("poses[{i}]")))
        .collect::<Result<Vec<_>, _>>()?;
    let planes = list("planes")?
        .iter()
        .enumerate()
        .map(|(j, p)| plane_from(p, &format!("planes[{j}]")))
        .collect::<Result<Vec<_>, _>>()?;
    let mut graph = FactorGraph::default();
    for (i, f) in list("factors")?.iter().enumerate() {
        let at = |k: &str| format!("factors[{i}].{k}");
        let kind = match f["type"]
            .as_str()
            .ok_or_else(|| GraphImportError::Field(at("type")))?
        {
            "prior" => FactorKind::PosePrior {
                pose: index(&f["pose"], &at("pose"))?,
                prior: pose_from(&f["prior"], &at("prior"))?,
            },
            "odometry" => FactorKind::Odometry {
                from: index(&f["from"], &at("from"))?,
                to: index(&f["to"], &at("to"))?,
                measured: pose_from(&f["measured"], &at("measured"))?,
            },
            "plane" => FactorKind::PlaneObservation {
                base: index(&f["base"], &at("base"))?,
                pose: index(&f["pose"], &at("pose"))?,
                plane: index(&f["plane"], &at("plane"))?,
                measured: plane_from(&f["measured"], &at("measured"))?,
            },
            "perpendicular" => FactorKind::Perpendicular {
                a: pair(&f["a"], &at("a"))?,
                b: pair(&f["b"], &at("b"))?,
            },
            "parallel" => FactorKind::Parallel {
                a: pair(&f["a"], &at("a"))?,
                b: pair(&f["b"], &at("b"))?,
            },
            "doppler" => {
                let d = floats(&f["measured"], &at("measured"), 3)?;
                let w = floats(&f["sqrt_information"], &at("sqrt_information"), 9)?;
                FactorKind::DopplerTranslation {
                    from: index(&f["from"], &at("from"))?,
                    to: index(&f["to"], &at("to"))?,
                    measured: Vector3::new(d[0], d[1], d[2]),
                    sqrt_information: Matrix3::from_row_slice(&w),
                }
            }
            other => return Err(GraphImportError::UnknownFactor(other.to_string())),
        };
        let kernel: RobustKernel = serde_json::from_value(f["kernel"].clone())
            .map_err(|_| GraphImportError::Field(at("kernel")))?;
        let sigmas = f["sigmas"]
            .as_array()
            .ok_or_else(|| GraphImportError::Field(at("sigmas")))?
            .iter()
            .map(|x| {
                x.as_f64()
                    .ok_or_else(|| GraphImportError::Field(at("sigmas")))
            })
            .collect::<Result<Vec<_>, _>>()?;
        graph.add(Factor {
            kind,
            sigmas,
            kernel,
        });
    }
    Ok((graph, Values { poses, planes }))
}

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
                FactorKind::DopplerTranslation {
                    from,
                    to,
                    measured,
                    sqrt_information,
                } => {
                    let rows: Vec<f64> = (0..3)
                        .flat_map(|r| (0..3).map(move |c| sqrt_information[(r, c)]))
                        .collect();
                    json!({"type": "doppler", "from": from, "to": to,
                           "measured": measured.as_slice(), "sqrt_information": rows})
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
            FactorKind::DopplerTranslation {
                from: 0,
                to: 1,
                measured: Vector3::new(1.0, 0.2, -0.1),
                sqrt_information: Matrix3::new(9.0, 1.0, 0.0, 0.0, 7.0, -2.0, 0.0, 0.0, 11.0),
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
            [
                "prior",
                "odometry",
                "plane",
                "perpendicular",
                "parallel",
                "doppler"
            ]
        );
        assert_eq!(v["factors"][2]["kernel"]["kind"], "huber");
        assert_eq!(
            v["factors"][2]["measured"][3].as_f64().unwrap(),
            plane.coords()[3]
        );
        assert_eq!(v["poses"][1][6], 1.0);
        assert_eq!(v["factors"][5]["sqrt_information"][5], -2.0, "row-major");
        assert_eq!(v["update"], 3);
        let (back, start) = import_graph(&v).unwrap();
        // Equal up to the renormalisation of planes on reading (an ulp).
        assert_eq!(back.factors.len(), g.factors.len());
        for (a, b) in back.factors.iter().zip(&g.factors) {
            assert_eq!(
                (a.dim(), a.keys(), &a.sigmas, a.kernel),
                (b.dim(), b.keys(), &b.sigmas, b.kernel)
            );
            assert!((a.whitened_residual(&start) - b.whitened_residual(&values)).norm() < 1e-12);
        }
        let mut broken = v.clone();
        broken["factors"][1]["type"] = json!("loop");
        assert_eq!(
            import_graph(&broken).unwrap_err(),
            GraphImportError::UnknownFactor("loop".into())
        );
    }
}
