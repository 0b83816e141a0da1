//! The ColoRadar layout: round trips, layout facts, and bad input.

use radarflow_kinds::Pose;
use radarflow_kinds::coloradar::*;
use std::fs;
use std::path::{Path, PathBuf};

const E: usize = 32;
const A: usize = 128;
const R: usize = 128;

fn heat_with(n: usize) -> Vec<f32> {
    let mut h = vec![0f32; E * A * R * 2];
    for (k, x) in h.iter_mut().enumerate() {
        *x = ((k * 7 + n * 13) % 1000) as f32 * 0.5;
    }
    h
}

/// Writes `<root>/calib` and `<root>/seq` with `frames` radar frames, twice
/// as many LiDAR scans, poses and IMU samples.
fn write_sequence(root: &Path, frames: usize) -> PathBuf {
    let mut calib = Calibration::mmwcas_default();
    calib.base_to_cascade = Pose::from_axis_angle([0.1, 0.0, 0.2], [0.0, 0.0, 1.0], 0.3);
    calib.base_to_lidar = Pose::from_axis_angle([0.0, 0.05, 0.3], [0.0, 1.0, 0.0], 0.1);
    calib.write(&root.join("calib")).unwrap();
    let seq = root.join("seq");
    let mut w = SequenceWriter::create(&seq).unwrap();
    let t0 = 1_608_581_024_000_000_000u64;
    for n in 0..frames {
        w.write_heatmap(t0 + n as u64 * 200_000_000, &heat_with(n))
            .unwrap();
    }
    for n in 0..2 * frames {
        let pts: Vec<[f32; 4]> = (0..100)
            .map(|i| [1.0 + i as f32 * 0.01, n as f32, 0.5, i as f32])
            .collect();
        w.write_lidar(t0 + n as u64 * 100_000_000 + 5_000_000, &pts)
            .unwrap();
    }
    for n in 0..=frames {
        let p = Pose::from_axis_angle([n as f64, 0.0, 0.0], [0.0, 0.0, 1.0], 0.0);
        w.write_pose(t0 + n as u64 * 200_000_000, &p).unwrap();
        w.write_imu(
            t0 + n as u64 * 200_000_000,
            [0.0, 0.0, 9.81],
            [0.0, 0.0, n as f64],
        )
        .unwrap();
    }
    w.write_adc(t0, &vec![3i16; 12 * 16 * 16 * 256 * 2])
        .unwrap();
    w.finish().unwrap();
    seq
}

#[test]
fn round_trip_of_every_file_kind() {
    let dir = tempfile::tempdir().unwrap();
    let seq_dir = write_sequence(dir.path(), 3);
    let seq = Sequence::open(&seq_dir, None).unwrap();
    let mut calib = Calibration::mmwcas_default();
    calib.base_to_cascade = Pose::from_axis_angle([0.1, 0.0, 0.2], [0.0, 0.0, 1.0], 0.3);
    calib.base_to_lidar = Pose::from_axis_angle([0.0, 0.05, 0.3], [0.0, 1.0, 0.0], 0.1);
    assert_eq!(seq.calib.heatmap, calib.heatmap);
    assert_eq!(seq.calib.antenna, calib.antenna);
    assert_eq!(seq.calib.waveform, calib.waveform);
    for (a, b) in [
        (seq.calib.base_to_cascade, calib.base_to_cascade),
        (seq.calib.base_to_lidar, calib.base_to_lidar),
    ] {
        for i in 0..3 {
            assert!((a.translation[i] - b.translation[i]).abs() < 1e-12);
        }
        for i in 0..4 {
            assert!((a.rotation[i] - b.rotation[i]).abs() < 1e-12);
        }
    }
    assert_eq!(seq.frames(), 3);
    assert_eq!(seq.radar_stamps[1], 1_608_581_024_200_000_000, "ns exact");
    for n in 0..3 {
        assert_eq!(seq.read_heatmap(n).unwrap(), heat_with(n));
    }
    assert_eq!(seq.lidar_stamps.len(), 6);
    let l = seq.read_lidar(4).unwrap();
    assert_eq!(l.len(), 100);
    assert_eq!(l[7], [1.07, 4.0, 0.5, 7.0]);
    assert_eq!(seq.gt_poses.len(), 4);
    assert_eq!(seq.gt_poses[2].translation, [2.0, 0.0, 0.0]);
    assert_eq!(seq.imu[3], [0.0, 0.0, 9.81, 0.0, 0.0, 3.0]);
    assert_eq!(seq.adc_stamps.len(), 1);
    let mut adc = vec![0i16; 12 * 16 * 16 * 256 * 2];
    seq.read_adc_into(0, &mut adc).unwrap();
    assert!(adc.iter().all(|&x| x == 3));
}

#[test]
fn layout_sizes_index_order_ranges_and_tables() {
    let dir = tempfile::tempdir().unwrap();
    let seq_dir = write_sequence(dir.path(), 1);
    let f = seq_dir.join("cascade/heatmaps/data/heatmap_0.bin");
    assert_eq!(fs::metadata(&f).unwrap().len(), 4_194_304);
    assert_eq!(
        fs::metadata(seq_dir.join("cascade/adc_samples/data/frame_0.bin"))
            .unwrap()
            .len(),
        12 * 16 * 16 * 256 * 2 * 2
    );

    // A value written at (e, a, r, c) reads back there, at the documented offset.
    let (e, a, r, c) = (17usize, 101usize, 63usize, 1usize);
    let k = ((e * 128 + a) * 128 + r) * 2 + c;
    let mut bytes = fs::read(&f).unwrap();
    bytes[k * 4..k * 4 + 4].copy_from_slice(&(-1234.5f32).to_le_bytes());
    fs::write(&f, &bytes).unwrap();
    let seq = Sequence::open(&seq_dir, None).unwrap();
    let h = seq.read_heatmap(0).unwrap();
    assert_eq!(seq.calib.heatmap.index(e, a, r, c), k);
    assert_eq!(h[k], -1234.5);
    // A cropped read of rows 8..24 starts at row 8.
    let mut crop = vec![0f32; 16 * 128 * 128 * 2];
    seq.read_heatmap_into(0, 8..24, &mut crop).unwrap();
    assert_eq!(crop[k - 8 * 128 * 128 * 2], -1234.5);

    // Ranges are (i + 1) * bin width.
    let hc = &seq.calib.heatmap;
    assert_eq!(hc.range_of_bin(0), 0.0592943951488);
    assert!((hc.ranges()[127] - 128.0 * 0.0592943951488).abs() < 1e-12);
    assert!((hc.ranges()[127] - 7.5897).abs() < 1e-3);

    // Angle tables come from the file, not from a formula.
    let cfg = dir.path().join("calib/cascade/heatmap_cfg.txt");
    let text = fs::read_to_string(&cfg).unwrap();
    let mut odd: Vec<f64> = (0..128).map(|i| -1.0 + i as f64 * 0.01).collect();
    odd[5] = -0.9491;
    let text: String = text
        .lines()
        .map(|l| {
            if l.starts_with("azimuth_bins") {
                format!(
                    "azimuth_bins {}\n",
                    odd.iter()
                        .map(|x| x.to_string())
                        .collect::<Vec<_>>()
                        .join(" ")
                )
            } else {
                format!("{l}\n")
            }
        })
        .collect();
    fs::write(&cfg, text).unwrap();
    let seq = Sequence::open(&seq_dir, None).unwrap();
    assert_eq!(seq.calib.heatmap.azimuth_bins, odd);
}

#[test]
fn mmwcas_tables_are_evenly_spaced_in_sine() {
    let c = Calibration::mmwcas_default();
    let az = &c.heatmap.azimuth_bins;
    let el = &c.heatmap.elevation_bins;
    assert_eq!((az.len(), el.len()), (128, 32));
    assert!((az[0].to_degrees() + 78.32).abs() < 1e-9);
    assert!((az[127].to_degrees() - 78.32).abs() < 1e-9);
    assert!((el[0].to_degrees() + 72.97).abs() < 1e-9);
    assert!(
        (el[11].to_degrees() + 16.12).abs() < 0.01,
        "{}",
        el[11].to_degrees()
    );
    assert!((el[20].to_degrees() - 16.12).abs() < 0.01);
    let d: Vec<f64> = az.windows(2).map(|w| w[1].sin() - w[0].sin()).collect();
    assert!(d.iter().all(|x| (x - d[0]).abs() < 1e-12));
    let w = &c.waveform;
    assert!((w.range_resolution() - c.heatmap.range_bin_width).abs() < 1e-6);
    assert!(
        (w.velocity_resolution() - 0.2244).abs() < 1e-3,
        "{}",
        w.velocity_resolution()
    );
}

fn err(seq_dir: &Path) -> String {
    Sequence::open(seq_dir, None).unwrap_err().to_string()
}

#[test]
fn missing_file_names_it() {
    let dir = tempfile::tempdir().unwrap();
    let seq = write_sequence(dir.path(), 2);
    fs::remove_file(seq.join("cascade/heatmaps/timestamps.txt")).unwrap();
    let e = err(&seq);
    assert!(
        e.contains("cascade/heatmaps/timestamps.txt: missing, expected one timestamp"),
        "{e}"
    );
    fs::remove_file(dir.path().join("calib/transforms/base_to_lidar.txt")).unwrap();
    let e = err(&seq);
    assert!(e.contains("base_to_lidar.txt: missing"), "{e}");
    fs::remove_dir_all(dir.path().join("calib")).unwrap();
    let e = err(&seq);
    assert!(
        e.contains("calib: missing, expected the calibration folder"),
        "{e}"
    );
    let e = err(&dir.path().join("nope"));
    assert!(
        e.contains("nope: missing, expected a ColoRadar sequence folder"),
        "{e}"
    );
}

#[test]
fn truncated_and_oversized_heatmaps_name_the_size() {
    let dir = tempfile::tempdir().unwrap();
    let seq = write_sequence(dir.path(), 13);
    let f = seq.join("cascade/heatmaps/data/heatmap_12.bin");
    let bytes = fs::read(&f).unwrap();
    fs::write(&f, &bytes[..4_000_000]).unwrap();
    let e = err(&seq);
    assert!(
        e.contains("heatmap_12.bin: 4000000 bytes, expected 4194304 = 32 x 128 x 128 x 2 f32"),
        "{e}"
    );
    let mut long = bytes.clone();
    long.extend_from_slice(&[0; 8]);
    fs::write(&f, &long).unwrap();
    let e = err(&seq);
    assert!(
        e.contains("heatmap_12.bin: 4194312 bytes, expected 4194304"),
        "{e}"
    );
    // Truncated after opening (a file cut while replaying).
    fs::write(&f, &bytes).unwrap();
    let s = Sequence::open(&seq, None).unwrap();
    fs::write(&f, &bytes[..100]).unwrap();
    let e = s.read_heatmap(12).unwrap_err().to_string();
    assert!(
        e.contains("heatmap_12.bin: 100 bytes, expected 4194304"),
        "{e}"
    );
    // A LiDAR scan that is not whole rows.
    let l = seq.join("lidar/pointclouds/lidar_pointcloud_3.bin");
    fs::write(&l, [0u8; 20]).unwrap();
    fs::write(&f, &bytes).unwrap();
    let e = err(&seq);
    assert!(
        e.contains("lidar_pointcloud_3.bin: 20 bytes, expected a multiple of 16"),
        "{e}"
    );
}

#[test]
fn nan_in_a_heatmap_names_file_and_element() {
    let dir = tempfile::tempdir().unwrap();
    let seq = write_sequence(dir.path(), 2);
    let f = seq.join("cascade/heatmaps/data/heatmap_1.bin");
    let mut bytes = fs::read(&f).unwrap();
    bytes[40..44].copy_from_slice(&f32::NAN.to_le_bytes());
    fs::write(&f, &bytes).unwrap();
    let s = Sequence::open(&seq, None).unwrap();
    s.read_heatmap(0).unwrap();
    let e = s.read_heatmap(1).unwrap_err().to_string();
    assert!(
        e.contains("heatmap_1.bin: non-finite value (NaN or inf) at element 10"),
        "{e}"
    );
}

#[test]
fn missing_calib_key_and_bad_lines() {
    let dir = tempfile::tempdir().unwrap();
    let seq = write_sequence(dir.path(), 1);
    let cfg = dir.path().join("calib/cascade/heatmap_cfg.txt");
    let good = fs::read_to_string(&cfg).unwrap();
    let text: String = good
        .lines()
        .filter(|l| !l.starts_with("range_bin_width"))
        .map(|l| format!("{l}\n"))
        .collect();
    fs::write(&cfg, text).unwrap();
    let e = err(&seq);
    assert!(
        e.contains("heatmap_cfg.txt: missing key `range_bin_width`"),
        "{e}"
    );
    fs::write(
        &cfg,
        good.replace("num_azimuth_bins 128", "num_azimuth_bins 12x8"),
    )
    .unwrap();
    let e = err(&seq);
    assert!(
        e.contains("heatmap_cfg.txt:2: `12x8` is not a number"),
        "{e}"
    );
    fs::write(&cfg, &good).unwrap();
    let wf = dir.path().join("calib/cascade/waveform_cfg.txt");
    let w = fs::read_to_string(&wf).unwrap();
    fs::write(&wf, w.replace("frequency_slope", "slope")).unwrap();
    let e = err(&seq);
    assert!(
        e.contains("waveform_cfg.txt: missing key `frequency_slope`"),
        "{e}"
    );
    fs::write(&wf, &w).unwrap();
    let gt = seq.join("groundtruth/groundtruth_poses.txt");
    let g = fs::read_to_string(&gt).unwrap();
    fs::write(&gt, g.replacen('\n', " 5\n", 1)).unwrap();
    let e = err(&seq);
    assert!(
        e.contains("groundtruth_poses.txt:1: expected 7 numbers \"x y z qx qy qz qw\", found 8"),
        "{e}"
    );
}

#[test]
fn frame_count_mismatch_names_both_files() {
    let dir = tempfile::tempdir().unwrap();
    let seq = write_sequence(dir.path(), 3);
    let st = seq.join("cascade/heatmaps/timestamps.txt");
    let s = fs::read_to_string(&st).unwrap();
    fs::write(
        &st,
        s.lines()
            .take(2)
            .map(|l| format!("{l}\n"))
            .collect::<String>(),
    )
    .unwrap();
    let e = err(&seq);
    assert!(
        e.contains("cascade/heatmaps/data: 3 frames but")
            && e.contains(
                "cascade/heatmaps/timestamps.txt lists 2 timestamps, expected one per frame"
            ),
        "{e}"
    );
    fs::write(&st, s).unwrap();
    fs::remove_file(seq.join("lidar/pointclouds/lidar_pointcloud_2.bin")).unwrap();
    let e = err(&seq);
    assert!(
        e.contains("lidar_pointcloud_2.bin: missing, expected files numbered 0..5"),
        "{e}"
    );
    let imu = seq.join("imu/timestamps.txt");
    fs::write(&imu, "1.0\n").unwrap();
    fs::write(
        seq.join("lidar/pointclouds/lidar_pointcloud_2.bin"),
        [0u8; 16],
    )
    .unwrap();
    let e = err(&seq);
    assert!(
        e.contains("imu_data.txt: 4 frames but") && e.contains("lists 1 timestamps"),
        "{e}"
    );
}

#[test]
fn pose_interpolation_matches_hand_computed_values() {
    let a = Pose::IDENTITY;
    let b = Pose::from_axis_angle(
        [2.0, -4.0, 1.0],
        [0.0, 0.0, 1.0],
        std::f64::consts::FRAC_PI_2,
    );
    let stamps = [1_000, 2_000];
    let poses = [a, b];
    let mid = interpolate_pose(&stamps, &poses, 1_500).unwrap();
    assert_eq!(mid.translation, [1.0, -2.0, 0.5]);
    let s = (std::f64::consts::FRAC_PI_4 / 2.0).sin();
    let c = (std::f64::consts::FRAC_PI_4 / 2.0).cos();
    let q = mid.rotation;
    assert!(q[0].abs() < 1e-12 && q[1].abs() < 1e-12);
    assert!(
        (q[2] - s).abs() < 1e-12 && (q[3] - c).abs() < 1e-12,
        "45 deg about z: {q:?}"
    );
    // A quarter of the way: 22.5 deg; rotating x gives (cos, sin, 0).
    let quarter = interpolate_pose(&stamps, &poses, 1_250).unwrap();
    let x = quarter.rotate([1.0, 0.0, 0.0]);
    let t = 22.5f64.to_radians();
    assert!((x[0] - t.cos()).abs() < 1e-12 && (x[1] - t.sin()).abs() < 1e-12);
    assert_eq!(quarter.translation, [0.5, -1.0, 0.25]);
    // Clamped outside the span.
    assert_eq!(interpolate_pose(&stamps, &poses, 0).unwrap(), a);
    assert_eq!(interpolate_pose(&stamps, &poses, 9_000).unwrap(), b);
    // Shortest arc: q and -q are the same rotation.
    let neg = Pose {
        rotation: b.rotation.map(|v| -v),
        ..b
    };
    let m2 = a.interpolate(&neg, 0.5);
    let x = m2.rotate([1.0, 0.0, 0.0]);
    assert!((x[0] - 0.5f64.sqrt()).abs() < 1e-12 && (x[1] - 0.5f64.sqrt()).abs() < 1e-12);
}

#[test]
fn transforms_compose_invert_and_apply() {
    let t = Pose::from_axis_angle(
        [1.0, 2.0, 3.0],
        [0.0, 0.0, 1.0],
        std::f64::consts::FRAC_PI_2,
    );
    assert_eq!(
        t.apply([1.0, 0.0, 0.0]).map(|v| (v * 1e9).round() / 1e9),
        [1.0, 3.0, 3.0]
    );
    let id = t.compose(&t.inverse());
    let p = id.apply([0.3, -0.2, 5.0]);
    assert!((p[0] - 0.3).abs() < 1e-12 && (p[1] + 0.2).abs() < 1e-12 && (p[2] - 5.0).abs() < 1e-12);
    let u = Pose::from_axis_angle([0.0, 0.0, 1.0], [1.0, 0.0, 0.0], 0.7);
    let q = [0.5, 0.25, -1.0];
    let a = t.compose(&u).apply(q);
    let b = t.apply(u.apply(q));
    for i in 0..3 {
        assert!((a[i] - b[i]).abs() < 1e-12);
    }
    let path = Path::new("x.txt");
    let back = Pose::parse(path, &t.to_text()).unwrap();
    assert_eq!(back, t);
    let e = Pose::parse(path, "1 2 3\n0 0 1\n").unwrap_err().to_string();
    assert!(
        e.contains("x.txt:2: expected 4 numbers \"qx qy qz qw\", found 3"),
        "{e}"
    );
}

#[test]
fn stamps_parse_to_exact_nanoseconds() {
    assert_eq!(
        parse_stamp_ns("1608581024.123456789"),
        Some(1_608_581_024_123_456_789)
    );
    assert_eq!(parse_stamp_ns("12.5"), Some(12_500_000_000));
    assert_eq!(parse_stamp_ns("1.5e1"), Some(15_000_000_000));
    assert_eq!(parse_stamp_ns("abc"), None);
    assert_eq!(format_stamp(12_000_000_001), "12.000000001");
    assert_eq!(nearest(&[10, 20, 30], 24), Some(1));
    assert_eq!(nearest(&[10, 20, 30], 26), Some(2));
    assert_eq!(nearest(&[10, 20, 30], 0), Some(0));
    assert_eq!(nearest(&[], 0), None);
}

/// Replaces line `line` (1-based) of `path` with `text`.
fn set_line(path: &Path, line: usize, text: &str) {
    let old = fs::read_to_string(path).unwrap();
    let new: String = old
        .lines()
        .enumerate()
        .map(|(i, l)| {
            if i + 1 == line {
                format!("{text}\n")
            } else {
                format!("{l}\n")
            }
        })
        .collect();
    fs::write(path, new).unwrap();
}

#[test]
fn nan_poses_and_nan_or_zero_quaternions_are_refused_with_file_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let seq = write_sequence(dir.path(), 2);
    let gt = seq.join("groundtruth/groundtruth_poses.txt");
    let good_gt = fs::read_to_string(&gt).unwrap();
    // A NaN position in the second pose.
    set_line(&gt, 2, "NaN 0 0 0 0 0 1");
    let e = err(&seq);
    assert!(
        e.contains("groundtruth_poses.txt:2: `NaN` is not a finite number"),
        "{e}"
    );
    // An infinite quaternion component.
    set_line(&gt, 2, "1 0 0 0 0 inf 1");
    let e = err(&seq);
    assert!(
        e.contains("groundtruth_poses.txt:2: `inf` is not a finite number"),
        "{e}"
    );
    // An all-zero quaternion was silently the identity.
    fs::write(&gt, &good_gt).unwrap();
    set_line(&gt, 3, "2 0 0 0 0 0 0");
    let e = err(&seq);
    assert!(
        e.contains(
            "groundtruth_poses.txt:3: quaternion `0 0 0 0` has norm 0, expected a unit quaternion"
        ),
        "{e}"
    );
    fs::write(&gt, &good_gt).unwrap();
    Sequence::open(&seq, None).unwrap();

    // The calibration: a NaN quaternion, then an all-zero one.
    let b2c = dir.path().join("calib/transforms/base_to_cascade.txt");
    fs::write(&b2c, "0.1 0 0.2\nnan 0 0 1\n").unwrap();
    let e = err(&seq);
    assert!(
        e.contains("base_to_cascade.txt:2: `nan` is not a finite number"),
        "{e}"
    );
    fs::write(&b2c, "0.1 0 0.2\n\n0 0 0 0\n").unwrap();
    let e = err(&seq);
    assert!(
        e.contains(
            "base_to_cascade.txt:3: quaternion `0 0 0 0` has norm 0, expected a unit quaternion"
        ),
        "{e}"
    );
    // Rounding in the file is fine; a quaternion far from unit norm is not.
    fs::write(&b2c, "0.1 0 0.2\n0 0 0.7071 0.7071\n").unwrap();
    let s = Sequence::open(&seq, None).unwrap();
    let q = s.calib.base_to_cascade.rotation;
    assert!((q[2] - 0.5f64.sqrt()).abs() < 1e-12, "normalised: {q:?}");
    fs::write(&b2c, "0.1 0 0.2\n0 0 1 1\n").unwrap();
    let e = err(&seq);
    assert!(
        e.contains("base_to_cascade.txt:2: quaternion `0 0 1 1` has norm 1.414"),
        "{e}"
    );
}

#[test]
fn an_empty_imu_file_and_nan_imu_values_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let seq = write_sequence(dir.path(), 2);
    let data = seq.join("imu/imu_data.txt");
    let stamps = seq.join("imu/timestamps.txt");
    let good = fs::read_to_string(&data).unwrap();
    set_line(&data, 2, "0 0 9.81 0 NaN 0");
    let e = err(&seq);
    assert!(
        e.contains("imu_data.txt:2: `NaN` is not a finite number"),
        "{e}"
    );
    // Both files empty: the source emitted zeros for every frame.
    fs::write(&data, "").unwrap();
    fs::write(&stamps, "\n").unwrap();
    let e = err(&seq);
    assert!(
        e.contains(
            "imu_data.txt: no IMU samples, expected at least one \"ax ay az gx gy gz\" line"
        ),
        "{e}"
    );
    fs::write(&data, good).unwrap();
}

#[test]
fn nan_lidar_points_name_the_file_and_point() {
    let dir = tempfile::tempdir().unwrap();
    let seq = write_sequence(dir.path(), 2);
    let f = seq.join("lidar/pointclouds/lidar_pointcloud_1.bin");
    let mut bytes = fs::read(&f).unwrap();
    // Point 7, column y.
    bytes[7 * 16 + 4..7 * 16 + 8].copy_from_slice(&f32::NAN.to_le_bytes());
    fs::write(&f, &bytes).unwrap();
    let s = Sequence::open(&seq, None).unwrap();
    s.read_lidar(0).unwrap();
    let e = s.read_lidar(1).unwrap_err().to_string();
    assert!(
        e.contains("lidar_pointcloud_1.bin: non-finite `y` (NaN or inf) in point 7"),
        "{e}"
    );
    let e = parse_lidar(&f, &bytes).unwrap_err().to_string();
    assert!(e.contains("in point 7"), "{e}");
    bytes[7 * 16 + 4..7 * 16 + 8].copy_from_slice(&f32::INFINITY.to_le_bytes());
    bytes[3 * 16 + 12..3 * 16 + 16].copy_from_slice(&f32::NEG_INFINITY.to_le_bytes());
    let e = parse_lidar(&f, &bytes).unwrap_err().to_string();
    assert!(
        e.contains("non-finite `intensity` (NaN or inf) in point 3"),
        "{e}"
    );
}

#[test]
fn byte_entry_points_agree_with_the_file_readers() {
    let dir = tempfile::tempdir().unwrap();
    let seq_dir = write_sequence(dir.path(), 2);
    let seq = Sequence::open(&seq_dir, None).unwrap();
    let read = |rel: &str| fs::read(seq_dir.join(rel)).unwrap();
    let p = Path::new("mem");
    let stamps = parse_stamps(p, text_of(p, &read(seq_paths::GT_STAMPS)).unwrap()).unwrap();
    assert_eq!(stamps, seq.gt_stamps);
    let poses = parse_poses(p, text_of(p, &read(seq_paths::GT_POSES)).unwrap()).unwrap();
    assert_eq!(poses, seq.gt_poses);
    let imu = parse_imu(p, text_of(p, &read(seq_paths::IMU_DATA)).unwrap()).unwrap();
    assert_eq!(imu, seq.imu);
    let heat = parse_heatmap(
        &seq.calib.heatmap,
        p,
        &fs::read(seq.heatmap_path(1)).unwrap(),
    )
    .unwrap();
    assert_eq!(heat, seq.read_heatmap(1).unwrap());
    let e = parse_heatmap(&seq.calib.heatmap, p, &[0u8; 12])
        .unwrap_err()
        .to_string();
    assert!(e.contains("mem: 12 bytes, expected 4194304"), "{e}");
    let lidar = parse_lidar(p, &fs::read(seq.lidar_path(2)).unwrap()).unwrap();
    assert_eq!(lidar, seq.read_lidar(2).unwrap());
    let calib_dir = dir.path().join("calib");
    let t = |rel: &str| fs::read_to_string(calib_dir.join(rel)).unwrap();
    let (h, w, a, c, l) = (
        t(calib_paths::HEATMAP),
        t(calib_paths::WAVEFORM),
        t(calib_paths::ANTENNA),
        t(calib_paths::BASE_TO_CASCADE),
        t(calib_paths::BASE_TO_LIDAR),
    );
    let texts = CalibrationTexts {
        heatmap: &h,
        waveform: &w,
        antenna: &a,
        base_to_cascade: &c,
        base_to_lidar: &l,
    };
    assert_eq!(
        Calibration::from_texts(&calib_dir, &texts).unwrap(),
        seq.calib
    );
    // Bytes that are not UTF-8 name their line.
    let e = text_of(p, b"1.0\n2.0\n\xff\n").unwrap_err().to_string();
    assert_eq!(e, "mem:3: byte 8 is not UTF-8, expected text");
}
