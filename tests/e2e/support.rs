//! Helpers shared by every module of the end-to-end test binary: the
//! `radarflow` binary as a command, graphs run in this process, the result
//! files they write, the out-of-tree plugin builds, and the process and
//! iceoryx2 checks of the multi-process tests.
//!
//! All modules run as threads of one test binary: process-wide state (the
//! machine's iceoryx2 files, one-time builds) is guarded here.

use radarflow_core::executor::{self, NodeOutcome, RunReport, StopSignal};
use radarflow_core::graph::load_graph_str;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output};
use std::sync::{Mutex, MutexGuard, RwLock, RwLockReadGuard, RwLockWriteGuard};
use std::time::{Duration, Instant};

/// iceoryx2's files are machine-wide: one test at a time, so that the
/// leftover check of one never sees another's live files (and a run's
/// clean-up of a killed run's stale files never takes a live run's). Every
/// test that runs a graph in processes mode or with an isolated node takes
/// it, whichever module it is in.
pub static SERIAL: Mutex<()> = Mutex::new(());

/// Held shared by the CPU-heavy work of the other tests (graphs run in this
/// process, see [`run_graph`]; the heaviest `radarflow` runs), exclusively
/// by [`serial`]: the multi-process tests kill children at moments and
/// wait for them with deadlines, and had their binary to themselves before
/// the test binaries were merged.
static HEAVY: RwLock<()> = RwLock::new(());

/// The guard of a multi-process (iceoryx2) test: one at a time, and no
/// heavy work of another test beside it.
pub struct Serial {
    _heavy: RwLockWriteGuard<'static, ()>,
    _serial: MutexGuard<'static, ()>,
}

pub fn serial() -> Serial {
    let serial = SERIAL.lock().unwrap_or_else(|p| p.into_inner());
    Serial {
        _heavy: HEAVY.write().unwrap_or_else(|p| p.into_inner()),
        _serial: serial,
    }
}

/// Taken by CPU-heavy work that may overlap other such work but not a
/// multi-process test (see [`HEAVY`]).
pub fn heavy() -> RwLockReadGuard<'static, ()> {
    HEAVY.read().unwrap_or_else(|p| p.into_inner())
}

/// The `radarflow` binary, run in the workspace root with no `RUST_LOG` and
/// no `RADARFLOW_PLUGIN_PATH` from the caller's environment.
pub fn radarflow() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_radarflow"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"))
        .env_remove("RUST_LOG")
        .env_remove("RADARFLOW_PLUGIN_PATH");
    c
}

/// stdout and stderr of a finished command.
pub fn text(o: &Output) -> (String, String) {
    (
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// Files (not folders) under `dir`, recursively.
pub fn files_under(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let Ok(entries) = std::fs::read_dir(dir) else {
        return out;
    };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            out.extend(files_under(&p));
        } else {
            out.push(p);
        }
    }
    out
}

/// No `iox2_` file in /dev/shm and no file under the iceoryx2 root.
pub fn assert_no_iceoryx_files() {
    let shm: Vec<String> = std::fs::read_dir("/dev/shm")
        .map(|d| {
            d.flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.starts_with("iox2_"))
                .collect()
        })
        .unwrap_or_default();
    assert!(shm.is_empty(), "iceoryx2 files left in /dev/shm: {shm:?}");
    let root = files_under(Path::new("/tmp/iceoryx2"));
    assert!(
        root.is_empty(),
        "iceoryx2 files left in /tmp/iceoryx2: {root:?}"
    );
}

/// The stats lines without their wall-clock stamps.
pub fn without_stamps(text: &str) -> Vec<String> {
    text.lines()
        .map(|l| {
            let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
            v.as_object_mut().unwrap().remove("stamp_ns");
            v.to_string()
        })
        .collect()
}

pub fn sequences(text: &str) -> Vec<u64> {
    text.lines()
        .map(|l| {
            let v: serde_json::Value = serde_json::from_str(l).unwrap();
            v["sequence"].as_u64().unwrap()
        })
        .collect()
}

pub fn wait_timeout(child: &mut Child, limit: Duration) -> std::process::ExitStatus {
    let t0 = Instant::now();
    loop {
        if let Some(s) = child.try_wait().unwrap() {
            return s;
        }
        if t0.elapsed() > limit {
            let _ = child.kill();
            panic!("radarflow did not end within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Waits for `child` (its stderr piped) at most `limit`, reading its stderr
/// meanwhile: its status and stderr, or a panic that shows the stderr of a
/// run that did not end (killed then).
pub fn wait_with_stderr(child: &mut Child, limit: Duration) -> (std::process::ExitStatus, String) {
    let mut pipe = child.stderr.take().expect("stderr piped");
    let reader = std::thread::spawn(move || {
        let mut err = String::new();
        let _ = std::io::Read::read_to_string(&mut pipe, &mut err);
        err
    });
    let t0 = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break Some(s);
        }
        if t0.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let err = reader.join().unwrap();
    match status {
        Some(s) => (s, err),
        None => panic!("radarflow did not end within {limit:?}; its stderr:\n{err}"),
    }
}

pub fn read_pid(dir: &Path, node: &str, limit: Duration) -> i32 {
    let t0 = Instant::now();
    loop {
        if let Ok(s) = std::fs::read_to_string(dir.join(format!("{node}.pid")))
            && let Ok(pid) = s.trim().parse()
        {
            return pid;
        }
        assert!(t0.elapsed() < limit, "no pid file for `{node}`");
        std::thread::sleep(Duration::from_millis(10));
    }
}

pub fn alive(pid: i32) -> bool {
    // A reaped child has no /proc entry (a zombie still has one: not reaped).
    Path::new(&format!("/proc/{pid}")).exists()
}

pub fn signal(pid: i32, sig: &str) {
    let ok = Command::new("kill")
        .args([sig, &pid.to_string()])
        .status()
        .unwrap()
        .success();
    assert!(ok, "kill {sig} {pid}");
}

/// `text` loaded as the graph file `path` with the built-in plugins and run
/// in this process (threads mode), whatever the outcome.
pub fn run_graph(text: &str, path: &Path) -> RunReport {
    let _heavy = heavy();
    let mut registry = radarflow::builtin_registry();
    let g = load_graph_str(text, path, &mut registry, &[]).unwrap_or_else(|e| panic!("{e}"));
    executor::run(&g, StopSignal::new()).unwrap()
}

/// [`run_graph`], which must succeed with every node finished.
pub fn run(text: &str, path: &Path) -> RunReport {
    let report = run_graph(text, path);
    assert!(report.succeeded(), "{report}");
    for n in &report.nodes {
        assert_eq!(n.outcome, NodeOutcome::Finished, "{report}");
    }
    report
}

/// The `rows` of an evaluator's JSON table.
pub fn rows(path: &Path) -> Vec<serde_json::Value> {
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    v["rows"].as_array().unwrap().clone()
}

/// A JSON-lines file (stats-sink's output), each line parsed.
pub fn jsonl(path: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// The shared library `lib` of the out-of-tree crate `manifest` (relative
/// to the workspace root), built with the cargo that runs the tests into
/// `target/out-of-tree` (shared with core's tests), once per test run: the
/// first caller builds, later ones (on any thread) get the same path.
pub fn out_of_tree_lib(manifest: &str, lib: &str) -> PathBuf {
    static BUILT: Mutex<Vec<(String, PathBuf)>> = Mutex::new(Vec::new());
    let mut built = BUILT.lock().unwrap_or_else(|p| p.into_inner());
    if let Some((_, p)) = built.iter().find(|(m, _)| m == manifest) {
        return p.clone();
    }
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
    let path = target.join("debug").join(format!(
        "{}{lib}{}",
        std::env::consts::DLL_PREFIX,
        std::env::consts::DLL_SUFFIX
    ));
    built.push((manifest.to_string(), path.clone()));
    path
}
