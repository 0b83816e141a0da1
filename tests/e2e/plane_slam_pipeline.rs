//! graphs/plane_slam.toml's pipeline end to end on a short simulated flight:
//! sim -> lidar-depth (oracle depth) + noisy-odometry -> plane-slam ->
//! trajectory-eval, every node finishing and every result file written.
//! (Synthetic data; the ATE figures of longer sequences are in
//! docs/plane_slam.md.)

use crate::support::run;
use radarflow_kinds::tum::tum_text;
use radarflow_plugin_plane_slam::input_log::read_input_log;
use radarflow_plugin_plane_slam::plane_slam_system::{PlaneSlam, SlamParams};

#[test]
fn the_plane_slam_graph_runs_end_to_end() {
    let dir = tempfile::tempdir().unwrap();
    let text = r#"
[graph]
name = "plane-slam-short"

[[node]]
id = "radar"
plugin = "sim"
params = { scene = "lab", seed = 2, frames = 16 }

[[node]]
id = "label"
plugin = "lidar-depth"
inputs = { lidar = "radar/lidar", radar = "radar/radar" }

[[node]]
id = "odometry"
plugin = "noisy-odometry"
inputs = { truth = "radar/pose" }
params = { seed = 1 }

[[node]]
id = "slam"
plugin = "plane-slam"
inputs = { depth = "label/depth", odometry = "odometry/pose" }
params = { out_dir = "out", submap_frames = 4, export_graphs = true, input_log = "out/inputs.rfslam" }

[[node]]
id = "eval"
plugin = "trajectory-eval"
inputs = { truth = "radar/pose", odometry = "odometry/pose", estimate = "slam/pose" }
params = { out_dir = "out", sequence = "lab_seed2_short" }
"#;
    run(text, &dir.path().join("g.toml"));
    let out = dir.path().join("out");
    let eval: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("trajectory_eval.json")).unwrap())
            .unwrap();
    assert_eq!(eval["odometry"]["poses"], 16);
    assert_eq!(eval["estimate"]["poses"], 16);
    assert!(eval["estimate"]["ate_rmse"].as_f64().unwrap().is_finite());
    let updates: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("updates.json")).unwrap()).unwrap();
    let updates = updates.as_array().unwrap();
    assert_eq!(updates.len(), 4, "16 frames in submaps of 4");
    assert!(
        updates.iter().any(|u| u["planes"].as_u64().unwrap() > 0),
        "a lab has walls"
    );
    let tum = std::fs::read_to_string(out.join("slam.tum")).unwrap();
    assert_eq!(tum.lines().count(), 16);
    let graphs = std::fs::read_to_string(out.join("factor_graphs.jsonl")).unwrap();
    assert_eq!(graphs.lines().count(), 4);
    for f in [
        "planes.png",
        "trajectories.png",
        "truth.tum",
        "odometry.tum",
        "estimate.tum",
        "trajectory_eval.md",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }

    // The recorded inputs replayed through the SLAM system with the node's
    // params give the node's smoothed trajectory to the last printed digit.
    let log = read_input_log(&out.join("inputs.rfslam")).unwrap_or_else(|e| panic!("{e}"));
    assert!(!log.with_velocity);
    assert_eq!(log.frames.len(), 16);
    let mut slam = PlaneSlam::new(SlamParams {
        submap_frames: 4,
        ..SlamParams::default()
    });
    for f in &log.frames {
        slam.add_frame(f.odometry, &f.points_f64()).unwrap();
    }
    slam.finish().unwrap();
    let replayed: Vec<_> = log
        .frames
        .iter()
        .map(|f| f.stamp)
        .zip(slam.trajectory())
        .collect();
    assert_eq!(tum_text(&replayed), tum);
}
