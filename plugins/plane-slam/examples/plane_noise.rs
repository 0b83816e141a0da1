//! How noisy the plane observations of a depth source are, measured against
//! ground truth: recorded SLAM inputs (a node's `input_log`) are run through
//! the plane SLAM system, and every re-observation factor (a plane seen
//! again in a later submap) is evaluated with the keyframes at their **true**
//! poses and each plane at its first sighting. What is left is the
//! sighting-to-sighting error of the planes themselves, in the factor's S^3
//! tangent units: its robust standard deviation is what `plane_sigma`
//! should be for that depth source (the residual also holds the wrong
//! associations, hence the median-based estimate and the tail quantiles).
//! Calibrate on tuning sequences only. Synthetic data when the runs are.
//!
//! cargo run --release -p radarflow-plugin-plane-slam --example plane_noise -- [--set k=v,...] DIR...
//!
//! Each DIR holds `inputs.rfslam` and `truth.tum` (see `input_replay`).

use radarflow_plugin_plane_slam::backend::factor::FactorKind;
use radarflow_plugin_plane_slam::plane_slam_system::SlamParams;
use radarflow_plugin_plane_slam::tools::{recorded_run, slam_overrides};
use std::path::Path;

/// Median-absolute-deviation standard deviation (consistent for a normal).
fn robust_sigma(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let m = v[v.len() / 2];
    let mut d: Vec<f64> = v.iter().map(|x| (x - m).abs()).collect();
    d.sort_by(f64::total_cmp);
    1.4826 * d[d.len() / 2]
}

/// The raw (unwhitened) residuals of the re-observations of one run.
fn residuals(dir: &Path, params: &SlamParams) -> Result<Vec<[f64; 3]>, String> {
    let run = recorded_run::load(dir)?;
    let (slam, _) =
        recorded_run::replay(&run, params).map_err(|e| format!("{}: {e}", dir.display()))?;
    let truth = run.truth;
    let mut at_truth = slam.values().clone();
    // `load` matched one true pose to every logged frame.
    for (k, &frame) in slam.keyframe_frames().iter().enumerate() {
        at_truth.poses[k] = truth[frame];
    }
    let factors = &slam.graph().factors;
    for f in factors {
        if let FactorKind::PlaneObservation {
            base,
            pose,
            plane,
            measured,
        } = f.kind
            && base == pose
        {
            at_truth.planes[plane] = measured;
        }
    }
    Ok(factors
        .iter()
        .filter(
            |f| matches!(f.kind, FactorKind::PlaneObservation { base, pose, .. } if base != pose),
        )
        .map(|f| {
            let r = f.whitened_residual(&at_truth);
            [0, 1, 2].map(|i| r[i] * f.sigmas[i])
        })
        .collect())
}

fn main() {
    let mut params = SlamParams::default();
    let mut dirs = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        if a == "--set" {
            let Some(kv) = args.next() else {
                eprintln!("--set needs k=v,...");
                std::process::exit(2);
            };
            if let Err(e) = slam_overrides::apply(&mut params, &kv) {
                eprintln!("--set: {e}");
                std::process::exit(2);
            }
        } else {
            dirs.push(a);
        }
    }
    if dirs.is_empty() {
        eprintln!("no run folder given (each holds inputs.rfslam and truth.tum)");
        std::process::exit(2);
    }
    let mut all = Vec::new();
    for dir in dirs {
        match residuals(Path::new(&dir), &params) {
            Ok(r) => all.extend(r),
            Err(e) => {
                eprintln!("{e}");
                std::process::exit(1);
            }
        }
    }
    if all.len() < 10 {
        eprintln!("only {} re-observations: too few to say", all.len());
        std::process::exit(1);
    }
    let n = all.len();
    let axis = |i: usize| robust_sigma(all.iter().map(|r| r[i]).collect());
    let mut norms: Vec<f64> = all
        .iter()
        .map(|r| (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt())
        .collect();
    norms.sort_by(f64::total_cmp);
    let q = |p: f64| norms[((n as f64 * p) as usize).min(n - 1)];
    let sigmas = [axis(0), axis(1), axis(2)];
    println!(
        "{n} re-observations at the true poses: robust sigma per tangent axis {:.4} {:.4} {:.4} (mean {:.4}); residual norm median {:.4}, p90 {:.4}, p99 {:.4}",
        sigmas[0],
        sigmas[1],
        sigmas[2],
        sigmas.iter().sum::<f64>() / 3.0,
        q(0.5),
        q(0.9),
        q(0.99)
    );
}
