//! Shared pieces of radarflow's fuzz targets.
//!
//! Every target feeds libFuzzer's bytes to one reader of untrusted input
//! through the library's public API, exactly as the runtime or a tool calls
//! it, and lets any panic escape: a panic, an abort, a hang or a blown memory
//! limit inside library code is a finding, never something the harness
//! catches. Readers that only take a path get the bytes through a file in a
//! per-process scratch folder ([`scratch_file`]), on `/dev/shm` by default.
//!
//! Setting `RADARFLOW_FUZZ_VERBOSE=1` prints each input's outcome (the
//! reader's `Ok` summary or its error message) to stderr: run a target with
//! `-runs=0` over a corpus folder to see what the seeds reach, or over one
//! artifact to read the error a reader gives it.

#![warn(missing_docs)]

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// Environment variable naming the folder under which each fuzz process makes
/// its scratch folder (`fuzz/run.sh` sets it to a fresh folder it removes).
pub const SCRATCH_ENV: &str = "RADARFLOW_FUZZ_TMP";

/// Environment variable that turns on [`report`].
pub const VERBOSE_ENV: &str = "RADARFLOW_FUZZ_VERBOSE";

static SCRATCH: OnceLock<PathBuf> = OnceLock::new();
static VERBOSE: OnceLock<bool> = OnceLock::new();

extern "C" fn remove_scratch() {
    if let Some(dir) = SCRATCH.get() {
        let _ = std::fs::remove_dir_all(dir);
    }
}

/// This process's scratch folder, made on first use and removed when the
/// process exits normally (libFuzzer ends a run with `exit`): under
/// `$RADARFLOW_FUZZ_TMP`, else `/dev/shm` (tmpfs, so per-input files cost no
/// disk I/O), else the system temp folder.
///
/// # Panics
/// If no such folder can be made: a broken machine, not a finding.
pub fn scratch_dir() -> &'static Path {
    SCRATCH.get_or_init(|| {
        let base = std::env::var_os(SCRATCH_ENV)
            .map(PathBuf::from)
            .unwrap_or_else(|| {
                let shm = Path::new("/dev/shm");
                if shm.is_dir() {
                    shm.to_path_buf()
                } else {
                    std::env::temp_dir()
                }
            });
        let dir = base.join(format!("radarflow-fuzz-{}", std::process::id()));
        if let Err(e) = std::fs::create_dir_all(&dir) {
            panic!("harness: cannot make scratch folder {}: {e}", dir.display());
        }
        // SAFETY: `remove_scratch` is an `extern "C" fn()` that touches only
        // a `OnceLock` already set here; registering it has no other effect.
        unsafe {
            libc::atexit(remove_scratch);
        }
        dir
    })
}

/// Writes `bytes` to the file `name` in this process's scratch folder
/// (replacing the previous input's file) and returns its path.
///
/// # Panics
/// If the scratch folder cannot be written (full tmpfs): a harness problem.
pub fn scratch_file(name: &str, bytes: &[u8]) -> PathBuf {
    let path = scratch_dir().join(name);
    write_or_panic(&path, bytes);
    path
}

/// Writes `bytes` to `path`, creating its parent folders.
///
/// # Panics
/// If that fails: the harness cannot do its job, which is not a finding.
pub fn write_or_panic(path: &Path, bytes: &[u8]) {
    if let Some(parent) = path.parent()
        && let Err(e) = std::fs::create_dir_all(parent)
    {
        panic!("harness: cannot make {}: {e}", parent.display());
    }
    if let Err(e) = std::fs::write(path, bytes) {
        panic!("harness: cannot write {}: {e}", path.display());
    }
}

/// Prints a reader's outcome when `RADARFLOW_FUZZ_VERBOSE` is set.
pub fn report(target: &str, outcome: std::fmt::Arguments<'_>) {
    if *VERBOSE.get_or_init(|| std::env::var_os(VERBOSE_ENV).is_some_and(|v| v != "0")) {
        eprintln!("[{target}] {outcome}");
    }
}

/// Splits `data` at each occurrence of `sep` into at most `n` parts (the last
/// part keeps any further separators), padding with empty parts: how targets
/// that feed several files carve one input into them.
pub fn split_parts<'a>(data: &'a [u8], sep: &[u8], n: usize) -> Vec<&'a [u8]> {
    let mut parts = Vec::with_capacity(n);
    let mut rest = data;
    while parts.len() + 1 < n {
        match rest.windows(sep.len()).position(|w| w == sep) {
            Some(i) => {
                parts.push(&rest[..i]);
                rest = &rest[i + sep.len()..];
            }
            None => break,
        }
    }
    parts.push(rest);
    while parts.len() < n {
        parts.push(&[]);
    }
    parts
}

/// The `radarflow` binary's built-in plugins (its `builtin_registry`), less the two
/// learned-depth stages unless the `weights` feature is on: depending on the
/// `radarflow` package itself would build candle for every target. The root
/// package's e2e test `cli::the_fuzz_registry_has_every_built_in_plugin_crate`
/// fails when a plugin crate is added there and not here.
pub fn registry() -> radarflow_core::PluginRegistry {
    let mut r = radarflow_core::PluginRegistry::new();
    radarflow_plugin_affine::register(&mut r);
    radarflow_plugin_cascade_dsp::register(&mut r);
    radarflow_plugin_cfar::register(&mut r);
    radarflow_plugin_coloradar::register(&mut r);
    radarflow_plugin_depth_eval::register(&mut r);
    radarflow_plugin_doppler_velocity::register(&mut r);
    radarflow_plugin_lidar_depth::register(&mut r);
    radarflow_plugin_noisy_odometry::register(&mut r);
    radarflow_plugin_occupancy_mapper::register(&mut r);
    radarflow_plugin_plane_slam::register(&mut r);
    radarflow_plugin_render::register(&mut r);
    radarflow_plugin_sim::register(&mut r);
    radarflow_plugin_stats_sink::register(&mut r);
    radarflow_plugin_tensor_source::register(&mut r);
    radarflow_plugin_trajectory_eval::register(&mut r);
    radarflow_plugin_velocity_eval::register(&mut r);
    #[cfg(feature = "weights")]
    radarflow_plugin_depth_net::register(&mut r);
    r
}

/// The schemas a sample can be laid out by: every output port of every
/// built-in plugin, in registry order (the first byte of a `shm_message`
/// input picks one, modulo their count).
pub fn output_schemas() -> Vec<radarflow_core::message::PortSchema> {
    registry()
        .all()
        .iter()
        .flat_map(|f| f.descriptor().outputs.iter().map(|p| p.schema.clone()))
        .collect()
}

/// Bytes of a [`ShmHeader`] as it lies in a shared-memory sample: its fields
/// in declaration order, little-endian, with no padding (the `repr(C)` layout
/// of the v2 header, whose fields are all naturally aligned).
pub const SHM_HEADER_BYTES: usize = std::mem::size_of::<ShmHeader>();

use radarflow_ipc::transport::{MAX_RANK, MAX_TENSORS, ShmHeader};

/// Little-endian reads from the front of a byte slice; past its end every
/// byte reads as zero.
struct ZeroPadded<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl ZeroPadded<'_> {
    fn array<const N: usize>(&mut self) -> [u8; N] {
        let mut out = [0u8; N];
        for (i, b) in out.iter_mut().enumerate() {
            *b = self.bytes.get(self.at + i).copied().unwrap_or(0);
        }
        self.at += N;
        out
    }
    fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.array())
    }
    fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.array())
    }
}

/// Reads a [`ShmHeader`] from the front of `bytes` (missing bytes read as
/// zero) and returns it with the bytes after it.
pub fn shm_header_from_bytes(bytes: &[u8]) -> (ShmHeader, &[u8]) {
    let mut c = ZeroPadded { bytes, at: 0 };
    let mut h = ShmHeader::empty(c.u64());
    h.edge_seq = c.u64();
    h.sequence = c.u64();
    h.stamp_ns = c.u64();
    h.origin_ns = c.u64();
    h.frame_id = c.array();
    h.flags = c.u32();
    h.tensors = c.u32();
    for r in h.ranks.iter_mut() {
        *r = c.u32();
    }
    for shape in h.shapes.iter_mut() {
        for d in shape.iter_mut() {
            *d = c.u64();
        }
    }
    debug_assert_eq!(c.at, SHM_HEADER_BYTES);
    (h, bytes.get(SHM_HEADER_BYTES..).unwrap_or(&[]))
}

/// The bytes [`shm_header_from_bytes`] reads back to `h` (for seeds).
pub fn shm_header_to_bytes(h: &ShmHeader) -> Vec<u8> {
    let mut v = Vec::with_capacity(SHM_HEADER_BYTES);
    for x in [
        h.schema_hash,
        h.edge_seq,
        h.sequence,
        h.stamp_ns,
        h.origin_ns,
    ] {
        v.extend_from_slice(&x.to_le_bytes());
    }
    v.extend_from_slice(&h.frame_id);
    v.extend_from_slice(&h.flags.to_le_bytes());
    v.extend_from_slice(&h.tensors.to_le_bytes());
    for r in &h.ranks {
        v.extend_from_slice(&r.to_le_bytes());
    }
    for shape in &h.shapes {
        for d in shape {
            v.extend_from_slice(&d.to_le_bytes());
        }
    }
    v
}

const _: () =
    assert!(SHM_HEADER_BYTES == 5 * 8 + 32 + 2 * 4 + MAX_TENSORS * 4 + MAX_TENSORS * MAX_RANK * 8);

#[cfg(test)]
mod tests {
    use super::split_parts;

    #[test]
    fn parts_are_split_at_separators_and_padded() {
        let p = split_parts(b"a--b--c--d", b"--", 3);
        assert_eq!(p, [&b"a"[..], b"b", b"c--d"]);
        let p = split_parts(b"a", b"--", 3);
        assert_eq!(p, [&b"a"[..], b"", b""]);
    }
}
