//! A JSON results file that several evaluator nodes, in one graph or in several runs, add
//! rows to: `{"rows": [...]}`, one row per (method, sequence) or whatever key the caller
//! names. Each update holds an exclusive lock on the file while it reads, merges and
//! rewrites it (and while the caller writes what it derives from the rows, such as a
//! Markdown table), so two evaluators finishing at the same moment do not lose each
//! other's rows.
//!
//! An existing file is read only when it is a regular file of at most [`MAX_RESULTS_BYTES`]
//! (an `output` of `/dev/zero` or `/dev/full` would otherwise be read without end), and
//! [`check_writable`] lets a node refuse an unusable output when it is created rather than
//! at the end of its stream.

use serde_json::{Value, json};
use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// Why a results file could not be updated.
#[derive(Debug)]
pub enum ResultsFileError {
    /// The directory could not be created or the file opened, locked, read or written.
    Io {
        /// The file.
        path: PathBuf,
        /// What was being done.
        action: &'static str,
        /// The cause.
        source: std::io::Error,
    },
    /// The file exists but is not a results file (`{"rows": [...]}`); it is left as it is.
    NotAResultsFile {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
    },
}

impl std::fmt::Display for ResultsFileError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Io {
                path,
                action,
                source,
            } => write!(f, "cannot {action} {}: {source}", path.display()),
            Self::NotAResultsFile { path, reason } => write!(
                f,
                "{} is not a results file ({reason}); move it away or choose another output",
                path.display()
            ),
        }
    }
}

impl std::error::Error for ResultsFileError {}

/// Largest existing results file that is read and merged into, bytes (a thousand rows with
/// per-frame details take a few MB).
pub const MAX_RESULTS_BYTES: u64 = 64 << 20;

fn not_regular(path: &Path, t: std::fs::FileType) -> ResultsFileError {
    use std::os::unix::fs::FileTypeExt;
    let kind = if t.is_dir() {
        "a directory"
    } else if t.is_char_device() {
        "a character device"
    } else if t.is_block_device() {
        "a block device"
    } else if t.is_fifo() {
        "a FIFO"
    } else if t.is_socket() {
        "a socket"
    } else {
        "not a file"
    };
    ResultsFileError::NotAResultsFile {
        path: path.to_path_buf(),
        reason: format!("{kind}, not a regular file"),
    }
}

fn too_large(path: &Path, len: u64) -> ResultsFileError {
    ResultsFileError::NotAResultsFile {
        path: path.to_path_buf(),
        reason: format!("{len} bytes, more than the {MAX_RESULTS_BYTES} a results file may hold"),
    }
}

/// Refuses an existing `path` that is not a regular file, before it is opened (opening a
/// device or a FIFO can block or have effects).
fn refuse_non_regular(path: &Path) -> Result<(), ResultsFileError> {
    match std::fs::metadata(path) {
        Ok(m) if !m.is_file() => Err(not_regular(path, m.file_type())),
        _ => Ok(()),
    }
}

/// Reads the rest of an open results file, at most [`MAX_RESULTS_BYTES`] of it.
fn read_bounded(path: &Path, file: &mut File) -> Result<String, ResultsFileError> {
    let meta = file.metadata().map_err(|source| ResultsFileError::Io {
        path: path.to_path_buf(),
        action: "inspect",
        source,
    })?;
    if !meta.is_file() {
        return Err(not_regular(path, meta.file_type()));
    }
    if meta.len() > MAX_RESULTS_BYTES {
        return Err(too_large(path, meta.len()));
    }
    let mut text = String::new();
    Read::take(&mut *file, MAX_RESULTS_BYTES + 1)
        .read_to_string(&mut text)
        .map_err(|source| ResultsFileError::Io {
            path: path.to_path_buf(),
            action: "read",
            source,
        })?;
    if text.len() as u64 > MAX_RESULTS_BYTES {
        return Err(too_large(path, text.len() as u64));
    }
    Ok(text)
}

/// The rows of a results file's text (none when it is empty).
fn rows_of(path: &Path, text: &str) -> Result<Vec<Value>, ResultsFileError> {
    if text.trim().is_empty() {
        return Ok(Vec::new());
    }
    let doc: Value = serde_json::from_str(text).map_err(|e| ResultsFileError::NotAResultsFile {
        path: path.to_path_buf(),
        reason: e.to_string(),
    })?;
    doc.get("rows")
        .and_then(Value::as_array)
        .cloned()
        .ok_or_else(|| ResultsFileError::NotAResultsFile {
            path: path.to_path_buf(),
            reason: "no \"rows\" array".into(),
        })
}

/// Checks, when a node is created, that [`add_row`] will be able to update `path` at the
/// end of its stream: the directory is created and writable, and an existing file is a
/// regular, writable results file within [`MAX_RESULTS_BYTES`] (it is read, not changed).
pub fn check_writable(path: &Path) -> Result<(), ResultsFileError> {
    refuse_non_regular(path)?;
    radarflow_core::output_path::ensure_writable_file(path).map_err(|e| ResultsFileError::Io {
        path: e.path,
        action: e.action,
        source: e.source,
    })?;
    match File::open(path) {
        Ok(mut f) => rows_of(path, &read_bounded(path, &mut f)?).map(|_| ()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(source) => Err(ResultsFileError::Io {
            path: path.to_path_buf(),
            action: "open",
            source,
        }),
    }
}

/// The field marking a row written by a run in which a node failed for good.
pub const RUN_FAILED: &str = "run_failed";

/// Whether `row` was written by a run in which a node failed (see [`RUN_FAILED`]).
pub fn is_from_failed_run(row: &Value) -> bool {
    row.get(RUN_FAILED).and_then(Value::as_bool) == Some(true)
}

/// Adds `row` to the results file at `path` (created with its directories if missing),
/// replacing an earlier row with the same values of the `key` fields, and returns all rows.
///
/// When a node of the calling node's run has failed ([`radarflow_core::executor::run_has_failed`],
/// asked from a plugin's `stop`), the row is marked [`RUN_FAILED`] and does not replace an
/// earlier row of a complete run: a run cut short at frame 2 leaves the good row in place.
/// `derived` runs while the file is still locked, with the rows, to write what depends on
/// them (a table, a plot) consistently with the file.
pub fn add_row<E>(
    path: &Path,
    row: Value,
    key: &[&str],
    derived: impl FnOnce(&[Value]) -> Result<(), E>,
) -> Result<Result<Vec<Value>, E>, ResultsFileError> {
    let io = |action: &'static str| {
        let path = path.to_path_buf();
        move |source| ResultsFileError::Io {
            path,
            action,
            source,
        }
    };
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(io("create the directory of"))?;
    }
    refuse_non_regular(path)?;
    let mut file: File = OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(path)
        .map_err(io("open"))?;
    // Held until `file` is dropped at the end of this function.
    file.lock().map_err(io("lock"))?;
    let text = read_bounded(path, &mut file)?;
    let mut rows = rows_of(path, &text)?;
    let mut row = row;
    let failed = radarflow_core::executor::run_has_failed();
    if failed && let Some(obj) = row.as_object_mut() {
        obj.insert(RUN_FAILED.into(), Value::Bool(true));
    }
    let same = |r: &Value| key.iter().all(|k| r.get(*k) == row.get(*k));
    let earlier = rows.iter().position(same);
    match earlier.map(|i| &mut rows[i]) {
        // A failed run's short row never replaces a complete one.
        Some(r) if failed && !is_from_failed_run(r) => {
            tracing::warn!(
                "{}: a node of this run failed: its row is not written, the earlier complete row is kept",
                path.display()
            );
            return Ok(derived(&rows).map(|()| rows));
        }
        Some(r) => *r = row,
        None => rows.push(row),
    }
    let out = serde_json::to_string_pretty(&json!({ "rows": rows })).map_err(|e| {
        ResultsFileError::NotAResultsFile {
            path: path.to_path_buf(),
            reason: e.to_string(),
        }
    })?;
    file.set_len(0).map_err(io("truncate"))?;
    file.seek(SeekFrom::Start(0)).map_err(io("rewind"))?;
    file.write_all(out.as_bytes()).map_err(io("write"))?;
    file.flush().map_err(io("write"))?;
    Ok(derived(&rows).map(|()| rows))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_are_added_and_replaced_by_key() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("sub/results.json");
        let ok = |_: &[Value]| Ok::<(), ()>(());
        let a = json!({"method": "cfar", "sequence": "h7", "x": 1});
        let b = json!({"method": "net", "sequence": "h7", "x": 2});
        add_row(&p, a, &["method", "sequence"], ok)
            .unwrap()
            .unwrap();
        add_row(&p, b, &["method", "sequence"], ok)
            .unwrap()
            .unwrap();
        let a2 = json!({"method": "cfar", "sequence": "h7", "x": 3});
        let rows = add_row(&p, a2, &["method", "sequence"], ok)
            .unwrap()
            .unwrap();
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[0]["x"], 3);
        let on_disk: Value = serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
        assert_eq!(on_disk["rows"].as_array().unwrap(), &rows);
    }

    #[test]
    fn a_failed_runs_row_never_replaces_a_complete_one() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("results.json");
        let ok = |_: &[Value]| Ok::<(), ()>(());
        let key = ["method", "sequence"];
        let good = json!({"method": "net", "sequence": "h7", "frames": 150});
        add_row(&p, good, &key, ok).unwrap().unwrap();
        let stop = radarflow_core::executor::StopSignal::new();
        let _run = radarflow_core::executor::CurrentRunGuard::new(&stop);
        stop.fail();
        let short = json!({"method": "net", "sequence": "h7", "frames": 2});
        let rows = add_row(&p, short, &key, ok).unwrap().unwrap();
        assert_eq!(rows.len(), 1);
        assert_eq!(rows[0]["frames"], 150, "the complete row is kept");
        // A key with no earlier row gets the failed run's row, marked as such ...
        let other = json!({"method": "net", "sequence": "lab3", "frames": 2});
        let rows = add_row(&p, other, &key, ok).unwrap().unwrap();
        assert_eq!(rows.len(), 2);
        assert!(is_from_failed_run(&rows[1]) && !is_from_failed_run(&rows[0]));
        // ... which a later failed run may replace, and a complete one always does.
        let again = json!({"method": "net", "sequence": "lab3", "frames": 3});
        let rows = add_row(&p, again, &key, ok).unwrap().unwrap();
        assert_eq!(rows[1]["frames"], 3);
        drop(_run);
        let complete = json!({"method": "net", "sequence": "lab3", "frames": 150});
        let rows = add_row(&p, complete, &key, ok).unwrap().unwrap();
        assert_eq!(rows[1]["frames"], 150);
        assert!(!is_from_failed_run(&rows[1]));
    }

    #[test]
    fn concurrent_writers_lose_no_row() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("results.json");
        let table = dir.path().join("table.md");
        std::thread::scope(|s| {
            for i in 0..8 {
                let (p, table) = (&p, &table);
                s.spawn(move || {
                    let row = json!({"method": format!("m{i}"), "sequence": "s"});
                    add_row(p, row, &["method", "sequence"], |rows| {
                        std::fs::write(table, rows.len().to_string())
                    })
                    .unwrap()
                    .unwrap();
                });
            }
        });
        let doc: Value = serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
        assert_eq!(doc["rows"].as_array().unwrap().len(), 8);
        // The last writer's table saw every row.
        assert_eq!(std::fs::read_to_string(&table).unwrap(), "8");
    }

    #[test]
    fn devices_are_refused_and_never_read() {
        // `output = "/dev/full"` was read without end to merge rows.
        for dev in ["/dev/full", "/dev/zero"] {
            let p = Path::new(dev);
            let e = add_row(p, json!({"method": "m"}), &["method"], |_| Ok::<(), ()>(()))
                .unwrap_err()
                .to_string();
            assert_eq!(
                e,
                format!(
                    "{dev} is not a results file (a character device, not a regular file); move it away or choose another output"
                )
            );
            assert_eq!(check_writable(p).unwrap_err().to_string(), e);
        }
        let dir = tempfile::tempdir().unwrap();
        let e = check_writable(dir.path()).unwrap_err().to_string();
        assert!(e.contains("(a directory, not a regular file)"), "{e}");
    }

    #[test]
    fn an_oversized_results_file_is_refused_without_reading_it() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("big.json");
        File::create(&p)
            .unwrap()
            .set_len(MAX_RESULTS_BYTES + 1)
            .unwrap();
        let e = add_row(&p, json!({}), &["method"], |_| Ok::<(), ()>(()))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("(67108865 bytes, more than the 67108864 a results file may hold)"),
            "{e}"
        );
        assert_eq!(std::fs::metadata(&p).unwrap().len(), MAX_RESULTS_BYTES + 1);
        assert_eq!(check_writable(&p).unwrap_err().to_string(), e);
    }

    #[test]
    fn check_writable_accepts_new_and_results_files_and_refuses_foreign_or_unwritable_ones() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("sub/r.json");
        check_writable(&p).unwrap();
        add_row(
            &p,
            json!({"method": "a"}),
            &["method"],
            |_| Ok::<(), ()>(()),
        )
        .unwrap()
        .unwrap();
        check_writable(&p).unwrap();
        std::fs::write(&p, "my notes").unwrap();
        let e = check_writable(&p).unwrap_err().to_string();
        assert!(e.contains("is not a results file"), "{e}");
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "my notes");
        let e = check_writable(Path::new("/proc/radarflow/r.json"))
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("cannot create directory /proc/radarflow"),
            "{e}"
        );
        let plain = dir.path().join("plain");
        std::fs::write(&plain, "x").unwrap();
        let e = check_writable(&plain.join("r.json"))
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("cannot create directory"), "{e}");
    }

    #[test]
    fn a_foreign_file_is_refused_and_kept() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("notes.json");
        std::fs::write(&p, "my notes").unwrap();
        let e = add_row(&p, json!({}), &["method"], |_| Ok::<(), ()>(())).unwrap_err();
        assert!(e.to_string().contains("not a results file"), "{e}");
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "my notes");
    }
}
