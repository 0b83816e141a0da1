//! Re-solves every factor graph of a `factor_graphs.jsonl` export with our
//! Levenberg-Marquardt, `REPEATS` times each, and prints the median time
//! and the final error per update: the Rust side of
//! benches/gtsam_plane_slam.py, run on the same file in the same session.
//!
//! PLANE_SLAM_GRAPHS=out/plane_slam/factor_graphs.jsonl \
//!     cargo bench -p radarflow-plugin-plane-slam --bench solve_exported

use radarflow_plugin_plane_slam::graph_export::import_graph;
use radarflow_plugin_plane_slam::levenberg_marquardt::LevenbergMarquardt;
use radarflow_plugin_plane_slam::solver::GraphSolver;
use std::time::Instant;

const REPEATS: usize = 7;

fn main() {
    let Ok(path) = std::env::var("PLANE_SLAM_GRAPHS") else {
        eprintln!("set PLANE_SLAM_GRAPHS to a factor_graphs.jsonl export; nothing to do");
        return;
    };
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("{path}: {e}");
            std::process::exit(1);
        }
    };
    let mut total = 0.0;
    let mut rows = Vec::new();
    for (n, line) in text.lines().filter(|l| !l.trim().is_empty()).enumerate() {
        let parsed = serde_json::from_str(line)
            .map_err(|e| e.to_string())
            .and_then(|v| import_graph(&v).map_err(|e| e.to_string()).map(|g| (v, g)));
        let (v, (graph, start)) = match parsed {
            Ok(x) => x,
            Err(e) => {
                eprintln!("{path} line {}: {e}", n + 1);
                std::process::exit(1);
            }
        };
        let mut times = Vec::new();
        let mut last = None;
        for _ in 0..REPEATS {
            let mut values = start.clone();
            let t = Instant::now();
            let report = LevenbergMarquardt::default().solve(&graph, &mut values);
            times.push(t.elapsed().as_secs_f64() * 1e3);
            last = Some(report);
        }
        times.sort_by(f64::total_cmp);
        let median = times[REPEATS / 2];
        total += median;
        match last {
            Some(Ok(r)) => {
                println!(
                    "update {:3}: {:4} factors | ours {median:8.3} ms median of {REPEATS} | error {:.4} -> {:.4} ({} it)",
                    v["update"],
                    graph.factors.len(),
                    r.initial_error,
                    r.final_error,
                    r.iterations
                );
                rows.push(serde_json::json!({"update": v["update"], "ms": median, "initial_error": r.initial_error,
                    "final_error": r.final_error, "iterations": r.iterations}));
            }
            Some(Err(e)) => {
                eprintln!("update {}: {e}", v["update"]);
                std::process::exit(1);
            }
            None => {}
        }
    }
    println!("total: ours {total:.2} ms over {} updates", rows.len());
    if let Ok(out) = std::env::var("PLANE_SLAM_BENCH_JSON")
        && let Err(e) = std::fs::write(&out, serde_json::Value::Array(rows).to_string())
    {
        eprintln!("{out}: {e}");
    }
}
