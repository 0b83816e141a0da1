//! A JSON results file that several evaluator nodes, in one graph or in several runs, add
//! rows to: `{"rows": [...]}`, one row per (method, sequence) or whatever key the caller
//! names. Each update holds an exclusive lock on the file while it reads, merges and
//! rewrites it (and while the caller writes what it derives from the rows, such as a
//! Markdown table), so two evaluators finishing at the same moment do not lose each
//! other's rows.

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

/// Adds `row` to the results file at `path` (created with its directories if missing),
/// replacing an earlier row with the same values of the `key` fields, and returns all rows.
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
    let mut file: File = OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(path)
        .map_err(io("open"))?;
    // Held until `file` is dropped at the end of this function.
    file.lock().map_err(io("lock"))?;
    let mut text = String::new();
    file.read_to_string(&mut text).map_err(io("read"))?;
    let mut rows = if text.trim().is_empty() {
        Vec::new()
    } else {
        let doc: Value =
            serde_json::from_str(&text).map_err(|e| ResultsFileError::NotAResultsFile {
                path: path.to_path_buf(),
                reason: e.to_string(),
            })?;
        doc.get("rows")
            .and_then(Value::as_array)
            .cloned()
            .ok_or_else(|| ResultsFileError::NotAResultsFile {
                path: path.to_path_buf(),
                reason: "no \"rows\" array".into(),
            })?
    };
    let same = |r: &Value| key.iter().all(|k| r.get(*k) == row.get(*k));
    match rows.iter_mut().find(|r| same(r)) {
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
    fn a_foreign_file_is_refused_and_kept() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("notes.json");
        std::fs::write(&p, "my notes").unwrap();
        let e = add_row(&p, json!({}), &["method"], |_| Ok::<(), ()>(())).unwrap_err();
        assert!(e.to_string().contains("not a results file"), "{e}");
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "my notes");
    }
}
