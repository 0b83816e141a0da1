//! The `map-eval` plugin: the map of an estimated depth against the map of a
//! reference depth (the LiDAR labels), both built from the same poses in one
//! node, compared at end of stream (thesis section 6.1).
//!
//! Two `occupancy-mapper`s and the `map-compare` tool do the same through
//! files; this node is for a pipeline that should print its own score. Both
//! maps use OctoMap's default sensor model and the same `resolution`,
//! `max_range` and `extrinsics`. At end of stream it writes the comparison
//! (voxel precision, recall, F-score, Chamfer distance; see
//! [`crate::compare`]) as a Markdown table and JSON, the estimate's map as
//! `<name>.bt` and `<name>_topdown.png`, and logs the scores.

use crate::bt::save_bt;
use crate::compare::{CompareError, MapComparison, compare_maps, markdown_table};
use crate::export::{ExportError, top_down, write_png};
use crate::insertion_params::{GridParams, MountParams, ThreadParams, file_stem};
use crate::map::OccupancyMap;
use crate::plugin::{DepthPixels, pixels_to_world};
use crate::scan::ScanIntegrator;
use crate::sensor_model::SensorModel;
use radarflow_core::output_path::ensure_writable_dir;
use radarflow_core::prelude::*;
use radarflow_kinds::{DepthImage, Pose};
use std::path::PathBuf;

/// The `map-eval` plugin.
pub struct MapEval {
    id: String,
    estimate: OccupancyMap,
    reference: OccupancyMap,
    integrator: ScanIntegrator,
    extrinsics: Pose,
    max_range: Option<f64>,
    out_dir: PathBuf,
    name: String,
    method: String,
    sequence: String,
    ceiling: f64,
    points: Vec<[f32; 3]>,
    frames: u64,
}

impl MapEval {
    /// Inserts one depth image into `map` from `sensor` = T_world<-sensor.
    fn integrate(&mut self, which: Which, depth: &DepthImage<'_>, sensor: &Pose) {
        pixels_to_world(
            DepthPixels {
                depth: depth.depth(),
                valid: depth.valid(),
                azimuth: depth.azimuth(),
                elevation: depth.elevation(),
            },
            sensor,
            None,
            &mut self.points,
        );
        let origin = sensor.translation.map(|x| x as f32);
        let map = match which {
            Which::Estimate => &mut self.estimate,
            Which::Reference => &mut self.reference,
        };
        self.integrator
            .insert(map, origin, &self.points, self.max_range);
    }

    /// The comparison of the maps built so far.
    pub fn comparison(&self) -> Result<MapComparison, CompareError> {
        compare_maps(&self.reference, &self.estimate)
    }
}

/// Params of `map-eval`.
#[derive(Params)]
pub struct EvalParams {
    #[param(flatten)]
    grid: GridParams,
    #[param(flatten)]
    mount: MountParams,
    #[param(flatten)]
    threads: ThreadParams,
    /// output folder (relative to the graph file; created)
    #[param(default = "map_eval")]
    out_dir: String,
    /// file stem of the outputs
    #[param(default = "map")]
    name: String,
    /// method name of the table row
    #[param(default = "estimate")]
    method: String,
    /// sequence name of the table row
    #[param(default = "sequence")]
    sequence: String,
    /// top-down PNG: voxels above this world z are removed, m
    #[param(default = 2.0)]
    ceiling: f64,
}

/// Ports of `map-eval`.
#[derive(Ports)]
pub struct EvalPorts {
    /// estimated depth (cfar, learned)
    #[input(schema = DepthImage::schema(None, None))]
    estimate: Port,
    /// reference depth (lidar-depth)
    #[input(schema = DepthImage::schema(None, None))]
    reference: Port,
    /// T_world<-cascade at the frame's stamp
    #[input(schema = Pose::schema())]
    pose: Port,
}
const IO: EvalPorts = EvalPorts::PORTS;

/// What the evaluator's params make, checked beyond what their declarations
/// check (the map, the extrinsics, the file stem): [`EvalConfig::check`] is
/// the one function both `output_schemas` (what `radarflow check` runs) and
/// `new` call.
struct EvalConfig {
    extrinsics: Pose,
    max_range: Option<f64>,
    name: String,
}

impl EvalConfig {
    fn check(p: &EvalParams) -> Result<EvalConfig, PluginError> {
        OccupancyMap::new(p.grid.resolution, SensorModel::default())
            .map_err(|e| PluginError::new(e.to_string()))?;
        Ok(EvalConfig {
            extrinsics: p.mount.rigid()?,
            max_range: p.grid.max_range()?,
            name: file_stem(&p.name)?,
        })
    }
}

#[derive(Clone, Copy)]
enum Which {
    Estimate,
    Reference,
}

/// The comparison as a JSON object (NaN and infinities as null).
fn comparison_json(method: &str, sequence: &str, frames: u64, m: &MapComparison) -> String {
    let f = |x: f64| x.is_finite().then_some(x);
    let doc = serde_json::json!({
        "method": method,
        "sequence": sequence,
        "frames": frames,
        "reference_occupied": m.reference_occupied,
        "candidate_occupied": m.candidate_occupied,
        "true_positives": m.true_positives,
        "precision": f(m.precision),
        "recall": f(m.recall),
        "f_score": f(m.f_score),
        "chamfer_m": f(m.chamfer_m),
        "candidate_to_reference_m": f(m.candidate_to_reference_m),
        "reference_to_candidate_m": f(m.reference_to_candidate_m),
    });
    serde_json::to_string_pretty(&doc).expect("JSON of plain values") + "\n"
}

impl Stage for MapEval {
    const NAME: &'static str = "map-eval";
    const SUMMARY: &'static str = "Occupancy map of an estimated depth vs the map of the LiDAR depth, same poses: voxel F-score, Chamfer.";
    const DOC: &'static str = "Builds two OctoMap-compatible maps from the same poses (`pose` = T_world<-cascade, \
             `extrinsics` = T_cascade<-sensor), one from `estimate`, one from `reference`, with \
             OctoMap's default sensor model. At end of stream writes <out_dir>/<name>_eval.md and \
             <name>_eval.json (voxel precision, recall, F-score of the occupied voxels, Chamfer \
             distance), <name>.bt and <name>_topdown.png of the estimate's map, and logs the scores.";
    const VERSION: &'static str = env!("CARGO_PKG_VERSION");
    type Params = EvalParams;
    type Ports = EvalPorts;

    fn output_schemas(p: &EvalParams, _inputs: &PortSchemas) -> Result<PortSchemas, String> {
        EvalConfig::check(p).map_err(|e| e.to_string())?;
        Ok(<Self as Plugin>::descriptor().declared_outputs())
    }

    fn new(p: EvalParams, ctx: &NodeContext) -> Result<Self, PluginError> {
        let c = EvalConfig::check(&p)?;
        let map = || {
            OccupancyMap::new(p.grid.resolution, SensorModel::default())
                .map_err(|e| PluginError::new(e.to_string()))
        };
        let out_dir = ctx.resolve_path(&p.out_dir);
        // Now, not after the whole run: the results are written at end of stream.
        ensure_writable_dir(&out_dir)
            .map_err(|e| PluginError::new(format!("param `out_dir`: {e}")))?;
        Ok(MapEval {
            id: ctx.node_id.clone(),
            estimate: map()?,
            reference: map()?,
            integrator: ScanIntegrator::new(p.threads.threads),
            extrinsics: c.extrinsics,
            max_range: c.max_range,
            out_dir,
            name: c.name,
            method: p.method,
            sequence: p.sequence,
            ceiling: p.ceiling,
            points: Vec::new(),
            frames: 0,
        })
    }

    fn process(&mut self, inputs: &Inputs, _outputs: &mut Outputs) -> Result<Flow, PluginError> {
        let estimate = DepthImage::view(inputs.require(IO.estimate)?)?;
        let reference = DepthImage::view(inputs.require(IO.reference)?)?;
        let pose = Pose::read(inputs.require(IO.pose)?)?;
        let world = Pose::from_array(pose.to_array())
            .ok_or_else(|| PluginError::new(format!("pose {pose:?} is not a rigid transform")))?;
        let sensor = world.compose(&self.extrinsics);
        self.integrate(Which::Estimate, &estimate, &sensor);
        self.integrate(Which::Reference, &reference, &sensor);
        self.frames += 1;
        Ok(Flow::Continue)
    }

    fn stop(&mut self) -> Result<(), PluginError> {
        let dir = &self.out_dir;
        std::fs::create_dir_all(dir)
            .map_err(|e| PluginError::new(format!("cannot create {}: {e}", dir.display())))?;
        let write = |file: String, text: &str| -> Result<(), PluginError> {
            let p = dir.join(file);
            std::fs::write(&p, text)
                .map_err(|e| PluginError::new(format!("cannot write {}: {e}", p.display())))
        };
        self.estimate.prune();
        self.reference.prune();
        let m = self
            .comparison()
            .map_err(|e| PluginError::new(format!("comparing the maps: {e}")))?;
        let row = format!("{} ({})", self.method, self.sequence);
        write(
            format!("{}_eval.md", self.name),
            &markdown_table(&[(row, m)]),
        )?;
        write(
            format!("{}_eval.json", self.name),
            &comparison_json(&self.method, &self.sequence, self.frames, &m),
        )?;
        let bt = dir.join(format!("{}.bt", self.name));
        save_bt(&self.estimate, &bt)
            .map_err(|e| PluginError::new(format!("{}: {e}", bt.display())))?;
        match top_down(&self.estimate, self.ceiling, 4) {
            Ok(img) => {
                let png = dir.join(format!("{}_topdown.png", self.name));
                write_png(&img, &png)
                    .map_err(|e| PluginError::new(format!("{}: {e}", png.display())))?;
            }
            Err(ExportError::NothingToDraw) => {}
            Err(e) => return Err(PluginError::new(e.to_string())),
        }
        tracing::info!(node = %self.id, frames = self.frames,
            "map-eval: {} vs reference map: precision {:.3}, recall {:.3}, F-score {:.3}, Chamfer {:.3} m ({} / {} occupied voxels), in {}",
            self.method, m.precision, m.recall, m.f_score, m.chamfer_m, m.candidate_occupied, m.reference_occupied, dir.display());
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_json_row_names_its_fields_and_writes_nan_as_null() {
        let m = MapComparison {
            reference_occupied: 10,
            candidate_occupied: 0,
            true_positives: 0,
            precision: f64::NAN,
            recall: 0.0,
            f_score: 0.0,
            candidate_to_reference_m: f64::NAN,
            reference_to_candidate_m: f64::INFINITY,
            chamfer_m: f64::NAN,
        };
        let j: serde_json::Value =
            serde_json::from_str(&comparison_json("CFAR", "hallway \"7\"", 3, &m)).unwrap();
        assert_eq!(j["method"], "CFAR");
        assert_eq!(j["sequence"], "hallway \"7\"");
        assert_eq!(j["frames"], 3);
        assert!(j["precision"].is_null() && j["reference_to_candidate_m"].is_null());
        assert_eq!(j["recall"], 0.0);
        assert_eq!(j["reference_occupied"], 10);
    }

    use crate::plugin::tests::{params_with, refused_values};

    #[test]
    fn check_refuses_exactly_what_new_refuses() {
        let tmp = tempfile::tempdir().unwrap();
        let ctx = NodeContext {
            graph_dir: tmp.path().to_path_buf(),
            ..NodeContext::default()
        };
        let ok = params_with::<MapEval>(&[]);
        assert!(<MapEval as Plugin>::output_schemas(&ok, &PortSchemas::new()).is_ok());
        assert!(<MapEval as Plugin>::new(&ok, &ctx).is_ok());
        for (name, value, words) in refused_values() {
            let p = params_with::<MapEval>(&[(name, value.clone())]);
            let checked = <MapEval as Plugin>::output_schemas(&p, &PortSchemas::new())
                .expect_err(&format!("check accepted {name} = {value}"));
            let run = <MapEval as Plugin>::new(&p, &ctx)
                .err()
                .unwrap_or_else(|| panic!("new accepted {name} = {value}"));
            assert!(checked.contains(words), "{checked}");
            assert_eq!(checked, run.to_string());
        }
    }

    #[test]
    fn an_unwritable_out_dir_fails_new_not_the_end_of_stream() {
        let tmp = tempfile::tempdir().unwrap();
        std::fs::write(tmp.path().join("plain"), b"x").unwrap();
        let ctx = NodeContext {
            graph_dir: tmp.path().to_path_buf(),
            ..NodeContext::default()
        };
        for dir in ["plain/eval", "/proc/radarflow-eval"] {
            let p = params_with::<MapEval>(&[("out_dir", ParamValue::String(dir.into()))]);
            let e = <MapEval as Plugin>::new(&p, &ctx)
                .err()
                .unwrap_or_else(|| panic!("out_dir {dir} accepted"))
                .to_string();
            assert!(e.contains("`out_dir`") && e.contains(dir), "{e}");
        }
    }
}
