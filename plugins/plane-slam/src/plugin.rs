//! The `plane-slam` plugin: depth images and odometry in, the optimised
//! pose per frame and the plane map out; at the end of the stream the
//! smoothed trajectory (TUM), a picture of the planes coloured by id with
//! the trajectory, the per-update solve records, every plane detection
//! (`sightings.json`) and, on request, every update's factor graph (JSON
//! lines, for benches/gtsam_plane_slam.py) and a recording of the node's
//! inputs (`input_log`, for the `input_replay` example).
//!
//! `plane-doppler-slam` is the same plugin with a third input, `velocity`
//! (the `doppler-velocity` radar-frame estimate with its covariance), whose
//! per-frame velocities are integrated into a translation factor between
//! consecutive keyframes. The graph language has no optional inputs, hence
//! two registered names over one implementation.

use crate::backend::levenberg_marquardt::LevenbergMarquardt;
use crate::backend::robust_kernel::RobustKernel;
use crate::frontend::association::AssociationParams;
use crate::frontend::doppler_integration::{IntegrationParams, VelocitySample};
use crate::frontend::plane_extraction::RansacParams;
use crate::plane_slam_system::{LocalMapKind, PlaneSlam, SlamParams};
use crate::tools::input_log::InputLogWriter;
use nalgebra::{Isometry3, Point3};
use radarflow_core::prelude::*;
use radarflow_kinds::picture::{Canvas, palette};
use radarflow_kinds::pose_isometry::{isometry_of, pose_of};
use radarflow_kinds::tum::write_tum;
use radarflow_kinds::{DepthImage, PlaneSet, Pose, Velocity, VelocityQuality};
use std::io::Write as _;
use std::path::{Path, PathBuf};

/// Most planes on the `planes` port.
pub const MAX_PLANES: usize = 1024;

/// The plane SLAM plugin; `DOPPLER` says whether it has the `velocity`
/// input.
pub struct PlaneSlamNode<const DOPPLER: bool> {
    id: String,
    slam: PlaneSlam,
    out_dir: Option<PathBuf>,
    export_graphs: bool,
    stamps: Vec<f64>,
    /// Frames whose velocity was not usable (quality flag or values).
    unusable_velocities: usize,
    /// Where the inputs are recorded (param `input_log`).
    input_log: Option<InputLogWriter>,
}

/// `plane-slam`: depth + odometry.
pub type PlaneSlamPlugin = PlaneSlamNode<false>;
/// `plane-doppler-slam`: depth + odometry + Doppler velocity.
pub type PlaneDopplerSlamPlugin = PlaneSlamNode<true>;

/// Params of `plane-slam` and `plane-doppler-slam` (one set: the `velocity_*`
/// ones are read by `plane-doppler-slam` only); the defaults are
/// [`SlamParams::default`]'s.
#[derive(Params)]
pub struct PlaneSlamParams {
    /// frames per submap
    #[param(default = SlamParams::default().submap_frames, range = 1.0..=1e4)]
    submap_frames: usize,
    /// submap voxel edge, m
    #[param(default = SlamParams::default().voxel_size, range = 0.01..=10.0)]
    voxel_size: f64,
    /// submap: voxel (mean point per hit voxel) or octree (occupied voxel centres of the occupancy octree)
    #[param(default = local_map_name(SlamParams::default().local_map), choices = ["voxel", "octree"])]
    local_map: String,
    /// depth points farther are ignored, m
    #[param(default = SlamParams::default().max_range, range = 0.1..=1e3)]
    max_range: f64,
    /// RANSAC inlier distance, m
    #[param(default = SlamParams::default().ransac.distance_threshold, range = 1e-4..=10.0)]
    ransac_threshold: f64,
    /// RANSAC hypotheses per plane
    #[param(default = SlamParams::default().ransac.iterations, range = 1.0..=1e6)]
    ransac_iterations: usize,
    /// planes per submap
    #[param(default = SlamParams::default().ransac.max_planes, range = 1.0..=100.0)]
    max_planes_per_submap: usize,
    /// fewest inlier voxels of a plane
    #[param(default = SlamParams::default().ransac.min_inliers, range = 3.0..=1e7)]
    min_inliers: usize,
    /// smallest in-plane extent, m
    #[param(default = SlamParams::default().ransac.min_extent, range = 0.0..=1e3)]
    min_extent: f64,
    /// largest normal angle of a match, deg
    #[param(default = SlamParams::default().association.max_angle.to_degrees(), range = 0.0..=90.0)]
    association_angle_deg: f64,
    /// largest average centre-to-plane distance of a match, m
    #[param(default = SlamParams::default().association.max_distance, range = 0.0..=100.0)]
    association_distance: f64,
    /// tolerance of parallel / perpendicular, deg (0: no structural factors)
    #[param(default = SlamParams::default().structural_angle.to_degrees(), range = 0.0..=45.0)]
    structural_angle_deg: f64,
    /// plane observation sigma (S^3 tangent); depends on the depth source: LiDAR 0.01 (tuned;
    /// measured 0.017), learned radar depth 0.046 (measured with the plane_noise example)
    #[param(default = SlamParams::default().plane_sigma, range = 1e-6..=10.0)]
    plane_sigma: f64,
    /// structural factor sigma
    #[param(default = SlamParams::default().structural_sigma, range = 1e-6..=10.0)]
    structural_sigma: f64,
    /// odometry translation sigma per metre
    #[param(default = SlamParams::default().odometry_translation_sigma, range = 1e-6..=10.0)]
    odometry_translation_sigma: f64,
    /// odometry rotation sigma per metre, rad
    #[param(default = SlamParams::default().odometry_rotation_sigma, range = 1e-6..=10.0)]
    odometry_rotation_sigma: f64,
    /// kernel of plane factors
    #[param(default = "huber", choices = ["none", "huber", "cauchy"])]
    robust_kernel: String,
    /// kernel threshold, whitened units
    #[param(default = 1.345, range = 1e-6..=1e3)]
    robust_threshold: f64,
    /// LM iterations per update
    #[param(default = SlamParams::default().solver.max_iterations, range = 1.0..=1e4)]
    max_iterations: usize,
    /// RANSAC seed
    #[param(default = 0, range = 0.0..=9e15)]
    seed: u64,
    /// folder of the end-of-stream files (empty: none)
    #[param(default = "")]
    out_dir: String,
    /// record every frame's SLAM input (stamp, odometry, depth points, velocity) to this file, for
    /// replaying with the plane-slam `input_replay` example (empty: none)
    #[param(default = "")]
    input_log: String,
    /// write every update's factor graph to out_dir/factor_graphs.jsonl
    #[param(default = false)]
    export_graphs: bool,
    /// plane-doppler-slam: multiplies each frame's velocity covariance
    #[param(default = SlamParams::default().doppler.covariance_scale, range = 1e-6..=1e6)]
    velocity_covariance_scale: f64,
    /// plane-doppler-slam: odometry heading error used to rotate the velocities, rad per metre
    #[param(default = SlamParams::default().doppler.heading_sigma, range = 0.0..=10.0)]
    velocity_heading_sigma: f64,
    /// plane-doppler-slam: sigma added to every axis of a Doppler translation, m
    #[param(default = SlamParams::default().doppler.floor_sigma, range = 1e-6..=10.0)]
    velocity_floor_sigma: f64,
    /// plane-doppler-slam: multiplies each velocity (a Doppler speed scale calibrated against
    /// ground truth)
    #[param(default = SlamParams::default().doppler.velocity_scale, range = 0.5..=2.0)]
    velocity_scale: f64,
    /// plane-doppler-slam: [x, y, z] m/s added to each frame's velocity sigma in the sensor frame
    /// (down-weights a poorly observed axis)
    #[param(default = SlamParams::default().doppler.sensor_sigma_floor)]
    velocity_sigma_floor: Vec<f64>,
}

/// Ports of `plane-slam` (and, with [`VelocityPort`] after its inputs, of
/// `plane-doppler-slam`).
#[derive(Ports)]
pub struct PlaneSlamPorts {
    /// depth image (lidar-depth, cfar or the learned net)
    #[input(schema = DepthImage::schema(None, None))]
    depth: Port,
    /// odometry T_odom<-sensor for the same frame
    #[input(schema = Pose::schema())]
    odometry: Port,
    /// the frame's pose estimate T_world<-sensor
    #[output(schema = Pose::schema())]
    pose: Port,
    /// plane map, world frame
    #[output(schema = PlaneSet::schema(Some(MAX_PLANES)))]
    planes: Port,
}
const IO: PlaneSlamPorts = PlaneSlamPorts::PORTS;

/// The input `plane-doppler-slam` adds to those of `plane-slam`.
#[derive(Ports)]
pub struct VelocityPort {
    /// the radar's ego velocity in its own frame (doppler-velocity `velocity`), same frame
    #[input(schema = Velocity::schema())]
    velocity: Port,
}

/// Ports of `plane-doppler-slam`: those of `plane-slam`, then the input
/// `velocity` (the graph language has no optional inputs, and the port
/// derive no flattening: the two sets are joined here).
pub struct PlaneDopplerSlamPorts {
    /// The ports of `plane-slam`, at the same positions.
    pub slam: PlaneSlamPorts,
    /// `velocity`, after `plane-slam`'s inputs.
    pub velocity: Port,
}

impl PortSet for PlaneDopplerSlamPorts {
    const PORTS: Self = PlaneDopplerSlamPorts {
        slam: PlaneSlamPorts::PORTS,
        velocity: Port::new(IO.odometry.index() + 1, VelocityPort::PORTS.velocity.name()),
    };
    fn inputs() -> Vec<PortSpec> {
        [PlaneSlamPorts::inputs(), VelocityPort::inputs()].concat()
    }
    fn outputs() -> Vec<PortSpec> {
        PlaneSlamPorts::outputs()
    }
}
const DOPPLER_IO: PlaneDopplerSlamPorts = PlaneDopplerSlamPorts::PORTS;

/// `velocity_sigma_floor`: three non-negative m/s.
fn velocity_sigma_floor(p: &PlaneSlamParams) -> Result<[f64; 3], PluginError> {
    let v = &p.velocity_sigma_floor;
    match v[..] {
        [x, y, z] if v.iter().all(|s| s.is_finite() && *s >= 0.0) => Ok([x, y, z]),
        _ => Err(PluginError::new(format!(
            "velocity_sigma_floor must be three non-negative numbers [x, y, z] (m/s), got {v:?}"
        ))),
    }
}

fn slam_params(p: &PlaneSlamParams) -> Result<SlamParams, PluginError> {
    let d = SlamParams::default();
    let kernel = RobustKernel::parse(&p.robust_kernel, p.robust_threshold)
        .map_err(|e| PluginError::new(e.to_string()))?;
    Ok(SlamParams {
        submap_frames: p.submap_frames,
        voxel_size: p.voxel_size,
        local_map: p.local_map.parse().map_err(PluginError::new)?,
        max_range: p.max_range,
        ransac: RansacParams {
            distance_threshold: p.ransac_threshold,
            iterations: p.ransac_iterations,
            max_planes: p.max_planes_per_submap,
            min_inliers: p.min_inliers,
            min_extent: p.min_extent,
            seed: p.seed,
        },
        association: AssociationParams {
            max_angle: p.association_angle_deg.to_radians(),
            max_distance: p.association_distance,
        },
        structural_angle: p.structural_angle_deg.to_radians(),
        plane_sigma: p.plane_sigma,
        structural_sigma: p.structural_sigma,
        odometry_translation_sigma: p.odometry_translation_sigma,
        odometry_rotation_sigma: p.odometry_rotation_sigma,
        kernel,
        solver: LevenbergMarquardt {
            max_iterations: p.max_iterations,
            ..d.solver
        },
        record_graphs: p.export_graphs,
        doppler: IntegrationParams {
            covariance_scale: p.velocity_covariance_scale,
            heading_sigma: p.velocity_heading_sigma,
            floor_sigma: p.velocity_floor_sigma,
            velocity_scale: p.velocity_scale,
            sensor_sigma_floor: velocity_sigma_floor(p)?,
        },
    })
}

/// The documentation of both stages (what `radarflow plugins NAME` prints).
const DOC: &str = "Thesis section 6.3. Every `submap_frames` frames, the depth points of those frames, \
             placed by the odometry, are voxel-downsampled into a submap in the frame of its last \
             frame (a keyframe); planes are extracted by RANSAC (least-squares refit, minimum \
             inliers and extent), associated with the known planes by normal angle and average \
             centre-to-plane distance, and added to the factor graph: odometry between keyframes, \
             relative plane factors on S^3 (the plane stored in the keyframe that first saw it), \
             perpendicular / parallel factors between planes within `structural_angle_deg` of 90 / \
             0 degrees, robust kernel on plane factors; then Levenberg-Marquardt. `pose`: each \
             frame's pose as known when it arrives (its keyframe's optimised pose + odometry); \
             `planes`: the plane map in the world frame (n.x + d = 0, ids stable). With `out_dir`: \
             `slam.tum` (the smoothed trajectory after the last update), `planes.png` (top-down, \
             plane inliers coloured by id, trajectory black), `updates.json` (per-update sizes \
             and solve times), `sightings.json` (every plane detection: keyframe, plane id, \
             new or associated, inliers, extent, RMS inlier distance, range, incidence angle) \
             and with `export_graphs` `factor_graphs.jsonl`; with `input_log` the node's inputs \
             frame by frame (binary; the plane-slam `input_replay` example re-runs SLAM on them). \
             `plane-doppler-slam` adds input `velocity` (doppler-velocity's radar-frame `velocity`, \
             same frames): its velocities, rotated by the odometry's orientation, are integrated \
             (trapezoid) between keyframes into a translation factor with the propagated \
             covariance (times `velocity_covariance_scale`, plus the heading error \
             `velocity_heading_sigma` and a floor); frames flagged other than good or zero-velocity \
             break the integration (no factor for the submaps next to them).";

impl Stage for PlaneSlamPlugin {
    const NAME: &'static str = "plane-slam";
    const SUMMARY: &'static str = "SLAM with infinite planes: submaps, RANSAC planes, relative S^3 plane factors, structural constraints, LM.";
    const DOC: &'static str = DOC;
    const VERSION: &'static str = env!("CARGO_PKG_VERSION");
    type Params = PlaneSlamParams;
    type Ports = PlaneSlamPorts;

    fn new(p: PlaneSlamParams, ctx: &NodeContext) -> Result<Self, PluginError> {
        Self::create(p, ctx)
    }
    fn process(&mut self, inputs: &Inputs, outputs: &mut Outputs) -> Result<Flow, PluginError> {
        self.step(inputs, outputs)
    }
    fn stop(&mut self) -> Result<(), PluginError> {
        self.finish()
    }
}

impl Stage for PlaneDopplerSlamPlugin {
    const NAME: &'static str = "plane-doppler-slam";
    const SUMMARY: &'static str = "Plane SLAM plus Doppler translation factors from the radar's ego velocity between keyframes.";
    const DOC: &'static str = DOC;
    const VERSION: &'static str = env!("CARGO_PKG_VERSION");
    type Params = PlaneSlamParams;
    type Ports = PlaneDopplerSlamPorts;

    fn new(p: PlaneSlamParams, ctx: &NodeContext) -> Result<Self, PluginError> {
        Self::create(p, ctx)
    }
    fn process(&mut self, inputs: &Inputs, outputs: &mut Outputs) -> Result<Flow, PluginError> {
        self.step(inputs, outputs)
    }
    fn stop(&mut self) -> Result<(), PluginError> {
        self.finish()
    }
}

/// What the two stages share: `DOPPLER` adds the `velocity` input.
impl<const DOPPLER: bool> PlaneSlamNode<DOPPLER> {
    fn create(p: PlaneSlamParams, ctx: &NodeContext) -> Result<Self, PluginError> {
        let out = p.out_dir.as_str();
        let export_graphs = p.export_graphs;
        if export_graphs && out.is_empty() {
            return Err(PluginError::new("param `export_graphs` needs `out_dir`"));
        }
        let out_dir = (!out.is_empty()).then(|| ctx.resolve_path(out));
        // Checked now, not after the whole stream: an unwritable folder would lose the run.
        if let Some(dir) = &out_dir {
            radarflow_core::output_path::ensure_writable_dir(dir)
                .map_err(|e| PluginError::new(format!("param `out_dir`: {e}")))?;
        }
        let log = p.input_log.as_str();
        let input_log = if log.is_empty() {
            None
        } else {
            Some(
                InputLogWriter::create(&ctx.resolve_path(log), DOPPLER)
                    .map_err(|e| PluginError::new(format!("param `input_log`: {e}")))?,
            )
        };
        Ok(PlaneSlamNode {
            id: ctx.node_id.clone(),
            slam: PlaneSlam::new(slam_params(&p)?),
            out_dir,
            export_graphs,
            stamps: Vec::new(),
            unusable_velocities: 0,
            input_log,
        })
    }

    fn step(&mut self, inputs: &Inputs, outputs: &mut Outputs) -> Result<Flow, PluginError> {
        let depth_msg = inputs.require(IO.depth)?;
        let odo_msg = inputs.require(IO.odometry)?;
        let depth = DepthImage::view(depth_msg)?;
        let odometry = isometry_of(&Pose::read(odo_msg)?)
            .map_err(|e| PluginError::new(format!("input `odometry`: {e}")))?;
        let points: Vec<Point3<f64>> = depth
            .points()
            .map(|p| Point3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2])))
            .collect();
        let stamp = depth_msg.header().stamp_ns as f64 * 1e-9;
        let sample = if DOPPLER {
            let v = Velocity::read(inputs.require(DOPPLER_IO.velocity)?)?;
            let sample = usable_velocity(&v);
            if sample.is_none() {
                self.unusable_velocities += 1;
            }
            sample
        } else {
            None
        };
        if let Some(log) = &mut self.input_log {
            // The f64 points are widened f32s: narrowing gives them back exactly.
            let narrow = points.iter().map(|p| [p.x as f32, p.y as f32, p.z as f32]);
            log.write(stamp, &odometry, narrow, sample.as_ref())
                .map_err(|e| PluginError::new(format!("param `input_log`: {e}")))?;
        }
        let pose = if DOPPLER {
            self.slam
                .add_frame_with_velocity(odometry, &points, stamp, sample)
        } else {
            self.slam.add_frame(odometry, &points)
        }
        .map_err(|e| PluginError::new(e.to_string()))?;
        self.stamps.push(stamp);

        let mut msg = outputs.lend(IO.pose)?;
        *msg.header_mut() = *depth_msg.header();
        msg.header_mut().frame_id = FrameId::new("world").unwrap_or_default();
        msg.tensor_mut::<f64>("pose")?
            .data_mut()
            .copy_from_slice(&pose_of(&pose).to_array());
        outputs.send(IO.pose, msg)?;

        let map = self.slam.plane_map();
        let n = map.len().min(MAX_PLANES);
        let mut msg = outputs.lend_shaped(IO.planes, &[&[n, 4], &[n]])?;
        *msg.header_mut() = *depth_msg.header();
        msg.header_mut().frame_id = FrameId::new("world").unwrap_or_default();
        {
            let mut planes = msg.tensor_mut::<f64>("planes")?;
            for (o, (_, p)) in planes.data_mut().chunks_exact_mut(4).zip(&map) {
                let nrm = p.plane.normal();
                o.copy_from_slice(&[nrm.x, nrm.y, nrm.z, p.plane.offset()]);
            }
        }
        for (o, (id, _)) in msg
            .tensor_mut::<u32>("ids")?
            .data_mut()
            .iter_mut()
            .zip(&map)
        {
            *o = *id;
        }
        outputs.send(IO.planes, msg)?;
        Ok(Flow::Continue)
    }

    fn finish(&mut self) -> Result<(), PluginError> {
        // A failing log must not cost the results: flush it last.
        let results = self.finish_and_write();
        let log = match &mut self.input_log {
            Some(log) => log
                .flush()
                .map_err(|e| PluginError::new(format!("param `input_log`: {e}"))),
            None => Ok(()),
        };
        results.and(log)
    }
}

impl<const DOPPLER: bool> PlaneSlamNode<DOPPLER> {
    fn finish_and_write(&mut self) -> Result<(), PluginError> {
        self.slam
            .finish()
            .map_err(|e| PluginError::new(e.to_string()))?;
        let updates = self.slam.updates();
        let solve: Vec<f64> = updates.iter().map(|u| u.solve.seconds * 1e3).collect();
        tracing::info!(
            node = %self.id,
            keyframes = self.slam.values().poses.len(),
            planes = self.slam.values().planes.len(),
            factors = self.slam.graph().factors.len(),
            doppler_factors = updates.iter().filter(|u| u.doppler_factor).count(),
            unusable_velocities = self.unusable_velocities,
            "plane-slam done: {} updates, solve {:.2} ms mean, {:.2} ms max",
            updates.len(),
            solve.iter().sum::<f64>() / solve.len().max(1) as f64,
            solve.iter().copied().fold(0.0, f64::max)
        );
        let Some(dir) = &self.out_dir else {
            return Ok(());
        };
        self.write_results(dir)
            .map_err(|e| PluginError::new(format!("{}: {e}", dir.display())))
    }
}

fn local_map_name(k: LocalMapKind) -> &'static str {
    match k {
        LocalMapKind::VoxelPoints => "voxel",
        LocalMapKind::Octree => "octree",
    }
}

/// The sample of a velocity message, or `None` where the estimator flagged
/// it (too few points, degenerate) or its values are not a velocity with a
/// covariance.
fn usable_velocity(v: &Velocity) -> Option<VelocitySample> {
    if !matches!(
        v.quality,
        VelocityQuality::Good | VelocityQuality::ZeroVelocity
    ) {
        return None;
    }
    let c = &v.covariance;
    VelocitySample::new(
        nalgebra::Vector3::from(v.velocity),
        nalgebra::Matrix3::from_fn(|r, k| c[r][k]),
    )
    .ok()
}

impl<const DOPPLER: bool> PlaneSlamNode<DOPPLER> {
    fn write_results(&self, dir: &Path) -> Result<(), Box<dyn std::error::Error>> {
        std::fs::create_dir_all(dir)?;
        let trajectory = self.slam.trajectory();
        let stamped: Vec<(f64, Isometry3<f64>)> = self
            .stamps
            .iter()
            .copied()
            .zip(trajectory.iter().copied())
            .collect();
        write_tum(&dir.join("slam.tum"), &stamped)?;
        std::fs::write(
            dir.join("updates.json"),
            serde_json::to_string_pretty(self.slam.updates())?,
        )?;
        std::fs::write(
            dir.join("sightings.json"),
            serde_json::to_string_pretty(self.slam.sightings())?,
        )?;
        if self.export_graphs {
            let mut f =
                std::io::BufWriter::new(std::fs::File::create(dir.join("factor_graphs.jsonl"))?);
            for g in self.slam.exported_graphs() {
                writeln!(f, "{g}")?;
            }
            f.flush()?;
        }
        plane_picture(&self.slam, &trajectory).save(&dir.join("planes.png"))?;
        Ok(())
    }
}

/// Top-down picture of the plane map: each plane's inliers (as placed by
/// the optimised keyframes) in its id's colour, the trajectory in black.
pub fn plane_picture(slam: &PlaneSlam, trajectory: &[Isometry3<f64>]) -> Canvas {
    let poses = &slam.values().poses;
    let placed: Vec<(usize, Vec<[f64; 2]>)> = slam
        .landmarks()
        .iter()
        .enumerate()
        .map(|(j, l)| {
            let t = poses[l.base];
            (
                j,
                l.points
                    .iter()
                    .map(|p| {
                        let q = t * p;
                        [q.x, q.y]
                    })
                    .collect(),
            )
        })
        .collect();
    let path: Vec<[f64; 2]> = trajectory
        .iter()
        .map(|p| [p.translation.x, p.translation.y])
        .collect();
    let mut c = Canvas::fitting(
        placed
            .iter()
            .flat_map(|(_, v)| v.iter().copied())
            .chain(path.iter().copied()),
        900,
    );
    for (j, pts) in &placed {
        for p in pts {
            c.dot(*p, 1, palette(*j));
        }
    }
    c.polyline(&path, 1, [0, 0, 0]);
    c.scale_bar();
    c
}

#[cfg(test)]
mod tests {
    use super::*;

    fn new_error(out_dir: &str) -> String {
        let mut params = Params::new();
        for p in <PlaneSlamPlugin as Plugin>::descriptor().params {
            if let Some(v) = p.default {
                params.insert(&p.name, v);
            }
        }
        params.insert("out_dir", ParamValue::String(out_dir.into()));
        <PlaneSlamPlugin as Plugin>::new(&params, &NodeContext::default())
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default()
    }

    #[test]
    fn every_port_handle_names_its_declared_position() {
        let d = <PlaneDopplerSlamPlugin as Plugin>::descriptor();
        let p = DOPPLER_IO;
        for (port, specs) in [
            (p.slam.depth, &d.inputs),
            (p.slam.odometry, &d.inputs),
            (p.velocity, &d.inputs),
            (p.slam.pose, &d.outputs),
            (p.slam.planes, &d.outputs),
        ] {
            assert_eq!(specs[port.index()].name, port.name());
        }
        let names = |s: &[PortSpec]| s.iter().map(|p| p.name.clone()).collect::<Vec<_>>();
        assert_eq!(names(&d.inputs), ["depth", "odometry", "velocity"]);
        let plain = <PlaneSlamPlugin as Plugin>::descriptor();
        assert_eq!(names(&plain.inputs), ["depth", "odometry"]);
        assert_eq!(plain.outputs, d.outputs);
        assert_eq!(plain.params, d.params);
    }

    #[test]
    fn an_unwritable_out_dir_is_refused_when_the_node_is_created() {
        let dir = std::env::temp_dir().join(format!("rf_slam_out_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let plain = dir.join("plain");
        std::fs::write(&plain, "x").unwrap();
        let e = new_error(&plain.join("out").display().to_string());
        assert!(
            e.starts_with("param `out_dir`: cannot create directory"),
            "{e}"
        );
        let e = new_error("/proc/radarflow-test");
        assert!(
            e.starts_with("param `out_dir`: cannot create directory /proc/radarflow-test"),
            "{e}"
        );
        assert_eq!(new_error(&dir.join("out").display().to_string()), "");
        assert_eq!(new_error(""), "", "no out_dir: nothing to check");
        std::fs::remove_dir_all(&dir).ok();
    }
}
