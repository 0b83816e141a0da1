//! What the library-plugin tests share: building a plugin crate out of tree.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

/// The repository's root.
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Builds the plugin crate at `manifest` (relative to the repository) into
/// `<target>/out-of-tree` with the cargo running the tests; returns the
/// path of its library `lib_name`.
pub fn build(manifest: &str, lib_name: &str) -> PathBuf {
    let target = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .parent()
        .expect("the target dir above target/tmp")
        .join("out-of-tree");
    let manifest = repo_root().join(manifest);
    let started = Instant::now();
    let status = Command::new(env!("CARGO"))
        .arg("build")
        .arg("--quiet")
        .arg("--manifest-path")
        .arg(&manifest)
        .arg("--target-dir")
        .arg(&target)
        // The outer test build's settings are not the fixture's.
        .env_remove("CARGO_TARGET_DIR")
        .env_remove("RUSTFLAGS")
        .env_remove("CARGO_ENCODED_RUSTFLAGS")
        .status()
        .expect("cargo runs");
    assert!(status.success(), "building {} failed", manifest.display());
    eprintln!(
        "built {} in {:.1} s",
        manifest.display(),
        started.elapsed().as_secs_f64()
    );
    target.join("debug").join(format!(
        "{}{lib_name}{}",
        std::env::consts::DLL_PREFIX,
        std::env::consts::DLL_SUFFIX
    ))
}
