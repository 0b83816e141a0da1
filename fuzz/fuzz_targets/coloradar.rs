//! The ColoRadar readers. The first byte picks one; the rest is its input:
//!
//! - 0..=3: the calibration files' parsers (`HeatmapConfig`, `Pose`,
//!   `AntennaConfig`, `WaveformConfig`), from text;
//! - 4: a timestamps file (`read_stamps`);
//! - 5, 6: a ground-truth pose file (7 numbers a row) and an IMU file (6),
//!   through `read_rows`;
//! - 7: a whole sequence folder, opened with `Sequence::open` as the
//!   `coloradar` source opens it, then every heatmap and ADC frame read and
//!   the range bins and poses taken as the source takes them. The input is
//!   split at `\n===\n` into: heatmap_cfg.txt, waveform_cfg.txt,
//!   base_to_cascade.txt, the heatmap stamps, the ground-truth stamps, the
//!   ground-truth poses, the ADC stamps (empty: no ADC folder), ADC frame 0,
//!   heatmap 0. The antenna file, base_to_lidar.txt, an empty LiDAR and an
//!   empty IMU record are fixed, valid files.

#![no_main]

use libfuzzer_sys::fuzz_target;
use radarflow_fuzz::{report, scratch_dir, split_parts, write_or_panic};
use radarflow_kinds::Pose;
use radarflow_kinds::coloradar::{
    AntennaConfig, FormatError, HeatmapConfig, Sequence, WaveformConfig, calib_paths, read_rows,
    read_stamps, seq_paths,
};
use std::path::Path;

/// Separator of the sequence mode's files.
const SEP: &[u8] = b"\n===\n";

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

fn outcome<T>(what: &str, r: Result<T, FormatError>, ok: impl FnOnce(&T) -> String) {
    match r {
        Ok(v) => report("coloradar", format_args!("{what} ok: {}", ok(&v))),
        Err(e) => report("coloradar", format_args!("{what} error: {e}")),
    }
}

fn open_sequence(data: &[u8]) {
    let root = scratch_dir().join("coloradar");
    // Last input's folders go: every file below is this input's.
    let _ = std::fs::remove_dir_all(&root);
    let calib = root.join("calib");
    let seq = root.join("seq");
    let parts = split_parts(data, SEP, 9);
    let (heat_cfg, wave_cfg, b2c, heat_stamps, gt_stamps, gt_poses) =
        (parts[0], parts[1], parts[2], parts[3], parts[4], parts[5]);
    let (adc_stamps, adc_frame, heatmap) = (parts[6], parts[7], parts[8]);
    let antenna = AntennaConfig::mmwcas().to_text();
    let identity = Pose::IDENTITY.to_text();
    for (rel, bytes) in [
        (calib_paths::HEATMAP, heat_cfg),
        (calib_paths::WAVEFORM, wave_cfg),
        (calib_paths::BASE_TO_CASCADE, b2c),
        (calib_paths::ANTENNA, antenna.as_bytes()),
        (calib_paths::BASE_TO_LIDAR, identity.as_bytes()),
    ] {
        write_or_panic(&calib.join(rel), bytes);
    }
    let heat_file = Path::new(seq_paths::HEATMAP_DIR).join("heatmap_0.bin");
    for (rel, bytes) in [
        (heat_file.as_path(), heatmap),
        (Path::new(seq_paths::HEATMAP_STAMPS), heat_stamps),
        (Path::new(seq_paths::LIDAR_STAMPS), &[][..]),
        (Path::new(seq_paths::GT_STAMPS), gt_stamps),
        (Path::new(seq_paths::GT_POSES), gt_poses),
        (Path::new(seq_paths::IMU_STAMPS), &[][..]),
        (Path::new(seq_paths::IMU_DATA), &[][..]),
    ] {
        write_or_panic(&seq.join(rel), bytes);
    }
    if let Err(e) = std::fs::create_dir_all(seq.join(seq_paths::LIDAR_DIR)) {
        panic!("harness: cannot make the LiDAR folder: {e}");
    }
    if !adc_stamps.is_empty() {
        let frame = Path::new(seq_paths::ADC_DIR).join("frame_0.bin");
        write_or_panic(&seq.join(frame), adc_frame);
        write_or_panic(&seq.join(seq_paths::ADC_STAMPS), adc_stamps);
    }
    let s = match Sequence::open(&seq, None) {
        Ok(s) => s,
        Err(e) => {
            report("coloradar", format_args!("sequence error: {e}"));
            return;
        }
    };
    // What the source does with an opened sequence.
    let ranges = s.calib.heatmap.ranges();
    let cascade_from_lidar = s.cascade_from_lidar();
    let mut read = 0;
    for n in 0..s.frames() {
        let pose = s.cascade_pose_at(s.radar_stamps[n]);
        match s.read_heatmap(n) {
            Ok(h) => {
                read += 1;
                report(
                    "coloradar",
                    format_args!("heatmap {n}: {} values at {:?}", h.len(), pose.translation),
                );
            }
            Err(e) => report("coloradar", format_args!("heatmap {n} error: {e}")),
        }
    }
    for n in 0..s.adc_stamps.len() {
        let mut adc = vec![0i16; s.calib.waveform.adc_len()];
        if let Err(e) = s.read_adc_into(n, &mut adc) {
            report("coloradar", format_args!("adc {n} error: {e}"));
        }
    }
    report(
        "coloradar",
        format_args!(
            "sequence ok: {} frames ({read} read), {} range bins, {} poses, lidar {:?}",
            s.frames(),
            ranges.len(),
            s.gt_poses.len(),
            cascade_from_lidar.translation
        ),
    );
}

fuzz_target!(|data: &[u8]| {
    let Some((&which, rest)) = data.split_first() else {
        return;
    };
    let path = Path::new("fuzz-input.txt");
    match which % 8 {
        0 => outcome(
            "heatmap_cfg",
            HeatmapConfig::parse(path, &text(rest)),
            |c| c.size_words(),
        ),
        1 => outcome("transform", Pose::parse(path, &text(rest)), |t| {
            format!("{:?}", t.inverse().compose(t).translation)
        }),
        2 => outcome(
            "antenna_cfg",
            AntennaConfig::parse(path, &text(rest)),
            |a| format!("{} tx, {} rx", a.tx.len(), a.rx.len()),
        ),
        3 => outcome(
            "waveform_cfg",
            WaveformConfig::parse(path, &text(rest)),
            |w| {
                format!(
                    "range resolution {} m, velocity resolution {} m/s",
                    w.range_resolution(),
                    w.velocity_resolution()
                )
            },
        ),
        4 => {
            let f = radarflow_fuzz::scratch_file("timestamps.txt", rest);
            outcome("timestamps", read_stamps(&f), |s| {
                format!("{} stamps", s.len())
            });
        }
        5 => {
            let f = radarflow_fuzz::scratch_file("groundtruth_poses.txt", rest);
            outcome("poses", read_rows(&f, 7, "x y z qx qy qz qw"), |r| {
                format!("{} poses", r.len())
            });
        }
        6 => {
            let f = radarflow_fuzz::scratch_file("imu_data.txt", rest);
            outcome("imu", read_rows(&f, 6, "ax ay az gx gy gz"), |r| {
                format!("{} samples", r.len())
            });
        }
        _ => open_sequence(rest),
    }
});
