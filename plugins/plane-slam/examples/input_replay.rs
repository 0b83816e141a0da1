//! Replays recorded SLAM inputs (a node's `input_log`, see
//! `radarflow_plugin_plane_slam::tools::input_log`) through the plane SLAM system
//! with parameter variants, and prints the ATE of each against the ground
//! truth beside the log: for tuning SLAM and for comparing SLAM changes over
//! many sequences in seconds, without the radar synthesis and the depth net.
//! With the node's own parameters (give those its graph sets with `--base`)
//! the replay gives the node's trajectory bit for bit. Synthetic data when
//! the recorded runs are.
//!
//! cargo run --release -p radarflow-plugin-plane-slam --example input_replay -- \
//!     [--base k=v,...] [--variant NAME:k=v,...]... DIR...
//!
//! Each DIR holds `inputs.rfslam` (the log) and `truth.tum` (trajectory-eval
//! writes it into its `out_dir`). `--base` applies to every variant (give
//! the node's graph params here, e.g. `velocity_scale=1.028`); without
//! `--variant` the one variant is `base`. Keys: src/tools/slam_overrides.rs.

use radarflow_plugin_plane_slam::plane_slam_system::SlamParams;
use radarflow_plugin_plane_slam::tools::{recorded_run, slam_overrides};
use radarflow_plugin_trajectory_eval::report::evaluate;
use std::path::{Path, PathBuf};

/// ATE reduction against the odometry, online and smoothed, and the solve
/// time in total.
struct Outcome {
    odometry_ate: f64,
    online: f64,
    smoothed: f64,
    solve_ms: f64,
}

fn replay(dir: &Path, params: &SlamParams) -> Result<Outcome, String> {
    let run = recorded_run::load(dir)?;
    let (slam, online) =
        recorded_run::replay(&run, params).map_err(|e| format!("{}: {e}", dir.display()))?;
    let stamps: Vec<f64> = run.log.frames.iter().map(|f| f.stamp).collect();
    let odometry: Vec<_> = run.log.frames.iter().map(|f| f.odometry).collect();
    if stamps.len() < 2 {
        return Err(format!("{}: fewer than 2 frames", dir.display()));
    }
    let name = dir.display().to_string();
    let on = evaluate(&name, &stamps, &run.truth, &odometry, &online, 5);
    let sm = evaluate(&name, &stamps, &run.truth, &odometry, &slam.trajectory(), 5);
    Ok(Outcome {
        odometry_ate: on.odometry.ate_rmse,
        online: on.ate_reduction,
        smoothed: sm.ate_reduction,
        solve_ms: slam.updates().iter().map(|u| u.solve.seconds * 1e3).sum(),
    })
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => v[n / 2],
        n => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

fn fail(msg: String) -> ! {
    eprintln!("{msg}");
    std::process::exit(2);
}

fn main() {
    let mut args = std::env::args().skip(1);
    let mut base = String::new();
    let mut variants: Vec<(String, String)> = Vec::new();
    let mut dirs: Vec<PathBuf> = Vec::new();
    while let Some(a) = args.next() {
        match a.as_str() {
            "--base" => {
                base = args
                    .next()
                    .unwrap_or_else(|| fail("--base needs k=v,...".into()))
            }
            "--variant" => {
                let v = args
                    .next()
                    .unwrap_or_else(|| fail("--variant needs NAME:k=v,...".into()));
                let (name, kv) = v.split_once(':').unwrap_or((&v, ""));
                variants.push((name.to_string(), kv.to_string()));
            }
            d => dirs.push(PathBuf::from(d)),
        }
    }
    if dirs.is_empty() {
        fail("no run folder given (each holds inputs.rfslam and truth.tum)".into());
    }
    if variants.is_empty() {
        variants.push(("base".into(), String::new()));
    }
    let params: Vec<SlamParams> = variants
        .iter()
        .map(|(name, kv)| {
            let mut p = SlamParams::default();
            slam_overrides::apply(&mut p, &base)
                .and_then(|()| slam_overrides::apply(&mut p, kv))
                .unwrap_or_else(|e| fail(format!("variant {name}: {e}")));
            p
        })
        .collect();
    let jobs: Vec<(usize, usize)> = (0..dirs.len())
        .flat_map(|d| (0..params.len()).map(move |v| (d, v)))
        .collect();
    let workers = std::thread::available_parallelism().map_or(1, |n| n.get());
    let next = std::sync::atomic::AtomicUsize::new(0);
    let results: Vec<std::sync::Mutex<Option<Result<Outcome, String>>>> =
        jobs.iter().map(|_| std::sync::Mutex::new(None)).collect();
    std::thread::scope(|s| {
        for _ in 0..workers {
            s.spawn(|| {
                loop {
                    let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    let Some(&(d, v)) = jobs.get(i) else { break };
                    let r = replay(&dirs[d], &params[v]);
                    if let Ok(mut slot) = results[i].lock() {
                        *slot = Some(r);
                    }
                }
            });
        }
    });
    let mut table: Vec<Vec<Option<Outcome>>> = (0..dirs.len())
        .map(|_| (0..params.len()).map(|_| None).collect())
        .collect();
    for (&(d, v), r) in jobs.iter().zip(results) {
        match r.into_inner().ok().flatten() {
            Some(Ok(o)) => table[d][v] = Some(o),
            Some(Err(e)) => fail(e),
            None => fail(format!("{}: no result", dirs[d].display())),
        }
    }
    let pct = |x: f64| -100.0 * x;
    print!("| run | odometry ATE m |");
    for (name, _) in &variants {
        print!(" {name} smoothed (online) |");
    }
    println!();
    println!("|---|---|{}", "---|".repeat(variants.len()));
    for (d, row) in table.iter().enumerate() {
        let odo = row.iter().flatten().map(|o| o.odometry_ate).next();
        print!("| {} | {:.3} |", dirs[d].display(), odo.unwrap_or(f64::NAN));
        for o in row.iter().flatten() {
            print!(" {:+.0} % ({:+.0} %) |", pct(o.smoothed), pct(o.online));
        }
        println!();
    }
    for (v, (name, kv)) in variants.iter().enumerate() {
        let col: Vec<&Outcome> = table.iter().filter_map(|r| r[v].as_ref()).collect();
        let met = |f: fn(&Outcome) -> f64| col.iter().filter(|o| f(o) >= 0.5).count();
        let worse = col.iter().filter(|o| o.smoothed < 0.0).count();
        println!(
            "{name} [{kv}]: smoothed median {:+.0} %, {}/{} meet -50 %, {worse} worse than odometry; online median {:+.0} %, {}/{} meet; solve {:.0} ms per run",
            pct(median(col.iter().map(|o| o.smoothed).collect())),
            met(|o| o.smoothed),
            col.len(),
            pct(median(col.iter().map(|o| o.online).collect())),
            met(|o| o.online),
            col.len(),
            col.iter().map(|o| o.solve_ms).sum::<f64>() / col.len().max(1) as f64,
        );
    }
}
