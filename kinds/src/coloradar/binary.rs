//! The binary frames decoded from bytes: heatmaps ([`parse_heatmap`]) and
//! LiDAR scans ([`parse_lidar`]), refusing a wrong length or a NaN or
//! infinity ([`first_non_finite`]).
//!
//! ```text
//! <root>/<seq>/cascade/heatmaps/data/heatmap_N.bin   f32 LE [elev][azim][range][2]
//! <root>/<seq>/cascade/adc_samples/data/frame_N.bin  i16 LE [tx][rx][chirp][sample][I/Q] (optional)
//! <root>/<seq>/lidar/pointclouds/lidar_pointcloud_N.bin  f32 rows x y z intensity
//! ```
//!
//! Heatmap element `(e, a, r, c)` sits at `((e * A + a) * R + r) * 2 + c`
//! (c = 0 intensity, c = 1 Doppler).

use super::calibration::HeatmapConfig;
use super::error::FormatError;
use std::path::Path;

/// Decodes the bytes of a heatmap file of `cfg`'s size (f32 LE), refusing a
/// wrong length or a non-finite value: the entry point for reading (or
/// fuzzing) a heatmap from memory.
pub fn parse_heatmap(
    cfg: &HeatmapConfig,
    path: &Path,
    bytes: &[u8],
) -> Result<Vec<f32>, FormatError> {
    if bytes.len() as u64 != cfg.heatmap_bytes() {
        return Err(FormatError::WrongSize {
            path: path.to_path_buf(),
            actual: bytes.len() as u64,
            expected: cfg.size_words(),
        });
    }
    let values: Vec<f32> = bytes
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect();
    match first_non_finite(&values) {
        Some(index) => Err(FormatError::NotFinite {
            path: path.to_path_buf(),
            index,
        }),
        None => Ok(values),
    }
}

/// Decodes the bytes of a LiDAR scan (rows of f32 LE x y z intensity),
/// refusing a length that is not whole rows or a non-finite value.
pub fn parse_lidar(path: &Path, bytes: &[u8]) -> Result<Vec<[f32; 4]>, FormatError> {
    if !bytes.len().is_multiple_of(16) {
        return Err(lidar_size_error(path, bytes.len() as u64));
    }
    let values: Vec<f32> = bytes
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect();
    check_points(path, &values)?;
    Ok(values
        .chunks_exact(4)
        .map(|p| [p[0], p[1], p[2], p[3]])
        .collect())
}

pub(super) fn lidar_size_error(path: &Path, len: u64) -> FormatError {
    FormatError::WrongSize {
        path: path.to_path_buf(),
        actual: len,
        expected: "a multiple of 16 = rows of 4 f32 (x y z intensity)".into(),
    }
}

/// Refuses a scan (x y z intensity rows) holding a NaN or an infinity.
pub(super) fn check_points(path: &Path, values: &[f32]) -> Result<(), FormatError> {
    match first_non_finite(values) {
        Some(i) => Err(FormatError::NotFinitePoint {
            path: path.to_path_buf(),
            point: i / 4,
            column: ["x", "y", "z", "intensity"][i % 4],
        }),
        None => Ok(()),
    }
}

/// Index of the first NaN or infinity. Branch-free per block (so it
/// vectorises); only a bad block is searched element by element.
pub fn first_non_finite(values: &[f32]) -> Option<usize> {
    const BLOCK: usize = 1024;
    for (b, block) in values.chunks(BLOCK).enumerate() {
        let bad = block.iter().fold(0u32, |acc, x| {
            acc | u32::from(x.to_bits() & 0x7f80_0000 == 0x7f80_0000)
        });
        if bad != 0 {
            return block
                .iter()
                .position(|x| !x.is_finite())
                .map(|i| b * BLOCK + i);
        }
    }
    None
}
