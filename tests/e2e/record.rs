//! `radarflow run --record`: a run recorded to MCAP, read back by our
//! reader (`radarflow record info`) and by the official Python `mcap`
//! library (`tests/python/check_mcap.py`; `pip install mcap`), and the
//! refusal of processes mode.

use crate::support::{heavy, radarflow, text};
use radarflow_core::graph::load_graph_str;
use std::path::Path;
use std::process::Command;

const SIM: &str = r#"
[graph]
name = "rec-sim"

[[node]]
id = "sim"
plugin = "sim"
params = { scene = "hallway", seed = 3, frames = 3 }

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

/// What `check_mcap.py` expects: per `node/port` of the graph at `graph`
/// (every output, or `only`), the count and the resolved schema.
fn expected(graph: &Path, text: &str, counts: &serde_json::Value, only: &[&str]) -> String {
    let mut registry = radarflow::builtin_registry();
    let g = load_graph_str(text, graph, &mut registry, &[]).unwrap();
    let mut channels = serde_json::Map::new();
    for n in &g.nodes {
        for p in &n.factory.descriptor().outputs {
            let topic = format!("{}/{}", n.id, p.name);
            if !only.is_empty() && !only.contains(&topic.as_str()) {
                continue;
            }
            let schema = n
                .output_schemas
                .get(&p.name)
                .cloned()
                .unwrap_or_else(|| p.schema.clone());
            channels.insert(
                topic.clone(),
                serde_json::json!({
                    "count": counts[&topic],
                    "schema_name": format!("radarflow.{}", schema.kind.as_deref().unwrap_or("tensors")),
                    "schema": serde_json::to_value(&schema).unwrap(),
                }),
            );
        }
    }
    // The Foxglove channels beside them, by the kinds' table in the README.
    let mut foxglove = serde_json::Map::new();
    for (topic, c) in &channels {
        let kind = c["schema_name"]
            .as_str()
            .unwrap()
            .trim_start_matches("radarflow.");
        let views: &[(&str, &str)] = match kind {
            "depth-image" => &[
                ("", "foxglove.RawImage"),
                ("/points", "foxglove.PointCloud"),
            ],
            "point-cloud" | "radar-volume" => &[("", "foxglove.PointCloud")],
            "pose" => &[
                ("", "foxglove.PoseInFrame"),
                ("/tf", "foxglove.FrameTransform"),
                ("/path", "foxglove.PosesInFrame"),
            ],
            "plane-set" => &[("", "foxglove.SceneUpdate")],
            _ => &[],
        };
        for (suffix, schema) in views {
            foxglove.insert(
                format!("/{topic}{suffix}"),
                serde_json::json!({ "count": c["count"], "schema_name": schema }),
            );
        }
    }
    serde_json::json!({ "graph": g.name, "channels": channels, "foxglove": foxglove }).to_string()
}

/// Runs the official Python reader on `file`; `import mcap` failing fails
/// the test, saying how to install it.
fn python_check(file: &Path, expected: &str, dir: &Path) -> String {
    let exp = dir.join("expected.json");
    std::fs::write(&exp, expected).unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/check_mcap.py");
    let probe = Command::new("python3")
        .args(["-c", "import mcap"])
        .output()
        .expect("python3 must be installed for this test");
    assert!(
        probe.status.success(),
        "the official Python MCAP reader is missing: `pip install mcap` (this test checks our files with it; .ci/run installs it): {}",
        String::from_utf8_lossy(&probe.stderr)
    );
    let o = Command::new("python3")
        .arg(&script)
        .arg(file)
        .arg(&exp)
        .output()
        .unwrap();
    let (out, err) = text(&o);
    assert!(o.status.success(), "check_mcap.py failed:\n{out}\n{err}");
    out
}

#[test]
fn a_recorded_sim_run_reads_back_with_our_reader_and_python_mcap() {
    let _heavy = heavy();
    let dir = tempfile::tempdir().unwrap();
    let graph = dir.path().join("sim.toml");
    std::fs::write(&graph, SIM).unwrap();
    let file = dir.path().join("run.mcap");
    let metrics = dir.path().join("metrics.json");
    let o = radarflow()
        .arg("run")
        .arg(&graph)
        .args(["--no-progress", "--record"])
        .arg(&file)
        .arg("--metrics")
        .arg(&metrics)
        .output()
        .unwrap();
    let (_, err) = text(&o);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("recorded "), "the end's log line: {err}");

    // Every output port of every node: sim's four (sinks have none).
    let m: serde_json::Value = serde_json::from_slice(&std::fs::read(&metrics).unwrap()).unwrap();
    let rec = m["recording"].as_array().unwrap();
    let mut counts = serde_json::Map::new();
    for r in rec {
        assert_eq!(r["dropped"], 0, "{r}");
        counts.insert(r["topic"].as_str().unwrap().to_string(), r["taken"].clone());
    }
    assert!(counts.len() >= 4, "{counts:?}");
    for port in ["sim/radar", "sim/pose", "sim/lidar", "sim/imu"] {
        assert_eq!(counts[port], 3, "{port}: {counts:?}");
    }

    // Our reader.
    let o = radarflow()
        .args(["record", "info"])
        .arg(&file)
        .output()
        .unwrap();
    let (out, err) = text(&o);
    assert!(o.status.success(), "{err}");
    assert!(out.contains("status: complete"), "{out}");
    assert!(out.contains("compression: zstd"), "{out}");
    // The raw channels, and the Foxglove views of radar, LiDAR and pose
    // (the pose's three times: PoseInFrame, FrameTransform, PosesInFrame).
    let fox = 5;
    assert!(
        out.contains(&format!(
            "messages: {} on {} channels",
            3 * (counts.len() + fox),
            counts.len() + fox
        )),
        "{out}"
    );
    let radar_line = out
        .lines()
        .find(|l| l.trim_start().starts_with("sim/radar "))
        .unwrap();
    assert!(
        radar_line.contains("radarflow.radar-volume") && radar_line.trim_end().ends_with(" 3"),
        "{out}"
    );

    // The official reader: channels, counts and schemas as written.
    let py = python_check(
        &file,
        &expected(&graph, SIM, &serde_json::Value::Object(counts), &[]),
        dir.path(),
    );
    assert!(py.trim_end().ends_with("ok"), "{py}");

    // A picture of it: the three poses over the three LiDAR clouds.
    let png = dir.path().join("run.png");
    let o = radarflow()
        .args(["record", "picture"])
        .arg(&file)
        .arg(&png)
        .output()
        .unwrap();
    let (out, err) = text(&o);
    assert!(o.status.success(), "{err}");
    assert!(
        out.contains(" 3 poses of sim/pose over ") && out.contains("points of sim/lidar"),
        "{out}"
    );
    assert_eq!(&std::fs::read(&png).unwrap()[1..4], b"PNG");

    // A file cut short (a run killed hard) is read up to its last complete chunk.
    let bytes = std::fs::read(&file).unwrap();
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let o = radarflow()
        .args(["record", "info"])
        .arg(&cut)
        .output()
        .unwrap();
    let (out, err) = text(&o);
    assert!(
        o.status.success(),
        "a cut file is described, not refused: {err}"
    );
    assert!(out.contains("CUT SHORT"), "{out}");
    assert!(
        out.contains("readable up to the last complete chunk"),
        "{out}"
    );
}

#[test]
fn runtime_record_settings_are_relative_to_the_graph_file() {
    let dir = tempfile::tempdir().unwrap();
    let graph_text = r#"
[graph]
name = "rec-tensors"

[runtime]
record = "out.mcap"
record_ports = ["scale/out"]

[[node]]
id = "src"
plugin = "tensor-source"
params = { shape = [4, 8], frames = 5 }

[[node]]
id = "scale"
plugin = "affine"
inputs = { in = "src/tensor" }
params = { scale = 2.0 }

[[node]]
id = "sink"
plugin = "stats-sink"
inputs = { tensor = "scale/out" }
params = { output = "stats.jsonl" }
"#;
    let graph = dir.path().join("g.toml");
    std::fs::write(&graph, graph_text).unwrap();
    let o = radarflow()
        .arg("run")
        .arg(&graph)
        .arg("--no-progress")
        .output()
        .unwrap();
    let (_, err) = text(&o);
    assert!(o.status.success(), "{err}");
    let file = dir.path().join("out.mcap");
    assert!(file.exists(), "{err}");
    let counts = serde_json::json!({ "scale/out": 5 });
    python_check(
        &file,
        &expected(&graph, graph_text, &counts, &["scale/out"]),
        dir.path(),
    );
    // --record-ports picks others, --record another file.
    let other = dir.path().join("other.mcap");
    let o = radarflow()
        .arg("run")
        .arg(&graph)
        .args([
            "--no-progress",
            "--record-ports",
            "src/tensor,scale/out",
            "--record",
        ])
        .arg(&other)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o).1);
    let o = radarflow()
        .args(["record", "info"])
        .arg(&other)
        .output()
        .unwrap();
    let (out, _) = text(&o);
    assert!(out.contains("messages: 10 on 2 channels"), "{out}");
    // A port that is not there is refused before anything runs.
    let o = radarflow()
        .arg("run")
        .arg(&graph)
        .args(["--no-progress", "--record-ports", "src/nope"])
        .output()
        .unwrap();
    let (_, err) = text(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("cannot record `src/nope`"), "{err}");
}

#[test]
fn record_in_processes_mode_is_refused_with_a_clear_message() {
    let dir = tempfile::tempdir().unwrap();
    let graph = dir.path().join("p.toml");
    std::fs::write(
        &graph,
        r#"
[graph]
name = "rec-processes"

[runtime]
mode = "processes"

[[node]]
id = "src"
plugin = "tensor-source"
params = { shape = [4], frames = 2 }

[[node]]
id = "sink"
plugin = "stats-sink"
inputs = { tensor = "src/tensor" }
params = { output = "stats.jsonl" }
"#,
    )
    .unwrap();
    let file = dir.path().join("p.mcap");
    let o = radarflow()
        .arg("run")
        .arg(&graph)
        .args(["--no-progress", "--record"])
        .arg(&file)
        .output()
        .unwrap();
    let (_, err) = text(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("recording (--record, [runtime] record) works in threads mode only for now")
            && err.contains("mode = \"processes\"")
            && err.contains("not built yet"),
        "{err}"
    );
    assert!(!file.exists(), "nothing recorded, no file left");
    assert!(!dir.path().join("stats.jsonl").exists(), "nothing ran");
}

/// A run killed with SIGKILL while it records leaves a file without its
/// summary; `record info` reads it up to its last complete chunk, and
/// `record recover` writes a well-formed file from it, which the official
/// Python reader opens with a summary and reads message by message.
#[test]
fn a_recording_cut_by_kill_9_is_read_and_recovered() {
    let _h = heavy();
    let dir = tempfile::tempdir().unwrap();
    let graph = dir.path().join("sim.toml");
    // Endless at 20 Hz: killed mid-run, about 4 MiB of radar a frame.
    let text_ = SIM.replace("frames = 3 }", "frames = 100000 }\nrate_hz = 20");
    std::fs::write(&graph, text_).unwrap();
    let file = dir.path().join("run.mcap");
    let mut child = radarflow()
        .arg("run")
        .arg(&graph)
        .args(["--no-progress", "--record"])
        .arg(&file)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Wait for a few chunks' worth of data, then kill it hard.
    let t0 = std::time::Instant::now();
    while std::fs::metadata(&file).map_or(0, |m| m.len()) < 12 << 20
        && t0.elapsed() < std::time::Duration::from_secs(90)
    {
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    child.kill().unwrap();
    child.wait().unwrap();

    let o = radarflow()
        .args(["record", "info"])
        .arg(&file)
        .output()
        .unwrap();
    let (out, err) = text(&o);
    assert!(o.status.success(), "{err}");
    assert!(out.contains("CUT SHORT"), "{out}");

    let fixed = dir.path().join("fixed.mcap");
    let o = radarflow()
        .args(["record", "recover"])
        .arg(&file)
        .arg(&fixed)
        .output()
        .unwrap();
    let (out, err) = text(&o);
    assert!(o.status.success(), "{err}");
    assert!(
        out.starts_with("recovered ") && out.contains("the input stops"),
        "{out}"
    );
    let o = radarflow()
        .args(["record", "info"])
        .arg(&fixed)
        .output()
        .unwrap();
    let (info, _) = text(&o);
    assert!(info.contains("status: complete"), "{info}");
    let script = r#"
import sys
from mcap.reader import make_reader
with open(sys.argv[1], "rb") as f:
    r = make_reader(f)
    s = r.get_summary()
    assert s is not None and s.statistics.message_count > 0, s
    n = sum(1 for _ in r.iter_messages())
    assert n == s.statistics.message_count, (n, s.statistics.message_count)
    topics = sorted({c.topic for c in s.channels.values()})
    print(n, " ".join(topics))
"#;
    let o = Command::new("python3")
        .args(["-c", script])
        .arg(&fixed)
        .output()
        .unwrap();
    let (py, err) = text(&o);
    assert!(o.status.success(), "{err}");
    let n: u64 = py.split_whitespace().next().unwrap().parse().unwrap();
    assert!(n >= 4, "a few frames survive: {py}");
    assert!(py.contains("sim/radar") && py.contains("/sim/pose"), "{py}");
    // The same messages as `record info` counted on the cut file.
    let cut_messages = out
        .split_whitespace()
        .nth(2)
        .and_then(|x| x.parse::<u64>().ok())
        .unwrap();
    assert_eq!(cut_messages, n, "{out}");
}
