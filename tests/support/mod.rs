//! Helpers shared by the end-to-end tests that run the `radarflow` binary
//! across processes (`tests/processes.rs`, `tests/mixed.rs`).

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// iceoryx2's files are machine-wide: one test at a time, so that the
/// leftover check of one never sees another's live files.
pub static SERIAL: Mutex<()> = Mutex::new(());

pub fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|p| p.into_inner())
}

pub fn radarflow() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_radarflow"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"))
        .env_remove("RUST_LOG")
        .env_remove("RADARFLOW_PLUGIN_PATH");
    c
}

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
