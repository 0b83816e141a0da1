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
use radarflow_core::kinds::{PointCloud, Pose, RadarVolume, Velocity};
use radarflow_core::prelude::*;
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

fn elevation_range(params: &Params) -> Result<Range<usize>, String> {
    let e = params.usize_list("elevation_bins").map_err(|e| e.0)?;
    match e[..] {
        [a, b] if a < b && b <= 32 => Ok(a..b),
        _ => Err(format!(
            "param `elevation_bins` must be [first, end) with first < end <= 32, found {e:?}"
        )),
    }
}

/// The node's settings, read and checked from its params.
struct Settings {
    kind: SceneKind,
    seed: u64,
    options: SimOptions,
    threads: usize,
    frames: u64,
    elev: Range<usize>,
}

/// Every param check of the node: the one function both `output_schemas`
/// (what `radarflow check` runs) and `new` (what `run` runs) call, so that
/// check refuses all that run would.
fn settings(params: &Params) -> Result<Settings, String> {
    let p = |e: radarflow_core::params::ParamError| e.0;
    let kind: SceneKind = params.str("scene").map_err(p)?.parse()?;
    let seed = params.int("seed").map_err(p)?;
    let seed =
        u64::try_from(seed).map_err(|_| format!("param `seed` must be >= 0, found {seed}"))?;
    let mut options = SimOptions::default();
    options.radar.noise_sigma = params.f64("noise_sigma").map_err(p)?;
    options.radar.reflectivity_scale = params.f64("reflectivity_scale").map_err(p)?;
    options.radar.multipath_gain = params.f64("multipath_gain").map_err(p)?;
    options.radar.speckle = params.f64("speckle").map_err(p)?;
    options.radar.channel_phase_error_deg = params.f64("channel_phase_error_deg").map_err(p)?;
    options.radar.channel_gain_error_db = params.f64("channel_gain_error_db").map_err(p)?;
    options.movers = params.usize("movers").map_err(p)?;
    let threads = params.usize("threads").map_err(p)?;
    Ok(Settings {
        kind,
        seed,
        options,
        threads,
        frames: params.usize("frames").map_err(p)? as u64,
        elev: elevation_range(params)?,
    })
}

fn imu_schema() -> PortSchema {
    PortSchema::tensors(vec![
        TensorSchema::new("accel", DType::F64, Shape::fixed(&[3])),
        TensorSchema::new("gyro", DType::F64, Shape::fixed(&[3])),
    ])
}

fn header(seq: u64, stamp: u64, frame: &str) -> MessageHeader {
    MessageHeader {
        sequence: seq,
        stamp_ns: stamp,
        frame_id: FrameId::new(frame).unwrap_or_default(),
    }
}

impl Plugin for SimSource {
    fn descriptor() -> PluginDescriptor {
        PluginDescriptor::new(
            "sim",
            "Simulated cascade radar, LiDAR, pose and IMU frames (same ports as `coloradar`).",
        )
        .version(env!("CARGO_PKG_VERSION"))
        .doc(
            "A physically grounded simulator: procedural indoor scenes, a quadrotor-like rig at \
             about 1.2 m/s, an OS1-64-like LiDAR and the MMWCAS radar's heat volume from \
             scatterers, the real virtual array and the real processing chain. Deterministic for \
             a seed. `radarflow simulate` writes the same frames as a ColoRadar sequence.",
        )
        .param(
            ParamSpec::optional(
                "scene",
                ParamKind::String,
                ParamValue::String("hallway".into()),
                "scene kind",
            )
            .with_choices(&["hallway", "lab", "office"]),
        )
        .param(
            ParamSpec::optional(
                "seed",
                ParamKind::Int,
                ParamValue::Int(0),
                "seed of scene, motion and noise",
            )
            .with_range(0.0, 9e15),
        )
        .param(
            ParamSpec::optional(
                "frames",
                ParamKind::Int,
                ParamValue::Int(100),
                "radar frames to produce",
            )
            .with_range(1.0, 9e15),
        )
        .param(
            ParamSpec::optional(
                "elevation_bins",
                ParamKind::IntList,
                ParamValue::List(vec![ParamValue::Int(8), ParamValue::Int(24)]),
                "elevation bins to keep, [first, end)",
            )
            .with_range(0.0, 32.0),
        )
        .param(
            ParamSpec::optional(
                "threads",
                ParamKind::Int,
                ParamValue::Int(0),
                "threads per frame (0: all cores)",
            )
            .with_range(0.0, 256.0),
        )
        .param(
            ParamSpec::optional(
                "noise_sigma",
                ParamKind::Float,
                ParamValue::Float(RadarModel::default().noise_sigma),
                "thermal noise at the ADC, counts rms per I/Q component",
            )
            .with_range(0.0, 1e4),
        )
        .param(
            ParamSpec::optional(
                "reflectivity_scale",
                ParamKind::Float,
                ParamValue::Float(RadarModel::default().reflectivity_scale),
                "echo amplitude (ADC counts) of 1 m^2 at 1 m on boresight",
            )
            .with_range(0.0, 1e6),
        )
        .param(
            ParamSpec::optional(
                "multipath_gain",
                ParamKind::Float,
                ParamValue::Float(RadarModel::default().multipath_gain),
                "amplitude factor of multipath bounces (0: none)",
            )
            .with_range(0.0, 10.0),
        )
        .param(
            ParamSpec::optional(
                "speckle",
                ParamKind::Float,
                ParamValue::Float(RadarModel::default().speckle),
                "fraction of each scatterer's power that is Rayleigh speckle",
            )
            .with_range(0.0, 1.0),
        )
        .param(
            ParamSpec::optional(
                "channel_phase_error_deg",
                ParamKind::Float,
                ParamValue::Float(RadarModel::default().channel_phase_error_deg),
                "residual per-channel phase calibration error, deg rms",
            )
            .with_range(0.0, 180.0),
        )
        .param(
            ParamSpec::optional(
                "channel_gain_error_db",
                ParamKind::Float,
                ParamValue::Float(RadarModel::default().channel_gain_error_db),
                "residual per-channel gain calibration error, dB rms",
            )
            .with_range(0.0, 20.0),
        )
        .param(
            ParamSpec::optional(
                "movers",
                ParamKind::Int,
                ParamValue::Int(0),
                "moving objects (people walking, doors swinging), see the movers module",
            )
            .with_range(0.0, 64.0),
        )
        .output(PortSpec::new(
            "radar",
            RadarVolume::schema(None, Some(128), Some(128)),
            "heat volume, frame cascade",
        ))
        .output(PortSpec::new(
            "lidar",
            PointCloud::schema(Some(MAX_LIDAR_POINTS)),
            "LiDAR scan at the radar stamp, cascade frame",
        ))
        .output(PortSpec::new(
            "pose",
            Pose::schema(),
            "T_world<-cascade at the radar stamp",
        ))
        .output(PortSpec::new(
            "imu",
            imu_schema(),
            "IMU sample at the radar stamp, base frame",
        ))
        .output(PortSpec::new(
            "gt_velocity",
            Velocity::schema(),
            "ground-truth cascade velocity in the cascade frame",
        ))
    }

    fn output_schemas(params: &Params, _inputs: &PortSchemas) -> Result<PortSchemas, String> {
        let e = settings(params)?.elev;
        let mut out = Self::descriptor().declared_outputs();
        out.insert(
            "radar".into(),
            RadarVolume::schema(Some(e.len()), Some(128), Some(128)),
        );
        Ok(out)
    }

    fn new(params: &Params, _ctx: &NodeContext) -> Result<Self, PluginError> {
        let s = settings(params).map_err(PluginError::new)?;
        let sim = Simulator::new(s.kind, s.seed, &s.options)?;
        let threads = match s.threads {
            0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
            n => n,
        };
        Ok(SimSource {
            sim,
            frames: s.frames,
            sent: 0,
            elev: s.elev,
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

        let mut radar = outputs.lend("radar")?;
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
        outputs.send("radar", radar)?;

        let scan = sim.lidar_scan(t, (1 << 40) | k);
        let n = scan.len().min(MAX_LIDAR_POINTS);
        let c_from_l = sim.cascade_from_lidar();
        let mut lidar = outputs.lend_shaped("lidar", &[&[n, 4]])?;
        *lidar.header_mut() = header(k, stamp, "cascade");
        {
            let mut pts = lidar.tensor_mut::<f32>("points")?;
            for (o, p) in pts.data_mut().chunks_exact_mut(4).zip(&scan) {
                let q = c_from_l.apply([p[0] as f64, p[1] as f64, p[2] as f64]);
                o.copy_from_slice(&[q[0] as f32, q[1] as f32, q[2] as f32, p[3]]);
            }
        }
        outputs.send("lidar", lidar)?;

        let pose = sim.cascade_pose(t);
        let mut msg = outputs.lend("pose")?;
        *msg.header_mut() = header(k, stamp, "world");
        let p = Pose {
            translation: pose.translation,
            rotation: pose.rotation,
        };
        msg.tensor_mut::<f64>("pose")?
            .data_mut()
            .copy_from_slice(&p.to_array());
        outputs.send("pose", msg)?;

        let (accel, gyro) = sim.imu_sample((t / IMU_PERIOD).round() as u64);
        let mut msg = outputs.lend("imu")?;
        *msg.header_mut() = header(k, stamp, "imu");
        msg.tensor_mut::<f64>("accel")?
            .data_mut()
            .copy_from_slice(&accel);
        msg.tensor_mut::<f64>("gyro")?
            .data_mut()
            .copy_from_slice(&gyro);
        outputs.send("imu", msg)?;

        let v = sim.cascade_velocity(t);
        let mut msg = outputs.lend("gt_velocity")?;
        *msg.header_mut() = header(k, stamp, "cascade");
        msg.tensor_mut::<f64>("velocity")?
            .data_mut()
            .copy_from_slice(&v);
        msg.tensor_mut::<f64>("covariance")?.data_mut().fill(0.0);
        msg.tensor_mut::<u32>("quality")?
            .data_mut()
            .copy_from_slice(&[0, 0]);
        outputs.send("gt_velocity", msg)?;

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
