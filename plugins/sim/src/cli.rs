//! `radarflow simulate`: the logic behind the CLI subcommand.

use crate::scene::SceneKind;
use crate::simulator::SimOptions;
use crate::writer::{SimReport, simulate};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::Path;

/// Simulates `frames` frames of `scene` (hallway, lab or office) from `seed`
/// into `out`, with a progress bar on stderr unless `quiet`; prints where the
/// sequence went and how long it took.
pub fn cli_simulate(
    scene: &str,
    seed: u64,
    frames: u64,
    out: &Path,
    quiet: bool,
) -> Result<SimReport, String> {
    let kind: SceneKind = scene.parse()?;
    let pb = if quiet {
        ProgressBar::hidden()
    } else {
        let pb = ProgressBar::new(frames);
        pb.set_style(
            ProgressStyle::with_template(
                "{spinner} [{elapsed_precise}] {bar:40} {pos}/{len} frames {per_sec} eta {eta}",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        pb
    };
    let report = simulate(kind, seed, frames, out, &SimOptions::default(), &|n| {
        pb.set_position(n)
    });
    pb.finish_and_clear();
    let report = report?;
    if !quiet {
        eprintln!(
            "wrote {} radar frames, {} LiDAR scans, {} poses to {} (calibration in {}) in {:.1} s",
            report.frames,
            report.lidar_scans,
            report.poses,
            report.sequence_dir.display(),
            report.calib_dir.display(),
            report.elapsed.as_secs_f64()
        );
    }
    Ok(report)
}
