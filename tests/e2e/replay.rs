//! `radarflow replay FILE.mcap GRAPH`: a recorded source replayed into the
//! live rest of the graph. The key check: the main job
//! (`graphs/radar_slam.toml`, shortened) run live with its simulator
//! recorded, then replayed from that recording with the simulator
//! replaced, writes byte-identical results. And the refusals, with names
//! and exit code 2 before anything runs.

use crate::support::{files_under, heavy, radarflow, text};
use std::path::{Path, PathBuf};

/// Radar frames of the shortened main job: enough for SLAM keyframes and
/// every evaluator, few enough for a debug build on two cores.
const FRAMES: u64 = 8;

/// The simulator's output ports in `graphs/radar_slam.toml` (node `radar`).
const SIM_PORTS: &str = "radar/radar,radar/lidar,radar/pose,radar/imu,radar/gt_velocity";

/// `graphs/radar_slam.toml` with `FRAMES` frames, written to
/// `root/graphs/radar_slam.toml` (its results then land in
/// `root/out/radar_slam`).
fn short_radar_slam(root: &Path) -> PathBuf {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/graphs/radar_slam.toml"
    ))
    .unwrap();
    let text = text.replace("frames = 150", &format!("frames = {FRAMES}"));
    assert!(
        text.contains(&format!("frames = {FRAMES}")),
        "the graph's frame count moved"
    );
    let path = root.join("graphs/radar_slam.toml");
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(&path, text).unwrap();
    path
}

/// A result file's content for the comparison, with its wall-clock fields
/// taken out. The only ones: `"seconds"` of every entry of plane SLAM's
/// `updates.json` (`radar_slam/updates.json` and
/// `radar_slam/doppler/updates.json`: how long each optimisation took).
/// Everything else is compared byte for byte.
fn comparable(path: &Path) -> Vec<u8> {
    let bytes = std::fs::read(path).unwrap();
    if path.file_name().is_some_and(|n| n == "updates.json") {
        let mut v: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
        let mut removed = 0;
        strip_seconds(&mut v, &mut removed);
        assert!(
            removed > 0,
            "{}: no `seconds` field left to ignore",
            path.display()
        );
        return serde_json::to_vec_pretty(&v).unwrap();
    }
    bytes
}

fn strip_seconds(v: &mut serde_json::Value, removed: &mut usize) {
    match v {
        serde_json::Value::Object(m) => {
            if m.remove("seconds").is_some() {
                *removed += 1;
            }
            m.values_mut().for_each(|x| strip_seconds(x, removed));
        }
        serde_json::Value::Array(a) => a.iter_mut().for_each(|x| strip_seconds(x, removed)),
        _ => {}
    }
}

/// Files under `dir`, relative to it, sorted.
fn relative_files(dir: &Path) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = files_under(dir)
        .into_iter()
        .map(|p| p.strip_prefix(dir).unwrap().to_path_buf())
        .collect();
    files.sort();
    files
}

#[test]
fn a_replayed_simulator_reproduces_the_main_jobs_results_byte_for_byte() {
    let _heavy = heavy();
    let dir = tempfile::tempdir().unwrap();
    let live = short_radar_slam(&dir.path().join("live"));
    let file = dir.path().join("sim.mcap");
    let metrics = dir.path().join("live-metrics.json");
    let o = radarflow()
        .arg("run")
        .arg(&live)
        .args(["--no-progress", "--record"])
        .arg(&file)
        .args(["--record-ports", SIM_PORTS, "--metrics"])
        .arg(&metrics)
        .output()
        .unwrap();
    let (_, err) = text(&o);
    assert!(o.status.success(), "live run: {err}");
    // Every message of the simulator is in the file (none dropped).
    let m: serde_json::Value = serde_json::from_slice(&std::fs::read(&metrics).unwrap()).unwrap();
    for r in m["recording"].as_array().unwrap() {
        assert_eq!(
            (&r["taken"], &r["dropped"]),
            (&FRAMES.into(), &0.into()),
            "{r}"
        );
    }

    let again = short_radar_slam(&dir.path().join("replay"));
    let metrics = dir.path().join("replay-metrics.json");
    let o = radarflow()
        .arg("replay")
        .arg(&file)
        .arg(&again)
        .args(["--replace", "radar", "--fast", "--no-progress", "--metrics"])
        .arg(&metrics)
        .output()
        .unwrap();
    let (_, err) = text(&o);
    assert!(o.status.success(), "replay: {err}");
    let m: serde_json::Value = serde_json::from_slice(&std::fs::read(&metrics).unwrap()).unwrap();
    let radar = m["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|n| n["id"] == "radar")
        .unwrap();
    assert_eq!(radar["plugin"], "replay", "{radar}");
    assert_eq!(
        radar["fired"], FRAMES,
        "one firing per recorded frame: {radar}"
    );

    let (a, b) = (dir.path().join("live/out"), dir.path().join("replay/out"));
    let files = relative_files(&a);
    assert!(
        files.len() >= 10,
        "the evaluators' tables, pictures and trajectories: {files:?}"
    );
    assert_eq!(files, relative_files(&b), "the same files");
    let differ: Vec<&PathBuf> = files
        .iter()
        .filter(|f| comparable(&a.join(f)) != comparable(&b.join(f)))
        .collect();
    assert!(
        differ.is_empty(),
        "replayed results differ from the live run's: {differ:?}"
    );
}

/// The small sim graph of the refusal tests.
const SIM: &str = r#"
[graph]
name = "replay-sim"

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
id = "pose"
plugin = "stats-sink"
inputs = { tensor = "sim/pose" }
params = { output = "pose.jsonl" }
"#;

/// `SIM` run in `dir` with `sim`'s `ports` recorded to `dir/rec.mcap`;
/// the graph file.
fn record_sim(dir: &Path, ports: &str) -> PathBuf {
    let graph = dir.join("sim.toml");
    std::fs::write(&graph, SIM).unwrap();
    let o = radarflow()
        .arg("run")
        .arg(&graph)
        .args(["--no-progress", "--record"])
        .arg(dir.join("rec.mcap"))
        .args(["--record-ports", ports])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o).1);
    graph
}

/// `radarflow replay` of `dir/rec.mcap` with `graph` and `args`: exit code
/// and stderr.
fn replay(dir: &Path, graph: &Path, args: &[&str]) -> (Option<i32>, String) {
    let o = radarflow()
        .arg("replay")
        .arg(dir.join("rec.mcap"))
        .arg(graph)
        .args(args)
        .arg("--no-progress")
        .output()
        .unwrap();
    (o.status.code(), text(&o).1)
}

#[test]
fn a_replay_of_the_sim_source_feeds_the_sinks_the_recorded_frames() {
    let dir = tempfile::tempdir().unwrap();
    let all = "sim/radar,sim/lidar,sim/pose,sim/imu,sim/gt_velocity";
    let graph = record_sim(dir.path(), all);
    let live = std::fs::read(dir.path().join("radar.jsonl")).unwrap();
    std::fs::remove_file(dir.path().join("radar.jsonl")).unwrap();
    // Default: every source (here `sim`), at the recorded pace (0.2 s).
    let t0 = std::time::Instant::now();
    let (code, err) = replay(dir.path(), &graph, &[]);
    assert_eq!(code, Some(0), "{err}");
    assert!(t0.elapsed().as_secs_f64() >= 0.2, "paced by the stamps");
    assert!(err.contains("replaying sim from"), "{err}");
    assert_eq!(std::fs::read(dir.path().join("radar.jsonl")).unwrap(), live);
    let (code, err) = replay(dir.path(), &graph, &["--speed", "0"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("--speed 0"), "{err}");
}

#[test]
fn a_missing_channel_is_refused_naming_it_and_the_channels_present() {
    let dir = tempfile::tempdir().unwrap();
    let graph = record_sim(dir.path(), "sim/radar,sim/pose");
    std::fs::remove_file(dir.path().join("radar.jsonl")).unwrap();
    let (code, err) = replay(dir.path(), &graph, &["--replace", "sim", "--fast"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("no channel `sim/lidar`")
            && err.contains("its channels are: sim/pose, sim/radar"),
        "{err}"
    );
    assert!(err.contains("replaying node `sim`"), "{err}");
    assert!(
        !dir.path().join("radar.jsonl").exists(),
        "nothing ran before the refusal"
    );
    let (code, err) = replay(dir.path(), &graph, &["--replace", "nope"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("sim, radar, pose"), "{err}");
}

#[test]
fn a_port_recorded_with_another_schema_is_refused_naming_both_schemas() {
    let dir = tempfile::tempdir().unwrap();
    let all = "sim/radar,sim/lidar,sim/pose,sim/imu,sim/gt_velocity";
    record_sim(dir.path(), all);
    // The same graph keeping other elevation rows: another radar volume.
    let other = dir.path().join("other.toml");
    std::fs::write(
        &other,
        SIM.replace("frames = 2 }", "frames = 2, elevation_bins = [8, 20] }"),
    )
    .unwrap();
    let (code, err) = replay(dir.path(), &other, &["--fast"]);
    assert_eq!(code, Some(2), "{err}");
    for part in [
        "`sim/radar`",
        "recorded schema is radar-volume {heat: f32 [16, 128, 128, 2]",
        "graph resolves radar-volume {heat: f32 [12, 128, 128, 2]",
    ] {
        assert!(err.contains(part), "{part} in: {err}");
    }
    // Not a recording at all.
    let o = radarflow()
        .arg("replay")
        .arg(&other)
        .arg(&other)
        .output()
        .unwrap();
    let (_, err) = text(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("is not a readable MCAP file"), "{err}");
}
