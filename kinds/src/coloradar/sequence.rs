//! [`Sequence`]: a sequence folder opened and validated (its calibration,
//! every stamp, pose and IMU sample in memory, every binary file checked for
//! size), then read frame by frame.
//!
//! ```text
//! <root>/calib/...                                    the calibration (default: <seq>/../calib)
//! <root>/<seq>/cascade/heatmaps/data/heatmap_N.bin   f32 LE [elev][azim][range][2]
//! <root>/<seq>/cascade/heatmaps/timestamps.txt       one stamp (seconds) per line
//! <root>/<seq>/cascade/adc_samples/data/frame_N.bin  i16 LE [tx][rx][chirp][sample][I/Q] (optional)
//! <root>/<seq>/lidar/pointclouds/lidar_pointcloud_N.bin  f32 rows x y z intensity
//! <root>/<seq>/lidar/timestamps.txt
//! <root>/<seq>/groundtruth/groundtruth_poses.txt     "x y z qx qy qz qw" (base in world)
//! <root>/<seq>/groundtruth/timestamps.txt
//! <root>/<seq>/imu/imu_data.txt                      "ax ay az gx gy gz"
//! <root>/<seq>/imu/timestamps.txt
//! ```

use super::binary::{check_points, first_non_finite, lidar_size_error};
use super::calibration::Calibration;
use super::error::{FormatError, io_err};
use super::layout::{adc_name, count_numbered, heatmap_name, lidar_name, seq_paths};
use super::rows::{parse_imu, parse_poses};
use super::stamps::{interpolate_pose, read_stamps};
use super::text::read_text;
use crate::pose::Pose;
use std::fs::{self, File};
use std::io;
use std::path::{Path, PathBuf};

/// A validated sequence folder: every stamp, pose and IMU sample in memory,
/// the binary files checked for size (their contents are read per frame).
#[derive(Clone, Debug)]
pub struct Sequence {
    /// The sequence folder.
    pub dir: PathBuf,
    /// Its calibration.
    pub calib: Calibration,
    /// Stamp of each heatmap, ns.
    pub radar_stamps: Vec<u64>,
    /// Stamp of each LiDAR scan, ns.
    pub lidar_stamps: Vec<u64>,
    /// Points in each LiDAR scan.
    pub lidar_points: Vec<usize>,
    /// Ground-truth stamps, ns.
    pub gt_stamps: Vec<u64>,
    /// Ground-truth poses T_world<-base.
    pub gt_poses: Vec<Pose>,
    /// IMU stamps, ns.
    pub imu_stamps: Vec<u64>,
    /// IMU samples: ax ay az gx gy gz.
    pub imu: Vec<[f64; 6]>,
    /// Stamps of the raw ADC frames (empty when the sequence has none).
    pub adc_stamps: Vec<u64>,
}

fn file_len(path: &Path) -> Result<u64, FormatError> {
    fs::metadata(path).map(|m| m.len()).map_err(io_err(path))
}

fn check_counts(
    data: PathBuf,
    data_count: usize,
    stamps: PathBuf,
    stamp_count: usize,
) -> Result<(), FormatError> {
    if data_count != stamp_count {
        return Err(FormatError::CountMismatch {
            data,
            data_count,
            stamps,
            stamp_count,
        });
    }
    Ok(())
}

fn check_ascending(path: &Path, stamps: &[u64]) -> Result<(), FormatError> {
    if let Some(i) = stamps.windows(2).position(|w| w[1] < w[0]) {
        return Err(FormatError::Parse {
            path: path.to_path_buf(),
            line: i + 2,
            message: "timestamps must not decrease".into(),
        });
    }
    Ok(())
}

impl Sequence {
    /// Opens and validates `seq_dir`; calibration from `calib_dir`, or
    /// `<seq_dir>/../calib` when `None`.
    pub fn open(seq_dir: &Path, calib_dir: Option<&Path>) -> Result<Sequence, FormatError> {
        use seq_paths::*;
        if !seq_dir.is_dir() {
            return Err(FormatError::Missing {
                path: seq_dir.to_path_buf(),
                what: "a ColoRadar sequence folder (cascade/, lidar/, groundtruth/, imu/)".into(),
            });
        }
        let calib_dir = match calib_dir {
            Some(c) => c.to_path_buf(),
            None => seq_dir.join("..").join("calib"),
        };
        let calib = Calibration::load(&calib_dir)?;
        let p = |rel: &str| seq_dir.join(rel);

        // Heatmaps.
        let heat_dir = p(HEATMAP_DIR);
        let n = count_numbered(&heat_dir, "heatmap_", ".bin")?;
        let radar_stamps = read_stamps(&p(HEATMAP_STAMPS))?;
        check_ascending(&p(HEATMAP_STAMPS), &radar_stamps)?;
        check_counts(heat_dir.clone(), n, p(HEATMAP_STAMPS), radar_stamps.len())?;
        let want = calib.heatmap.heatmap_bytes();
        for i in 0..n {
            let f = heat_dir.join(heatmap_name(i));
            let len = file_len(&f)?;
            if len != want {
                return Err(FormatError::WrongSize {
                    path: f,
                    actual: len,
                    expected: calib.heatmap.size_words(),
                });
            }
        }

        // LiDAR.
        let lidar_dir = p(LIDAR_DIR);
        let nl = count_numbered(&lidar_dir, "lidar_pointcloud_", ".bin")?;
        let lidar_stamps = read_stamps(&p(LIDAR_STAMPS))?;
        check_ascending(&p(LIDAR_STAMPS), &lidar_stamps)?;
        check_counts(lidar_dir.clone(), nl, p(LIDAR_STAMPS), lidar_stamps.len())?;
        let mut lidar_points = Vec::with_capacity(nl);
        for i in 0..nl {
            let f = lidar_dir.join(lidar_name(i));
            let len = file_len(&f)?;
            if len % 16 != 0 {
                return Err(lidar_size_error(&f, len));
            }
            lidar_points.push((len / 16) as usize);
        }

        // Ground truth.
        let gt_stamps = read_stamps(&p(GT_STAMPS))?;
        check_ascending(&p(GT_STAMPS), &gt_stamps)?;
        let gt_poses = parse_poses(
            &p(GT_POSES),
            &read_text(&p(GT_POSES), "\"x y z qx qy qz qw\" lines")?,
        )?;
        check_counts(p(GT_POSES), gt_poses.len(), p(GT_STAMPS), gt_stamps.len())?;
        if gt_poses.is_empty() {
            return Err(FormatError::Parse {
                path: p(GT_POSES),
                line: 0,
                message: "no poses, expected at least one \"x y z qx qy qz qw\" line".into(),
            });
        }

        // IMU.
        let imu_stamps = read_stamps(&p(IMU_STAMPS))?;
        check_ascending(&p(IMU_STAMPS), &imu_stamps)?;
        let imu = parse_imu(
            &p(IMU_DATA),
            &read_text(&p(IMU_DATA), "\"ax ay az gx gy gz\" lines")?,
        )?;
        check_counts(p(IMU_DATA), imu.len(), p(IMU_STAMPS), imu_stamps.len())?;
        if imu.is_empty() {
            return Err(FormatError::Parse {
                path: p(IMU_DATA),
                line: 0,
                message: "no IMU samples, expected at least one \"ax ay az gx gy gz\" line".into(),
            });
        }

        // Raw ADC, optional.
        let adc_dir = p(ADC_DIR);
        let adc_stamps = if adc_dir.is_dir() {
            let na = count_numbered(&adc_dir, "frame_", ".bin")?;
            let stamps = read_stamps(&p(ADC_STAMPS))?;
            check_counts(adc_dir.clone(), na, p(ADC_STAMPS), stamps.len())?;
            let want = calib.waveform.adc_len() as u64 * 2;
            for i in 0..na {
                let f = adc_dir.join(adc_name(i));
                let len = file_len(&f)?;
                if len != want {
                    let w = &calib.waveform;
                    return Err(FormatError::WrongSize {
                        path: f,
                        actual: len,
                        expected: format!(
                            "{want} = {} x {} x {} x {} x 2 i16",
                            w.num_tx, w.num_rx, w.num_chirps_per_frame, w.num_adc_samples_per_chirp
                        ),
                    });
                }
            }
            stamps
        } else {
            Vec::new()
        };

        Ok(Sequence {
            dir: seq_dir.to_path_buf(),
            calib,
            radar_stamps,
            lidar_stamps,
            lidar_points,
            gt_stamps,
            gt_poses,
            imu_stamps,
            imu,
            adc_stamps,
        })
    }

    /// Number of radar frames.
    pub fn frames(&self) -> usize {
        self.radar_stamps.len()
    }

    /// Path of heatmap `n`.
    pub fn heatmap_path(&self, n: usize) -> PathBuf {
        self.dir.join(seq_paths::HEATMAP_DIR).join(heatmap_name(n))
    }

    /// Path of LiDAR scan `n`.
    pub fn lidar_path(&self, n: usize) -> PathBuf {
        self.dir.join(seq_paths::LIDAR_DIR).join(lidar_name(n))
    }

    /// Path of raw ADC frame `n`.
    pub fn adc_path(&self, n: usize) -> PathBuf {
        self.dir.join(seq_paths::ADC_DIR).join(adc_name(n))
    }

    /// Reads elevation rows `elev` of heatmap `n` straight into `out` (one
    /// seek and one `read_exact`, no intermediate buffer), then checks that
    /// every value is finite.
    pub fn read_heatmap_into(
        &self,
        n: usize,
        elev: std::ops::Range<usize>,
        out: &mut [f32],
    ) -> Result<(), FormatError> {
        use std::io::{Read, Seek, SeekFrom};
        let h = &self.calib.heatmap;
        let slab = h.num_azimuth_bins * h.num_range_bins * 2;
        let path = self.heatmap_path(n);
        assert!(elev.end <= h.num_elevation_bins && out.len() == elev.len() * slab);
        let mut f = File::open(&path).map_err(io_err(&path))?;
        f.seek(SeekFrom::Start((elev.start * slab * 4) as u64))
            .map_err(io_err(&path))?;
        f.read_exact(bytemuck::cast_slice_mut(out))
            .map_err(|e| match e.kind() {
                io::ErrorKind::UnexpectedEof => FormatError::WrongSize {
                    path: path.clone(),
                    actual: file_len(&path).unwrap_or(0),
                    expected: h.size_words(),
                },
                _ => FormatError::Io {
                    path: path.clone(),
                    error: e,
                },
            })?;
        #[cfg(target_endian = "big")]
        compile_error!("the ColoRadar reader assumes a little-endian host");
        if let Some(i) = first_non_finite(out) {
            return Err(FormatError::NotFinite {
                path,
                index: elev.start * slab + i,
            });
        }
        Ok(())
    }

    /// Reads a whole heatmap into a new vector.
    pub fn read_heatmap(&self, n: usize) -> Result<Vec<f32>, FormatError> {
        let mut v = vec![0f32; self.calib.heatmap.heatmap_len()];
        self.read_heatmap_into(n, 0..self.calib.heatmap.num_elevation_bins, &mut v)?;
        Ok(v)
    }

    /// Reads LiDAR scan `n` (LiDAR frame) into `out`, which must hold
    /// `lidar_points[n] * 4` values; a NaN or infinite value is refused,
    /// naming the file and the point.
    pub fn read_lidar_into(&self, n: usize, out: &mut [f32]) -> Result<(), FormatError> {
        use std::io::Read;
        let path = self.lidar_path(n);
        let mut f = File::open(&path).map_err(io_err(&path))?;
        f.read_exact(bytemuck::cast_slice_mut(out))
            .map_err(|e| FormatError::Io {
                path: path.clone(),
                error: e,
            })?;
        check_points(&path, out)
    }

    /// Reads LiDAR scan `n` (LiDAR frame).
    pub fn read_lidar(&self, n: usize) -> Result<Vec<[f32; 4]>, FormatError> {
        let mut v = vec![[0f32; 4]; self.lidar_points[n]];
        self.read_lidar_into(n, bytemuck::cast_slice_mut(&mut v))?;
        Ok(v)
    }

    /// Reads raw ADC frame `n` into `out`.
    pub fn read_adc_into(&self, n: usize, out: &mut [i16]) -> Result<(), FormatError> {
        use std::io::Read;
        let path = self.adc_path(n);
        let mut f = File::open(&path).map_err(io_err(&path))?;
        f.read_exact(bytemuck::cast_slice_mut(out))
            .map_err(|e| FormatError::Io {
                path: path.clone(),
                error: e,
            })
    }

    /// Ground-truth T_world<-base at `t` (interpolated).
    pub fn base_pose_at(&self, t: u64) -> Pose {
        interpolate_pose(&self.gt_stamps, &self.gt_poses, t).unwrap_or(Pose::IDENTITY)
    }

    /// T_world<-cascade at `t`.
    pub fn cascade_pose_at(&self, t: u64) -> Pose {
        self.base_pose_at(t).compose(&self.calib.base_to_cascade)
    }

    /// T_cascade<-lidar = T_base<-cascade^-1 * T_base<-lidar.
    pub fn cascade_from_lidar(&self) -> Pose {
        self.calib
            .base_to_cascade
            .inverse()
            .compose(&self.calib.base_to_lidar)
    }
}
