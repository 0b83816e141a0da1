//! Process isolation end to end: `[runtime] mode = "processes"` runs every
//! node as a child of the `radarflow` binary, edges over iceoryx2 shared
//! memory. Every test ends by checking that no iceoryx2 file is left.

use std::process::Stdio;
use std::time::Duration;

use crate::support::*;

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
    assert_eq!(
        status.code(),
        Some(130),
        "an interrupted run is not a complete one: {err}"
    );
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

/// A small seeded generator (SplitMix64), so a failing random run can be
/// replayed with `RADARFLOW_TEST_SEED`.
struct Rng(u64);

impl Rng {
    fn from_env_or_clock() -> Rng {
        let seed = std::env::var("RADARFLOW_TEST_SEED")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or_else(|| {
                std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .map_or(1, |d| d.as_nanos() as u64)
            });
        eprintln!("random kills: RADARFLOW_TEST_SEED={seed}");
        Rng(seed)
    }

    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
}

/// `kill -9 pid`, where the process may have ended already.
fn kill_hard(pid: i32) {
    // SAFETY: kill(2) with a pid read from the run's pid file.
    unsafe {
        libc::kill(pid, libc::SIGKILL);
    }
}

fn node<'a>(m: &'a serde_json::Value, id: &str) -> &'a serde_json::Value {
    m["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|n| n["id"] == id)
        .unwrap_or_else(|| panic!("no node {id}: {m}"))
}

fn edge_to<'a>(m: &'a serde_json::Value, to: &str) -> &'a serde_json::Value {
    m["edges"]
        .as_array()
        .unwrap()
        .iter()
        .find(|e| e["to"] == to)
        .unwrap_or_else(|| panic!("no edge to {to}: {m}"))
}

/// `src -> gain -> stats` and `src -> gain2 -> stats2`; in `mode` (for
/// "mixed": threads mode with `src` and `gain` isolated), `restart` on
/// `src` and `gain`.
fn fan_out(mode: &str, frames: u64, restart: bool) -> String {
    let (mode, isolate) = match mode {
        "mixed" => ("threads", "isolate = true"),
        m => (m, ""),
    };
    let restart = if restart {
        "restart = \"on-failure\"\nmax_restarts = 1\nrestart_backoff_ms = 20"
    } else {
        ""
    };
    format!(
        r#"
[graph]
name = "fan-out"
[runtime]
mode = "{mode}"
[[node]]
id = "src"
plugin = "tensor-source"
rate_hz = 100.0
params = {{ shape = [16, 16], frames = {frames}, value = 1.0, step = 0.5 }}
{isolate}
{restart}
[[node]]
id = "gain"
plugin = "affine"
inputs = {{ in = "src/tensor" }}
params = {{ scale = 0.3, offset = -2.0 }}
{isolate}
{restart}
[[node]]
id = "stats"
plugin = "stats-sink"
inputs = {{ tensor = "gain/out" }}
params = {{ output = "stats.jsonl" }}
[[node]]
id = "gain2"
plugin = "affine"
inputs = {{ in = "src/tensor" }}
params = {{ scale = -1.5, offset = 0.25 }}
[[node]]
id = "stats2"
plugin = "stats-sink"
inputs = {{ tensor = "gain2/out" }}
params = {{ output = "stats2.jsonl" }}
"#
    )
}

/// What one run under a kill gave.
struct Killed {
    code: Option<i32>,
    err: String,
    metrics: serde_json::Value,
    dir: tempfile::TempDir,
}

impl Killed {
    fn lines(&self, file: &str) -> Vec<u64> {
        sequences(&std::fs::read_to_string(self.dir.path().join(file)).unwrap_or_default())
    }
}

/// Runs `graph`, `kill -9`s `victim` `delay` after its process started.
fn run_and_kill(graph: &str, victim: &str, delay: Duration, env: &[(&str, &str)]) -> Killed {
    run_and_kill_when(graph, victim, |_| std::thread::sleep(delay), env)
}

/// Runs `graph`, `kill -9`s `victim` once its process has started and
/// `when` (given the run's folder) has returned.
fn run_and_kill_when(
    graph: &str,
    victim: &str,
    when: impl FnOnce(&std::path::Path),
    env: &[(&str, &str)],
) -> Killed {
    let dir = tempfile::tempdir().unwrap();
    let g = dir.path().join("graph.toml");
    std::fs::write(&g, graph).unwrap();
    let metrics = dir.path().join("metrics.json");
    let mut cmd = radarflow();
    cmd.arg("run")
        .arg(&g)
        .args(["--no-progress", "--metrics"])
        .arg(&metrics)
        .env("RADARFLOW_PID_DIR", dir.path())
        .stderr(Stdio::piped());
    for (k, v) in env {
        cmd.env(k, v);
    }
    let mut child = cmd.spawn().unwrap();
    let pid = read_pid(dir.path(), victim, Duration::from_secs(10));
    when(dir.path());
    kill_hard(pid);
    // Well under the 15 s drain timeout: a run whose consumers never saw
    // the end of stream cannot pass.
    let (status, err) = wait_with_stderr(&mut child, Duration::from_secs(12));
    let metrics = serde_json::from_str(&std::fs::read_to_string(&metrics).unwrap_or_default())
        .unwrap_or_else(|e| panic!("no metrics ({e}): {err}"));
    Killed {
        code: status.code(),
        err,
        metrics,
        dir,
    }
}

#[test]
fn a_producer_killed_at_random_moments_never_takes_the_run_down() {
    let _g = serial();
    let mut rng = Rng::from_env_or_clock();
    let frames = 60;
    for mode in ["processes", "mixed"] {
        for round in 0..6 {
            let victim = if rng.below(2) == 0 { "src" } else { "gain" };
            let restart = rng.below(2) == 0;
            // From the child's first moments (connecting) to past its end.
            let delay = Duration::from_millis(rng.below(900));
            let what = format!(
                "{mode} round {round}: kill -9 {victim} after {delay:?}, restart {restart}"
            );
            eprintln!("{what}");
            let r = run_and_kill(&fan_out(mode, frames, restart), victim, delay, &[]);
            let (m, err) = (&r.metrics, &r.err);
            assert!(!err.contains("did not drain"), "{what}: {err}");
            // Only the victim may have failed; every other node ended
            // cleanly and was never killed.
            for n in m["nodes"].as_array().unwrap() {
                if n["id"] != victim {
                    assert_ne!(n["outcome"], "failed", "{what}: {n}\n{err}");
                }
            }
            let failures = m["failures"].as_array().unwrap();
            assert!(
                failures.iter().all(|f| f["node"] == victim),
                "{what}: {failures:?}"
            );
            match r.code {
                Some(0) => assert!(failures.is_empty(), "{what}"),
                Some(1) => assert_eq!(failures.len(), 1, "{what}: {err}"),
                c => panic!("{what}: exit {c:?}\n{err}"),
            }
            // Every sink wrote a line for every frame it processed, in
            // order, and the frames the other branch missed are the ones
            // the source never sent or the victim never passed on.
            for (sink, file) in [("stats", "stats.jsonl"), ("stats2", "stats2.jsonl")] {
                let seqs = r.lines(file);
                assert_eq!(
                    seqs.len() as u64,
                    node(m, sink)["fired"].as_u64().unwrap(),
                    "{what}: {sink}"
                );
                assert!(seqs.iter().all(|&s| s < frames), "{what}: {seqs:?}");
            }
            // The branch the victim is not on lost nothing the source sent
            // (a replay after a restart counts as repeats, not as frames).
            let seqs2 = r.lines("stats2.jsonl");
            let e2 = edge_to(m, "gain2/in");
            let repeats = e2["sequence_repeats"].as_u64().unwrap_or(0);
            let mut distinct = seqs2.clone();
            distinct.sort_unstable();
            distinct.dedup();
            assert_eq!(
                seqs2.len() as u64 - distinct.len() as u64,
                repeats,
                "{what}: repeats {e2}"
            );
            assert_eq!(
                distinct,
                (0..distinct.len() as u64).collect::<Vec<_>>(),
                "{what}: the other branch has every frame up to its last"
            );
            if restart {
                assert_eq!(distinct.len() as u64, frames, "{what}: {err}");
            }
            assert_no_iceoryx_files();
        }
    }
}

/// A source killed just after its end of stream, under `on-failure`,
/// used to be restarted into a graph whose consumers had all ended: the new
/// instance waited 20 s for readers that never came, and the run did not
/// end (the random-kill test above found it; about 1 kill in 6 near the
/// end hung). Now a node whose consumer processes have all ended is not
/// restarted, and a restarted instance waits at most
/// `RESTART_CONNECT_TIMEOUT` (2 s) for readers that may be gone. The kill
/// lands when the far sink has written every frame, the moment the source
/// is sending its end of stream or exiting.
#[test]
fn a_source_killed_as_it_ends_does_not_hold_the_run_for_consumers_that_have_ended() {
    let _g = serial();
    for round in 0..6 {
        // Whole lines only: the sink may be writing the last one.
        let far_sink_has_every_frame = |dir: &std::path::Path| {
            let t0 = std::time::Instant::now();
            while std::fs::read_to_string(dir.join("stats2.jsonl"))
                .unwrap_or_default()
                .matches('\n')
                .count()
                < 30
                && t0.elapsed() < Duration::from_secs(10)
            {
                std::thread::sleep(Duration::from_millis(1));
            }
        };
        let r = run_and_kill_when(
            &fan_out("processes", 30, true),
            "src",
            far_sink_has_every_frame,
            &[],
        );
        assert!(
            matches!(r.code, Some(0) | Some(1)),
            "round {round}: {:?}\n{}",
            r.code,
            r.err
        );
        for f in r.metrics["failures"].as_array().unwrap() {
            assert_eq!(
                f["node"], "src",
                "round {round}: only the victim fails: {}",
                r.err
            );
        }
        // Every frame, once; or, where the kill landed after the last frame
        // but before the end of stream reached the sinks, once more from a
        // restarted source replaying the sequence (the documented on-failure
        // behaviour, reported as repeats), never a partial or lost frame.
        let once: Vec<u64> = (0..30).collect();
        let replayed: Vec<u64> = (0..30).chain(0..30).collect();
        let got = r.lines("stats2.jsonl");
        assert!(
            got == once || got == replayed,
            "round {round}: the far sink has every frame once (or a full replay): {got:?}"
        );
        assert_no_iceoryx_files();
    }
}

#[test]
fn a_healthy_node_that_cannot_drain_is_told_to_finish_and_keeps_its_outputs() {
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
        .env("RADARFLOW_DRAIN_TIMEOUT_S", "1")
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let gain = read_pid(dir.path(), "gain", Duration::from_secs(10));
    let stats = read_pid(dir.path(), "stats", Duration::from_secs(10));
    std::thread::sleep(Duration::from_millis(800));
    // A stage that hangs (alive, never ends its stream): the sink behind it
    // cannot drain by itself.
    signal(gain, "-STOP");
    std::thread::sleep(Duration::from_millis(300));
    signal(child.id() as i32, "-INT");
    let status = wait_timeout(&mut child, Duration::from_secs(15));
    let mut err = String::new();
    std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
    assert!(!alive(gain) && !alive(stats), "{err}");
    assert!(err.contains("telling them to finish now"), "{err}");
    // The hung stage is the only casualty; the sink ran its stop (which
    // writes a plugin's outputs) instead of being killed.
    assert_eq!(status.code(), Some(1), "{err}");
    assert!(
        err.contains("node{id=stats plugin=stats-sink}: stats-sink done"),
        "{err}"
    );
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&metrics).unwrap()).unwrap();
    let failures = m["failures"].as_array().unwrap();
    assert_eq!(failures.len(), 1, "{err}");
    assert_eq!(failures[0]["node"], "gain", "{err}");
    let sink = node(&m, "stats");
    assert_ne!(sink["outcome"], "failed", "{sink}");
    let seqs = sequences(&std::fs::read_to_string(dir.path().join("stats.jsonl")).unwrap());
    assert!(seqs.len() > 10, "{seqs:?}");
    assert_eq!(seqs.len() as u64, sink["fired"].as_u64().unwrap(), "{sink}");
    assert_eq!(seqs, (0..seqs.len() as u64).collect::<Vec<_>>());
    assert_no_iceoryx_files();
}

#[test]
fn a_sink_killed_and_restarted_appends_and_its_count_spans_every_incarnation() {
    let _g = serial();
    let restart = "restart = \"on-failure\"\nmax_restarts = 2\nrestart_backoff_ms = 50\n";
    // The sink is the last node: the restart keys are its own.
    let graph = pipeline("processes", 150, "rate_hz = 100.0", "") + restart;
    let r = run_and_kill(&graph, "stats", Duration::from_millis(700), &[]);
    let (m, err) = (&r.metrics, &r.err);
    assert_eq!(r.code, Some(0), "{err}");
    let sink = node(m, "stats");
    assert_eq!(sink["restarts"], 1, "{sink}");
    let seqs = r.lines("stats.jsonl");
    assert_eq!(
        seqs.first(),
        Some(&0),
        "what the first instance wrote survives"
    );
    assert_eq!(seqs.last(), Some(&149), "the restarted instance appended");
    assert!(seqs.windows(2).all(|w| w[0] < w[1]), "{seqs:?}");
    assert!(seqs.len() > 100, "{}: {err}", seqs.len());
    // Every line written is a firing counted, the killed instance's too
    // (it may have died between writing a line and counting it).
    let fired = sink["fired"].as_u64().unwrap();
    let lines = seqs.len() as u64;
    assert!(
        fired == lines || fired + 1 == lines,
        "fired {fired}, lines {lines}"
    );
    // The frames sent while it was down are a gap the restarted instance
    // cannot see; the report counts it from where each instance's stream
    // stopped and resumed. (Its receiving thread may have taken a frame or
    // two past the last one it wrote when it was killed.)
    let gaps = edge_to(m, "stats/tensor")["sequence_gaps"]
        .as_u64()
        .unwrap();
    assert!(gaps > 0, "{err}");
    assert!(
        (148..=150).contains(&(lines + gaps)),
        "lines {lines} + gaps {gaps}: every frame seen or counted missing"
    );
    assert!(
        err.contains("gap: gain/out -> stats/tensor missed"),
        "{err}"
    );
    assert_no_iceoryx_files();
}

#[test]
fn a_restarted_source_is_counted_across_restarts_and_its_replay_reported_as_repeats() {
    let _g = serial();
    let graph = pipeline("processes", 150, "rate_hz = 100.0", "").replace(
        "rate_hz = 100.0",
        "rate_hz = 100.0\nrestart = \"on-failure\"\nmax_restarts = 1\nrestart_backoff_ms = 50",
    );
    let r = run_and_kill(&graph, "src", Duration::from_millis(700), &[]);
    let (m, err) = (&r.metrics, &r.err);
    assert_eq!(r.code, Some(0), "{err}");
    // The restarted source starts again from frame 0: the frames of its
    // first life arrive a second time, and the report says so.
    let repeats = edge_to(m, "gain/in")["sequence_repeats"].as_u64().unwrap();
    assert!(repeats > 10, "{m}");
    assert_eq!(
        edge_to(m, "stats/tensor")["sequence_repeats"],
        repeats,
        "{m}"
    );
    assert!(
        err.contains(&format!(
            "repeat: src/tensor -> gain/in saw {repeats} frames again"
        )),
        "{err}"
    );
    assert!(
        err.contains(&format!("repeats={repeats}")),
        "the sink's log: {err}"
    );
    let seqs = r.lines("stats.jsonl");
    let mut distinct = seqs.clone();
    distinct.sort_unstable();
    distinct.dedup();
    assert_eq!(distinct, (0..150).collect::<Vec<_>>());
    assert_eq!(
        seqs.len() as u64,
        150 + repeats,
        "every line is a frame or a repeat"
    );
    // The source's count is both lives: the second's 150 and the first's,
    // all of which but the one in flight reached `gain`.
    let src = node(m, "src");
    let fired = src["fired"].as_u64().unwrap();
    assert!(
        (150 + repeats..=150 + repeats + 1).contains(&fired),
        "fired {fired}, repeats {repeats}: {src}"
    );
    assert_eq!(src["restarts"], 1, "{src}");
    assert_no_iceoryx_files();
}

fn run_dirs(tmp: &std::path::Path) -> Vec<String> {
    std::fs::read_dir(tmp)
        .map(|d| {
            d.flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.starts_with("radarflow-"))
                .collect()
        })
        .unwrap_or_default()
}

#[test]
fn a_run_killed_hard_leaves_no_run_folder_once_the_next_run_is_done() {
    let _g = serial();
    let dir = tempfile::tempdir().unwrap();
    let tmp = dir.path().join("tmp");
    std::fs::create_dir(&tmp).unwrap();
    let g = dir.path().join("graph.toml");
    std::fs::write(&g, pipeline("processes", 0, "rate_hz = 50.0", "")).unwrap();
    let mut child = radarflow()
        .arg("run")
        .arg(&g)
        .arg("--no-progress")
        .env("RADARFLOW_PID_DIR", dir.path())
        .env("TMPDIR", &tmp)
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let pids: Vec<i32> = ["src", "gain", "stats"]
        .iter()
        .map(|n| read_pid(dir.path(), n, Duration::from_secs(10)))
        .collect();
    std::thread::sleep(Duration::from_millis(500));
    kill_hard(child.id() as i32);
    let _ = child.wait();
    let t0 = std::time::Instant::now();
    while pids.iter().any(|&p| alive(p)) {
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "children outlived the parent"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    assert_eq!(run_dirs(&tmp).len(), 1, "the killed run's folder is there");
    std::fs::write(&g, pipeline("processes", 10, "", "")).unwrap();
    let o = radarflow()
        .arg("run")
        .arg(&g)
        .arg("--no-progress")
        .env("TMPDIR", &tmp)
        .output()
        .unwrap();
    let (_, err) = text(&o);
    assert!(o.status.success(), "{err}");
    assert_eq!(run_dirs(&tmp), Vec::<String>::new(), "{err}");
    assert_no_iceoryx_files();
}

#[test]
fn shared_memory_segments_of_a_run_are_readable_and_writable_by_their_owner_only() {
    use std::os::unix::fs::PermissionsExt;
    let _g = serial();
    let dir = tempfile::tempdir().unwrap();
    let g = dir.path().join("graph.toml");
    std::fs::write(&g, pipeline("processes", 0, "rate_hz = 50.0", "")).unwrap();
    let mut child = radarflow()
        .arg("run")
        .arg(&g)
        .arg("--no-progress")
        .env("RADARFLOW_PID_DIR", dir.path())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    for n in ["src", "gain", "stats"] {
        read_pid(dir.path(), n, Duration::from_secs(10));
    }
    std::thread::sleep(Duration::from_millis(800));
    let segments: Vec<(String, u32)> = std::fs::read_dir("/dev/shm")
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with("iox2_"))
        .filter_map(|e| {
            let mode = e.metadata().ok()?.permissions().mode();
            Some((e.file_name().to_string_lossy().into_owned(), mode))
        })
        .collect();
    signal(child.id() as i32, "-INT");
    let status = wait_timeout(&mut child, Duration::from_secs(20));
    let mut err = String::new();
    std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
    assert_eq!(status.code(), Some(130), "{err}");
    // Two edges: each a data segment per publisher, a service segment and
    // connections; and iceoryx2's global management segment.
    assert!(segments.len() >= 5, "{segments:?}");
    assert!(
        segments.iter().any(|(n, _)| n.ends_with(".global_mgmt")),
        "{segments:?}"
    );
    for (name, mode) in &segments {
        assert_eq!(mode & 0o077, 0, "{name} has mode {mode:o}");
    }
    assert_no_iceoryx_files();
}

#[test]
fn a_killed_stage_takes_nothing_of_the_mappers_finished_map_with_it() {
    let _g = serial();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let text = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("graphs/occupancy_map.toml"),
    )
    .unwrap()
    .replace("mode = \"threads\"", "mode = \"processes\"")
    .replace("frames = 40", "frames = 6")
    .replace("../out/occupancy_map", out.to_str().unwrap());
    assert!(text.contains("frames = 6") && text.contains("\"processes\""));
    let g = dir.path().join("occupancy_map.toml");
    std::fs::write(&g, text).unwrap();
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
    let label = read_pid(dir.path(), "label", Duration::from_secs(10));
    // Kill the LiDAR stage once the mapper has integrated two frames.
    let t0 = std::time::Instant::now();
    while std::fs::read_to_string(out.join("map_stats.jsonl"))
        .map_or(true, |s| s.lines().count() < 2)
    {
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "the mapper never started"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    kill_hard(label);
    let status = wait_timeout(&mut child, Duration::from_secs(12));
    let mut err = String::new();
    std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
    assert_eq!(status.code(), Some(1), "the killed stage failed: {err}");
    assert!(!err.contains("did not drain"), "{err}");
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&metrics).unwrap()).unwrap();
    let failures = m["failures"].as_array().unwrap();
    assert_eq!(failures.len(), 1, "{err}");
    assert_eq!(failures[0]["node"], "label", "{err}");
    let map = node(&m, "map");
    assert_eq!(map["outcome"], "finished", "{map}");
    let integrated = map["fired"].as_u64().unwrap();
    assert!(integrated >= 2, "{map}");
    // The map of the frames it integrated, written by its stop.
    let bt = radarflow_plugin_occupancy_mapper::bt::load_bt(
        &out.join("lidar.bt"),
        radarflow_kinds::occupancy::SensorModel::default(),
    )
    .unwrap_or_else(|e| panic!("{e}: {err}"));
    assert!(bt.stats().occupied_voxels > 50, "{:?}", bt.stats());
    let ply = std::fs::read_to_string(out.join("lidar.ply")).unwrap();
    assert!(ply.starts_with("ply\nformat ascii 1.0\n"));
    let png = std::fs::read(out.join("lidar_topdown.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    let lines = std::fs::read_to_string(out.join("map_stats.jsonl")).unwrap();
    assert_eq!(lines.lines().count() as u64, integrated, "{err}");
    assert_no_iceoryx_files();
}

#[test]
fn a_silent_input_is_counted_once_per_silence_in_both_modes() {
    let _g = serial();
    for mode in ["threads", "processes"] {
        let dir = tempfile::tempdir().unwrap();
        let g = dir.path().join("graph.toml");
        // Three frames 250 ms apart; the sink's input times out at 100 ms.
        let graph_text = format!(
            r#"
[graph]
name = "silent"
[runtime]
mode = "{mode}"
[[node]]
id = "src"
plugin = "tensor-source"
rate_hz = 4.0
params = {{ shape = [4], frames = 3 }}
[[node]]
id = "stats"
plugin = "stats-sink"
inputs = {{ tensor = {{ from = "src/tensor", timeout_ms = 100 }} }}
params = {{ output = "stats.jsonl" }}
"#
        );
        std::fs::write(&g, graph_text).unwrap();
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
        let timeouts = edge_to(&m, "stats/tensor")["timeouts"].as_u64().unwrap();
        // The two gaps between frames, perhaps the start (a child connects
        // before its producer sends) and the wait for the end: never one
        // per wake-up.
        assert!((2..=4).contains(&timeouts), "{mode}: {timeouts}\n{err}");
        assert_eq!(node(&m, "stats")["input_timeouts"], timeouts, "{mode}");
        assert!(
            err.contains("input timeout: no message on `stats/tensor` from `src/tensor`")
                && err.contains("(timeout_ms = 100)"),
            "{mode}: {err}"
        );
        assert!(
            err.contains("timeout: src/tensor -> stats/tensor went silent past timeout_ms"),
            "{mode}: {err}"
        );
        assert_eq!(
            std::fs::read_to_string(dir.path().join("stats.jsonl"))
                .unwrap()
                .lines()
                .count(),
            3,
            "{mode}"
        );
    }
    assert_no_iceoryx_files();
}
