//! The written sequence: ColoRadar layout, read back by the `coloradar`
//! format module's reader, and deterministic for a seed.

use radarflow_kinds::coloradar::{Calibration, Sequence, seq_paths};
use radarflow_plugin_sim::simulator::rig_calibration;
use radarflow_plugin_sim::{SceneKind, SimOptions, simulate};
use std::path::Path;

fn lines(p: &Path) -> usize {
    std::fs::read_to_string(p).unwrap().lines().count()
}

fn options(threads: usize) -> SimOptions {
    SimOptions {
        threads,
        ..SimOptions::default()
    }
}

#[test]
fn the_written_sequence_has_the_coloradar_layout_and_the_reader_reads_it() {
    let dir = tempfile::tempdir().unwrap();
    let report = simulate(SceneKind::Office, 4, 2, dir.path(), &options(0), &|_| {}).unwrap();
    let seq = dir.path().join("office_seed4");
    assert_eq!(report.sequence_dir, seq);
    assert_eq!((report.frames, report.lidar_scans), (2, 4));
    for n in 0..2 {
        let p = seq
            .join(seq_paths::HEATMAP_DIR)
            .join(format!("heatmap_{n}.bin"));
        assert_eq!(
            std::fs::metadata(&p).unwrap().len(),
            4_194_304,
            "{}",
            p.display()
        );
    }
    for n in 0..4 {
        let p = seq
            .join(seq_paths::LIDAR_DIR)
            .join(format!("lidar_pointcloud_{n}.bin"));
        let len = std::fs::metadata(&p).unwrap().len();
        assert!(
            len > 16 * 10_000 && len.is_multiple_of(16),
            "{}: {len} bytes",
            p.display()
        );
    }
    assert_eq!(lines(&seq.join(seq_paths::HEATMAP_STAMPS)), 2);
    assert_eq!(lines(&seq.join(seq_paths::LIDAR_STAMPS)), 4);
    let poses = report.poses as usize;
    assert!(poses >= 40, "{poses}");
    for p in [
        seq_paths::GT_POSES,
        seq_paths::GT_STAMPS,
        seq_paths::IMU_DATA,
        seq_paths::IMU_STAMPS,
    ] {
        assert_eq!(lines(&seq.join(p)), poses, "{p}");
    }
    for f in [
        "cascade/heatmap_cfg.txt",
        "cascade/waveform_cfg.txt",
        "cascade/antenna_cfg.txt",
        "transforms/base_to_cascade.txt",
        "transforms/base_to_lidar.txt",
    ] {
        assert!(dir.path().join("calib").join(f).is_file(), "{f}");
    }

    // The format module's reader takes it as it is.
    let s = Sequence::open(&seq, None).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.frames(), 2);
    assert_eq!(s.lidar_stamps.len(), 4);
    assert_eq!(
        s.calib,
        Calibration::load(&dir.path().join("calib")).unwrap()
    );
    let rig = rig_calibration();
    assert_eq!(s.calib.heatmap, rig.heatmap);
    assert_eq!(s.calib.antenna, rig.antenna);
    for (a, b) in s
        .calib
        .base_to_lidar
        .rotation
        .iter()
        .zip(rig.base_to_lidar.rotation)
    {
        assert!((a - b).abs() < 1e-12);
    }
    assert!(
        (s.radar_stamps[1] - s.radar_stamps[0]) == 200_000_000,
        "5 Hz"
    );
    assert!(
        (s.lidar_stamps[1] - s.lidar_stamps[0]) == 100_000_000,
        "10 Hz"
    );
    let heat = s.read_heatmap(1).unwrap();
    let raw = std::fs::read(s.heatmap_path(1)).unwrap();
    assert_eq!(bytemuck_f32(&raw), heat);
    assert!(heat.iter().step_by(2).all(|&x| x > 0.0 && x.is_finite()));
    assert!(heat.iter().skip(1).step_by(2).all(|&d| d.abs() <= 1.81));
    // Ground truth at 100 Hz: at most 1.5 cm between samples (at most 1.5 m/s).
    let p1 = s.gt_poses[poses - 1].translation;
    let d = ((p1[0] - s.gt_poses[poses - 2].translation[0]).powi(2)
        + (p1[1] - s.gt_poses[poses - 2].translation[1]).powi(2))
    .sqrt();
    assert!(d > 0.0 && d < 0.015, "{d} m in 10 ms");
}

fn bytemuck_f32(b: &[u8]) -> Vec<f32> {
    b.chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect()
}

fn all_files(root: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p.strip_prefix(root).unwrap().display().to_string();
                out.push((rel, std::fs::read(&p).unwrap()));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn the_same_seed_gives_the_same_bytes_and_another_seed_other_bytes() {
    let (a, b, c) = (
        tempfile::tempdir().unwrap(),
        tempfile::tempdir().unwrap(),
        tempfile::tempdir().unwrap(),
    );
    // Also: one worker thread or two, the same bytes.
    simulate(SceneKind::Lab, 11, 2, a.path(), &options(1), &|_| {}).unwrap();
    simulate(SceneKind::Lab, 11, 2, b.path(), &options(2), &|_| {}).unwrap();
    let (fa, fb) = (all_files(a.path()), all_files(b.path()));
    assert_eq!(fa.len(), fb.len());
    for ((na, da), (nb, db)) in fa.iter().zip(&fb) {
        assert_eq!(na, nb);
        assert!(da == db, "{na} differs between two runs of the same seed");
    }
    simulate(SceneKind::Lab, 12, 2, c.path(), &options(0), &|_| {}).unwrap();
    let h = |d: &Path, seed: u64| {
        std::fs::read(d.join(format!(
            "lab_seed{seed}/cascade/heatmaps/data/heatmap_1.bin"
        )))
        .unwrap()
    };
    assert_ne!(h(a.path(), 11), h(c.path(), 12));
    let g = |d: &Path, seed: u64| {
        std::fs::read(d.join(format!("lab_seed{seed}/groundtruth/groundtruth_poses.txt"))).unwrap()
    };
    assert_ne!(g(a.path(), 11), g(c.path(), 12));
}
