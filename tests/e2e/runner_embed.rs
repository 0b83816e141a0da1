//! `radarflow_ipc::Runner` in an embedding program: `examples/embed_runner.rs`
//! builds a graph in code (no graph file) with a plugin of its own
//! (`embed-scale`, which the `radarflow` binary does not have) and runs it
//! in threads, processes and mixed mode; in the last two its node
//! processes are the example itself, serving as its own child.

use crate::support::{jsonl, serial};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

/// The example binary, built once (a no-op when `cargo test` built the
/// examples already; `cargo test --test e2e` does not).
fn embed_runner() -> &'static Path {
    static EXE: OnceLock<PathBuf> = OnceLock::new();
    EXE.get_or_init(|| {
        // .../target/<profile>/deps/e2e-<hash>
        let exe = std::env::current_exe().unwrap();
        let profile_dir = exe.parent().and_then(Path::parent).unwrap().to_path_buf();
        let profile = match profile_dir.file_name().and_then(|n| n.to_str()) {
            Some("debug") | None => "dev".to_string(),
            Some(p) => p.to_string(),
        };
        let status = Command::new(env!("CARGO"))
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .args(["build", "--quiet", "--example", "embed_runner", "--profile"])
            .arg(&profile)
            .env("CARGO_TARGET_DIR", profile_dir.parent().unwrap())
            .status()
            .expect("cargo runs");
        assert!(status.success(), "cargo build --example embed_runner");
        let path = profile_dir.join("examples/embed_runner");
        assert!(path.exists(), "{} was not built", path.display());
        path
    })
}

fn run(mode: &str, out: &Path, pids: &Path, extra: &[&str]) -> Output {
    Command::new(embed_runner())
        .args([mode, out.to_str().unwrap(), "20"])
        .args(extra)
        .env("RADARFLOW_PID_DIR", pids)
        .env_remove("RUST_LOG")
        .env_remove("RADARFLOW_PLUGIN_PATH")
        .output()
        .unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Every frame, in order, went through `embed-scale`: element k of frame n
/// is `3 * (1 + n + 0.5 k)`, so the four elements sum to `12 (1 + n) + 9`.
fn assert_scaled_frames(out: &Path, frames: u64) {
    let lines = jsonl(out);
    assert_eq!(lines.len() as u64, frames, "{lines:?}");
    for (n, l) in lines.iter().enumerate() {
        assert_eq!(l["sequence"], n as u64, "{l}");
        let t = &l["tensors"]["data"];
        let base = 1.0 + n as f64;
        assert_eq!(t["count"], 4, "{l}");
        assert_eq!(t["sum"].as_f64().unwrap(), 12.0 * base + 9.0, "{l}");
        assert_eq!(t["min"].as_f64().unwrap(), 3.0 * base, "{l}");
        assert_eq!(t["max"].as_f64().unwrap(), 3.0 * (base + 1.5), "{l}");
    }
}

fn pid_files(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

#[test]
fn a_graph_built_in_code_runs_in_processes_mode_with_the_embedders_own_plugin() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let (out, pids) = (dir.path().join("out.jsonl"), dir.path().join("pids"));
    std::fs::create_dir(&pids).unwrap();
    let o = run("processes", &out, &pids, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_scaled_frames(&out, 20);
    // Every node was a process of the example (none other has `embed-scale`).
    assert_eq!(pid_files(&pids), ["scale.pid", "sink.pid", "source.pid"]);
}

#[test]
fn a_graph_built_in_code_runs_in_mixed_mode_with_the_embedders_own_plugin() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let (out, pids) = (dir.path().join("out.jsonl"), dir.path().join("pids"));
    std::fs::create_dir(&pids).unwrap();
    let o = run("mixed", &out, &pids, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_scaled_frames(&out, 20);
    // Only the isolated node was a process; source and sink were threads.
    assert_eq!(pid_files(&pids), ["scale.pid"]);
}

#[test]
fn a_graph_built_in_code_runs_in_threads_mode_with_the_same_output() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let (out, pids) = (dir.path().join("out.jsonl"), dir.path().join("pids"));
    std::fs::create_dir(&pids).unwrap();
    let o = run("threads", &out, &pids, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_scaled_frames(&out, 20);
    assert!(pid_files(&pids).is_empty());
}

#[test]
fn node_processes_of_a_program_without_the_plugin_fail_naming_node_and_plugin() {
    // The `radarflow` binary as the child program: it cannot build
    // `embed-scale`, and says so for the node it was started for.
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let (out, pids) = (dir.path().join("out.jsonl"), dir.path().join("pids"));
    std::fs::create_dir(&pids).unwrap();
    let o = run(
        "mixed",
        &out,
        &pids,
        &["--child-program", env!("CARGO_BIN_EXE_radarflow")],
    );
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("error: node `scale`: the graph does not load here"),
        "{err}"
    );
    assert!(err.contains("embed-scale"), "{err}");
}
