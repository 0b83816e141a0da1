//! The ATE table of graphs/slam_ate_eval.toml runs: for each run folder
//! (its `out/slam_ate`), each SLAM variant's sub-folder (e.g.
//! `learned_doppler`: learned depth, planes + Doppler) holds `truth.tum`,
//! `odometry.tum`, `estimate.tum` (the online pose stream, written by
//! trajectory-eval) and `slam.tum` (the smoothed trajectory, written by the
//! SLAM node); this prints odometry, online and smoothed ATE (RMSE after
//! SE(3) alignment) with the reductions, as Markdown. Synthetic data when
//! the runs are.
//!
//! cargo run --release -p radarflow-plugin-plane-slam --example tum_ate -- NAME=DIR...

use radarflow_kinds::tum::read_tum;
use radarflow_plugin_trajectory_eval::report::evaluate;
use std::path::Path;

/// The variant folders of a run (those with a `slam.tum`), sorted.
fn variants(dir: &Path) -> Result<Vec<String>, String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .map_err(|e| format!("{}: {e}", dir.display()))?
        .filter_map(|e| e.ok())
        .filter(|e| e.path().join("slam.tum").is_file())
        .filter_map(|e| e.file_name().to_str().map(str::to_string))
        .collect();
    v.sort();
    Ok(v)
}

fn row(name: &str, dir: &Path, variant: &str) -> Result<String, String> {
    let d = dir.join(variant);
    let (stamps, truth) = read_tum(&d.join("truth.tum"))?;
    let (_, odometry) = read_tum(&d.join("odometry.tum"))?;
    let (_, online) = read_tum(&d.join("estimate.tum"))?;
    let (_, smoothed) = read_tum(&d.join("slam.tum"))?;
    let n = truth
        .len()
        .min(odometry.len())
        .min(online.len())
        .min(smoothed.len());
    let on = evaluate(
        name,
        &stamps[..n],
        &truth[..n],
        &odometry[..n],
        &online[..n],
        5,
    );
    let sm = evaluate(
        name,
        &stamps[..n],
        &truth[..n],
        &odometry[..n],
        &smoothed[..n],
        5,
    );
    Ok(format!(
        "| {name} | {variant} | {n} | {:.3} | {:.3} ({:+.0} %) | {:.3} ({:+.0} %) |",
        on.odometry.ate_rmse,
        on.estimate.ate_rmse,
        -100.0 * on.ate_reduction,
        sm.estimate.ate_rmse,
        -100.0 * sm.ate_reduction
    ))
}

fn main() {
    let mut rows = vec![
        "| sequence | depth_factors | frames | odometry ATE m | SLAM ATE online m | SLAM ATE smoothed m |"
            .to_string(),
        "|---|---|---|---|---|---|".to_string(),
    ];
    for arg in std::env::args().skip(1) {
        let Some((name, dir)) = arg.split_once('=') else {
            eprintln!("expected NAME=DIR, found `{arg}`");
            std::process::exit(2);
        };
        let names = match variants(Path::new(dir)) {
            Ok(v) => v,
            Err(e) => {
                eprintln!("{e}");
                std::process::exit(1);
            }
        };
        for variant in &names {
            match row(name, Path::new(dir), variant) {
                Ok(r) => rows.push(r),
                Err(e) => {
                    eprintln!("{e}");
                    std::process::exit(1);
                }
            }
        }
    }
    println!("{}", rows.join("\n"));
}
