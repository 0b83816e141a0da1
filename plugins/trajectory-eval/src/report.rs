//! The evaluation table of one sequence and the files it is written to.

use crate::trajectory_error::{TrajectoryErrors, trajectory_errors};
use nalgebra::Isometry3;
use radarflow_kinds::picture::{Canvas, CanvasError};
use radarflow_kinds::tum::write_tum;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::Path;

/// Odometry and estimate errors of one sequence.
#[derive(Clone, Debug, Serialize)]
pub struct EvaluationReport {
    /// Sequence name.
    pub sequence: String,
    /// Duration covered, s.
    pub duration_s: f64,
    /// Path length of the ground truth, m.
    pub path_length_m: f64,
    /// The odometry baseline.
    pub odometry: TrajectoryErrors,
    /// The estimate.
    pub estimate: TrajectoryErrors,
    /// 1 - ATE(estimate) / ATE(odometry): 0.5 means half the error.
    pub ate_reduction: f64,
}

/// Why the results could not be written.
#[derive(Debug)]
pub enum ReportError {
    /// A file could not be written.
    Io(std::io::Error),
    /// The picture failed.
    Picture(CanvasError),
}

impl std::fmt::Display for ReportError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Io(e) => write!(f, "cannot write results: {e}"),
            Self::Picture(e) => e.fmt(f),
        }
    }
}

impl std::error::Error for ReportError {}

/// Evaluates both trajectories against the truth.
pub fn evaluate(
    sequence: &str,
    stamps: &[f64],
    truth: &[Isometry3<f64>],
    odometry: &[Isometry3<f64>],
    estimate: &[Isometry3<f64>],
    rpe_delta: usize,
) -> EvaluationReport {
    let odo = trajectory_errors(odometry, truth, rpe_delta);
    let est = trajectory_errors(estimate, truth, rpe_delta);
    let path_length_m = truth
        .windows(2)
        .map(|w| (w[1].translation.vector - w[0].translation.vector).norm())
        .sum();
    EvaluationReport {
        sequence: sequence.to_string(),
        duration_s: match (stamps.first(), stamps.last()) {
            (Some(a), Some(b)) => b - a,
            _ => 0.0,
        },
        path_length_m,
        ate_reduction: if odo.ate_rmse > 0.0 {
            1.0 - est.ate_rmse / odo.ate_rmse
        } else {
            0.0
        },
        odometry: odo,
        estimate: est,
    }
}

/// The Markdown table of reports (one or several sequences).
pub fn markdown(reports: &[EvaluationReport]) -> String {
    let mut s = String::from(
        "| sequence | frames | path m | trajectory | ATE RMSE m | ATE max m | RPE t m | RPE rot deg | final drift m |\n|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in reports {
        for (name, e) in [("odometry", &r.odometry), ("estimate", &r.estimate)] {
            let _ = writeln!(
                s,
                "| {} | {} | {:.1} | {name} | {:.3} | {:.3} | {:.3} | {:.2} | {:.3} |",
                r.sequence,
                e.poses,
                r.path_length_m,
                e.ate_rmse,
                e.ate_max,
                e.rpe_translation_rmse,
                e.rpe_rotation_rmse_deg,
                e.final_drift
            );
        }
        let _ = writeln!(
            s,
            "| {} | | | ATE reduction | {:.1} % | | | | |",
            r.sequence,
            100.0 * r.ate_reduction
        );
    }
    s
}

/// A top-down picture: truth black, odometry blue, estimate red.
pub fn trajectory_picture(
    truth: &[Isometry3<f64>],
    odometry: &[Isometry3<f64>],
    estimate: &[Isometry3<f64>],
) -> Canvas {
    let xy = |v: &[Isometry3<f64>]| -> Vec<[f64; 2]> {
        v.iter()
            .map(|p| [p.translation.x, p.translation.y])
            .collect()
    };
    let (t, o, e) = (xy(truth), xy(odometry), xy(estimate));
    let mut c = Canvas::fitting(t.iter().chain(&o).chain(&e).copied(), 900);
    c.polyline(&o, 1, [40, 90, 230]);
    c.polyline(&t, 1, [0, 0, 0]);
    c.polyline(&e, 1, [220, 30, 30]);
    c.scale_bar();
    c
}

/// Writes the JSON, Markdown, TUM files and picture into `dir`.
pub fn write_all(
    dir: &Path,
    report: &EvaluationReport,
    stamps: &[f64],
    truth: &[Isometry3<f64>],
    odometry: &[Isometry3<f64>],
    estimate: &[Isometry3<f64>],
) -> Result<(), ReportError> {
    std::fs::create_dir_all(dir).map_err(ReportError::Io)?;
    let json = serde_json::to_string_pretty(report).map_err(|e| ReportError::Io(e.into()))?;
    std::fs::write(dir.join("trajectory_eval.json"), json).map_err(ReportError::Io)?;
    std::fs::write(
        dir.join("trajectory_eval.md"),
        markdown(std::slice::from_ref(report)),
    )
    .map_err(ReportError::Io)?;
    for (name, poses) in [
        ("truth", truth),
        ("odometry", odometry),
        ("estimate", estimate),
    ] {
        let stamped: Vec<(f64, Isometry3<f64>)> =
            stamps.iter().copied().zip(poses.iter().copied()).collect();
        write_tum(&dir.join(format!("{name}.tum")), &stamped).map_err(ReportError::Io)?;
    }
    trajectory_picture(truth, odometry, estimate)
        .save(&dir.join("trajectories.png"))
        .map_err(ReportError::Picture)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_table_and_files_are_written() {
        let truth: Vec<_> = (0..30)
            .map(|i| Isometry3::translation(0.2 * i as f64, 0.0, 0.0))
            .collect();
        let odo: Vec<_> = truth
            .iter()
            .enumerate()
            .map(|(i, p)| Isometry3::translation(0.0, 0.01 * (i * i) as f64, 0.0) * p)
            .collect();
        let est: Vec<_> = truth
            .iter()
            .enumerate()
            .map(|(i, p)| Isometry3::translation(0.0, 0.002 * (i * i) as f64, 0.0) * p)
            .collect();
        let stamps: Vec<f64> = (0..30).map(|i| 0.2 * i as f64).collect();
        let r = evaluate("line", &stamps, &truth, &odo, &est, 5);
        assert!(r.estimate.ate_rmse < r.odometry.ate_rmse);
        let want = 1.0 - r.estimate.ate_rmse / r.odometry.ate_rmse;
        assert!(
            (r.ate_reduction - want).abs() < 1e-12 && r.ate_reduction > 0.5,
            "{r:?}"
        );
        assert!((r.path_length_m - 5.8).abs() < 1e-9);
        let md = markdown(std::slice::from_ref(&r));
        assert!(md.contains("| line | 30 | 5.8 | odometry |"), "{md}");
        assert!(
            md.contains(&format!("ATE reduction | {:.1} %", 100.0 * want)),
            "{md}"
        );
        let dir = std::env::temp_dir().join(format!("radarflow-eval-{}", std::process::id()));
        write_all(&dir, &r, &stamps, &truth, &odo, &est).unwrap();
        for f in [
            "trajectory_eval.json",
            "trajectory_eval.md",
            "truth.tum",
            "estimate.tum",
            "trajectories.png",
        ] {
            assert!(dir.join(f).is_file(), "{f}");
        }
        std::fs::remove_dir_all(dir).unwrap();
    }
}
