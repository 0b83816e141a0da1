//! The `coloradar` source in a small graph over a written sequence.

use radarflow_core::PluginRegistry;
use radarflow_core::executor::{self, StopSignal};
use radarflow_core::graph::load_graph_str;
use radarflow_core::prelude::*;
use radarflow_kinds::coloradar::*;
use radarflow_kinds::{PointCloud, Pose, RadarVolume};
use radarflow_plugin_coloradar::ColoradarSource;
use std::path::Path;
use std::sync::Mutex;

/// What the sink saw per firing: headers of radar, lidar, pose, imu, and
/// copies of the data.
struct Seen {
    headers: [MessageHeader; 4],
    heat: Vec<f32>,
    elevation: Vec<f32>,
    range: Vec<f32>,
    points: Vec<[f32; 4]>,
    pose: Pose,
    gyro: Vec<f64>,
}

static SEEN: Mutex<Vec<Seen>> = Mutex::new(Vec::new());
/// Held by each test that runs the `collect` sink, so they do not share SEEN.
static SERIAL: Mutex<()> = Mutex::new(());

struct Collect;

impl Plugin for Collect {
    fn descriptor() -> PluginDescriptor {
        PluginDescriptor::new("collect", "test sink")
            .input(PortSpec::new(
                "radar",
                RadarVolume::schema(None, None, None),
                "",
            ))
            .input(PortSpec::new("lidar", PointCloud::schema(None), ""))
            .input(PortSpec::new("pose", Pose::schema(), ""))
            .input(PortSpec::new("imu", PortSchema::any(), ""))
    }
    fn new(_: &Params, _: &NodeContext) -> Result<Self, PluginError> {
        Ok(Collect)
    }
    fn process(&mut self, inputs: &Inputs, _: &mut Outputs) -> Result<Flow, PluginError> {
        let r = inputs.require("radar")?;
        let l = inputs.require("lidar")?;
        let p = inputs.require("pose")?;
        let i = inputs.require("imu")?;
        let v = RadarVolume::view(r)?;
        SEEN.lock().unwrap().push(Seen {
            headers: [*r.header(), *l.header(), *p.header(), *i.header()],
            heat: v.heat().to_vec(),
            elevation: v.elevation().to_vec(),
            range: v.range().to_vec(),
            points: PointCloud::view(l)?.iter().collect(),
            pose: Pose::read(p)?,
            gyro: i.tensor::<f64>("gyro")?.data().to_vec(),
        });
        Ok(Flow::Continue)
    }
}

fn heat_with(n: usize) -> Vec<f32> {
    (0..32 * 128 * 128 * 2)
        .map(|k| ((k * 3 + n * 101) % 4093) as f32)
        .collect()
}

const T0: u64 = 1_000_000_000_000;

fn write(root: &Path, frames: usize) {
    let mut calib = Calibration::mmwcas_default();
    // Cascade 10 cm ahead of the base, LiDAR 20 cm above it, yawed 90 deg.
    calib.base_to_cascade = Pose::from_axis_angle([0.1, 0.0, 0.0], [0.0, 0.0, 1.0], 0.0);
    calib.base_to_lidar = Pose::from_axis_angle(
        [0.0, 0.0, 0.2],
        [0.0, 0.0, 1.0],
        std::f64::consts::FRAC_PI_2,
    );
    calib.write(&root.join("calib")).unwrap();
    let mut w = SequenceWriter::create(&root.join("seq")).unwrap();
    for n in 0..frames {
        w.write_heatmap(T0 + n as u64 * 200_000_000, &heat_with(n))
            .unwrap();
    }
    for n in 0..2 * frames {
        // Scan n holds one point, 1 m ahead of the LiDAR, tagged with n.
        w.write_lidar(
            T0 + n as u64 * 100_000_000 + 10_000_000,
            &[[1.0, 0.0, 0.0, n as f32]],
        )
        .unwrap();
    }
    for n in 0..=frames {
        // Base moves 1 m along x per 200 ms frame, pose samples every 200 ms
        // offset by 100 ms, so every radar stamp is halfway between two.
        let t = T0 + n as u64 * 200_000_000 + 100_000_000;
        w.write_pose(
            t,
            &Pose::from_axis_angle([n as f64 + 0.5, 0.0, 0.0], [0.0, 0.0, 1.0], 0.0),
        )
        .unwrap();
        w.write_imu(t, [0.0, 0.0, 9.8], [0.0, 0.0, n as f64])
            .unwrap();
    }
    w.finish().unwrap();
}

fn run(root: &Path, params: &str) -> Vec<Seen> {
    let text = format!(
        r#"
[graph]
name = "replay-test"

[[node]]
id = "replay"
plugin = "coloradar"
params = {{ sequence = "seq", {params} }}

[[node]]
id = "sink"
plugin = "collect"
inputs = {{ radar = "replay/radar", lidar = "replay/lidar", pose = "replay/pose", imu = "replay/imu" }}
sync = "exact"
"#
    );
    let mut reg = PluginRegistry::new();
    reg.register::<ColoradarSource>().register::<Collect>();
    let g = load_graph_str(&text, &root.join("g.toml"), &mut reg, &[])
        .unwrap_or_else(|e| panic!("{e}"));
    SEEN.lock().unwrap().clear();
    let report = executor::run(&g, StopSignal::new()).unwrap();
    assert!(report.succeeded(), "{report}");
    std::mem::take(&mut *SEEN.lock().unwrap())
}

// One test runs the graphs one after the other (they share the sink's store).
#[test]
fn replays_a_written_sequence_through_a_graph() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), 4);

    let seen = run(dir.path(), r#"rate = "fast""#);
    assert_eq!(seen.len(), 4, "frame count");
    let slab = 128 * 128 * 2;
    let calib = Calibration::mmwcas_default();
    for (k, s) in seen.iter().enumerate() {
        for h in &s.headers {
            assert_eq!(
                h.sequence, k as u64,
                "every output shares the radar sequence"
            );
            assert_eq!(
                h.stamp_ns,
                T0 + k as u64 * 200_000_000,
                "and the radar stamp"
            );
        }
        assert_eq!(s.headers[0].frame_id.as_str(), "cascade");
        assert_eq!(s.headers[1].frame_id.as_str(), "cascade");
        assert_eq!(s.headers[2].frame_id.as_str(), "world");
        // Heat intact: rows 8..24 of the file.
        assert_eq!(s.heat, heat_with(k)[8 * slab..24 * slab]);
        let want: Vec<f32> = calib.heatmap.elevation_bins[8..24]
            .iter()
            .map(|&x| x as f32)
            .collect();
        assert_eq!(s.elevation, want);
        assert_eq!(s.range[0], 0.0592943951488f64 as f32);
        // Nearest scan to radar stamp k*200ms is scan 2k (10 ms later).
        assert_eq!(s.points.len(), 1);
        let p = s.points[0];
        assert_eq!(p[3], (2 * k) as f32, "nearest LiDAR scan");
        // LiDAR point (1, 0, 0), LiDAR yawed 90 deg at z = 0.2: base (0, 1, 0.2);
        // cascade at base x = 0.1: (-0.1, 1, 0.2).
        assert!(
            (p[0] + 0.1).abs() < 1e-6 && (p[1] - 1.0).abs() < 1e-6 && (p[2] - 0.2).abs() < 1e-6,
            "{p:?}"
        );
        // Base pose halfway between samples k-1 (x = k - 0.5) and k (x = k + 0.5);
        // frame 0 precedes the first sample and clamps to it.
        let want_x = if k == 0 { 0.5 } else { k as f64 } + 0.1;
        assert!(
            (s.pose.translation[0] - want_x).abs() < 1e-9,
            "{:?}",
            s.pose
        );
        // IMU samples sit 100 ms either side: the tie goes to the earlier one.
        assert_eq!(s.gyro[2], k.saturating_sub(1) as f64, "nearest IMU sample");
    }

    // start / frames / crop.
    let seen = run(
        dir.path(),
        r#"rate = "fast", start = 1, frames = 2, elevation_bins = [0, 32]"#,
    );
    assert_eq!(seen.len(), 2);
    assert_eq!(seen[0].headers[0].sequence, 0);
    assert_eq!(seen[0].headers[0].stamp_ns, T0 + 200_000_000);
    assert_eq!(seen[1].heat, heat_with(2));

    // Recorded rate at 4x: 3 gaps of 200 ms / 4 = 150 ms at least.
    let t = std::time::Instant::now();
    let seen = run(dir.path(), r#"rate = "recorded", speed = 4.0"#);
    assert_eq!(seen.len(), 4);
    let el = t.elapsed().as_secs_f64();
    assert!(el >= 0.149, "recorded pacing took {el} s");
}

#[test]
fn bad_folders_fail_when_the_node_is_created() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), 2);
    std::fs::write(
        dir.path().join("seq/cascade/heatmaps/data/heatmap_1.bin"),
        [0u8; 12],
    )
    .unwrap();
    let mut reg = PluginRegistry::new();
    reg.register::<ColoradarSource>();
    let text = "[graph]\nname = \"x\"\n[[node]]\nid = \"replay\"\nplugin = \"coloradar\"\nparams = { sequence = \"seq\" }\n";
    let g = load_graph_str(text, &dir.path().join("g.toml"), &mut reg, &[]).unwrap();
    let e = match executor::run(&g, StopSignal::new()) {
        Err(e) => e.to_string(),
        Ok(r) => format!("{r}"),
    };
    assert!(
        e.contains("heatmap_1.bin: 12 bytes, expected 4194304"),
        "{e}"
    );
}

#[test]
fn a_looped_replay_plays_again_with_time_moving_on() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), 3);
    let text = r#"
[graph]
name = "loop-test"

[[node]]
id = "replay"
plugin = "coloradar"
params = { sequence = "seq", rate = "fast", loop = true }

[[node]]
id = "sink"
plugin = "collect"
inputs = { radar = "replay/radar", lidar = "replay/lidar", pose = "replay/pose", imu = "replay/imu" }
sync = "exact"
"#;
    let mut reg = PluginRegistry::new();
    reg.register::<ColoradarSource>().register::<Collect>();
    let g = load_graph_str(text, &dir.path().join("g.toml"), &mut reg, &[])
        .unwrap_or_else(|e| panic!("{e}"));
    SEEN.lock().unwrap().clear();
    // An endless source: stop the run once the sink has seen three passes.
    let stop = StopSignal::new();
    let stopper = {
        let stop = stop.clone();
        std::thread::spawn(move || {
            let t = std::time::Instant::now();
            while SEEN.lock().unwrap().len() < 9 && t.elapsed().as_secs() < 60 {
                std::thread::sleep(std::time::Duration::from_millis(5));
            }
            stop.request();
        })
    };
    let report = executor::run(&g, stop).unwrap();
    stopper.join().unwrap();
    let seen = std::mem::take(&mut *SEEN.lock().unwrap());
    assert!(
        seen.len() >= 9,
        "{} frames in a minute: {report}",
        seen.len()
    );
    // Pass p frame k: stamp T0 + k * 200 ms + p * (400 ms span + 200 ms period).
    for (i, s) in seen.iter().enumerate() {
        let (pass, k) = (i as u64 / 3, i % 3);
        assert_eq!(s.headers[0].sequence, i as u64, "sequences keep counting");
        assert_eq!(
            s.headers[0].stamp_ns,
            T0 + k as u64 * 200_000_000 + pass * 600_000_000,
            "frame {i}"
        );
        assert_eq!(s.heat, heat_with(k)[8 * 128 * 128 * 2..24 * 128 * 128 * 2]);
        assert_eq!(
            s.points[0][3],
            (2 * k) as f32,
            "LiDAR of the recorded frame"
        );
        assert_eq!(
            s.gyro[2],
            k.saturating_sub(1) as f64,
            "IMU of the recorded frame"
        );
    }
    assert!(
        seen.windows(2)
            .all(|w| w[1].headers[0].stamp_ns > w[0].headers[0].stamp_ns),
        "time moves forward across passes"
    );
}

#[test]
fn a_loop_with_nothing_to_play_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), 2);
    let mut reg = PluginRegistry::new();
    reg.register::<ColoradarSource>();
    let text = "[graph]\nname = \"x\"\n[[node]]\nid = \"replay\"\nplugin = \"coloradar\"\nparams = { sequence = \"seq\", start = 2, loop = true }\n";
    let g = load_graph_str(text, &dir.path().join("g.toml"), &mut reg, &[]).unwrap();
    let e = match executor::run(&g, StopSignal::new()) {
        Err(e) => e.to_string(),
        Ok(r) => format!("{r}"),
    };
    assert!(
        e.contains("param `loop` = true but there are no frames"),
        "{e}"
    );
}
