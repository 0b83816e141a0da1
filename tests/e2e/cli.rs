//! The `radarflow` binary, as a user runs it.

use crate::support::{heavy, radarflow, serial, text};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn write_graph(dir: &Path, body: &str) -> PathBuf {
    let p = dir.join("graph.toml");
    std::fs::write(&p, body).unwrap();
    p
}

#[test]
fn check_lists_every_mistake_of_a_broken_graph_with_file_line_and_key() {
    let o = radarflow()
        .args(["check", "tests/graphs/broken.toml"])
        .output()
        .unwrap();
    let (_, err) = text(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    for (line, needle) in [
        (19, "param `frames` must be an integer"),
        (20, "unknown key `rate_hzz`"),
        (23, "duplicate node id `radar`"),
        (25, "`dtype` = \"f16\" is not one of"),
        (31, "no node `radr`"),
        (35, "unknown plugin `stats-snk`"),
    ] {
        let at = format!("tests/graphs/broken.toml:{line}:");
        let block = err
            .split("\n\n")
            .find(|b| b.contains(needle))
            .unwrap_or_else(|| panic!("no error `{needle}` in:\n{err}"));
        assert!(
            block.contains(&at),
            "`{needle}` should point at {at}:\n{block}"
        );
    }
    assert!(err.contains("did you mean `rate_hz`?"), "{err}");
    assert!(err.contains("did you mean `radar/tensor`?"), "{err}");
    // Every registered plugin is listed (more join as stages land).
    let known = err
        .lines()
        .find(|l| l.contains("(known plugins: affine, "))
        .unwrap_or_else(|| panic!("no list of known plugins in:\n{err}"));
    for p in ["stats-sink", "tensor-source", "coloradar"] {
        assert!(known.contains(p), "{known}");
    }
    assert!(
        err.contains("6 errors in tests/graphs/broken.toml"),
        "{err}"
    );
}

#[test]
fn check_prints_the_resolved_graph_and_the_memory_of_each_edge() {
    let o = radarflow()
        .args(["check", "graphs/demo.toml"])
        .output()
        .unwrap();
    let (out, err) = text(&o);
    assert!(o.status.success(), "{err}");
    assert!(
        out.contains("radar/tensor  gain/in       block/4        4 MiB    20 MiB"),
        "{out}"
    );
    assert!(out.contains("total queue memory: 32 MiB"), "{out}");
    assert!(
        out.contains("dtype = \"f32\"  (default)"),
        "defaults are shown: {out}"
    );
}

#[test]
fn run_applies_overrides_and_writes_metrics() {
    let dir = tempfile::tempdir().unwrap();
    let g = write_graph(
        dir.path(),
        r#"
[graph]
name = "small"
[[node]]
id = "src"
plugin = "tensor-source"
params = { shape = [8], frames = 3 }
[[node]]
id = "stats"
plugin = "stats-sink"
inputs = { tensor = "src/tensor" }
params = { output = "stats.jsonl" }
"#,
    );
    let metrics = dir.path().join("metrics.json");
    let o = radarflow()
        .arg("run")
        .arg(&g)
        .args([
            "--set",
            "src.frames=7",
            "--set",
            "src.value=2.5",
            "--no-progress",
            "--metrics",
        ])
        .arg(&metrics)
        .output()
        .unwrap();
    let (_, err) = text(&o);
    assert!(o.status.success(), "{err}");
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&metrics).unwrap()).unwrap();
    assert_eq!(m["nodes"][0]["id"], "src");
    assert_eq!(m["nodes"][0]["fired"], 7, "--set src.frames=7 took effect");
    assert_eq!(m["nodes"][1]["fired"], 7);
    assert!(
        m["nodes"][1]["latency"]["p99_us"].as_f64().unwrap()
            >= m["nodes"][1]["latency"]["p50_us"].as_f64().unwrap()
    );
    assert_eq!(m["edges"][0]["dropped_full"], 0);
    let first = std::fs::read_to_string(dir.path().join("stats.jsonl")).unwrap();
    let first: serde_json::Value = serde_json::from_str(first.lines().next().unwrap()).unwrap();
    assert_eq!(
        first["tensors"]["data"]["min"], 2.5,
        "--set src.value=2.5 took effect"
    );

    let bad = radarflow()
        .arg("run")
        .arg(&g)
        .args(["--set", "src.frames=many"])
        .output()
        .unwrap();
    let (_, err) = text(&bad);
    assert_eq!(bad.status.code(), Some(2));
    assert!(
        err.contains("--set src.frames") && err.contains("must be an integer"),
        "{err}"
    );
}

#[test]
fn graph_prints_dot_and_mermaid() {
    let o = radarflow()
        .args(["graph", "graphs/demo.toml", "--format", "dot"])
        .output()
        .unwrap();
    let (out, _) = text(&o);
    assert!(o.status.success());
    assert!(out.starts_with("digraph"), "{out}");
    assert!(out.contains("\"radar\" -> \"gain\""), "{out}");
    let o = radarflow()
        .args(["graph", "graphs/demo.toml", "--format", "mermaid"])
        .output()
        .unwrap();
    let (out, _) = text(&o);
    assert!(out.starts_with("flowchart LR"), "{out}");
    assert!(
        out.contains("n1 -->|\"out -> tensor<br/>drop_oldest/2\"| n2"),
        "{out}"
    );
}

#[test]
fn plugins_lists_and_documents() {
    let o = radarflow().arg("plugins").output().unwrap();
    let (out, _) = text(&o);
    assert!(o.status.success());
    for name in ["tensor-source", "affine", "stats-sink"] {
        assert!(
            out.lines().any(|l| l.starts_with(name)),
            "{name} missing:\n{out}"
        );
    }
    let o = radarflow()
        .args(["plugins", "tensor-source"])
        .output()
        .unwrap();
    let (out, _) = text(&o);
    assert!(
        out.contains("frames") && out.contains("default 10"),
        "{out}"
    );
    assert!(out.contains("(none: this is a source)"), "{out}");
    let o = radarflow()
        .args(["plugins", "tensor-sauce"])
        .output()
        .unwrap();
    let (_, err) = text(&o);
    assert_eq!(o.status.code(), Some(2));
    assert!(err.contains("unknown plugin `tensor-sauce`"), "{err}");
}

#[test]
fn ctrl_c_stops_the_sources_and_drains_without_loss() {
    let dir = tempfile::tempdir().unwrap();
    let g = write_graph(
        dir.path(),
        r#"
[graph]
name = "endless"
[[node]]
id = "src"
plugin = "tensor-source"
rate_hz = 200.0
params = { shape = [1024], frames = 0 }
[[node]]
id = "stats"
plugin = "stats-sink"
inputs = { tensor = "src/tensor" }
params = { output = "stats.jsonl" }
"#,
    );
    let metrics = dir.path().join("metrics.json");
    let mut child = radarflow()
        .arg("run")
        .arg(&g)
        .arg("--metrics")
        .arg(&metrics)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(700));
    let killed = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let t0 = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(20),
            "Ctrl-C did not stop the run"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(
        status.code(),
        Some(130),
        "a requested stop drains cleanly but is not a complete run: {err}"
    );
    assert!(err.contains("(interrupted)"), "{err}");
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&metrics).unwrap()).unwrap();
    let produced = m["nodes"][0]["fired"].as_u64().unwrap();
    assert_eq!(m["nodes"][0]["outcome"], "stopped");
    assert!(produced > 10, "{m}");
    let lines = std::fs::read_to_string(dir.path().join("stats.jsonl")).unwrap();
    assert_eq!(
        lines.lines().count() as u64,
        produced,
        "every produced frame reached the sink and the file"
    );
}

#[test]
fn an_absurd_shape_is_a_graph_error_not_a_crash() {
    let dir = tempfile::tempdir().unwrap();
    let g = write_graph(
        dir.path(),
        r#"
[graph]
name = "huge"
[[node]]
id = "src"
plugin = "tensor-source"
params = { shape = [1000000, 1000000, 1000000] }
[[node]]
id = "stats"
plugin = "stats-sink"
inputs = { tensor = "src/tensor" }
"#,
    );
    let o = radarflow().arg("check").arg(&g).output().unwrap();
    let (_, err) = text(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("node `src`: output `tensor`") && err.contains("more than the 64 GiB"),
        "{err}"
    );
}

#[test]
fn the_sim_radar_data_graph_runs_end_to_end_on_a_few_frames() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("pictures");
    let stats = dir.path().join("stats.jsonl");
    let o = radarflow()
        .args([
            "run",
            "graphs/sim_radar.toml",
            "--no-progress",
            "--set",
            "radar.frames=2",
            "--set",
            "render.every=1",
        ])
        .arg("--set")
        .arg(format!("render.out_dir={}", out.display()))
        .arg("--set")
        .arg(format!("stats.output={}", stats.display()))
        .output()
        .unwrap();
    let (_, err) = text(&o);
    assert!(o.status.success(), "{err}");
    for f in [
        "native_000000.png",
        "topdown_000001.png",
        "depth_000001.png",
    ] {
        assert!(out.join(f).is_file(), "{f} missing: {err}");
    }
    let labels = std::fs::read_to_string(&stats).unwrap();
    assert_eq!(labels.lines().count(), 2);
    assert!(
        labels.contains("\"depth\":{\"dtype\":\"f32\",\"shape\":[16, 128]"),
        "{labels}"
    );
}

/// Runs an endless `src -> stats` graph in `mode` ("threads", "processes",
/// or "mixed": threads with `stats` isolated), sends `sig` after it
/// started; the exit status and stderr.
fn interrupted_run(mode: &str, sig: &str) -> (Option<i32>, String) {
    let dir = tempfile::tempdir().unwrap();
    let (mode, isolate) = match mode {
        "mixed" => ("threads", "isolate = true"),
        m => (m, ""),
    };
    let g = write_graph(
        dir.path(),
        &format!(
            r#"
[graph]
name = "endless"
[runtime]
mode = "{mode}"
[[node]]
id = "src"
plugin = "tensor-source"
rate_hz = 100.0
params = {{ shape = [64], frames = 0 }}
[[node]]
id = "stats"
plugin = "stats-sink"
inputs = {{ tensor = "src/tensor" }}
params = {{ output = "stats.jsonl" }}
{isolate}
"#
        ),
    );
    let mut child = radarflow()
        .arg("run")
        .arg(&g)
        .arg("--no-progress")
        .env("RADARFLOW_PID_DIR", dir.path())
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Started: the sink has written a frame.
    let t0 = Instant::now();
    while std::fs::read_to_string(dir.path().join("stats.jsonl"))
        .map_or(true, |s| s.lines().count() < 3)
    {
        assert!(t0.elapsed() < Duration::from_secs(20), "{mode}: no frames");
        std::thread::sleep(Duration::from_millis(20));
    }
    let sent = Command::new("kill")
        .args([sig, &child.id().to_string()])
        .status()
        .unwrap();
    assert!(sent.success());
    let t0 = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(20),
            "{mode}: {sig} did not stop the run"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    let mut err = String::new();
    std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
    (status.code(), err)
}

#[test]
fn an_interrupted_run_exits_130_on_sigint_and_143_on_sigterm_in_every_mode() {
    // Processes and mixed mode use iceoryx2: not beside the tests that
    // check the machine's iceoryx2 files.
    let _g = serial();
    for (mode, sig, code) in [
        ("threads", "-INT", 130),
        ("threads", "-TERM", 143),
        ("processes", "-TERM", 143),
        ("mixed", "-TERM", 143),
    ] {
        let (status, err) = interrupted_run(mode, sig);
        assert_eq!(status, Some(code), "{mode} {sig}: {err}");
        assert!(
            err.contains("(interrupted)"),
            "{mode} {sig}: drained, reported: {err}"
        );
        assert!(!err.contains("FAILED"), "{mode} {sig}: {err}");
    }
}

// ---- Graph loading hardening (issue 14): panics, slow paths, bad input ----

/// `tensor-source -> affine x (n/2 - 2) -> stats-sink`, then `n/2` more
/// stats-sinks on the source: a long chain and a wide fan-out in one file.
fn big_graph(n: usize) -> String {
    let mut s = String::from(
        "[graph]\nname = \"big\"\n\n[[node]]\nid = \"n0\"\nplugin = \"tensor-source\"\nparams = { shape = [4], frames = 1 }\n",
    );
    let chain = n / 2;
    for i in 1..chain - 1 {
        let from = if i == 1 {
            "n0/tensor".to_string()
        } else {
            format!("n{}/out", i - 1)
        };
        s.push_str(&format!(
            "\n[[node]]\nid = \"n{i}\"\nplugin = \"affine\"\ninputs = {{ in = \"{from}\" }}\n"
        ));
    }
    s.push_str(&format!(
        "\n[[node]]\nid = \"n{}\"\nplugin = \"stats-sink\"\ninputs = {{ tensor = \"n{}/out\" }}\n",
        chain - 1,
        chain - 2
    ));
    for i in chain..n {
        s.push_str(&format!(
            "\n[[node]]\nid = \"n{i}\"\nplugin = \"stats-sink\"\ninputs = {{ tensor = \"n0/tensor\" }}\n"
        ));
    }
    s
}

#[test]
fn check_of_a_100k_node_graph_finishes_in_seconds() {
    // Issue 14: a 40k-node chain took 17 s, 120k nodes over 120 s, 100k
    // sinks on one source 77 s (a 40k graph of this shape: 318 s). Now 8 to
    // 13 s in a debug build on a loaded 2-core machine; the bound is about
    // three times that.
    let _heavy = heavy();
    let dir = tempfile::tempdir().unwrap();
    let g = write_graph(dir.path(), &big_graph(100_000));
    let t = Instant::now();
    let o = radarflow()
        .arg("check")
        .arg(&g)
        .stdout(Stdio::piped())
        .output()
        .unwrap();
    let took = t.elapsed();
    let (out, err) = text(&o);
    assert_eq!(o.status.code(), Some(0), "{err}");
    assert!(out.contains("100000 nodes, 99999 edges"), "{}", &out[..300]);
    assert!(took < Duration::from_secs(40), "check took {took:?}");
}

#[test]
fn check_of_a_65536_character_node_id_reports_instead_of_panicking() {
    // Issue 14: rc 101, "Formatting argument out of range" in report.rs.
    let dir = tempfile::tempdir().unwrap();
    let id = "r".repeat(65_536);
    let g = write_graph(
        dir.path(),
        &format!(
            "[graph]\nname = \"long\"\n\n[[node]]\nid = \"{id}\"\nplugin = \"tensor-source\"\nparams = {{ shape = [4], frames = 1 }}\n\n[[node]]\nid = \"stats\"\nplugin = \"stats-sink\"\ninputs = {{ tensor = \"{id}/tensor\" }}\n"
        ),
    );
    let o = radarflow().arg("check").arg(&g).output().unwrap();
    let (out, err) = text(&o);
    assert_eq!(o.status.code(), Some(0), "{err}");
    assert!(out.contains(&format!("{id}/tensor  stats/tensor")), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn a_non_utf8_graph_file_names_its_line_and_byte_offset() {
    // Issue 14: "stream did not contain valid UTF-8", nothing else.
    let dir = tempfile::tempdir().unwrap();
    let g = dir.path().join("graph.toml");
    let mut bytes = b"[graph]\nname = \"x\"\n\n[[node]]\nid = \"r\xffadar\"\n".to_vec();
    bytes.extend_from_slice(b"plugin = \"tensor-source\"\n");
    std::fs::write(&g, bytes).unwrap();
    for cmd in ["check", "run"] {
        let o = radarflow().arg(cmd).arg(&g).output().unwrap();
        let (_, err) = text(&o);
        assert_eq!(o.status.code(), Some(2), "{cmd}: {err}");
        assert!(
            err.contains("is not valid UTF-8: byte 0xff at byte offset 36"),
            "{cmd}: {err}"
        );
        assert!(err.contains("graph.toml:5:8"), "{cmd}: {err}");
    }
}

#[test]
fn check_and_run_refuse_non_finite_float_params() {
    // Issue 14: `--set gain.scale=nan` (and inf) passed `check` and `run`.
    let dir = tempfile::tempdir().unwrap();
    for (value, shown) in [("nan", "NaN"), ("inf", "inf"), ("-inf", "-inf")] {
        for cmd in ["check", "run"] {
            let o = radarflow()
                .args([cmd, "graphs/demo.toml", "--set"])
                .arg(format!("gain.scale={value}"))
                .current_dir(env!("CARGO_MANIFEST_DIR"))
                .env("TMPDIR", dir.path())
                .output()
                .unwrap();
            let (_, err) = text(&o);
            assert_eq!(o.status.code(), Some(2), "{cmd} {value}: {err}");
            assert!(
                err.contains(&format!(
                    "`--set gain.scale`: param `scale` must be a finite number, found `{shown}`"
                )),
                "{cmd} {value}: {err}"
            );
        }
    }
    // In the file: the node, the param and the line.
    let text_in = std::fs::read_to_string("graphs/demo.toml")
        .unwrap()
        .replace("scale = 0.5", "scale = inf");
    let g = write_graph(dir.path(), &text_in);
    let o = radarflow().arg("check").arg(&g).output().unwrap();
    let (_, err) = text(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("node `gain`: param `scale` must be a finite number, found `inf`"),
        "{err}"
    );
}

#[test]
fn check_and_run_refuse_a_min_range_bin_past_the_volume() {
    // Issue 14: `min_range_bin=100000` (cfar) silently detected nothing.
    let dir = tempfile::tempdir().unwrap();
    for cmd in ["check", "run"] {
        let o = radarflow()
            .args([
                cmd,
                "graphs/cfar_depth.toml",
                "--set",
                "depth.min_range_bin=100000",
            ])
            .env("TMPDIR", dir.path())
            .output()
            .unwrap();
        let (_, err) = text(&o);
        assert_eq!(o.status.code(), Some(2), "{cmd}: {err}");
        assert!(
            err.contains("node `depth`: plugin `cfar` cannot work out its outputs: param `min_range_bin` = 100000 leaves no range bin to test: the input volume has 128 range bins"),
            "{cmd}: {err}"
        );
    }
}

#[test]
fn check_runs_the_param_checks_that_run_runs() {
    // Issue 14: `check` accepted what `run` rejected at once (extrinsics of
    // the wrong length, a zero quaternion).
    for value in ["[1, 2]", "[0, 0, 0, 0, 0, 0, 0]"] {
        let o = radarflow()
            .args(["check", "graphs/doppler_velocity.toml", "--set"])
            .arg(format!("lsq.extrinsics={value}"))
            .output()
            .unwrap();
        let (_, err) = text(&o);
        assert_eq!(o.status.code(), Some(2), "{value}: {err}");
        assert!(
            err.contains("node `lsq`: plugin `doppler-velocity-imu` cannot work out its outputs:"),
            "{value}: {err}"
        );
    }
    // affine: a finite f64 that is an infinite f32.
    let o = radarflow()
        .args(["check", "graphs/demo.toml", "--set", "gain.scale=1e300"])
        .output()
        .unwrap();
    let (_, err) = text(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("param `scale` must be a finite 32-bit float"),
        "{err}"
    );
}

#[test]
fn check_and_run_refuse_threads_mode_queues_over_the_memory_budget() {
    // Issue 14: `check` passed a threads-mode graph whose queues need
    // 238 GiB; `run` aborted on a 32 GB allocation. 4 MiB messages
    // (f32 [32, 128, 128, 2]) queued 60,000 deep: 234.4 GiB.
    let dir = tempfile::tempdir().unwrap();
    let body = "[graph]\nname = \"huge-queues\"\n\n[[node]]\nid = \"radar\"\nplugin = \"tensor-source\"\nparams = { shape = [32, 128, 128, 2], frames = 2 }\n\n[[node]]\nid = \"stats\"\nplugin = \"stats-sink\"\ninputs = { tensor = { from = \"radar/tensor\", depth = 60000 } }\n";
    let g = write_graph(dir.path(), body);
    for cmd in ["check", "run"] {
        let o = radarflow().arg(cmd).arg(&g).output().unwrap();
        let (_, err) = text(&o);
        assert_eq!(o.status.code(), Some(2), "{cmd}: {err}");
        assert!(
            err.contains("the queues of this process need 234.4 GiB (251662434304 B), over [runtime] memory_budget = 4 GiB (4294967296 B, the default): radar/tensor -> stats/tensor 4 MiB x (60000 + 1) = 234.4 GiB"),
            "{cmd}: {err}"
        );
        assert!(err.contains("graph.toml:12:30"), "{cmd}: {err}");
    }
    // Raised past the need, check passes and prints the budget.
    let g = write_graph(
        dir.path(),
        &body.replace(
            "name = \"huge-queues\"\n",
            "name = \"huge-queues\"\n[runtime]\nmemory_budget = \"240GiB\"\n",
        ),
    );
    let o = radarflow().arg("check").arg(&g).output().unwrap();
    let (out, err) = text(&o);
    assert_eq!(o.status.code(), Some(0), "{err}");
    assert!(
        out.contains("; memory budget 240 GiB (257698037760 B)"),
        "{out}"
    );
}

#[test]
fn a_plugin_path_folder_given_on_the_command_line_must_exist() {
    let dir = tempfile::tempdir().unwrap();
    let g = write_graph(
        dir.path(),
        "[graph]\nname = \"p\"\n\n[[node]]\nid = \"src\"\nplugin = \"tensor-source\"\nparams = { shape = [4], frames = 1 }\n\n[[node]]\nid = \"sink\"\nplugin = \"stats-sink\"\ninputs = { tensor = \"src/tensor\" }\n",
    );
    let missing = dir.path().join("no-such-plugins");
    for cmd in ["check", "run"] {
        let o = radarflow()
            .args(["--plugin-path"])
            .arg(&missing)
            .arg(cmd)
            .arg(&g)
            .output()
            .unwrap();
        let (_, err) = text(&o);
        assert_eq!(o.status.code(), Some(2), "{cmd}: {err}");
        assert!(
            err.contains("--plugin-path")
                && err.contains("no-such-plugins")
                && err.contains("does not exist"),
            "{cmd}: {err}"
        );
    }
    // A stale folder in the environment variable is a warning, as in PATH.
    let o = radarflow()
        .env("RADARFLOW_PLUGIN_PATH", &missing)
        .arg("check")
        .arg(&g)
        .output()
        .unwrap();
    let (_, err) = text(&o);
    assert_eq!(o.status.code(), Some(0), "{err}");
    assert!(
        err.contains("warning") && err.contains("no-such-plugins"),
        "{err}"
    );
}

/// Registering a built-in plugin is one line in the root `Cargo.toml`
/// (build.rs registers each `radarflow-plugin-*` dependency). The fuzz crate,
/// which cannot link the root package, keeps its own list: every plugin crate
/// of the root manifest must be in it (the learned-depth one behind its
/// `weights` feature), and every plugin in the registry must come from one.
#[test]
fn the_fuzz_registry_has_every_built_in_plugin_crate() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let manifest: toml::Table = std::fs::read_to_string(root.join("Cargo.toml"))
        .unwrap()
        .parse()
        .unwrap();
    let crates: Vec<String> = manifest["dependencies"]
        .as_table()
        .unwrap()
        .keys()
        .filter(|k| k.starts_with("radarflow-plugin-"))
        .map(|k| k.replace('-', "_"))
        .collect();
    assert!(crates.len() >= 17, "{crates:?}");
    let fuzz = std::fs::read_to_string(root.join("fuzz/src/lib.rs")).unwrap();
    for c in &crates {
        assert!(
            fuzz.contains(&format!("{c}::register(&mut r);")),
            "fuzz/src/lib.rs `registry()` lacks `{c}::register(&mut r);`"
        );
    }
    // Every folder under plugins/ is built in (the workspace glob makes it a
    // member; without the dependency line it would be built but not usable).
    for entry in std::fs::read_dir(root.join("plugins")).unwrap() {
        let name = entry.unwrap().file_name().into_string().unwrap();
        let c = format!("radarflow_plugin_{}", name.replace('-', "_"));
        assert!(
            crates.contains(&c),
            "plugins/{name} is not in the root [dependencies]"
        );
    }
    let listed = radarflow::builtin_registry().all().len();
    assert!(
        listed >= crates.len(),
        "{listed} plugins from {} crates",
        crates.len()
    );
}
