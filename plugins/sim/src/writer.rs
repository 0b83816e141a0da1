//! Writing a simulated sequence in the ColoRadar layout.
//!
//! `simulate` writes `out_dir/calib/` (with `Calibration::write`) and
//! `out_dir/<scene>_seed<S>/` with `SequenceWriter` of the `coloradar`
//! format module: heatmaps at 5 Hz, LiDAR scans (LiDAR frame) at 10 Hz,
//! ground-truth poses (base in world) and IMU samples at 100 Hz, covering the
//! radar frames. Frames are made in parallel (one frame per worker at a
//! time) and written in order; the bytes depend only on scene, seed and
//! options, never on the number of threads.

use crate::scene::SceneKind;
use crate::simulator::{IMU_PERIOD, SimOptions, Simulator, stamp_ns};
use radarflow_kinds::coloradar::SequenceWriter;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// What `simulate` wrote.
#[derive(Clone, Debug, PartialEq)]
pub struct SimReport {
    /// The sequence folder.
    pub sequence_dir: PathBuf,
    /// The calibration folder.
    pub calib_dir: PathBuf,
    /// Radar frames written.
    pub frames: u64,
    /// LiDAR scans written.
    pub lidar_scans: u64,
    /// Ground-truth poses (and IMU samples) written.
    pub poses: u64,
    /// Wall time.
    pub elapsed: Duration,
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> String + '_ {
    move |e| format!("{}: {e}", path.display())
}

/// Simulates `frames` radar frames of scene `kind` from `seed` into
/// `out_dir`; `on_frame` is called with the number of frames written so far.
pub fn simulate(
    kind: SceneKind,
    seed: u64,
    frames: u64,
    out_dir: &Path,
    options: &SimOptions,
    on_frame: &(dyn Fn(u64) + Sync),
) -> Result<SimReport, String> {
    let start = Instant::now();
    let sim = Simulator::new(kind, seed, options)?;
    let calib_dir = out_dir.join("calib");
    sim.calib.write(&calib_dir).map_err(io(&calib_dir))?;
    let seq_dir = out_dir.join(sim.sequence_name());
    let mut w = SequenceWriter::create(&seq_dir).map_err(io(&seq_dir))?;
    let threads = if options.threads == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        options.threads
    };
    let (ne, na, nr) = sim.radar.dims();
    let next = AtomicU64::new(0);
    type Done = (u64, Vec<f32>, [Vec<[f32; 4]>; 2]);
    let written = std::thread::scope(|s| -> Result<u64, String> {
        let (tx, rx) = mpsc::sync_channel::<Done>(threads * 2);
        for _ in 0..threads.min(frames.max(1) as usize) {
            let tx = tx.clone();
            let (sim, next) = (&sim, &next);
            s.spawn(move || {
                loop {
                    let k = next.fetch_add(1, Ordering::Relaxed);
                    if k >= frames {
                        break;
                    }
                    let mut heat = vec![0f32; ne * na * nr * 2];
                    sim.radar_frame(k, 0..ne, 1, &mut heat);
                    let scans =
                        [2 * k, 2 * k + 1].map(|j| sim.lidar_scan(Simulator::lidar_time(j), j));
                    if tx.send((k, heat, scans)).is_err() {
                        break;
                    }
                }
            });
        }
        drop(tx);
        let mut pending = BTreeMap::new();
        let mut n = 0u64;
        let result = (|| {
            for item in rx.iter() {
                pending.insert(item.0, item);
                while let Some((k, heat, scans)) = pending.remove(&n) {
                    w.write_heatmap(stamp_ns(Simulator::radar_time(k)), &heat)
                        .map_err(io(&seq_dir))?;
                    for (i, scan) in scans.iter().enumerate() {
                        let j = 2 * k + i as u64;
                        w.write_lidar(stamp_ns(Simulator::lidar_time(j)), scan)
                            .map_err(io(&seq_dir))?;
                    }
                    n += 1;
                    on_frame(n);
                }
            }
            Ok(n)
        })();
        if result.is_err() {
            // Stop the workers: they see a closed channel.
            next.store(frames, Ordering::Relaxed);
            drop(rx);
        }
        result
    })?;
    // Ground truth and IMU at 100 Hz over the whole sequence.
    let end = Simulator::radar_time(frames.max(1) - 1)
        .max(Simulator::lidar_time(2 * frames.max(1) - 1))
        + 0.1;
    let poses = (end / IMU_PERIOD).ceil() as u64 + 1;
    for i in 0..poses {
        let t = i as f64 * IMU_PERIOD;
        let stamp = stamp_ns(t);
        w.write_pose(stamp, &sim.trajectory.pose(t))
            .map_err(io(&seq_dir))?;
        let (a, g) = sim.imu_sample(i);
        w.write_imu(stamp, a, g).map_err(io(&seq_dir))?;
    }
    w.finish().map_err(io(&seq_dir))?;
    Ok(SimReport {
        sequence_dir: seq_dir,
        calib_dir,
        frames: written,
        lidar_scans: 2 * written,
        poses,
        elapsed: start.elapsed(),
    })
}
