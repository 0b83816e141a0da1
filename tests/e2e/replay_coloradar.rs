//! End to end: `graphs/replay_coloradar.toml` and `radarflow render` over a
//! small ColoRadar-layout sequence written with the format's SequenceWriter.

use crate::support::radarflow;
use radarflow_kinds::Pose;
use radarflow_kinds::coloradar::{Calibration, SequenceWriter};
use std::path::Path;

/// A wall 3 m ahead: LiDAR points on it, heat peaking at its range bin.
fn write_wall(root: &Path, frames: usize) {
    let calib = Calibration::mmwcas_default();
    calib.write(&root.join("calib")).unwrap();
    let h = &calib.heatmap;
    let mut w = SequenceWriter::create(&root.join("seq")).unwrap();
    let wall_bin = (3.0 / h.range_bin_width).round() as usize - 1;
    let mut heat = vec![0.01f32; h.heatmap_len()];
    for e in 0..32 {
        for a in 40..88 {
            heat[h.index(e, a, wall_bin, 0)] = 50.0;
        }
    }
    let wall: Vec<[f32; 4]> = (0..60)
        .flat_map(|i| {
            (0..10).map(move |j| [3.0, -1.5 + i as f32 * 0.05, -0.4 + j as f32 * 0.08, 1.0])
        })
        .collect();
    for n in 0..frames as u64 {
        let t = 5_000_000_000 + n * 200_000_000;
        w.write_heatmap(t, &heat).unwrap();
        w.write_lidar(t, &wall).unwrap();
        w.write_pose(t, &Pose::IDENTITY).unwrap();
        w.write_imu(t, [0.0, 0.0, 9.81], [0.0; 3]).unwrap();
    }
    w.finish().unwrap();
}

fn pngs(dir: &Path, prefix: &str) -> usize {
    std::fs::read_dir(dir)
        .unwrap()
        .filter(|e| {
            let n = e.as_ref().unwrap().file_name();
            let n = n.to_string_lossy();
            n.starts_with(prefix) && n.ends_with(".png")
        })
        .count()
}

#[test]
fn replay_graph_plays_a_written_sequence_and_renders() {
    let dir = tempfile::tempdir().unwrap();
    write_wall(dir.path(), 3);
    let out = dir.path().join("render");
    let metrics = dir.path().join("m.json");
    let graph = Path::new(env!("CARGO_MANIFEST_DIR")).join("graphs/replay_coloradar.toml");
    let o = radarflow()
        .arg("run")
        .arg(&graph)
        .arg("--set")
        .arg(format!(
            "replay.sequence={:?}",
            dir.path().join("seq").display().to_string()
        ))
        .arg("--set")
        .arg(format!("render.out_dir={:?}", out.display().to_string()))
        .arg("--metrics")
        .arg(&metrics)
        .arg("--no-progress")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    for p in ["native_", "topdown_", "depth_"] {
        assert_eq!(pngs(&out, p), 3, "{p} pictures in {}", out.display());
    }
    let m: serde_json::Value = serde_json::from_slice(&std::fs::read(&metrics).unwrap()).unwrap();
    let text = m.to_string();
    assert!(text.contains("\"replay\""), "{text}");
}

#[test]
fn replay_graph_names_a_bad_sequence() {
    let dir = tempfile::tempdir().unwrap();
    write_wall(dir.path(), 2);
    std::fs::write(
        dir.path().join("seq/cascade/heatmaps/data/heatmap_1.bin"),
        vec![0u8; 4_000_000],
    )
    .unwrap();
    let graph = Path::new(env!("CARGO_MANIFEST_DIR")).join("graphs/replay_coloradar.toml");
    let o = radarflow()
        .arg("run")
        .arg(&graph)
        .arg("--set")
        .arg(format!(
            "replay.sequence={:?}",
            dir.path().join("seq").display().to_string()
        ))
        .arg("--set")
        .arg(format!(
            "render.out_dir={:?}",
            dir.path().join("r").display().to_string()
        ))
        .arg("--no-progress")
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("heatmap_1.bin: 4000000 bytes, expected 4194304 = 32 x 128 x 128 x 2 f32"),
        "{err}"
    );
}

#[test]
fn render_subcommand_draws_a_sequence() {
    let dir = tempfile::tempdir().unwrap();
    write_wall(dir.path(), 2);
    let out = dir.path().join("pics");
    let o = radarflow()
        .arg("render")
        .arg(dir.path().join("seq"))
        .arg("--out")
        .arg(&out)
        .arg("--frames")
        .arg("1")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for p in ["native_", "topdown_", "depth_"] {
        assert_eq!(pngs(&out, p), 1, "{p}");
    }
}

/// Runs the replay graph over `<root>/seq`; returns (success, stderr).
fn run_replay(root: &Path) -> (bool, String) {
    let graph = Path::new(env!("CARGO_MANIFEST_DIR")).join("graphs/replay_coloradar.toml");
    let o = radarflow()
        .arg("run")
        .arg(&graph)
        .arg("--set")
        .arg(format!(
            "replay.sequence={:?}",
            root.join("seq").display().to_string()
        ))
        .arg("--set")
        .arg(format!(
            "render.out_dir={:?}",
            root.join("r").display().to_string()
        ))
        .arg("--no-progress")
        .output()
        .unwrap();
    (
        o.status.success(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

#[test]
fn replay_refuses_nan_poses_zero_quaternions_empty_imu_and_nan_points() {
    let dir = tempfile::tempdir().unwrap();
    write_wall(dir.path(), 2);
    let seq = dir.path().join("seq");
    let gt = seq.join("groundtruth/groundtruth_poses.txt");
    let good_gt = std::fs::read_to_string(&gt).unwrap();
    std::fs::write(&gt, good_gt.replacen("0 0 0 0 0 0 1", "nan 0 0 0 0 0 1", 1)).unwrap();
    let (ok, err) = run_replay(dir.path());
    assert!(!ok, "a NaN pose ran: {err}");
    assert!(
        err.contains("groundtruth_poses.txt:1: `nan` is not a finite number"),
        "{err}"
    );
    std::fs::write(&gt, good_gt.replacen("0 0 0 0 0 0 1", "0 0 0 0 0 0 0", 1)).unwrap();
    let (ok, err) = run_replay(dir.path());
    assert!(!ok, "a zero quaternion ran: {err}");
    assert!(
        err.contains("groundtruth_poses.txt:1: quaternion `0 0 0 0` has norm 0"),
        "{err}"
    );
    std::fs::write(&gt, &good_gt).unwrap();

    let b2c = dir.path().join("calib/transforms/base_to_cascade.txt");
    let good_b2c = std::fs::read_to_string(&b2c).unwrap();
    std::fs::write(&b2c, "0 0 0\nNaN 0 0 1\n").unwrap();
    let (ok, err) = run_replay(dir.path());
    assert!(
        !ok && err.contains("base_to_cascade.txt:2: `NaN` is not a finite number"),
        "{err}"
    );
    std::fs::write(&b2c, good_b2c).unwrap();

    std::fs::write(seq.join("imu/imu_data.txt"), "").unwrap();
    std::fs::write(seq.join("imu/timestamps.txt"), "").unwrap();
    let (ok, err) = run_replay(dir.path());
    assert!(!ok, "an empty IMU file ran: {err}");
    assert!(err.contains("imu_data.txt: no IMU samples"), "{err}");
}

#[test]
fn replay_fails_on_a_nan_lidar_point_naming_file_and_point() {
    let dir = tempfile::tempdir().unwrap();
    write_wall(dir.path(), 2);
    let f = dir
        .path()
        .join("seq/lidar/pointclouds/lidar_pointcloud_1.bin");
    let mut bytes = std::fs::read(&f).unwrap();
    bytes[5 * 16..5 * 16 + 4].copy_from_slice(&f32::NAN.to_le_bytes());
    std::fs::write(&f, bytes).unwrap();
    let (ok, err) = run_replay(dir.path());
    assert!(!ok, "a NaN LiDAR point ran: {err}");
    assert!(
        err.contains("lidar_pointcloud_1.bin: non-finite `x` (NaN or inf) in point 5"),
        "{err}"
    );
}
