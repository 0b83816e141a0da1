//! The `sim` source in a graph: end to end into `stats-sink`, every output
//! of a frame with the same sequence and stamp, and the volume it sends equal
//! to the elevation crop of the heatmap `radarflow simulate` writes.

use crate::support::{jsonl, run};
use radarflow_kinds::coloradar::Sequence;
use radarflow_plugin_sim::{SceneKind, SimOptions, simulate};

#[test]
fn a_sim_to_stats_sink_graph_runs_end_to_end() {
    let dir = tempfile::tempdir().unwrap();
    let text = r#"
[graph]
name = "sim"

[[node]]
id = "sim"
plugin = "sim"
params = { scene = "hallway", seed = 3, frames = 2 }

[[node]]
id = "radar"
plugin = "stats-sink"
inputs = { tensor = "sim/radar" }
params = { output = "radar.jsonl" }

[[node]]
id = "lidar"
plugin = "stats-sink"
inputs = { tensor = "sim/lidar" }
params = { output = "lidar.jsonl" }

[[node]]
id = "pose"
plugin = "stats-sink"
inputs = { tensor = "sim/pose" }
params = { output = "pose.jsonl" }

[[node]]
id = "imu"
plugin = "stats-sink"
inputs = { tensor = "sim/imu" }
params = { output = "imu.jsonl" }
"#;
    let report = run(text, &dir.path().join("sim.toml"));
    for n in &report.nodes {
        assert_eq!(n.fired, 2, "{report}");
    }
    let radar = jsonl(&dir.path().join("radar.jsonl"));
    assert_eq!(radar.len(), 2);
    assert_eq!(
        radar[0]["tensors"]["heat"]["shape"],
        serde_json::json!([16, 128, 128, 2])
    );
    for port in ["lidar", "pose", "imu"] {
        let lines = jsonl(&dir.path().join(format!("{port}.jsonl")));
        for (a, b) in radar.iter().zip(&lines) {
            assert_eq!(a["sequence"], b["sequence"], "{port}");
            assert_eq!(a["stamp_ns"], b["stamp_ns"], "{port}");
        }
    }
    let imu = jsonl(&dir.path().join("imu.jsonl"));
    let az = imu[1]["tensors"]["accel"]["max"].as_f64().unwrap();
    assert!(az > 8.0 && az < 12.0, "about +g on z: {az}");

    // The same frames as the written sequence (elevation rows 8..24).
    let out = tempfile::tempdir().unwrap();
    simulate(
        SceneKind::Hallway,
        3,
        2,
        out.path(),
        &SimOptions::default(),
        &|_| {},
    )
    .unwrap();
    let seq = Sequence::open(&out.path().join("hallway_seed3"), None).unwrap();
    for (k, line) in radar.iter().enumerate() {
        let heat = seq.read_heatmap(k).unwrap();
        let crop = &heat[8 * 128 * 128 * 2..24 * 128 * 128 * 2];
        let sum: f64 = crop.iter().map(|&x| x as f64).sum();
        assert_eq!(
            line["tensors"]["heat"]["sum"].as_f64().unwrap(),
            sum,
            "frame {k}"
        );
        assert_eq!(line["stamp_ns"].as_u64().unwrap(), seq.radar_stamps[k]);
    }
}
