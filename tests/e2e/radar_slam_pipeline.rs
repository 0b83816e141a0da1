//! The README's main job, `graphs/radar_slam.toml` (simulator -> learned
//! depth -> velocity, occupancy map, plane SLAM -> evaluators), on a short
//! flight: every node finishes and every evaluator writes its table.

use crate::support::run;

#[test]
fn the_main_job_radar_slam_graph_runs_and_every_evaluator_writes_its_table() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/graphs/radar_slam.toml"
    ))
    .unwrap();
    let text = text.replace("frames = 150", "frames = 24");
    assert!(
        text.contains("frames = 24"),
        "the graph's frame count moved"
    );
    std::fs::create_dir_all(dir.path().join("graphs")).unwrap();
    run(&text, &dir.path().join("graphs/radar_slam.toml"));
    let out = dir.path().join("out/radar_slam");
    let json = |name: &str| -> serde_json::Value {
        let p = out.join(name);
        let text = std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        serde_json::from_str(&text).unwrap()
    };
    let depth = json("depth_eval.json");
    assert_eq!(depth["rows"][0]["frames"], 24);
    let abs_rel = depth["rows"][0]["errors"]["abs_rel"].as_f64().unwrap();
    assert!(
        abs_rel > 0.0 && abs_rel < 0.3,
        "learned depth AbsRel {abs_rel}"
    );
    let velocity = json("velocity_eval.json");
    assert!(
        velocity["rows"][0]["rmse"]["vx"].as_f64().unwrap() < 0.5,
        "{velocity}"
    );
    let map = json("map_learned_eval.json");
    assert!(map["f_score"].as_f64().unwrap() > 0.0, "{map}");
    for f in [
        "trajectory_eval.md",
        "doppler/trajectory_eval.md",
        "slam.tum",
        "velocity.png",
        "map_learned.bt",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
}

/// The same pipeline fed by a recorded sequence (`graphs/radar_slam_replay.toml`,
/// the latency benchmark's source): the simulator writes a short ColoRadar-layout
/// sequence, the graph replays it and every stage finishes.
#[test]
fn the_replay_graph_runs_the_pipeline_on_a_recorded_sequence() {
    let dir = tempfile::tempdir().unwrap();
    radarflow_plugin_sim::cli_simulate("hallway", 7, 6, &dir.path().join("seq"), true).unwrap();
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/graphs/radar_slam_replay.toml"
    ))
    .unwrap();
    let seq = dir.path().join("seq/hallway_seed7");
    let text = text
        .replace(
            "../target/replay_seq/hallway_seed7",
            &seq.display().to_string(),
        )
        .replace("rate = \"recorded\"", "rate = \"fast\"");
    assert!(text.contains("rate = \"fast\""), "the replay source moved");
    std::fs::create_dir_all(dir.path().join("graphs")).unwrap();
    let report = run(&text, &dir.path().join("graphs/radar_slam_replay.toml"));
    let radar = report.nodes.iter().find(|n| n.id == "radar").unwrap();
    assert_eq!(radar.fired, 6, "{report}");
    let table = dir.path().join("out/radar_slam_replay/depth_eval.json");
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&table).unwrap()).unwrap();
    assert_eq!(doc["rows"][0]["frames"], 6, "{doc}");
}
