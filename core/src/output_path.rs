//! Checking at start that a node can write where its params say it will.
//!
//! An evaluator or a mapper that learns at end of stream that its output directory is
//! read-only, under `/proc`, or below a regular file has thrown away the whole run's
//! work. Every node that writes files calls one of these in `new`, so the run fails at
//! once, naming the path and the operating system's reason.
//!
//! The probe really creates (and removes) a file: permission bits alone do not say
//! whether a directory is writable (read-only mounts, `/proc`, ACLs, a full disk).

use std::fs::OpenOptions;
use std::path::{Path, PathBuf};

/// Why an output path cannot be written.
#[derive(Debug)]
pub struct OutputPathError {
    /// The path the node was asked to write.
    pub path: PathBuf,
    /// What was being tried (`create directory`, `write in`, ...).
    pub action: &'static str,
    /// The operating system's reason.
    pub source: std::io::Error,
}

impl std::fmt::Display for OutputPathError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "cannot {} {}: {}",
            self.action,
            self.path.display(),
            self.source
        )
    }
}

impl std::error::Error for OutputPathError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        Some(&self.source)
    }
}

impl From<OutputPathError> for crate::PluginError {
    fn from(e: OutputPathError) -> Self {
        crate::PluginError::new(e.to_string())
    }
}

/// Creates `dir` (with its parents) if needed and proves that a file can be created in it.
pub fn ensure_writable_dir(dir: &Path) -> Result<(), OutputPathError> {
    std::fs::create_dir_all(dir).map_err(|source| OutputPathError {
        path: dir.to_path_buf(),
        action: "create directory",
        source,
    })?;
    // Unique per call: the nodes of one process probe the same folder at once.
    static PROBES: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = PROBES.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let probe = dir.join(format!(".radarflow-write-probe-{}-{n}", std::process::id()));
    OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&probe)
        .map_err(|source| OutputPathError {
            path: dir.to_path_buf(),
            action: "write in",
            source,
        })?;
    // The probe proved the point; failing to remove it is not worth failing the run.
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

/// Proves that `file` can be written later: its directory is created and writable, and
/// the file itself, if it already exists, is a regular file that can be opened for writing
/// (it is not changed).
pub fn ensure_writable_file(file: &Path) -> Result<(), OutputPathError> {
    if let Some(dir) = file.parent().filter(|d| !d.as_os_str().is_empty()) {
        ensure_writable_dir(dir)?;
    }
    if file.is_dir() {
        return Err(OutputPathError {
            path: file.to_path_buf(),
            action: "write",
            source: std::io::Error::new(std::io::ErrorKind::IsADirectory, "it is a directory"),
        });
    }
    if file.exists() {
        // A device or a pipe (`/dev/full`, a FIFO) would take the run's work and lose
        // it at the end: outputs are files.
        if !file.metadata().is_ok_and(|m| m.is_file()) {
            return Err(OutputPathError {
                path: file.to_path_buf(),
                action: "write",
                source: std::io::Error::new(
                    std::io::ErrorKind::InvalidInput,
                    "it exists and is not a regular file",
                ),
            });
        }
        OpenOptions::new()
            .append(true)
            .open(file)
            .map_err(|source| OutputPathError {
                path: file.to_path_buf(),
                action: "write",
                source,
            })?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_fresh_directory_is_created_and_accepted() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("a/b/c");
        ensure_writable_dir(&dir).unwrap();
        assert!(dir.is_dir());
        assert_eq!(
            std::fs::read_dir(&dir).unwrap().count(),
            0,
            "probe left behind"
        );
        ensure_writable_file(&tmp.path().join("x/out.json")).unwrap();
    }

    #[test]
    fn nodes_probing_one_folder_at_once_all_succeed() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("shared");
        std::thread::scope(|s| {
            for _ in 0..8 {
                s.spawn(|| {
                    for _ in 0..50 {
                        ensure_writable_dir(&dir).unwrap();
                    }
                });
            }
        });
        assert_eq!(
            std::fs::read_dir(&dir).unwrap().count(),
            0,
            "probes left behind"
        );
    }

    #[test]
    fn a_parent_that_is_a_file_and_proc_are_refused_with_the_path() {
        let tmp = tempfile::tempdir().unwrap();
        let file = tmp.path().join("plain");
        std::fs::write(&file, b"x").unwrap();
        let e = ensure_writable_dir(&file.join("sub")).unwrap_err();
        assert!(e.to_string().contains("plain/sub"), "{e}");
        let e = ensure_writable_file(&file.join("out.json")).unwrap_err();
        assert!(e.to_string().contains("plain"), "{e}");
        let e = ensure_writable_dir(Path::new("/proc/radarflow-out")).unwrap_err();
        assert!(e.to_string().contains("/proc/radarflow-out"), "{e}");
        let e = ensure_writable_file(tmp.path()).unwrap_err();
        assert!(e.to_string().contains("directory"), "{e}");
        let e = ensure_writable_file(Path::new("/dev/full")).unwrap_err();
        assert!(e.to_string().contains("/dev/full"), "{e}");
        assert!(e.to_string().contains("not a regular file"), "{e}");
    }

    #[test]
    fn a_read_only_directory_is_refused_unless_root() {
        use std::os::unix::fs::PermissionsExt;
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("ro");
        std::fs::create_dir(&dir).unwrap();
        std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o555)).unwrap();
        let r = ensure_writable_dir(&dir);
        // root writes anywhere: the probe then rightly succeeds.
        // SAFETY: geteuid has no preconditions and cannot fail.
        let root = unsafe { libc::geteuid() } == 0;
        assert_eq!(r.is_ok(), root, "{r:?}");
        std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o755)).unwrap();
    }
}
