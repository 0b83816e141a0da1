//! [`SequenceWriter`]: writes a sequence folder in the ColoRadar layout,
//! frame by frame (heatmaps, LiDAR scans, raw ADC frames, ground-truth
//! poses, IMU samples), each with its stamp.
//!
//! ```text
//! <seq>/cascade/heatmaps/data/heatmap_N.bin        + cascade/heatmaps/timestamps.txt
//! <seq>/cascade/adc_samples/data/frame_N.bin       + cascade/adc_samples/timestamps.txt (on the first ADC frame)
//! <seq>/lidar/pointclouds/lidar_pointcloud_N.bin   + lidar/timestamps.txt
//! <seq>/groundtruth/groundtruth_poses.txt          + groundtruth/timestamps.txt
//! <seq>/imu/imu_data.txt                           + imu/timestamps.txt
//! ```
//!
//! Stamps are written as seconds with 9 decimals; binary files as the
//! host's (little-endian) bytes.

use super::calibration::{Calibration, HeatmapConfig, WaveformConfig};
use super::layout::{adc_name, heatmap_name, lidar_name, seq_paths};
use super::stamps::format_stamp;
use super::text::join;
use crate::pose::Pose;
use std::fs::{self, File};
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

/// Writes a sequence folder in the ColoRadar layout.
///
/// Stamps are nanoseconds; they are written as seconds with 9 decimals.
pub struct SequenceWriter {
    dir: PathBuf,
    heatmap_len: usize,
    adc_len: usize,
    heatmaps: usize,
    lidars: usize,
    adcs: usize,
    heat_stamps: BufWriter<File>,
    lidar_stamps: BufWriter<File>,
    gt_stamps: BufWriter<File>,
    gt_poses: BufWriter<File>,
    imu_stamps: BufWriter<File>,
    imu_data: BufWriter<File>,
    adc_stamps: Option<BufWriter<File>>,
}

fn create(path: PathBuf) -> io::Result<BufWriter<File>> {
    Ok(BufWriter::new(File::create(path)?))
}

impl SequenceWriter {
    /// Creates the folders of a sequence with MMWCAS sizes (32 x 128 x 128
    /// heatmaps, 12 x 16 x 16 x 256 ADC frames).
    pub fn create(seq_dir: &Path) -> io::Result<SequenceWriter> {
        let c = Calibration::mmwcas_default();
        Self::create_with(seq_dir, &c.heatmap, &c.waveform)
    }

    /// Creates the folders of a sequence with the given sizes.
    pub fn create_with(
        seq_dir: &Path,
        heatmap: &HeatmapConfig,
        waveform: &WaveformConfig,
    ) -> io::Result<SequenceWriter> {
        use seq_paths::*;
        for d in [HEATMAP_DIR, LIDAR_DIR, "groundtruth", "imu"] {
            fs::create_dir_all(seq_dir.join(d))?;
        }
        Ok(SequenceWriter {
            dir: seq_dir.to_path_buf(),
            heatmap_len: heatmap.heatmap_len(),
            adc_len: waveform.adc_len(),
            heatmaps: 0,
            lidars: 0,
            adcs: 0,
            heat_stamps: create(seq_dir.join(HEATMAP_STAMPS))?,
            lidar_stamps: create(seq_dir.join(LIDAR_STAMPS))?,
            gt_stamps: create(seq_dir.join(GT_STAMPS))?,
            gt_poses: create(seq_dir.join(GT_POSES))?,
            imu_stamps: create(seq_dir.join(IMU_STAMPS))?,
            imu_data: create(seq_dir.join(IMU_DATA))?,
            adc_stamps: None,
        })
    }

    /// The sequence folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Appends heatmap `N` (f32 [elev][azim][range][2]).
    pub fn write_heatmap(&mut self, stamp_ns: u64, heat: &[f32]) -> io::Result<()> {
        if heat.len() != self.heatmap_len {
            return Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                format!(
                    "heatmap has {} values, expected {}",
                    heat.len(),
                    self.heatmap_len
                ),
            ));
        }
        let path = self
            .dir
            .join(seq_paths::HEATMAP_DIR)
            .join(heatmap_name(self.heatmaps));
        write_le(&path, bytemuck::cast_slice(heat))?;
        writeln!(self.heat_stamps, "{}", format_stamp(stamp_ns))?;
        self.heatmaps += 1;
        Ok(())
    }

    /// Appends LiDAR scan `N` (rows x y z intensity, LiDAR frame).
    pub fn write_lidar(&mut self, stamp_ns: u64, points: &[[f32; 4]]) -> io::Result<()> {
        let path = self
            .dir
            .join(seq_paths::LIDAR_DIR)
            .join(lidar_name(self.lidars));
        write_le(&path, bytemuck::cast_slice(points))?;
        writeln!(self.lidar_stamps, "{}", format_stamp(stamp_ns))?;
        self.lidars += 1;
        Ok(())
    }

    /// Appends a ground-truth pose (base in world).
    pub fn write_pose(&mut self, stamp_ns: u64, pose: &Pose) -> io::Result<()> {
        writeln!(
            self.gt_poses,
            "{} {}",
            join(&pose.translation),
            join(&pose.rotation)
        )?;
        writeln!(self.gt_stamps, "{}", format_stamp(stamp_ns))
    }

    /// Appends an IMU sample (m/s^2, rad/s).
    pub fn write_imu(&mut self, stamp_ns: u64, accel: [f64; 3], gyro: [f64; 3]) -> io::Result<()> {
        writeln!(self.imu_data, "{} {}", join(&accel), join(&gyro))?;
        writeln!(self.imu_stamps, "{}", format_stamp(stamp_ns))
    }

    /// Appends raw ADC frame `N` (i16 [tx][rx][chirp][sample][I/Q]).
    pub fn write_adc(&mut self, stamp_ns: u64, adc: &[i16]) -> io::Result<()> {
        if adc.len() != self.adc_len {
            return Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                format!(
                    "ADC frame has {} values, expected {}",
                    adc.len(),
                    self.adc_len
                ),
            ));
        }
        if self.adc_stamps.is_none() {
            fs::create_dir_all(self.dir.join(seq_paths::ADC_DIR))?;
            self.adc_stamps = Some(create(self.dir.join(seq_paths::ADC_STAMPS))?);
        }
        let path = self.dir.join(seq_paths::ADC_DIR).join(adc_name(self.adcs));
        write_le(&path, bytemuck::cast_slice(adc))?;
        if let Some(s) = self.adc_stamps.as_mut() {
            writeln!(s, "{}", format_stamp(stamp_ns))?;
        }
        self.adcs += 1;
        Ok(())
    }

    /// Flushes every file.
    pub fn finish(mut self) -> io::Result<()> {
        self.heat_stamps.flush()?;
        self.lidar_stamps.flush()?;
        self.gt_stamps.flush()?;
        self.gt_poses.flush()?;
        self.imu_stamps.flush()?;
        self.imu_data.flush()?;
        if let Some(s) = self.adc_stamps.as_mut() {
            s.flush()?;
        }
        Ok(())
    }
}

/// Writes bytes that are already little-endian on this (little-endian) host.
fn write_le(path: &Path, bytes: &[u8]) -> io::Result<()> {
    #[cfg(target_endian = "big")]
    compile_error!("the ColoRadar writer assumes a little-endian host");
    fs::write(path, bytes)
}
