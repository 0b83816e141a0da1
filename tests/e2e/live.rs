//! `radarflow run --live`: the run served over the Foxglove WebSocket
//! protocol, received by an independent client (`tests/python/foxglove_ws_client.py`,
//! Python `websockets`; `pip install websockets`) on every channel, a slow
//! client that does not slow the run, and the refusal of processes mode.

use crate::support::{heavy, radarflow, text, wait_timeout};
use std::io::{BufRead, BufReader, Read};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// A simulated hallway at `rate` Hz for `frames` frames: radar volume,
/// LiDAR cloud and pose from the simulator, the LiDAR depth image.
fn graph(dir: &Path, frames: u32, rate: u32) -> std::path::PathBuf {
    let text = format!(
        r#"
[graph]
name = "live-sim"

[[node]]
id = "sim"
plugin = "sim"
params = {{ scene = "hallway", seed = 3, frames = {frames} }}
rate_hz = {rate}

[[node]]
id = "depth"
plugin = "lidar-depth"
inputs = {{ lidar = "sim/lidar", radar = "sim/radar" }}

[[node]]
id = "sink"
plugin = "stats-sink"
inputs = {{ tensor = "depth/depth" }}
params = {{ output = "depth.jsonl" }}

[[node]]
id = "poses"
plugin = "stats-sink"
inputs = {{ tensor = "sim/pose" }}
params = {{ output = "pose.jsonl" }}
"#
    );
    let path = dir.join("live.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// Starts the run with `--live 127.0.0.1:0` and returns it with the port
/// it printed.
fn start(graph: &Path) -> (Child, u16, BufReader<std::process::ChildStderr>) {
    let mut child = radarflow()
        .arg("run")
        .arg(graph)
        .args(["--live", "127.0.0.1:0", "--no-progress"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut err = BufReader::new(child.stderr.take().unwrap());
    let mut line = String::new();
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(60) {
        line.clear();
        if err.read_line(&mut line).unwrap() == 0 {
            break;
        }
        if let Some(rest) = line.strip_prefix("live view: ws://127.0.0.1:") {
            let port: String = rest.chars().take_while(|c| c.is_ascii_digit()).collect();
            return (child, port.parse().unwrap(), err);
        }
    }
    let _ = child.kill();
    let _ = child.wait();
    panic!("the run printed no live view address: {line}");
}

fn client(port: u16, args: &[&str]) -> serde_json::Value {
    let probe = Command::new("python3")
        .args(["-c", "import websockets"])
        .output()
        .expect("python3 must be installed for this test");
    assert!(
        probe.status.success(),
        "the Python `websockets` package is missing: `pip install websockets` (this test talks to the live view with an independent client; .ci/run installs it): {}",
        String::from_utf8_lossy(&probe.stderr)
    );
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/foxglove_ws_client.py");
    let o = Command::new("python3")
        .arg(script)
        .arg(format!("ws://127.0.0.1:{port}"))
        .args(args)
        .output()
        .unwrap();
    let (out, err) = text(&o);
    assert!(o.status.success(), "{err}");
    serde_json::from_str(out.trim()).unwrap_or_else(|e| panic!("{e}: {out}"))
}

const TOPICS: [(&str, &str); 7] = [
    ("/sim/radar", "foxglove.PointCloud"),
    ("/sim/lidar", "foxglove.PointCloud"),
    ("/sim/pose", "foxglove.PoseInFrame"),
    ("/sim/pose/tf", "foxglove.FrameTransform"),
    ("/sim/pose/path", "foxglove.PosesInFrame"),
    ("/depth/depth", "foxglove.RawImage"),
    ("/depth/depth/points", "foxglove.PointCloud"),
];

#[test]
fn a_foxglove_client_receives_every_channel_of_a_running_graph() {
    let _h = heavy();
    let dir = tempfile::tempdir().unwrap();
    let (mut child, port, mut err) = start(&graph(dir.path(), 40, 8));
    let want: Vec<&str> = TOPICS.iter().map(|t| t.0).collect();
    let got = client(
        port,
        &["--seconds", "30", "--want", &want.join(","), "--min", "3"],
    );
    let mut rest = String::new();
    err.read_to_string(&mut rest).unwrap();
    let status = child.wait().unwrap();
    assert!(status.success(), "{rest}");
    for (topic, schema) in TOPICS {
        assert_eq!(got["schemas"][topic], schema, "{got}");
        assert!(
            got["counts"][topic].as_u64().unwrap_or(0) >= 3,
            "{topic}: {got}"
        );
    }
    // The depth image is 32FC1 over the simulator's crop; the pose is small.
    let image = got["first_bytes"]["/depth/depth"].as_u64().unwrap();
    assert!(image > 4 * 16 * 128, "{got}");
    assert!(
        rest.contains("live view:") && rest.contains("messages shown"),
        "{rest}"
    );
    // Every frame still reached the sinks.
    let lines = std::fs::read_to_string(dir.path().join("depth.jsonl")).unwrap();
    assert_eq!(lines.lines().count(), 40);
}

#[test]
fn a_slow_client_loses_messages_but_never_slows_the_run() {
    let _h = heavy();
    let dir = tempfile::tempdir().unwrap();
    let frames = 40;
    let started = Instant::now();
    let (mut child, port, mut err) = start(&graph(dir.path(), frames, 10));
    // Half a second per message: at 10 Hz and 7 channels it falls far behind.
    let got = client(port, &["--seconds", "8", "--slow", "0.5"]);
    let status = wait_timeout(&mut child, Duration::from_secs(60));
    let mut rest = String::new();
    err.read_to_string(&mut rest).unwrap();
    assert!(status.success(), "{rest}");
    // The run kept its rate (4 s of frames, plus start-up and the end).
    assert!(
        started.elapsed() < Duration::from_secs(40),
        "{:?}",
        started.elapsed()
    );
    let received: u64 = got["counts"]
        .as_object()
        .unwrap()
        .values()
        .map(|v| v.as_u64().unwrap())
        .sum();
    assert!(
        received < 7 * frames as u64,
        "a slow client sees less: {got}"
    );
    let lines = std::fs::read_to_string(dir.path().join("pose.jsonl")).unwrap();
    assert_eq!(
        lines.lines().count(),
        frames as usize,
        "no frame lost in the graph"
    );
}

#[test]
fn live_in_processes_mode_is_refused_with_a_clear_message() {
    let dir = tempfile::tempdir().unwrap();
    let g = graph(dir.path(), 2, 10);
    let text_ = std::fs::read_to_string(&g).unwrap().replace(
        "[graph]\nname = \"live-sim\"",
        "[graph]\nname = \"live-sim\"\n\n[runtime]\nmode = \"processes\"",
    );
    std::fs::write(&g, text_).unwrap();
    let o = radarflow()
        .arg("run")
        .arg(&g)
        .args(["--live", "127.0.0.1:0", "--no-progress"])
        .output()
        .unwrap();
    let (_, err) = text(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("--live") && err.contains("threads"), "{err}");
    let o = radarflow()
        .arg("run")
        .arg(&g)
        .args(["--live", "no-port", "--no-progress"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
}
