//! The `sim` source plugin: simulated frames on the fly, with the ports of
//! the `coloradar` replay source, so a graph swaps one for the other by
//! changing `plugin =`.
//!
//! Per radar frame k (stamp `EPOCH_NS + (0.1 + 0.2 k) s`, sequence k on every
//! port):
//! - `radar`: the heat volume, elevation bins `elevation_bins` (half-open,
//!   default [8, 24]), synthesised straight into the lent buffer, with the
//!   angle tables (radians) and range bin centres (m); frame "cascade".
//! - `lidar`: the LiDAR scan taken at the radar stamp, in the cascade frame;
//!   frame "cascade".
//! - `pose`: T_world<-cascade at the stamp; frame "world".
//! - `imu`: `accel` (m/s^2) and `gyro` (rad/s), f64 [3], base frame: the
//!   100 Hz IMU sample at the radar stamp (the same values as in the written
//!   sequence's `imu_data.txt`); frame "imu".
//! - `gt_velocity` (not on the `coloradar` source): the ground-truth
//!   velocity of the cascade in its own frame, kind `velocity`, covariance
//!   zero, quality Good: the reference for Doppler ego-motion (issue 7).
//!
//! Param `movers` (default 0) adds people walking and doors swinging
//! ([`crate::movers`]): they appear in the radar volume (with their own
//! Doppler) and in the LiDAR scan; the ground truth is the rig's, as before.

use crate::radar::RadarModel;
use crate::scene::SceneKind;
use crate::simulator::{IMU_PERIOD, SimOptions, Simulator, stamp_ns};
use radarflow_core::prelude::*;
use radarflow_kinds::{Imu, PointCloud, Pose, RadarVolume, Velocity, VelocityQuality};
use std::ops::Range;

/// Most points per LiDAR message (the `coloradar` source's bound).
pub const MAX_LIDAR_POINTS: usize = 131_072;

/// The `sim` plugin.
pub struct SimSource {
    sim: Simulator,
    frames: u64,
    sent: u64,
    elev: Range<usize>,
    threads: usize,
}

/// `elevation_bins`: a non-empty `[first, end)` of the 32 rows.
fn rows(e: &[usize]) -> Result<(), String> {
    match e {
        [a, b] if a < b && *b <= 32 => Ok(()),
        _ => Err("must be [first, end) with first < end <= 32".into()),
    }
}

/// Params of `sim`; the radar model's defaults are [`RadarModel::default`]'s.
#[derive(Params)]
pub struct SimParams {
    /// scene kind
    #[param(default = "hallway", choices = ["hallway", "lab", "office"])]
    scene: String,
    /// seed of scene, motion and noise
    #[param(default = 0, range = 0..=9e15)]
    seed: u64,
    /// radar frames to produce
    #[param(default = 100, range = 1..=9e15)]
    frames: u64,
    /// elevation bins to keep, [first, end)
    #[param(default = [8, 24], range = 0..=32, check = rows)]
    elevation_bins: Vec<usize>,
    /// threads per frame (0: all cores)
    #[param(default = 0, range = 0..=256)]
    threads: usize,
    /// thermal noise at the ADC, counts rms per I/Q component
    #[param(default = RadarModel::default().noise_sigma, range = 0.0..=1e4)]
    noise_sigma: f64,
    /// echo amplitude (ADC counts) of 1 m^2 at 1 m on boresight
    #[param(default = RadarModel::default().reflectivity_scale, range = 0.0..=1e6)]
    reflectivity_scale: f64,
    /// amplitude factor of multipath bounces (0: none)
    #[param(default = RadarModel::default().multipath_gain, range = 0.0..=10.0)]
    multipath_gain: f64,
    /// fraction of each scatterer's power that is Rayleigh speckle
    #[param(default = RadarModel::default().speckle, range = 0.0..=1.0)]
    speckle: f64,
    /// residual per-channel phase calibration error, deg rms
    #[param(default = RadarModel::default().channel_phase_error_deg, range = 0.0..=180.0)]
    channel_phase_error_deg: f64,
    /// residual per-channel gain calibration error, dB rms
    #[param(default = RadarModel::default().channel_gain_error_db, range = 0.0..=20.0)]
    channel_gain_error_db: f64,
    /// moving objects (people walking, doors swinging), see the movers module
    #[param(default = 0, range = 0..=64)]
    movers: usize,
}

impl SimParams {
    /// The rows kept (`rows` checked them).
    fn elev(&self) -> Range<usize> {
        self.elevation_bins[0]..self.elevation_bins[1]
    }
}

/// Ports of `sim`.
#[derive(Ports)]
pub struct SimPorts {
    /// heat volume, frame cascade
    #[output(schema = RadarVolume::schema(None, Some(128), Some(128)))]
    radar: Port,
    /// LiDAR scan at the radar stamp, cascade frame
    #[output(schema = PointCloud::schema(Some(MAX_LIDAR_POINTS)))]
    lidar: Port,
    /// T_world<-cascade at the radar stamp
    #[output(schema = Pose::schema())]
    pose: Port,
    /// IMU sample at the radar stamp, base frame
    #[output(schema = Imu::schema())]
    imu: Port,
    /// ground-truth cascade velocity in the cascade frame
    #[output(schema = Velocity::schema())]
    gt_velocity: Port,
}
const IO: SimPorts = SimPorts::PORTS;

fn header(seq: u64, stamp: u64, frame: &str) -> MessageHeader {
    MessageHeader {
        sequence: seq,
        stamp_ns: stamp,
        frame_id: FrameId::new(frame).unwrap_or_default(),
    }
}

impl Stage for SimSource {
    const NAME: &'static str = "sim";
    const SUMMARY: &'static str =
        "Simulated cascade radar, LiDAR, pose and IMU frames (same ports as `coloradar`).";
    const DOC: &'static str = "A physically grounded simulator: procedural indoor scenes, a quadrotor-like rig at \
             about 1.2 m/s, an OS1-64-like LiDAR and the MMWCAS radar's heat volume from \
             scatterers, the real virtual array and the real processing chain. Deterministic for \
             a seed. `radarflow simulate` writes the same frames as a ColoRadar sequence.";
    const VERSION: &'static str = env!("CARGO_PKG_VERSION");
    type Params = SimParams;
    type Ports = SimPorts;

    fn output_schemas(params: &SimParams, _inputs: &PortSchemas) -> Result<PortSchemas, String> {
        let e = params.elev();
        let mut out = <Self as Plugin>::descriptor().declared_outputs();
        out.insert(
            IO.radar.name().into(),
            RadarVolume::schema(Some(e.len()), Some(128), Some(128)),
        );
        Ok(out)
    }

    fn new(params: SimParams, _ctx: &NodeContext) -> Result<Self, PluginError> {
        let kind: SceneKind = params.scene.parse().map_err(PluginError::new)?;
        let mut options = SimOptions::default();
        options.radar.noise_sigma = params.noise_sigma;
        options.radar.reflectivity_scale = params.reflectivity_scale;
        options.radar.multipath_gain = params.multipath_gain;
        options.radar.speckle = params.speckle;
        options.radar.channel_phase_error_deg = params.channel_phase_error_deg;
        options.radar.channel_gain_error_db = params.channel_gain_error_db;
        options.movers = params.movers;
        let sim = Simulator::new(kind, params.seed, &options)?;
        let threads = match params.threads {
            0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
            n => n,
        };
        Ok(SimSource {
            sim,
            frames: params.frames,
            sent: 0,
            elev: params.elev(),
            threads,
        })
    }

    fn process(&mut self, _inputs: &Inputs, outputs: &mut Outputs) -> Result<Flow, PluginError> {
        if self.sent >= self.frames {
            return Ok(Flow::EndOfStream);
        }
        let k = self.sent;
        let t = Simulator::radar_time(k);
        let stamp = stamp_ns(t);
        let sim = &self.sim;

        let mut radar = outputs.lend(IO.radar)?;
        *radar.header_mut() = header(k, stamp, "cascade");
        sim.radar_frame(
            k,
            self.elev.clone(),
            self.threads,
            radar.tensor_mut::<f32>("heat")?.data_mut(),
        );
        for (name, values) in [
            ("azimuth", sim.radar.azimuth()),
            ("elevation", &sim.radar.elevation()[self.elev.clone()]),
            ("range", sim.radar.ranges()),
        ] {
            radar
                .tensor_mut::<f32>(name)?
                .data_mut()
                .copy_from_slice(values);
        }
        outputs.send(IO.radar, radar)?;

        let scan = sim.lidar_scan(t, (1 << 40) | k);
        let n = scan.len().min(MAX_LIDAR_POINTS);
        let c_from_l = sim.cascade_from_lidar();
        let mut lidar = PointCloud::lend(outputs, IO.lidar, header(k, stamp, "cascade"), n)?;
        {
            let mut pts = lidar.tensor_mut::<f32>("points")?;
            for (o, p) in pts.data_mut().chunks_exact_mut(4).zip(&scan) {
                let q = c_from_l.apply([p[0] as f64, p[1] as f64, p[2] as f64]);
                o.copy_from_slice(&[q[0] as f32, q[1] as f32, q[2] as f32, p[3]]);
            }
        }
        outputs.send(IO.lidar, lidar)?;

        let pose = sim.cascade_pose(t);
        pose.send(outputs, IO.pose, header(k, stamp, "world"))?;

        let (accel, gyro) = sim.imu_sample((t / IMU_PERIOD).round() as u64);
        Imu { accel, gyro }.send(outputs, IO.imu, header(k, stamp, "imu"))?;

        let truth = Velocity {
            velocity: sim.cascade_velocity(t),
            covariance: [[0.0; 3]; 3],
            inliers: 0,
            quality: VelocityQuality::Good,
        };
        truth.send(outputs, IO.gt_velocity, header(k, stamp, "cascade"))?;

        self.sent += 1;
        Ok(if self.sent >= self.frames {
            Flow::EndOfStream
        } else {
            Flow::Continue
        })
    }

    fn expected_frames(&self) -> Option<u64> {
        Some(self.frames)
    }
}
