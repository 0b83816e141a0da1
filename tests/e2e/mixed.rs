//! Mixed mode: threads mode with `isolate = true` nodes. The isolated nodes
//! run as children of the `radarflow` binary, every other node as a thread
//! of the parent; only the edges that cross the process boundary go over
//! iceoryx2 shared memory. Every test ends by checking that no iceoryx2 file
//! is left.

use std::process::Stdio;
use std::time::Duration;

use crate::support::*;

/// `src -> gain -> stats` (and, with `fan_out`, `src -> gain2 -> stats2`
/// beside it), `gain` isolated when `isolate` is set.
fn pipeline(isolate: bool, fan_out: bool, frames: u64, rate: &str, gain_extra: &str) -> String {
    let isolate = if isolate { "isolate = true" } else { "" };
    let mut g = format!(
        r#"
[graph]
name = "mixed"
[runtime]
mode = "threads"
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
{isolate}
{gain_extra}
[[node]]
id = "stats"
plugin = "stats-sink"
inputs = {{ tensor = "gain/out" }}
params = {{ output = "stats.jsonl" }}
"#
    );
    if fan_out {
        g.push_str(
            r#"
[[node]]
id = "gain2"
plugin = "affine"
inputs = { in = "src/tensor" }
params = { scale = -1.5, offset = 0.25 }
[[node]]
id = "stats2"
plugin = "stats-sink"
inputs = { tensor = "gain2/out" }
params = { output = "stats2.jsonl" }
"#,
        );
    }
    g
}

/// Runs `graph` to its end; the metrics and the stats files' contents.
fn run_to_end(graph: &str, sinks: &[&str]) -> (serde_json::Value, Vec<String>) {
    let dir = tempfile::tempdir().unwrap();
    let g = dir.path().join("graph.toml");
    std::fs::write(&g, graph).unwrap();
    let metrics = dir.path().join("metrics.json");
    let o = radarflow()
        .arg("run")
        .arg(&g)
        .args(["--no-progress", "--metrics"])
        .arg(&metrics)
        .env("RADARFLOW_PID_DIR", dir.path())
        .output()
        .unwrap();
    let (_, err) = text(&o);
    assert!(o.status.success(), "{err}");
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&metrics).unwrap()).unwrap();
    let files = sinks
        .iter()
        .map(|s| std::fs::read_to_string(dir.path().join(s)).unwrap())
        .collect();
    (m, files)
}

fn edge<'a>(m: &'a serde_json::Value, to: &str) -> &'a serde_json::Value {
    m["edges"]
        .as_array()
        .unwrap()
        .iter()
        .find(|e| e["to"] == to)
        .unwrap_or_else(|| panic!("no edge to {to}: {m}"))
}

#[test]
fn a_mixed_run_gives_the_same_outputs_as_threads_mode() {
    let _g = serial();
    let (_, threads) = run_to_end(&pipeline(false, false, 60, "", ""), &["stats.jsonl"]);
    let (m, mixed) = run_to_end(&pipeline(true, false, 60, "", ""), &["stats.jsonl"]);
    let edges = m["edges"].as_array().unwrap();
    assert_eq!(edges.len(), 2, "{m}");
    for e in edges {
        assert_eq!(e["sent"], 60, "{e}");
        assert_eq!(e["dropped_full"], 0, "{e}");
        assert_eq!(e["sequence_gaps"], 0, "{e}");
    }
    let nodes = m["nodes"].as_array().unwrap();
    let ids: Vec<&str> = nodes.iter().map(|n| n["id"].as_str().unwrap()).collect();
    assert_eq!(ids, ["src", "gain", "stats"], "one merged report");
    for n in nodes {
        assert_eq!(n["fired"], 60, "{n}");
        assert_eq!(n["outcome"], "finished", "{n}");
    }
    assert_eq!(
        nodes[0]["sent"], 60,
        "the source's sends into shared memory count"
    );
    assert_eq!(sequences(&mixed[0]), (0..60).collect::<Vec<_>>());
    assert_eq!(
        without_stamps(&threads[0]),
        without_stamps(&mixed[0]),
        "the same numbers, tensor by tensor, threads and mixed"
    );
    assert_no_iceoryx_files();
}

#[test]
fn a_port_feeding_a_thread_and_an_isolated_node_gives_the_same_outputs() {
    let _g = serial();
    let sinks = ["stats.jsonl", "stats2.jsonl"];
    let (_, threads) = run_to_end(&pipeline(false, true, 60, "", ""), &sinks);
    let (m, mixed) = run_to_end(&pipeline(true, true, 60, "", ""), &sinks);
    for to in ["gain/in", "stats/tensor", "gain2/in", "stats2/tensor"] {
        let e = edge(&m, to);
        assert_eq!(e["sent"], 60, "{e}");
        assert_eq!(e["dropped_full"], 0, "{e}");
    }
    for (t, x) in threads.iter().zip(&mixed) {
        assert_eq!(sequences(x), (0..60).collect::<Vec<_>>());
        assert_eq!(without_stamps(t), without_stamps(x));
    }
    assert_ne!(
        without_stamps(&mixed[0]),
        without_stamps(&mixed[1]),
        "the two branches compute different things"
    );
    assert_no_iceoryx_files();
}

#[test]
fn a_killed_isolated_stage_is_restarted_and_the_report_shows_the_gap() {
    let _g = serial();
    let dir = tempfile::tempdir().unwrap();
    let g = dir.path().join("graph.toml");
    std::fs::write(
        &g,
        pipeline(
            true,
            true,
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
    for threaded in ["src", "stats", "gain2", "stats2"] {
        assert!(
            !dir.path().join(format!("{threaded}.pid")).exists(),
            "`{threaded}` is a thread, not a process"
        );
    }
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
    let gaps = edge(&m, "stats/tensor")["sequence_gaps"].as_u64().unwrap();
    assert!(gaps > 0, "{m}");

    let seqs = sequences(&std::fs::read_to_string(dir.path().join("stats.jsonl")).unwrap());
    assert!(seqs.windows(2).all(|w| w[0] < w[1]), "in order: {seqs:?}");
    assert_eq!(*seqs.last().unwrap(), 149, "the run completed");
    assert_eq!(
        seqs.len() as u64 + gaps,
        150,
        "every frame is seen or counted as missing"
    );
    // The in-process branch beside it lost nothing.
    let seqs2 = sequences(&std::fs::read_to_string(dir.path().join("stats2.jsonl")).unwrap());
    assert_eq!(seqs2, (0..150).collect::<Vec<_>>());
    assert_no_iceoryx_files();
}

#[test]
fn check_sizes_only_the_edges_that_cross_processes() {
    let _g = serial();
    let dir = tempfile::tempdir().unwrap();
    let g = dir.path().join("graph.toml");
    let graph = |budget: &str| {
        pipeline(true, true, 10, "", "").replace(
            "mode = \"threads\"",
            &format!("mode = \"threads\"\nshm_budget = \"{budget}\""),
        )
    };
    std::fs::write(&g, graph("256KiB")).unwrap();
    let o = radarflow().arg("check").arg(&g).output().unwrap();
    let (out, err) = text(&o);
    assert!(o.status.success(), "{out}\n{err}");
    assert!(
        out.contains("runtime: threads, 1 node isolated in its own process (mixed)"),
        "{out}"
    );
    // The table's rows, with single spaces between columns.
    let shm: String = out[out
        .find("shared memory (edges between processes):")
        .expect(&out)..]
        .lines()
        .map(|l| l.split_whitespace().collect::<Vec<_>>().join(" ") + "\n")
        .collect();
    // 32 x 64 f32 = 8 KiB per message. src/tensor feeds the isolated gain
    // and, from the same samples, the in-process gain2: 2 x (4 + 3) + 2 = 16.
    assert!(
        shm.contains("src/tensor gain/in, gain2/in 8 KiB 2 x (4 + 3) + 2 = 16 128 KiB (131072 B)"),
        "{shm}"
    );
    assert!(
        shm.contains("gain/out stats/tensor 8 KiB 1 x (4 + 3) + 2 = 9 72 KiB (73728 B)"),
        "{shm}"
    );
    assert!(!shm.contains("gain2/out"), "an edge between threads: {shm}");
    assert!(
        shm.contains("total shared memory: 200 KiB (204800 B), budget 256 KiB (262144 B)\n"),
        "{shm}"
    );

    std::fs::write(&g, graph("150KiB")).unwrap();
    let o = radarflow().arg("check").arg(&g).output().unwrap();
    let (out, err) = text(&o);
    assert_eq!(o.status.code(), Some(2), "{out}\n{err}");
    assert!(
        err.contains("need 200 KiB (204800 B) of shared memory, over [runtime] shm_budget = 150 KiB (153600 B): src/tensor 128 KiB, gain/out 72 KiB"),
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
fn ctrl_c_drains_a_mixed_run_reaps_the_child_and_leaves_nothing() {
    let _g = serial();
    let dir = tempfile::tempdir().unwrap();
    let g = dir.path().join("graph.toml");
    std::fs::write(&g, pipeline(true, true, 0, "rate_hz = 50.0", "")).unwrap();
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
    std::thread::sleep(Duration::from_millis(800));
    signal(child.id() as i32, "-INT");
    let status = wait_timeout(&mut child, Duration::from_secs(20));
    let mut err = String::new();
    std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
    assert_eq!(
        status.code(),
        Some(130),
        "an interrupted run is not a complete one: {err}"
    );
    assert!(err.contains("(interrupted)"), "{err}");
    assert!(!alive(pid), "child {pid} still there");
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&metrics).unwrap()).unwrap();
    let fired = |id: &str| {
        m["nodes"]
            .as_array()
            .unwrap()
            .iter()
            .find(|n| n["id"] == id)
            .unwrap()["fired"]
            .as_u64()
            .unwrap()
    };
    assert!(fired("src") > 5, "{m}");
    for sink in ["stats", "stats2"] {
        assert_eq!(
            fired("src"),
            fired(sink),
            "what the source sent drained to {sink}: {m}"
        );
    }
    assert_no_iceoryx_files();
}

#[test]
fn an_isolated_stage_restarted_after_its_threaded_source_ended_still_ends() {
    let _g = serial();
    let dir = tempfile::tempdir().unwrap();
    let g = dir.path().join("graph.toml");
    // An unpaced source, so it ends while the isolated stage still works
    // through its queue; the stage is killed then, and its restart comes
    // after the source's end of stream was sent.
    let graph = pipeline(
        true,
        true,
        200,
        "",
        "restart = \"on-failure\"\nmax_restarts = 2\nrestart_backoff_ms = 20",
    )
    .replace("shape = [32, 64]", "shape = [256, 256]");
    std::fs::write(&g, graph).unwrap();
    let metrics = dir.path().join("metrics.json");
    let t0 = std::time::Instant::now();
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
    // The in-process branch has (nearly) every frame: the source is done.
    while std::fs::read_to_string(dir.path().join("stats2.jsonl"))
        .map_or(true, |s| s.lines().count() < 195)
    {
        assert!(t0.elapsed() < Duration::from_secs(30), "no progress");
        std::thread::sleep(Duration::from_millis(2));
    }
    // SAFETY: kill(2) of the child's pid (it may have ended already).
    unsafe {
        libc::kill(pid, libc::SIGKILL);
    }
    // Not the 20 s a restarted stage waited for a publisher and for
    // readers that were gone, nor for ever for an end of stream.
    let status = wait_timeout(&mut child, Duration::from_secs(12));
    let mut err = String::new();
    std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
    assert!(status.success(), "{err}");
    assert!(t0.elapsed() < Duration::from_secs(15), "{err}");
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&metrics).unwrap()).unwrap();
    let seqs = sequences(&std::fs::read_to_string(dir.path().join("stats.jsonl")).unwrap());
    assert!(seqs.windows(2).all(|w| w[0] < w[1]), "{seqs:?}");
    let gaps = edge(&m, "stats/tensor")["sequence_gaps"].as_u64().unwrap();
    let tail = 199 - seqs.last().copied().unwrap_or(0);
    assert_eq!(
        seqs.len() as u64 + gaps + tail,
        200,
        "every frame written, or counted missing, or after the last written: {err}"
    );
    let seqs2 = sequences(&std::fs::read_to_string(dir.path().join("stats2.jsonl")).unwrap());
    assert_eq!(seqs2, (0..200).collect::<Vec<_>>());
    assert_no_iceoryx_files();
}
