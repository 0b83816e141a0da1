//! Drives the real OctoMap (Debian's liboctomap-dev) for the compatibility
//! test and the benchmark: compiles `tests/octomap_compat/compat.cpp` with
//! g++ against it, and exchanges scans and leaves through files.
//!
//! Test support, not part of the library: included by `testsupport/mod.rs`.

use super::synthetic::SyntheticScan;
use radarflow_plugin_occupancy_mapper::key::VoxelKey;
use std::fmt;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The C++ program's source.
pub const COMPAT_SOURCE: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/tests/octomap_compat/compat.cpp"
);

/// Why the reference could not be built or run.
#[derive(Debug)]
pub enum ReferenceError {
    /// g++ or liboctomap is not installed (the reason says which).
    Unavailable(String),
    /// A file could not be written or read.
    Io(std::io::Error),
    /// The program failed or printed something unexpected.
    Failed(String),
}

impl fmt::Display for ReferenceError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ReferenceError::Unavailable(s) => write!(f, "OctoMap reference unavailable: {s}"),
            ReferenceError::Io(e) => write!(f, "OctoMap reference i/o: {e}"),
            ReferenceError::Failed(s) => write!(f, "OctoMap reference failed: {s}"),
        }
    }
}

impl std::error::Error for ReferenceError {}

impl From<std::io::Error> for ReferenceError {
    fn from(e: std::io::Error) -> Self {
        ReferenceError::Io(e)
    }
}

/// The compiled reference program.
#[derive(Clone, Debug)]
pub struct OctomapReference {
    exe: PathBuf,
}

/// A leaf as the reference prints it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReferenceLeaf {
    /// Depth (16: one voxel).
    pub depth: u32,
    /// Lowest voxel key.
    pub key: VoxelKey,
    /// OctoMap's `isNodeOccupied`.
    pub occupied: bool,
    /// Log-odds (printed with 9 significant digits: exact for f32).
    pub log_odds: f32,
}

/// Figures of one reference benchmark run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReferenceBench {
    /// Best wall time over the repeats for all scans, seconds.
    pub seconds: f64,
    /// Scans.
    pub frames: u64,
    /// Points over all scans.
    pub points: u64,
    /// Leaf nodes of the final tree.
    pub leaves: u64,
    /// All nodes of the final tree.
    pub nodes: u64,
    /// OctoMap's `memoryUsage()`, bytes.
    pub memory_bytes: u64,
    /// Known voxels at the finest depth (leaves expanded).
    pub known_voxels: u64,
    /// Of those, occupied.
    pub occupied_voxels: u64,
}

impl OctomapReference {
    /// Compiles the program into `dir` (`-O2`, no `-march`, so f32/f64
    /// arithmetic is not contracted into FMAs).
    pub fn build(dir: &Path) -> Result<OctomapReference, ReferenceError> {
        if !Path::new("/usr/include/octomap/octomap.h").exists() {
            return Err(ReferenceError::Unavailable(
                "/usr/include/octomap/octomap.h not found (apt-get install -y liboctomap-dev g++)"
                    .into(),
            ));
        }
        std::fs::create_dir_all(dir)?;
        let exe = dir.join("octomap_compat");
        let out = Command::new("g++")
            .args(["-O2", "-std=c++17", "-o"])
            .arg(&exe)
            .arg(COMPAT_SOURCE)
            .args(["-loctomap", "-loctomath"])
            .output()
            .map_err(|e| ReferenceError::Unavailable(format!("cannot run g++: {e}")))?;
        if !out.status.success() {
            return Err(ReferenceError::Failed(format!(
                "g++ failed: {}",
                String::from_utf8_lossy(&out.stderr)
            )));
        }
        Ok(OctomapReference { exe })
    }

    fn run(&self, args: &[&std::ffi::OsStr]) -> Result<String, ReferenceError> {
        let out = Command::new(&self.exe).args(args).output()?;
        if !out.status.success() {
            return Err(ReferenceError::Failed(format!(
                "{} {:?}: {}",
                self.exe.display(),
                args,
                String::from_utf8_lossy(&out.stderr)
            )));
        }
        Ok(String::from_utf8_lossy(&out.stdout).into_owned())
    }

    /// The leaves OctoMap reads from a `.bt` file.
    pub fn read_bt_leaves(
        &self,
        bt: &Path,
        scratch: &Path,
    ) -> Result<Vec<ReferenceLeaf>, ReferenceError> {
        let txt = scratch.join("bt_leaves.txt");
        self.run(&["dump-bt".as_ref(), bt.as_os_str(), txt.as_os_str()])?;
        parse_leaves(&std::fs::read_to_string(&txt)?)
    }

    /// The leaves after OctoMap inserts every scan with `insertPointCloud`
    /// (`max_range` `None`: -1, unlimited); OctoMap also writes that map
    /// with `writeBinary` to `scratch/insert_leaves.txt.bt`.
    pub fn insert_leaves(
        &self,
        scans: &Path,
        max_range: Option<f64>,
        scratch: &Path,
    ) -> Result<Vec<ReferenceLeaf>, ReferenceError> {
        let txt = scratch.join("insert_leaves.txt");
        let r = max_range.unwrap_or(-1.0).to_string();
        self.run(&[
            "insert".as_ref(),
            scans.as_os_str(),
            r.as_ref(),
            txt.as_os_str(),
        ])?;
        parse_leaves(&std::fs::read_to_string(&txt)?)
    }

    /// Times OctoMap inserting every scan, best of `repeat` runs.
    pub fn bench(
        &self,
        scans: &Path,
        max_range: Option<f64>,
        repeat: u32,
    ) -> Result<ReferenceBench, ReferenceError> {
        let r = max_range.unwrap_or(-1.0).to_string();
        let n = repeat.to_string();
        let line = self.run(&["bench".as_ref(), scans.as_os_str(), r.as_ref(), n.as_ref()])?;
        let words: Vec<&str> = line.split_whitespace().collect();
        let field = |name: &str| -> Result<f64, ReferenceError> {
            words
                .iter()
                .position(|w| *w == name)
                .and_then(|i| words.get(i + 1))
                .and_then(|v| v.parse::<f64>().ok())
                .ok_or_else(|| ReferenceError::Failed(format!("no `{name}` in {line:?}")))
        };
        Ok(ReferenceBench {
            seconds: field("seconds")?,
            frames: field("frames")? as u64,
            points: field("points")? as u64,
            leaves: field("leaves")? as u64,
            nodes: field("nodes")? as u64,
            memory_bytes: field("memory")? as u64,
            known_voxels: field("known")? as u64,
            occupied_voxels: field("occupied")? as u64,
        })
    }
}

/// Parses the reference's leaf lines.
pub fn parse_leaves(text: &str) -> Result<Vec<ReferenceLeaf>, ReferenceError> {
    text.lines()
        .map(|l| {
            let w: Vec<&str> = l.split_whitespace().collect();
            let bad = || ReferenceError::Failed(format!("bad leaf line {l:?}"));
            if w.len() != 6 {
                return Err(bad());
            }
            let n = |i: usize| w[i].parse::<u32>().map_err(|_| bad());
            let k = |i: usize| w[i].parse::<u16>().map_err(|_| bad());
            Ok(ReferenceLeaf {
                depth: n(0)?,
                key: VoxelKey([k(1)?, k(2)?, k(3)?]),
                occupied: n(4)? == 1,
                log_odds: w[5].parse::<f32>().map_err(|_| bad())?,
            })
        })
        .collect()
}

/// Writes scans in the reference's binary format.
pub fn write_scans(path: &Path, scans: &[SyntheticScan]) -> Result<(), ReferenceError> {
    let mut f = std::io::BufWriter::new(std::fs::File::create(path)?);
    f.write_all(&(scans.len() as u32).to_le_bytes())?;
    for s in scans {
        for c in s.origin {
            f.write_all(&c.to_le_bytes())?;
        }
        f.write_all(&(s.points.len() as u32).to_le_bytes())?;
        for p in &s.points {
            for c in p {
                f.write_all(&c.to_le_bytes())?;
            }
        }
    }
    f.flush()?;
    Ok(())
}
