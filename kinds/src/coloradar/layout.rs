//! Where things are inside a sequence folder: the paths ([`seq_paths`]),
//! the numbered file names, and the count of a folder of numbered files
//! (numbered 0..n without gaps).
//!
//! ```text
//! <seq>/cascade/heatmaps/data/heatmap_N.bin
//! <seq>/cascade/heatmaps/timestamps.txt
//! <seq>/cascade/adc_samples/data/frame_N.bin   (optional)
//! <seq>/cascade/adc_samples/timestamps.txt
//! <seq>/lidar/pointclouds/lidar_pointcloud_N.bin
//! <seq>/lidar/timestamps.txt
//! <seq>/groundtruth/groundtruth_poses.txt
//! <seq>/groundtruth/timestamps.txt
//! <seq>/imu/imu_data.txt
//! <seq>/imu/timestamps.txt
//! ```

use super::error::{FormatError, io_err};
use std::fs;
use std::path::Path;

/// Paths inside a sequence folder.
pub mod seq_paths {
    /// Heatmap files.
    pub const HEATMAP_DIR: &str = "cascade/heatmaps/data";
    /// Heatmap stamps.
    pub const HEATMAP_STAMPS: &str = "cascade/heatmaps/timestamps.txt";
    /// Raw ADC frames.
    pub const ADC_DIR: &str = "cascade/adc_samples/data";
    /// Raw ADC stamps.
    pub const ADC_STAMPS: &str = "cascade/adc_samples/timestamps.txt";
    /// LiDAR scans.
    pub const LIDAR_DIR: &str = "lidar/pointclouds";
    /// LiDAR stamps.
    pub const LIDAR_STAMPS: &str = "lidar/timestamps.txt";
    /// Ground-truth poses.
    pub const GT_POSES: &str = "groundtruth/groundtruth_poses.txt";
    /// Ground-truth stamps.
    pub const GT_STAMPS: &str = "groundtruth/timestamps.txt";
    /// IMU samples.
    pub const IMU_DATA: &str = "imu/imu_data.txt";
    /// IMU stamps.
    pub const IMU_STAMPS: &str = "imu/timestamps.txt";
}

/// `heatmap_N.bin`.
pub fn heatmap_name(n: usize) -> String {
    format!("heatmap_{n}.bin")
}

/// `lidar_pointcloud_N.bin`.
pub fn lidar_name(n: usize) -> String {
    format!("lidar_pointcloud_{n}.bin")
}

/// `frame_N.bin`.
pub fn adc_name(n: usize) -> String {
    format!("frame_{n}.bin")
}

/// Counts `prefix{0..}suffix` files in `dir`, requiring them to be numbered
/// 0..n without gaps.
pub fn count_numbered(dir: &Path, prefix: &str, suffix: &str) -> Result<usize, FormatError> {
    if !dir.is_dir() {
        return Err(FormatError::Missing {
            path: dir.to_path_buf(),
            what: format!("a folder of {prefix}N{suffix} files"),
        });
    }
    let mut numbers = Vec::new();
    for entry in fs::read_dir(dir).map_err(io_err(dir))? {
        let name = entry.map_err(io_err(dir))?.file_name();
        let name = name.to_string_lossy();
        if let Some(n) = name
            .strip_prefix(prefix)
            .and_then(|r| r.strip_suffix(suffix))
            .and_then(|n| n.parse::<usize>().ok())
        {
            numbers.push(n);
        }
    }
    numbers.sort_unstable();
    for (i, n) in numbers.iter().enumerate() {
        if *n != i {
            return Err(FormatError::Missing {
                path: dir.join(format!("{prefix}{i}{suffix}")),
                what: format!("files numbered 0..{} without gaps", numbers.len()),
            });
        }
    }
    Ok(numbers.len())
}
