//! The `occupancy-mapper` plugin: depth images + poses in, an OctoMap map
//! out.
//!
//! Each frame's valid depth pixels become sensor-frame points (x = r cos(el)
//! cos(az), y = r cos(el) sin(az), z = r sin(el)), go to the world through
//! `T_world<-cascade` (the `pose` input) times the `extrinsics` param
//! (`T_cascade<-sensor`), and are inserted as one scan from the sensor
//! origin with OctoMap's semantics and the `max_range` truncation. Invalid
//! pixels are skipped, or with `clear_invalid` cleared as max-range rays
//! (free space only). Each frame sends a small statistics tensor; at end of
//! stream the map is written to `out_dir` as `<name>.bt`, `<name>.ply`
//! (occupied voxel centres) and `<name>_topdown.png` (ceiling above
//! `ceiling` m removed, colour by height).

use crate::bt::save_bt;
use crate::export::{top_down, write_ply, write_png};
use crate::insertion_params::{GridParams, MountParams, ThreadParams, file_stem};
use crate::map::OccupancyMap;
use crate::scan::ScanIntegrator;
use crate::sensor_model::SensorModel;
use radarflow_core::output_path::ensure_writable_dir;
use radarflow_core::prelude::*;
use radarflow_kinds::{DepthImage, PointCloud, Pose};
use std::path::PathBuf;
use std::time::Instant;

/// The fields of the `stats` tensor, in order.
pub const STATS_FIELDS: [&str; 9] = [
    "frame",
    "points",
    "free_updates",
    "occupied_updates",
    "known_voxels",
    "occupied_voxels",
    "blocks",
    "memory_bytes",
    "insert_ms",
];

/// The `occupancy-mapper` plugin.
pub struct OccupancyMapper {
    map: OccupancyMap,
    integrator: ScanIntegrator,
    extrinsics: Pose,
    max_range: Option<f64>,
    clear_invalid: bool,
    out_dir: Option<PathBuf>,
    name: String,
    ceiling: f64,
    scale: u32,
    points: Vec<[f32; 3]>,
    frames: u64,
    publish_every: u64,
}

/// Most occupied voxel centres one `occupied` message carries; a larger map
/// is sent evenly thinned to this many.
pub const MAX_PUBLISHED_VOXELS: usize = 200_000;

fn stats_schema() -> PortSchema {
    PortSchema::tensors(vec![TensorSchema::new(
        "stats",
        DType::F64,
        Shape::fixed(&[STATS_FIELDS.len()]),
    )])
}

/// Params of `occupancy-mapper`.
#[derive(Params)]
pub struct MapperParams {
    #[param(flatten)]
    grid: GridParams,
    /// probability of a hit (OctoMap default 0.7)
    #[param(default = 0.7, range = 0.0..=1.0)]
    prob_hit: f64,
    /// probability of a miss (OctoMap default 0.4)
    #[param(default = 0.4, range = 0.0..=1.0)]
    prob_miss: f64,
    /// lower clamping probability (OctoMap default)
    #[param(default = 0.1192, range = 0.0..=1.0)]
    clamp_min: f64,
    /// upper clamping probability (OctoMap default)
    #[param(default = 0.971, range = 0.0..=1.0)]
    clamp_max: f64,
    /// occupied at or above this probability
    #[param(default = 0.5, range = 0.0..=1.0)]
    occupancy_threshold: f64,
    #[param(flatten)]
    mount: MountParams,
    /// insert invalid pixels as max-range rays (free space only; needs max_range > 0)
    #[param(default = false)]
    clear_invalid: bool,
    #[param(flatten)]
    threads: ThreadParams,
    /// folder for the end-of-stream files (relative to the graph); empty: none
    #[param(default = "")]
    out_dir: String,
    /// file stem of the end-of-stream files
    #[param(default = "map")]
    name: String,
    /// top-down PNG: voxels above this world z are removed, m
    #[param(default = 0.8)]
    ceiling: f64,
    /// top-down PNG: pixels per voxel edge
    #[param(default = 4, range = 1..=64)]
    pixels_per_voxel: u32,
    /// every this many frames, send the occupied voxel centres on `occupied`
    /// (world frame, for recordings and the live view); 0: never
    #[param(default = 0, range = 0..=1000000)]
    publish_every: u32,
}

/// Ports of `occupancy-mapper`.
#[derive(Ports)]
pub struct MapperPorts {
    /// depth image with validity mask (lidar-depth, cfar, learned)
    #[input(schema = DepthImage::schema(None, None))]
    depth: Port,
    /// T_world<-cascade at the frame's stamp
    #[input(schema = Pose::schema())]
    pose: Port,
    /// map statistics per frame
    #[output(schema = stats_schema())]
    stats: Port,
    /// occupied voxel centres (x, y, z, 1) in the world frame, every
    /// `publish_every` frames
    #[output(schema = PointCloud::schema(Some(MAX_PUBLISHED_VOXELS)))]
    occupied: Port,
}
const IO: MapperPorts = MapperPorts::PORTS;

/// A depth image as plain slices, row-major `[elevation][azimuth]`.
#[derive(Clone, Copy, Debug)]
pub struct DepthPixels<'a> {
    /// Range per pixel, metres.
    pub depth: &'a [f32],
    /// Non-zero where the range is a measurement.
    pub valid: &'a [u8],
    /// Azimuth per column, radians.
    pub azimuth: &'a [f32],
    /// Elevation per row, radians.
    pub elevation: &'a [f32],
}

/// Puts the valid pixels (finite, positive range) into `out` as world
/// points through `sensor` = T_world<-sensor; invalid pixels become points
/// at `invalid_range` along their ray when it is given (so that they clear
/// free space as max-range rays), and are skipped otherwise.
pub fn pixels_to_world(
    px: DepthPixels<'_>,
    sensor: &Pose,
    invalid_range: Option<f64>,
    out: &mut Vec<[f32; 3]>,
) {
    out.clear();
    let na = px.azimuth.len();
    for (e, &el) in px.elevation.iter().enumerate() {
        let el = f64::from(el);
        for (a, &az) in px.azimuth.iter().enumerate() {
            let i = e * na + a;
            let r = f64::from(px.depth[i]);
            let r = if px.valid[i] != 0 && r.is_finite() && r > 0.0 {
                r
            } else if let Some(far) = invalid_range {
                far
            } else {
                continue;
            };
            let az = f64::from(az);
            let p = [
                r * el.cos() * az.cos(),
                r * el.cos() * az.sin(),
                r * el.sin(),
            ];
            out.push(sensor.apply(p).map(|x| x as f32));
        }
    }
}

/// What the mapper's params make, checked beyond what their declarations
/// check (the sensor model, the map, the extrinsics, the file stem):
/// [`MapperConfig::check`] is the one function both `output_schemas` (what
/// `radarflow check` runs) and `new` call, so that `check` refuses whatever
/// `run` would.
struct MapperConfig {
    model: SensorModel,
    extrinsics: Pose,
    max_range: Option<f64>,
    name: String,
}

impl MapperConfig {
    fn check(p: &MapperParams) -> Result<MapperConfig, PluginError> {
        let model = SensorModel::from_probabilities(
            p.prob_hit,
            p.prob_miss,
            p.clamp_min,
            p.clamp_max,
            p.occupancy_threshold,
        )
        .map_err(|e| PluginError::new(e.to_string()))?;
        // The same check the map makes, here so that `check` sees it too.
        OccupancyMap::new(p.grid.resolution, model).map_err(|e| PluginError::new(e.to_string()))?;
        Ok(MapperConfig {
            model,
            extrinsics: p.mount.rigid()?,
            max_range: p.grid.max_range()?,
            name: file_stem(&p.name)?,
        })
    }
}

impl OccupancyMapper {
    /// Sends the occupied voxel centres on `occupied`, evenly thinned to
    /// [`MAX_PUBLISHED_VOXELS`]; a map past the export cap is skipped (and
    /// logged), not walked.
    fn send_occupied(
        &self,
        outputs: &mut Outputs,
        mut header: MessageHeader,
    ) -> Result<(), PluginError> {
        let mut centres = Vec::new();
        if let Err(e) = crate::export::for_each_occupied_centre(&self.map, |c| centres.push(c)) {
            tracing::warn!("occupied voxels not sent: {e}");
            return Ok(());
        }
        let step = centres.len().div_ceil(MAX_PUBLISHED_VOXELS).max(1);
        let n = centres.len().div_ceil(step);
        header.frame_id = FrameId::new("world").unwrap_or_default();
        let mut out = PointCloud::lend(outputs, IO.occupied, header, n)?;
        {
            let mut pts = out.tensor_mut::<f32>("points")?;
            for (o, c) in pts
                .data_mut()
                .chunks_exact_mut(4)
                .zip(centres.iter().step_by(step))
            {
                o.copy_from_slice(&[c[0] as f32, c[1] as f32, c[2] as f32, 1.0]);
            }
        }
        outputs.send(IO.occupied, out)
    }

    /// The map built so far.
    pub fn map(&self) -> &OccupancyMap {
        &self.map
    }

    /// Writes the `.bt`, PLY and top-down PNG into `dir`; returns the paths.
    pub fn write_outputs(&self, dir: &std::path::Path) -> Result<Vec<PathBuf>, PluginError> {
        std::fs::create_dir_all(dir)
            .map_err(|e| PluginError::new(format!("cannot create {}: {e}", dir.display())))?;
        let bt = dir.join(format!("{}.bt", self.name));
        save_bt(&self.map, &bt).map_err(|e| PluginError::new(format!("{}: {e}", bt.display())))?;
        let ply = dir.join(format!("{}.ply", self.name));
        let f = std::fs::File::create(&ply)
            .map_err(|e| PluginError::new(format!("{}: {e}", ply.display())))?;
        write_ply(&self.map, std::io::BufWriter::new(f))
            .map_err(|e| PluginError::new(format!("{}: {e}", ply.display())))?;
        let mut written = vec![bt, ply];
        match top_down(&self.map, self.ceiling, self.scale) {
            Ok(img) => {
                let png = dir.join(format!("{}_topdown.png", self.name));
                write_png(&img, &png)
                    .map_err(|e| PluginError::new(format!("{}: {e}", png.display())))?;
                written.push(png);
            }
            // An empty map has no picture; the .bt and PLY still say so.
            Err(crate::export::ExportError::NothingToDraw) => {}
            Err(e) => return Err(PluginError::new(e.to_string())),
        }
        Ok(written)
    }
}

impl Stage for OccupancyMapper {
    const NAME: &'static str = "occupancy-mapper";
    const SUMMARY: &'static str =
        "Depth images + poses -> OctoMap-compatible occupancy map (.bt, PLY, top-down PNG).";
    const DOC: &'static str = "Integrates each depth image (valid pixels) as one scan with OctoMap's insertPointCloud \
             semantics (free rays, occupied endpoints, occupied wins, once per voxel per scan, \
             max-range truncation) into hashed 8x8x8 leaf blocks, rays cast on `threads` threads. \
             `pose` is T_world<-cascade, `extrinsics` T_cascade<-sensor. Output `stats`: f64 \
             [frame, points, free_updates, occupied_updates, known_voxels, occupied_voxels, blocks, \
             memory_bytes, insert_ms]. With `publish_every` = N > 0, every N frames output `occupied`: \
             the occupied voxel centres in the world frame (a point cloud, at most 200000, evenly \
             thinned), which a recording or the live view shows in Foxglove. At end of stream, with `out_dir` set: <name>.bt (opens in \
             octovis), <name>.ply, <name>_topdown.png.";
    const VERSION: &'static str = env!("CARGO_PKG_VERSION");
    type Params = MapperParams;
    type Ports = MapperPorts;

    fn output_schemas(p: &MapperParams, _inputs: &PortSchemas) -> Result<PortSchemas, String> {
        MapperConfig::check(p).map_err(|e| e.to_string())?;
        Ok(<Self as Plugin>::descriptor().declared_outputs())
    }

    fn new(p: MapperParams, ctx: &NodeContext) -> Result<Self, PluginError> {
        let c = MapperConfig::check(&p)?;
        let map = OccupancyMap::new(p.grid.resolution, c.model)
            .map_err(|e| PluginError::new(e.to_string()))?;
        let out_dir = (!p.out_dir.is_empty()).then(|| ctx.resolve_path(&p.out_dir));
        if let Some(dir) = &out_dir {
            // Now, not after the whole run: the map is written at end of stream.
            ensure_writable_dir(dir)
                .map_err(|e| PluginError::new(format!("param `out_dir`: {e}")))?;
        }
        Ok(OccupancyMapper {
            map,
            integrator: ScanIntegrator::new(p.threads.threads),
            extrinsics: c.extrinsics,
            max_range: c.max_range,
            clear_invalid: p.clear_invalid,
            out_dir,
            name: c.name,
            ceiling: p.ceiling,
            scale: p.pixels_per_voxel,
            points: Vec::new(),
            frames: 0,
            publish_every: u64::from(p.publish_every),
        })
    }

    fn process(&mut self, inputs: &Inputs, outputs: &mut Outputs) -> Result<Flow, PluginError> {
        let depth = DepthImage::view(inputs.require(IO.depth)?)?;
        let pose = Pose::read(inputs.require(IO.pose)?)?;
        let world = Pose::from_array(pose.to_array())
            .ok_or_else(|| PluginError::new(format!("pose {pose:?} is not a rigid transform")))?;
        let sensor = world.compose(&self.extrinsics);
        let start = Instant::now();
        let far = match (self.clear_invalid, self.max_range) {
            (true, Some(r)) => Some(r + 1.0),
            _ => None,
        };
        pixels_to_world(
            DepthPixels {
                depth: depth.depth(),
                valid: depth.valid(),
                azimuth: depth.azimuth(),
                elevation: depth.elevation(),
            },
            &sensor,
            far,
            &mut self.points,
        );
        let origin = sensor.translation.map(|x| x as f32);
        let s = self
            .integrator
            .insert(&mut self.map, origin, &self.points, self.max_range);
        let ms = start.elapsed().as_secs_f64() * 1e3;
        let m = self.map.stats();
        let mut out = outputs.lend(IO.stats)?;
        out.tensor_mut::<f64>("stats")?
            .data_mut()
            .copy_from_slice(&[
                self.frames as f64,
                s.points as f64,
                s.free_updates as f64,
                s.occupied_updates as f64,
                m.known_voxels as f64,
                m.occupied_voxels as f64,
                m.blocks as f64,
                m.memory_bytes as f64,
                ms,
            ]);
        outputs.send(IO.stats, out)?;
        self.frames += 1;
        if self.publish_every > 0 && self.frames.is_multiple_of(self.publish_every) {
            let header = *inputs.require(IO.depth)?.header();
            self.send_occupied(outputs, header)?;
        }
        Ok(Flow::Continue)
    }

    fn stop(&mut self) -> Result<(), PluginError> {
        if let Some(dir) = self.out_dir.clone() {
            self.map.prune();
            self.write_outputs(&dir)?;
        }
        Ok(())
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use std::f32::consts::FRAC_PI_2;

    #[test]
    fn publish_every_sends_the_occupied_voxels_in_the_world_frame() {
        use radarflow_core::testing::run_once;
        let header = MessageHeader {
            sequence: 1,
            frame_id: FrameId::new("cascade").unwrap(),
            ..MessageHeader::default()
        };
        // One pixel straight ahead at 2 m, the sensor at x = 10.
        let depth = DepthImage::message(header, &[0.0], &[0.0], &[2.0], &[1]);
        let pose = Pose::from_array([10.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
            .unwrap()
            .message(header);
        let mut params = Params::new();
        params.insert("publish_every", ParamValue::Int(1));
        let sent = run_once::<OccupancyMapper>(
            &params,
            &[("depth", depth.clone()), ("pose", pose.clone())],
        )
        .unwrap();
        let (_, occupied) = sent.iter().find(|(p, _)| p == "occupied").expect("sent");
        assert_eq!(occupied.header().frame_id.as_str(), "world");
        let cloud = PointCloud::view(occupied).unwrap();
        assert_eq!(cloud.len(), 1, "one occupied voxel");
        let p = cloud.point(0);
        assert!(
            (p[0] - 12.0).abs() <= 0.1 && p[1].abs() <= 0.1 && p[2].abs() <= 0.1,
            "{p:?}"
        );
        // Off by default: statistics only.
        let sent = run_once::<OccupancyMapper>(&Params::new(), &[("depth", depth), ("pose", pose)])
            .unwrap();
        assert!(sent.iter().all(|(p, _)| p == "stats"), "{:?}", sent.len());
    }

    #[test]
    fn valid_pixels_go_to_the_world_through_pose_and_extrinsics() {
        // Two columns (az 0 and +90 deg), one row at elevation 0.
        let px = DepthPixels {
            depth: &[2.0, 3.0],
            valid: &[1, 0],
            azimuth: &[0.0, FRAC_PI_2],
            elevation: &[0.0],
        };
        let s = std::f64::consts::FRAC_1_SQRT_2;
        // Pose: at (1, 2, 1.5), yawed 90 deg left; sensor 0.1 m ahead of it.
        let pose = Pose::from_array([1.0, 2.0, 1.5, 0.0, 0.0, s, s]).unwrap();
        let ext = Pose::from_array([0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]).unwrap();
        let sensor = pose.compose(&ext);
        let mut out = Vec::new();
        pixels_to_world(px, &sensor, None, &mut out);
        assert_eq!(out.len(), 1, "the invalid pixel is skipped");
        // Forward 2.1 m from the pose, rotated onto +y.
        let want = [1.0, 2.0 + 2.1, 1.5];
        assert!(
            (0..3).all(|i| (f64::from(out[0][i]) - want[i]).abs() < 1e-5),
            "{out:?}"
        );
        pixels_to_world(px, &sensor, Some(8.59), &mut out);
        assert_eq!(out.len(), 2, "cleared as a max-range ray");
        // +90 deg azimuth after the yaw points along -x.
        let far = [1.0 - 8.59, 2.0 + 0.1, 1.5];
        assert!(
            (0..3).all(|i| (f64::from(out[1][i]) - far[i]).abs() < 1e-4),
            "{out:?}"
        );
    }

    /// The params `check` hands the plugin: defaults, then `set`.
    pub(crate) fn params_with<P: Plugin>(set: &[(&str, ParamValue)]) -> Params {
        let mut p = Params::new();
        for spec in P::descriptor().params {
            if let Some(d) = spec.default {
                p.insert(&spec.name, d);
            }
        }
        for (k, v) in set {
            p.insert(k, v.clone());
        }
        p
    }

    /// Values `run` refuses at once, each with words the refusal must hold.
    pub(crate) fn refused_values() -> Vec<(&'static str, ParamValue, &'static str)> {
        let list =
            |xs: &[f64]| ParamValue::List(xs.iter().map(|&x| ParamValue::Float(x)).collect());
        vec![
            ("extrinsics", list(&[1.0, 2.0]), "2 numbers"),
            ("extrinsics", list(&[0.0; 7]), "quaternion is zero"),
            // A non-finite number is refused by the param check the graph
            // loader runs, in its words (`MountParams::rigid` and
            // `GridParams::max_range` refuse it too, for a struct built in code).
            (
                "extrinsics",
                list(&[0.0, 0.0, 0.0, f64::NAN, 0.0, 0.0, 1.0]),
                "`extrinsics` must be a finite number, found `NaN`",
            ),
            (
                "max_range",
                ParamValue::Float(f64::NAN),
                "`max_range` must be a finite number, found `NaN`",
            ),
            ("max_range", ParamValue::Float(f64::INFINITY), "found `inf`"),
            (
                "ceiling",
                ParamValue::Float(f64::NEG_INFINITY),
                "`ceiling` must be a finite number",
            ),
        ]
    }

    #[test]
    fn check_refuses_exactly_what_new_refuses() {
        let ctx = NodeContext::default();
        let ok = params_with::<OccupancyMapper>(&[]);
        assert!(<OccupancyMapper as Plugin>::output_schemas(&ok, &PortSchemas::new()).is_ok());
        assert!(<OccupancyMapper as Plugin>::new(&ok, &ctx).is_ok());
        for (name, value, words) in refused_values() {
            let p = params_with::<OccupancyMapper>(&[(name, value.clone())]);
            let checked = <OccupancyMapper as Plugin>::output_schemas(&p, &PortSchemas::new())
                .expect_err(&format!("check accepted {name} = {value}"));
            let run = <OccupancyMapper as Plugin>::new(&p, &ctx)
                .err()
                .unwrap_or_else(|| panic!("new accepted {name} = {value}"));
            assert!(checked.contains(words), "{checked}");
            assert_eq!(checked, run.to_string());
        }
    }

    #[test]
    fn an_unwritable_out_dir_fails_new_not_the_end_of_stream() {
        let tmp = tempfile::tempdir().unwrap();
        let file = tmp.path().join("plain");
        std::fs::write(&file, b"x").unwrap();
        let ctx = NodeContext {
            graph_dir: tmp.path().to_path_buf(),
            ..NodeContext::default()
        };
        let out =
            |d: &str| params_with::<OccupancyMapper>(&[("out_dir", ParamValue::String(d.into()))]);
        for (dir, shown) in [
            ("plain/maps", "plain/maps"),
            ("/proc/radarflow-maps", "/proc/radarflow-maps"),
        ] {
            let e = <OccupancyMapper as Plugin>::new(&out(dir), &ctx)
                .err()
                .unwrap_or_else(|| panic!("out_dir {dir} accepted"))
                .to_string();
            assert!(e.contains("`out_dir`") && e.contains(shown), "{e}");
        }
        // A fresh folder is created at start, and left empty.
        let m = <OccupancyMapper as Plugin>::new(&out("maps/run1"), &ctx).unwrap();
        assert!(tmp.path().join("maps/run1").is_dir());
        assert_eq!(
            std::fs::read_dir(tmp.path().join("maps/run1"))
                .unwrap()
                .count(),
            0
        );
        drop(m);
        // No out_dir: nothing is checked or written.
        assert!(<OccupancyMapper as Plugin>::new(&out(""), &ctx).is_ok());
    }
}
