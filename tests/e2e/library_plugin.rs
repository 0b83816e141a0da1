//! Plugins built out of tree as shared libraries, used from graph files.
//!
//! The example crate `examples/plugins/gain` and the fixtures under
//! `tests/fixtures` are built once per run with the cargo that runs the
//! tests, into `target/out-of-tree` (shared with core's tests): see
//! `support::out_of_tree_lib`.

use crate::support::{out_of_tree_lib, radarflow, serial};
use std::path::{Path, PathBuf};
use std::process::Output;

fn gain_lib() -> PathBuf {
    out_of_tree_lib("examples/plugins/gain/Cargo.toml", "radarflow_example_gain")
}

/// `radarflow <args>` run in `dir`.
fn radarflow_in(args: &[&str], dir: &Path) -> Output {
    radarflow().args(args).current_dir(dir).output().unwrap()
}

fn graph(plugin: &str, gain_params: &str, runtime: &str) -> String {
    format!(
        r#"
[graph]
name = "library"
{runtime}
[[node]]
id = "src"
plugin = "tensor-source"
params = {{ shape = [6], frames = 5, value = 1.0, step = 1.0, ramp = 1.0 }}

[[node]]
id = "g"
plugin = "{plugin}"
inputs = {{ in = "src/tensor" }}
params = {{ {gain_params} }}

[[node]]
id = "stats"
plugin = "stats-sink"
inputs = {{ tensor = "g/out" }}
params = {{ output = "stats.jsonl" }}
"#
    )
}

fn sums(dir: &Path) -> Vec<f64> {
    std::fs::read_to_string(dir.join("stats.jsonl"))
        .unwrap()
        .lines()
        .map(|l| {
            serde_json::from_str::<serde_json::Value>(l).unwrap()["tensors"]["data"]["sum"]
                .as_f64()
                .unwrap()
        })
        .collect()
}

#[test]
fn a_plugin_library_loaded_by_path_runs_in_a_graph() {
    let dir = tempfile::tempdir().unwrap();
    let lib = gain_lib().display().to_string();
    std::fs::write(dir.path().join("g.toml"), graph(&lib, "gain = 3.0", "")).unwrap();
    let o = radarflow_in(&["run", "g.toml", "--no-progress"], dir.path());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // Frame n: elements 1 + n + k for k in 0..6, sum 6 + 6n + 15; times 3.
    let want: Vec<f64> = (0..5).map(|n| 3.0 * (21.0 + 6.0 * n as f64)).collect();
    assert_eq!(sums(dir.path()), want);
    let doc = radarflow_in(&["plugins", &lib], dir.path());
    let out = String::from_utf8_lossy(&doc.stdout);
    assert!(
        out.contains("gain") && out.contains(&lib),
        "origin is the library: {out}"
    );
}

#[test]
fn a_plugin_found_by_name_on_the_plugin_path() {
    let dir = tempfile::tempdir().unwrap();
    let plugins = dir.path().join("plugins");
    std::fs::create_dir(&plugins).unwrap();
    std::fs::copy(gain_lib(), plugins.join("libradarflow_example_gain.so")).unwrap();
    std::fs::write(
        dir.path().join("g.toml"),
        graph(
            "gain",
            "gain = 0.5",
            "[runtime]\nplugin_path = [\"plugins\"]\n",
        ),
    )
    .unwrap();
    let o = radarflow_in(&["run", "g.toml", "--no-progress"], dir.path());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(sums(dir.path())[0], 10.5);
}

#[test]
fn a_panicking_library_plugin_fails_its_node_by_name_and_the_process_survives() {
    let dir = tempfile::tempdir().unwrap();
    let lib = gain_lib().display().to_string();
    std::fs::write(dir.path().join("g.toml"), graph(&lib, "panic_at = 3", "")).unwrap();
    let o = radarflow_in(
        &["run", "g.toml", "--no-progress", "--metrics", "m.json"],
        dir.path(),
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(
        o.status.code(),
        Some(1),
        "a failed node fails the run, not the process: {err}"
    );
    assert!(
        err.contains("node `g` (gain) panicked: gain: panic_at = 3 reached"),
        "{err}"
    );
    assert_eq!(
        sums(dir.path()).len(),
        3,
        "frames before the panic were delivered"
    );
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("m.json")).unwrap()).unwrap();
    assert_eq!(m["failures"][0]["node"], "g");
    assert_eq!(m["failures"][0]["panicked"], true);
}

#[test]
fn an_abi_mismatch_in_a_graph_is_an_error_naming_the_library() {
    let bad = out_of_tree_lib(
        "tests/fixtures/bad-abi-plugin/Cargo.toml",
        "radarflow_test_bad_abi",
    );
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("g.toml"),
        graph(&bad.display().to_string(), "", ""),
    )
    .unwrap();
    let o = radarflow_in(&["check", "g.toml"], dir.path());
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains(&bad.display().to_string()) && err.contains("ABI v999"),
        "{err}"
    );
    assert!(
        err.contains("g.toml:12:10"),
        "the error points at the plugin line: {err}"
    );
}

#[test]
fn a_plugin_found_by_name_through_radarflow_plugin_path() {
    let dir = tempfile::tempdir().unwrap();
    let plugins = dir.path().join("elsewhere");
    std::fs::create_dir(&plugins).unwrap();
    std::fs::copy(gain_lib(), plugins.join("libradarflow_example_gain.so")).unwrap();
    std::fs::write(dir.path().join("g.toml"), graph("gain", "gain = 2.0", "")).unwrap();
    let without = radarflow_in(&["check", "g.toml"], dir.path());
    assert_eq!(
        without.status.code(),
        Some(2),
        "not found without the search path"
    );
    let o = radarflow()
        .args(["run", "g.toml", "--no-progress"])
        .current_dir(dir.path())
        .env("RADARFLOW_PLUGIN_PATH", &plugins)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(sums(dir.path())[0], 42.0);
}

// ---- Plugin load failures (issue 14) ----

#[test]
fn libraries_that_fail_to_load_are_named_when_a_plugin_is_unknown() {
    // Issue 14: a library in a plugin folder that failed to load (ABI or
    // layout mismatch, no entry symbol) was skipped without a word by check
    // and run, and the user read "unknown plugin ... did you mean ...?".
    let bad = out_of_tree_lib(
        "tests/fixtures/bad-abi-plugin/Cargo.toml",
        "radarflow_test_bad_abi",
    );
    let no_entry = out_of_tree_lib(
        "tests/fixtures/no-entry-plugin/Cargo.toml",
        "radarflow_test_no_entry",
    );
    let dir = tempfile::tempdir().unwrap();
    let plugins = dir.path().join("plugins");
    std::fs::create_dir(&plugins).unwrap();
    std::fs::copy(&bad, plugins.join("libbad_abi.so")).unwrap();
    std::fs::copy(&no_entry, plugins.join("libno_entry.so")).unwrap();
    std::fs::write(
        dir.path().join("g.toml"),
        graph(
            "gain",
            "gain = 2.0",
            "[runtime]\nplugin_path = [\"plugins\"]\n",
        ),
    )
    .unwrap();
    for cmd in ["check", "run"] {
        let o = radarflow_in(&[cmd, "g.toml"], dir.path());
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{cmd}: {err}");
        assert!(err.contains("unknown plugin `gain`"), "{cmd}: {err}");
        assert!(
            err.contains("2 plugin libraries on the plugin path failed to load"),
            "{cmd}: {err}"
        );
        assert!(
            err.contains("libbad_abi.so was built for radarflow plugin ABI v999"),
            "{cmd}: {err}"
        );
        assert!(
            err.contains("libno_entry.so is not a radarflow plugin: no symbol"),
            "{cmd}: {err}"
        );
        assert!(
            err.contains("rebuild it against this radarflow"),
            "{cmd}: {err}"
        );
    }
}

#[test]
fn a_missing_plugin_path_folder_and_a_mistyped_library_path_are_explained() {
    // Issue 14: a `plugin_path` folder that does not exist was ignored; a
    // mistyped `.so` path said only "dlopen failed".
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("g.toml"),
        graph(
            "./libgian.so",
            "gain = 2.0",
            "[runtime]\nplugin_path = [\"plugns\"]\n",
        ),
    )
    .unwrap();
    for cmd in ["check", "run"] {
        let o = radarflow_in(&[cmd, "g.toml"], dir.path());
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{cmd}: {err}");
        assert!(
            err.contains("[runtime]: plugin_path folder \"plugns\"")
                && err.contains("plugns) cannot be read: No such file or directory"),
            "{cmd}: {err}"
        );
        assert!(
            err.contains("libgian.so: dlopen failed:")
                && err.contains(
                    "libgian.so: cannot open shared object file: No such file or directory"
                ),
            "{cmd}: {err}"
        );
    }
}

fn stall_lib() -> PathBuf {
    out_of_tree_lib(
        "tests/fixtures/stall-plugin/Cargo.toml",
        "radarflow_test_stall",
    )
}

/// src (`frames`, at `rate`) -> `s` (the stall fixture with `params` and
/// the node keys `extra`) -> stats-sink writing stats.jsonl.
fn stall_graph(mode: &str, frames: u64, rate: &str, params: &str, extra: &str) -> String {
    let lib = stall_lib().display().to_string();
    format!(
        r#"
[graph]
name = "stall"
[runtime]
mode = "{mode}"
[[node]]
id = "src"
plugin = "tensor-source"
{rate}
params = {{ shape = [6], frames = {frames}, value = 1.0, step = 1.0 }}

[[node]]
id = "s"
plugin = "{lib}"
inputs = {{ in = "src/tensor" }}
params = {{ {params} }}
{extra}

[[node]]
id = "stats"
plugin = "stats-sink"
inputs = {{ tensor = "s/out" }}
params = {{ output = "stats.jsonl" }}
"#
    )
}

struct StallRun {
    code: Option<i32>,
    err: String,
    metrics: serde_json::Value,
    /// Lines of stats.jsonl, each parsed (a torn line fails the test).
    lines: usize,
    took: std::time::Duration,
}

fn run_stall(graph: &str) -> StallRun {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("g.toml"), graph).unwrap();
    let t0 = std::time::Instant::now();
    let o = radarflow_in(
        &["run", "g.toml", "--no-progress", "--metrics", "m.json"],
        dir.path(),
    );
    let took = t0.elapsed();
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    let metrics = std::fs::read_to_string(dir.path().join("m.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or_else(|| panic!("no metrics: {err}"));
    let stats = std::fs::read_to_string(dir.path().join("stats.jsonl")).unwrap_or_default();
    for l in stats.lines() {
        serde_json::from_str::<serde_json::Value>(l)
            .unwrap_or_else(|e| panic!("stats.jsonl line {l:?}: {e}\n{err}"));
    }
    StallRun {
        code: o.status.code(),
        err,
        metrics,
        lines: stats.lines().count(),
        took,
    }
}

fn stall_node(m: &serde_json::Value) -> &serde_json::Value {
    m["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|n| n["id"] == "s")
        .unwrap()
}

/// Frame 2 sleeps 300 ms, every other frame none.
const SLOW_FRAME_2: &str = "sleep_ms = 300, sleep_from = 2, sleep_every = 1000000";

#[test]
fn a_library_stage_past_its_deadline_is_counted_and_logged_with_node_and_frame() {
    // Processes mode uses iceoryx2: not beside the tests that check the
    // machine's iceoryx2 files.
    let _g = serial();
    for mode in ["threads", "processes"] {
        let r = run_stall(&stall_graph(mode, 6, "", SLOW_FRAME_2, "deadline_ms = 100"));
        assert_eq!(r.code, Some(0), "{mode}: {}", r.err);
        assert_eq!(
            stall_node(&r.metrics)["deadline_misses"],
            1,
            "{mode}: {}",
            r.err
        );
        assert_eq!(r.lines, 6, "{mode}: warn goes on");
        assert!(
            r.err.contains("deadline: process took")
                && r.err.contains("on frame 2, over deadline_ms = 100")
                && r.err.contains("node=s"),
            "{mode}: the log names node and frame: {}",
            r.err
        );
        assert!(
            r.err.contains("deadline: s missed its deadline 1 time"),
            "{mode}: the printed report counts it: {}",
            r.err
        );
    }
}

#[test]
fn on_deadline_stop_fails_the_run_naming_deadline_node_and_frame() {
    let r = run_stall(&stall_graph(
        "threads",
        6,
        "",
        SLOW_FRAME_2,
        "deadline_ms = 100\non_deadline = \"stop\"",
    ));
    assert_eq!(r.code, Some(1), "{}", r.err);
    assert!(
        r.err
            .contains("node `s` (stall) failed: deadline: process took")
            && r.err.contains("on frame 2, over deadline_ms = 100"),
        "{}",
        r.err
    );
    assert_eq!(
        r.lines, 3,
        "frames 0-2 reached the sink, which ended cleanly"
    );
    assert_eq!(r.metrics["failures"].as_array().unwrap().len(), 1);
}

#[test]
fn on_deadline_restart_recreates_the_stage_and_the_run_completes() {
    let r = run_stall(&stall_graph(
        "threads",
        6,
        "",
        SLOW_FRAME_2,
        "deadline_ms = 100\non_deadline = \"restart\"\nrestart = \"on-failure\"\nmax_restarts = 2\nrestart_backoff_ms = 10",
    ));
    assert_eq!(r.code, Some(0), "{}", r.err);
    let s = stall_node(&r.metrics);
    assert_eq!(
        (s["restarts"].as_u64(), s["deadline_misses"].as_u64()),
        (Some(1), Some(1))
    );
    assert_eq!(r.lines, 6);
}

/// Never returns on frame 3; watchdog 300 ms.
const HANG_AT_3: &str = "hang_at = 3";

#[test]
fn a_hung_stage_in_threads_mode_stops_the_run_naming_node_and_frame_and_the_sink_keeps_its_output()
{
    let r = run_stall(&stall_graph(
        "threads",
        8,
        "",
        HANG_AT_3,
        "watchdog_ms = 300",
    ));
    assert_eq!(r.code, Some(1), "{}", r.err);
    assert!(
        r.took < std::time::Duration::from_secs(15),
        "took {:?}",
        r.took
    );
    assert!(
        r.err
            .contains("node `s` (stall) failed: watchdog: stuck in process for")
            && r.err.contains("on frame 3 (watchdog_ms = 300)"),
        "{}",
        r.err
    );
    assert_eq!(r.lines, 3, "frames 0-2 written in full: {}", r.err);
    let sink = r.metrics["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|n| n["id"] == "stats")
        .unwrap();
    assert_eq!(sink["outcome"], "finished", "{}", r.err);
}

#[test]
fn a_hung_stage_in_processes_mode_is_killed_like_a_crash_and_restarted() {
    let _g = serial();
    // Without a restart policy: the run fails, naming the watchdog.
    let r = run_stall(&stall_graph(
        "processes",
        8,
        "",
        HANG_AT_3,
        "watchdog_ms = 300",
    ));
    assert_eq!(r.code, Some(1), "{}", r.err);
    assert!(
        r.err
            .contains("node `s` (stall) failed: watchdog: stuck in process for")
            && r.err.contains("on frame 3"),
        "{}",
        r.err
    );
    assert!(!r.err.contains("signal 9"), "{}", r.err);
    assert_eq!(r.lines, 3, "{}", r.err);
    // With restart = "on-failure": a fresh process takes the later frames.
    let r = run_stall(&stall_graph(
        "processes",
        15,
        "rate_hz = 10.0",
        HANG_AT_3,
        "watchdog_ms = 300\nrestart = \"on-failure\"\nrestart_backoff_ms = 10",
    ));
    assert_eq!(r.code, Some(0), "{}", r.err);
    let s = stall_node(&r.metrics);
    assert_eq!(s["restarts"], 1, "{}", r.err);
    assert!(
        s["errors"][0]
            .as_str()
            .is_some_and(|e| e.starts_with("watchdog: stuck in process for")),
        "{s}"
    );
    assert!(
        r.lines > 3 && r.lines < 15,
        "frames after the restart arrived, the hung one did not: {} lines\n{}",
        r.lines,
        r.err
    );
}

/// `examples/plugins/median`, the filter template of docs/plugins.md: its
/// own tests (`cargo test` in the crate, as its author runs them) pass, and
/// the library filters the simulator's LiDAR depth images in a graph. A
/// median of valid pixels only fills holes next to valid ones, and stays
/// within the depths of its input.
#[test]
fn the_median_example_passes_its_tests_and_filters_depth_images_in_a_graph() {
    let _heavy = crate::support::heavy();
    let manifest = "examples/plugins/median/Cargo.toml";
    let lib = out_of_tree_lib(manifest, "radarflow_example_median");
    let target = lib
        .parent()
        .and_then(Path::parent)
        .expect("target/out-of-tree");
    let o = std::process::Command::new(env!("CARGO"))
        .args(["test", "--quiet", "--manifest-path"])
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join(manifest))
        .arg("--target-dir")
        .arg(target)
        .env_remove("CARGO_TARGET_DIR")
        .env_remove("RUSTFLAGS")
        .env_remove("CARGO_ENCODED_RUSTFLAGS")
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "cargo test of the median example:\n{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );

    let dir = tempfile::tempdir().unwrap();
    let graph = format!(
        r#"
[graph]
name = "median"

[[node]]
id = "radar"
plugin = "sim"
params = {{ scene = "hallway", seed = 7, frames = 3 }}

[[node]]
id = "label"
plugin = "lidar-depth"
inputs = {{ lidar = "radar/lidar", radar = "radar/radar" }}
sync = "exact"

[[node]]
id = "median"
plugin = "{}"
inputs = {{ in = "label/depth" }}
params = {{ window = 3 }}

[[node]]
id = "before"
plugin = "stats-sink"
inputs = {{ tensor = "label/depth" }}
params = {{ output = "before.jsonl" }}

[[node]]
id = "after"
plugin = "stats-sink"
inputs = {{ tensor = "median/out" }}
params = {{ output = "after.jsonl" }}
"#,
        lib.display()
    );
    std::fs::write(dir.path().join("g.toml"), graph).unwrap();
    let o = radarflow_in(&["run", "g.toml", "--no-progress"], dir.path());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let before = crate::support::jsonl(&dir.path().join("before.jsonl"));
    let after = crate::support::jsonl(&dir.path().join("after.jsonl"));
    assert_eq!((before.len(), after.len()), (3, 3));
    for (b, a) in before.iter().zip(&after) {
        assert_eq!(a["sequence"], b["sequence"]);
        let (bv, av) = (&b["tensors"]["valid"], &a["tensors"]["valid"]);
        let (bd, ad) = (&b["tensors"]["depth"], &a["tensors"]["depth"]);
        assert_eq!(av["count"], bv["count"], "same image size");
        let (nb, na) = (bv["sum"].as_f64().unwrap(), av["sum"].as_f64().unwrap());
        assert!(nb > 100.0, "the label has valid pixels: {b}");
        assert!(
            na >= nb,
            "holes next to valid pixels are filled: {na} < {nb}"
        );
        assert!(
            na < av["count"].as_f64().unwrap(),
            "but not everywhere: {a}"
        );
        assert_eq!(
            a["tensors"]["azimuth"], b["tensors"]["azimuth"],
            "bins pass through"
        );
        // Medians of valid depths stay within the input's (whose invalid
        // pixels hold `empty_depth`, above any valid one).
        assert!(
            ad["max"].as_f64().unwrap() <= bd["max"].as_f64().unwrap(),
            "{a}"
        );
    }
}
