//! Process isolation end to end: `[runtime] mode = "processes"` runs every
//! node as a child of the `radarflow` binary, edges over iceoryx2 shared
//! memory. Every test ends by checking that no iceoryx2 file is left.

use std::process::Stdio;
use std::time::Duration;

mod support;
use support::*;

fn pipeline(mode: &str, frames: u64, rate: &str, gain_extra: &str) -> String {
    format!(
        r#"
[graph]
name = "isolated"
[runtime]
mode = "{mode}"
[[node]]
id = "src"
plugin = "tensor-source"
{rate}
params = {{ shape = [32, 64], frames = {frames}, value = 1.0, step = 0.5, ramp = 0.25 }}
[[node]]
id = "gain"
plugin = "affine"
inputs = {{ in = "src/tensor" }}
params = {{ scale = 0.3, offset = -2.0 }}
{gain_extra}
[[node]]
id = "stats"
plugin = "stats-sink"
inputs = {{ tensor = "gain/out" }}
params = {{ output = "stats.jsonl" }}
"#
    )
}

#[test]
fn processes_mode_gives_the_same_outputs_as_threads_mode() {
    let _g = serial();
    let mut outputs = Vec::new();
    for mode in ["threads", "processes"] {
        let dir = tempfile::tempdir().unwrap();
        let g = dir.path().join("graph.toml");
        std::fs::write(&g, pipeline(mode, 60, "", "")).unwrap();
        let metrics = dir.path().join("metrics.json");
        let o = radarflow()
            .arg("run")
            .arg(&g)
            .args(["--no-progress", "--metrics"])
            .arg(&metrics)
            .output()
            .unwrap();
        let (_, err) = text(&o);
        assert!(o.status.success(), "{mode}: {err}");
        let m: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&metrics).unwrap()).unwrap();
        for e in m["edges"].as_array().unwrap() {
            assert_eq!(e["sent"], 60, "{mode}: {e}");
            assert_eq!(e["dropped_full"], 0, "{mode}: {e}");
        }
        // End-to-end ages: the source's send time travels with each frame
        // (across two process hops in processes mode), so the sink's data
        // is at least as old as the stage before it saw it.
        let age = |node: usize, which: &str, p: &str| m["nodes"][node][which][p].as_f64().unwrap();
        assert_eq!(m["nodes"][0]["completion_age"]["count"], 0, "{mode}");
        for node in [1, 2] {
            assert_eq!(m["nodes"][node]["completion_age"]["count"], 60, "{mode}");
            assert!(age(node, "completion_age", "p50_us") > 0.0, "{mode}");
            assert!(
                age(node, "completion_age", "p50_us") >= age(node, "arrival_age", "p50_us"),
                "{mode}"
            );
            // A generous bound: an unpaced 60-frame run on a loaded machine.
            assert!(age(node, "completion_age", "max_us") < 30e6, "{mode}");
        }
        // Frame by frame the sink finishes after the stage before it began,
        // so the order holds for the percentiles too.
        for p in ["p50_us", "max_us"] {
            assert!(
                age(2, "completion_age", p) > age(1, "arrival_age", p),
                "{mode}: {p}"
            );
        }
        outputs.push(std::fs::read_to_string(dir.path().join("stats.jsonl")).unwrap());
    }
    assert_eq!(sequences(&outputs[1]), (0..60).collect::<Vec<_>>());
    assert_eq!(
        without_stamps(&outputs[0]),
        without_stamps(&outputs[1]),
        "the same numbers, tensor by tensor, in both modes"
    );
    assert_no_iceoryx_files();
}

#[test]
fn a_killed_stage_is_restarted_and_the_report_shows_the_gap() {
    let _g = serial();
    let dir = tempfile::tempdir().unwrap();
    let g = dir.path().join("graph.toml");
    std::fs::write(
        &g,
        pipeline(
            "processes",
            150,
            "rate_hz = 100.0",
            "restart = \"on-failure\"\nmax_restarts = 2\nrestart_backoff_ms = 50",
        ),
    )
    .unwrap();
    let metrics = dir.path().join("metrics.json");
    let mut child = radarflow()
        .arg("run")
        .arg(&g)
        .args(["--no-progress", "--metrics"])
        .arg(&metrics)
        .env("RADARFLOW_PID_DIR", dir.path())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let pid = read_pid(dir.path(), "gain", Duration::from_secs(10));
    std::thread::sleep(Duration::from_millis(500));
    signal(pid, "-9");
    let status = wait_timeout(&mut child, Duration::from_secs(30));
    let mut err = String::new();
    std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
    assert!(status.success(), "{err}");
    assert!(!alive(pid));
    assert!(err.contains("killed by signal 9 (SIGKILL)"), "{err}");
    assert!(err.contains("(1 restarts)"), "{err}");
    assert!(
        err.contains("gap: gain/out -> stats/tensor missed"),
        "{err}"
    );

    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&metrics).unwrap()).unwrap();
    let gain = m["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|n| n["id"] == "gain")
        .unwrap();
    assert_eq!(gain["restarts"], 1);
    assert_eq!(gain["outcome"], "finished");
    let edge = m["edges"]
        .as_array()
        .unwrap()
        .iter()
        .find(|e| e["to"] == "stats/tensor")
        .unwrap();
    let gaps = edge["sequence_gaps"].as_u64().unwrap();
    assert!(gaps > 0, "{edge}");

    let seqs = sequences(&std::fs::read_to_string(dir.path().join("stats.jsonl")).unwrap());
    assert!(seqs.windows(2).all(|w| w[0] < w[1]), "in order: {seqs:?}");
    assert_eq!(*seqs.last().unwrap(), 149, "the run completed");
    assert_eq!(
        seqs.len() as u64 + gaps,
        150,
        "every frame is seen or counted as missing"
    );
    assert_no_iceoryx_files();
}

#[test]
fn check_refuses_a_graph_over_the_shared_memory_budget_with_the_numbers() {
    let _g = serial();
    let dir = tempfile::tempdir().unwrap();
    let g = dir.path().join("graph.toml");
    let body = pipeline("processes", 10, "", "").replace(
        "mode = \"processes\"",
        "mode = \"processes\"\nshm_budget = \"64KiB\"",
    );
    std::fs::write(&g, body).unwrap();
    let o = radarflow().arg("check").arg(&g).output().unwrap();
    let (out, err) = text(&o);
    assert_eq!(o.status.code(), Some(2), "{out}\n{err}");
    // 32 x 64 f32 = 8 KiB per message; 1 reader x (4 + 3) + 2 loans = 9 samples.
    assert!(
        out.contains("src/tensor  gain/in       8 KiB    1 x (4 + 3) + 2 = 9"),
        "{out}"
    );
    assert!(
        out.contains("total shared memory: 144 KiB (147456 B), budget 64 KiB (65536 B): OVER"),
        "{out}"
    );
    assert!(
        err.contains("need 144 KiB (147456 B) of shared memory, over [runtime] shm_budget = 64 KiB (65536 B): src/tensor 72 KiB, gain/out 72 KiB"),
        "{err}"
    );
    let o = radarflow()
        .arg("run")
        .arg(&g)
        .arg("--no-progress")
        .output()
        .unwrap();
    let (_, err) = text(&o);
    assert_eq!(o.status.code(), Some(2), "run refuses it too: {err}");
    assert!(err.contains("over [runtime] shm_budget"), "{err}");
    assert_no_iceoryx_files();
}

#[test]
fn ctrl_c_stops_the_sources_drains_reaps_every_child_and_leaves_nothing() {
    let _g = serial();
    let dir = tempfile::tempdir().unwrap();
    let g = dir.path().join("graph.toml");
    std::fs::write(&g, pipeline("processes", 0, "rate_hz = 50.0", "")).unwrap();
    let metrics = dir.path().join("metrics.json");
    let mut child = radarflow()
        .arg("run")
        .arg(&g)
        .args(["--no-progress", "--metrics"])
        .arg(&metrics)
        .env("RADARFLOW_PID_DIR", dir.path())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let pids: Vec<i32> = ["src", "gain", "stats"]
        .iter()
        .map(|n| read_pid(dir.path(), n, Duration::from_secs(10)))
        .collect();
    std::thread::sleep(Duration::from_millis(800));
    signal(child.id() as i32, "-INT");
    let status = wait_timeout(&mut child, Duration::from_secs(20));
    let mut err = String::new();
    std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
    assert!(status.success(), "{err}");
    assert!(err.contains("(interrupted)"), "{err}");
    for pid in pids {
        assert!(!alive(pid), "child {pid} still there");
    }
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&metrics).unwrap()).unwrap();
    let fired: Vec<u64> = m["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| n["fired"].as_u64().unwrap())
        .collect();
    assert!(fired[0] > 5, "{fired:?}");
    assert_eq!(
        fired[0], fired[2],
        "what the source sent drained to the sink: {fired:?}"
    );
    assert_no_iceoryx_files();
}
