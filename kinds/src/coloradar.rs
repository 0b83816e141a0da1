//! The ColoRadar dataset layout (Kramer et al., IJRR 2021): read and write.
//!
//! ```text
//! <root>/calib/cascade/heatmap_cfg.txt      key value lines (bin counts, range bin width, angle tables)
//! <root>/calib/cascade/waveform_cfg.txt     key value lines (chirp parameters)
//! <root>/calib/cascade/antenna_cfg.txt      "tx i x y" / "rx i x y", half-wavelength units
//! <root>/calib/transforms/base_to_cascade.txt  "tx ty tz" then "qx qy qz qw" (T_base<-cascade)
//! <root>/calib/transforms/base_to_lidar.txt    same form (T_base<-lidar)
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
//!
//! Heatmap element `(e, a, r, c)` sits at `((e * A + a) * R + r) * 2 + c`
//! (c = 0 intensity, c = 1 Doppler); range bin `i` is centred at
//! `(i + 1) * range_bin_width` (the DC bin was dropped). Angle tables are read
//! from `heatmap_cfg.txt`, never recomputed.
//!
//! One module per part of the layout, everything re-exported here
//! (`coloradar::Sequence`, `coloradar::parse_stamps`, ...):
//!
//! - `calibration`: the calibration folder ([`Calibration`]: [`HeatmapConfig`],
//!   [`AntennaConfig`], [`WaveformConfig`], the transforms);
//! - `transform`: the file form of a calibration transform (a [`crate::Pose`]);
//! - `stamps`: timestamps files and looking up by stamp;
//! - `rows`: rows of numbers (ground-truth poses, IMU samples);
//! - `binary`: heatmap and LiDAR bytes;
//! - `layout`: paths and numbered file names inside a sequence folder;
//! - `sequence`: [`Sequence`], a sequence folder opened, validated and read;
//! - `writer`: [`SequenceWriter`];
//! - `text` and `error`: the text files' common reading, and [`FormatError`].

mod binary;
mod calibration;
mod error;
mod layout;
mod rows;
mod sequence;
mod stamps;
mod text;
mod transform;
mod writer;

pub use binary::{first_non_finite, parse_heatmap, parse_lidar};
pub use calibration::{
    AntennaConfig, Calibration, CalibrationTexts, HeatmapConfig, SPEED_OF_LIGHT, WaveformConfig,
    calib_paths,
};
pub use error::FormatError;
pub use layout::{adc_name, count_numbered, heatmap_name, lidar_name, seq_paths};
pub use rows::{parse_imu, parse_poses, parse_rows, read_rows};
pub use sequence::Sequence;
pub use stamps::{
    format_stamp, interpolate_pose, nearest, parse_stamp_ns, parse_stamps, read_stamps,
};
pub use text::{MAX_TEXT_BYTES, text_of};
pub use transform::QUATERNION_NORM_TOLERANCE;
pub use writer::SequenceWriter;
