//! Plugins built out of tree as shared libraries, used from graph files.
//!
//! The example crate `examples/plugins/gain` and the fixture
//! `tests/fixtures/bad-abi-plugin` are built once per run with the cargo that
//! runs the tests, into `target/out-of-tree` (shared with core's tests).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

fn build(manifest: &str, lib: &str) -> PathBuf {
    let target = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .parent()
        .expect("target dir")
        .join("out-of-tree");
    let status = Command::new(env!("CARGO"))
        .args(["build", "--quiet", "--manifest-path"])
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join(manifest))
        .arg("--target-dir")
        .arg(&target)
        .env_remove("CARGO_TARGET_DIR")
        .env_remove("RUSTFLAGS")
        .env_remove("CARGO_ENCODED_RUSTFLAGS")
        .status()
        .expect("cargo runs");
    assert!(status.success(), "building {manifest} failed");
    target.join("debug").join(format!(
        "{}{lib}{}",
        std::env::consts::DLL_PREFIX,
        std::env::consts::DLL_SUFFIX
    ))
}

fn gain_lib() -> &'static Path {
    static LIB: OnceLock<PathBuf> = OnceLock::new();
    LIB.get_or_init(|| build("examples/plugins/gain/Cargo.toml", "radarflow_example_gain"))
}

fn radarflow(args: &[&str], dir: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_radarflow"))
        .args(args)
        .current_dir(dir)
        .env_remove("RUST_LOG")
        .env_remove("RADARFLOW_PLUGIN_PATH")
        .output()
        .unwrap()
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
    let o = radarflow(&["run", "g.toml", "--no-progress"], dir.path());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // Frame n: elements 1 + n + k for k in 0..6, sum 6 + 6n + 15; times 3.
    let want: Vec<f64> = (0..5).map(|n| 3.0 * (21.0 + 6.0 * n as f64)).collect();
    assert_eq!(sums(dir.path()), want);
    let doc = radarflow(&["plugins", &lib], dir.path());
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
    let o = radarflow(&["run", "g.toml", "--no-progress"], dir.path());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(sums(dir.path())[0], 10.5);
}

#[test]
fn a_panicking_library_plugin_fails_its_node_by_name_and_the_process_survives() {
    let dir = tempfile::tempdir().unwrap();
    let lib = gain_lib().display().to_string();
    std::fs::write(dir.path().join("g.toml"), graph(&lib, "panic_at = 3", "")).unwrap();
    let o = radarflow(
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
    let bad = build(
        "tests/fixtures/bad-abi-plugin/Cargo.toml",
        "radarflow_test_bad_abi",
    );
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("g.toml"),
        graph(&bad.display().to_string(), "", ""),
    )
    .unwrap();
    let o = radarflow(&["check", "g.toml"], dir.path());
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
    let without = radarflow(&["check", "g.toml"], dir.path());
    assert_eq!(
        without.status.code(),
        Some(2),
        "not found without the search path"
    );
    let o = Command::new(env!("CARGO_BIN_EXE_radarflow"))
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
    let bad = build(
        "tests/fixtures/bad-abi-plugin/Cargo.toml",
        "radarflow_test_bad_abi",
    );
    let no_entry = build(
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
        let o = radarflow(&[cmd, "g.toml"], dir.path());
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
        let o = radarflow(&[cmd, "g.toml"], dir.path());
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
