//! The `coloradar` source: replays a ColoRadar sequence folder.

use radarflow_core::prelude::*;
use radarflow_kinds::coloradar::{Sequence, nearest};
use radarflow_kinds::{Imu, PointCloud, Pose, RadarVolume};
use std::time::{Duration, Instant};

/// Most points a LiDAR output can hold (Ouster OS1-64: 64 x 1024, twice over).
pub const MAX_LIDAR_POINTS: usize = 131_072;
/// Azimuth bins of the MMWCAS heat volume (the port schema is fixed to it).
pub const AZIMUTH_BINS: usize = 128;
/// Range bins of the MMWCAS heat volume.
pub const RANGE_BINS: usize = 128;
/// Longest sleep between two frames under `rate = "recorded"`, so a gap in the
/// recording does not stall the graph.
pub const MAX_PACING_SLEEP: Duration = Duration::from_secs(2);

/// The `coloradar` plugin.
pub struct ColoradarSource {
    seq: Sequence,
    elev: std::ops::Range<usize>,
    azimuth: Vec<f32>,
    elevation: Vec<f32>,
    range: Vec<f32>,
    cascade_from_lidar: Pose,
    speed: Option<f64>,
    first: usize,
    count: usize,
    /// Under `loop`: the stamp shift of one pass (its span plus one frame
    /// period), so time keeps moving forward from pass to pass.
    pass_shift: Option<u64>,
    sent: usize,
    started: Option<(Instant, u64)>,
}

/// How far the stamps of a looped pass move on from the pass before: the
/// pass' span plus one frame period (its mean, or 100 ms for a single frame),
/// so the replayed clock never stands still or goes back.
fn pass_shift(stamps: &[u64]) -> u64 {
    let (Some(&a), Some(&b)) = (stamps.first(), stamps.last()) else {
        return 0;
    };
    let span = b.saturating_sub(a);
    let period = match stamps.len() {
        0 | 1 => 100_000_000,
        n => (span / (n as u64 - 1)).max(1),
    };
    span + period
}

/// `elevation_bins` as `[first, end)` with `first < end`.
fn first_below_end(v: &[usize]) -> Result<(), String> {
    match v {
        [lo, hi] if lo < hi => Ok(()),
        _ => Err("must be [first, end) with first < end".into()),
    }
}

/// Params of `coloradar`.
#[derive(Params)]
pub struct ReplayParams {
    /// sequence folder (relative to the graph file)
    sequence: String,
    /// calibration folder; empty: <sequence>/../calib
    #[param(default = "")]
    calib: String,
    /// elevation rows kept, [first, end)
    #[param(default = [8, 24], range = 0..=4096, check = first_below_end)]
    elevation_bins: Vec<usize>,
    /// `recorded`: the recorded frame times divided by `speed`; `fast`: as fast as downstream accepts
    #[param(default = "recorded", choices = ["recorded", "fast"])]
    rate: String,
    /// playback speed under `recorded` (2.0: twice as fast)
    #[param(default = 1.0, range = 1e-3..=1e6)]
    speed: f64,
    /// frames to play (0: all)
    #[param(default = 0, range = 0..=9e18)]
    frames: usize,
    /// first frame
    #[param(default = 0, range = 0..=9e18)]
    start: usize,
    /// play `start`.. `frames` again and again, without end (sequences keep counting; stamps move on by one pass plus one frame period per pass)
    #[param(name = "loop", default = false)]
    r#loop: bool,
}

impl ReplayParams {
    /// The elevation rows kept, `[lo, hi)` (checked by the derive).
    pub fn elevation_crop(&self) -> (usize, usize) {
        (self.elevation_bins[0], self.elevation_bins[1])
    }
}

/// Ports of `coloradar`.
#[derive(Ports)]
pub struct ReplayPorts {
    /// heat volume (cropped in elevation), frame `cascade`
    #[output(schema = RadarVolume::schema(None, Some(AZIMUTH_BINS), Some(RANGE_BINS)))]
    radar: Port,
    /// nearest LiDAR scan in the cascade frame
    #[output(schema = PointCloud::schema(Some(MAX_LIDAR_POINTS)))]
    lidar: Port,
    /// T_world<-cascade at the radar stamp, frame `world`
    #[output(schema = Pose::schema())]
    pose: Port,
    /// nearest IMU sample: `accel` m/s^2, `gyro` rad/s
    #[output(schema = Imu::schema())]
    imu: Port,
}
const IO: ReplayPorts = ReplayPorts::PORTS;

fn frame(name: &str) -> FrameId {
    FrameId::new(name).unwrap_or_default()
}

impl Stage for ColoradarSource {
    const NAME: &'static str = "coloradar";
    const SUMMARY: &'static str =
        "Replays a ColoRadar sequence folder: radar heat volume, LiDAR, ground-truth pose, IMU.";
    const DOC: &'static str = "Reads `<sequence>/cascade/heatmaps`, `lidar`, `groundtruth` and `imu`, with calibration from \
                  `<sequence>/../calib` (or `calib`). Every output of radar frame k carries sequence k and the \
                  radar stamp, so `exact` sync matches them. `lidar` is the scan nearest in time, in the cascade \
                  frame; `pose` is T_world<-cascade interpolated at the radar stamp (linear + slerp); `imu` is the \
                  nearest sample. The folder is validated when the node is created.";
    const VERSION: &'static str = env!("CARGO_PKG_VERSION");
    type Params = ReplayParams;
    type Ports = ReplayPorts;

    fn output_schemas(params: &ReplayParams, _inputs: &PortSchemas) -> Result<PortSchemas, String> {
        let (lo, hi) = params.elevation_crop();
        Ok(schemas([
            (
                IO.radar,
                RadarVolume::schema(Some(hi - lo), Some(AZIMUTH_BINS), Some(RANGE_BINS)),
            ),
            (IO.lidar, PointCloud::schema(Some(MAX_LIDAR_POINTS))),
            (IO.pose, Pose::schema()),
            (IO.imu, Imu::schema()),
        ]))
    }

    fn new(params: ReplayParams, ctx: &NodeContext) -> Result<Self, PluginError> {
        let seq_dir = ctx.resolve_path(&params.sequence);
        let calib = (!params.calib.is_empty()).then(|| ctx.resolve_path(&params.calib));
        let seq = Sequence::open(&seq_dir, calib.as_deref()).map_err(|e| e.to_string())?;
        let h = &seq.calib.heatmap;
        if h.num_azimuth_bins != AZIMUTH_BINS || h.num_range_bins != RANGE_BINS {
            return Err(format!(
                "{}: {} azimuth x {} range bins, expected {AZIMUTH_BINS} x {RANGE_BINS} (the MMWCAS heat volume)",
                seq_dir.display(),
                h.num_azimuth_bins,
                h.num_range_bins
            )
            .into());
        }
        let (lo, hi) = params.elevation_crop();
        if hi > h.num_elevation_bins {
            return Err(format!(
                "param `elevation_bins` = [{lo}, {hi}) exceeds the {} elevation bins of the calibration",
                h.num_elevation_bins
            )
            .into());
        }
        if let Some(i) = seq.lidar_points.iter().position(|&n| n > MAX_LIDAR_POINTS) {
            return Err(format!(
                "{}: {} points, expected at most {MAX_LIDAR_POINTS}",
                seq.lidar_path(i).display(),
                seq.lidar_points[i]
            )
            .into());
        }
        let first = params.start;
        if first > seq.frames() {
            return Err(format!(
                "param `start` = {first} but the sequence has {} frames",
                seq.frames()
            )
            .into());
        }
        let mut count = seq.frames() - first;
        let frames = params.frames;
        if frames != 0 {
            count = count.min(frames);
        }
        if count == 0 && params.r#loop {
            return Err("param `loop` = true but there are no frames to play (`start` is the end of the sequence)".into());
        }
        let pass_shift = params
            .r#loop
            .then(|| pass_shift(&seq.radar_stamps[first..first + count]));
        let speed = match params.rate.as_str() {
            "fast" => None,
            _ => Some(params.speed),
        };
        let azimuth = h.azimuth_bins.iter().map(|&x| x as f32).collect();
        let elevation = h.elevation_bins[lo..hi].iter().map(|&x| x as f32).collect();
        let range = h.ranges().iter().map(|&x| x as f32).collect();
        let cascade_from_lidar = seq.cascade_from_lidar();
        Ok(ColoradarSource {
            seq,
            elev: lo..hi,
            azimuth,
            elevation,
            range,
            cascade_from_lidar,
            speed,
            first,
            count,
            pass_shift,
            sent: 0,
            started: None,
        })
    }

    fn process(&mut self, _inputs: &Inputs, outputs: &mut Outputs) -> Result<Flow, PluginError> {
        if self.sent >= self.count && self.pass_shift.is_none() {
            return Ok(Flow::EndOfStream);
        }
        let pass = (self.sent / self.count) as u64;
        let n = self.first + self.sent % self.count;
        let shift = self.pass_shift.unwrap_or(0).saturating_mul(pass);
        let stamp = self.seq.radar_stamps[n].saturating_add(shift);
        self.pace(stamp);
        let header = MessageHeader {
            sequence: self.sent as u64,
            stamp_ns: stamp,
            frame_id: frame("cascade"),
        };

        // Radar: the cropped rows go straight from the file into the lent buffer.
        let mut radar = outputs.lend(IO.radar)?;
        *radar.header_mut() = header;
        self.seq
            .read_heatmap_into(
                n,
                self.elev.clone(),
                radar.tensor_mut::<f32>("heat")?.data_mut(),
            )
            .map_err(|e| e.to_string())?;
        radar
            .tensor_mut::<f32>("azimuth")?
            .data_mut()
            .copy_from_slice(&self.azimuth);
        radar
            .tensor_mut::<f32>("elevation")?
            .data_mut()
            .copy_from_slice(&self.elevation);
        radar
            .tensor_mut::<f32>("range")?
            .data_mut()
            .copy_from_slice(&self.range);
        outputs.send(IO.radar, radar)?;

        // LiDAR: read into the lent buffer, then moved into the cascade frame in place.
        let recorded = self.seq.radar_stamps[n];
        let scan = nearest(&self.seq.lidar_stamps, recorded);
        let npts = scan.map_or(0, |i| self.seq.lidar_points[i]);
        let mut lidar = PointCloud::lend(outputs, IO.lidar, header, npts)?;
        {
            let mut t = lidar.tensor_mut::<f32>("points")?;
            let pts = t.data_mut();
            if let Some(i) = scan {
                self.seq
                    .read_lidar_into(i, pts)
                    .map_err(|e| e.to_string())?;
            }
            let tf = &self.cascade_from_lidar;
            for p in pts.chunks_exact_mut(4) {
                let q = tf.apply([p[0] as f64, p[1] as f64, p[2] as f64]);
                p[0] = q[0] as f32;
                p[1] = q[1] as f32;
                p[2] = q[2] as f32;
            }
        }
        outputs.send(IO.lidar, lidar)?;

        // Pose of the cascade in the world at the radar stamp.
        let pose = self.seq.cascade_pose_at(recorded);
        let world = MessageHeader {
            frame_id: frame("world"),
            ..header
        };
        pose.send(outputs, IO.pose, world)?;

        // IMU: nearest sample (a sequence has at least one, checked when opened).
        let imu = nearest(&self.seq.imu_stamps, recorded).map_or([0.0; 6], |i| self.seq.imu[i]);
        let sample = Imu {
            accel: [imu[0], imu[1], imu[2]],
            gyro: [imu[3], imu[4], imu[5]],
        };
        let imu_frame = MessageHeader {
            frame_id: frame("imu"),
            ..header
        };
        sample.send(outputs, IO.imu, imu_frame)?;

        self.sent += 1;
        Ok(if self.sent >= self.count && self.pass_shift.is_none() {
            Flow::EndOfStream
        } else {
            Flow::Continue
        })
    }

    fn expected_frames(&self) -> Option<u64> {
        // A looping replay has no end to show progress against.
        self.pass_shift.is_none().then_some(self.count as u64)
    }
}

impl ColoradarSource {
    /// The validated sequence being replayed.
    pub fn sequence(&self) -> &Sequence {
        &self.seq
    }

    /// Under `recorded`, sleeps until this frame's recorded offset from the
    /// first frame, divided by `speed`, has passed since the first frame.
    fn pace(&mut self, stamp: u64) {
        let Some(speed) = self.speed else { return };
        let (t0, s0) = *self.started.get_or_insert((Instant::now(), stamp));
        let due = t0 + Duration::from_secs_f64(stamp.saturating_sub(s0) as f64 * 1e-9 / speed);
        let now = Instant::now();
        if due > now {
            let wait = due - now;
            if wait > MAX_PACING_SLEEP {
                // A gap in the recording: shorten it, keep the later spacing.
                if let Some((t, _)) = self.started.as_mut() {
                    *t = t.checked_sub(wait - MAX_PACING_SLEEP).unwrap_or(*t);
                }
            }
            std::thread::sleep(wait.min(MAX_PACING_SLEEP));
        }
    }
}
