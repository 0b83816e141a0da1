//! Re-solves every factor graph of a `factor_graphs.jsonl` export with our
//! Levenberg-Marquardt (and, built with `--features factrs`, with factrs'
//! behind the same `GraphSolver` trait), `REPEATS` times each, and prints
//! the median time and the final error per update: the Rust side of
//! benches/gtsam_plane_slam.py, run on the same file in the same session.
//!
//! PLANE_SLAM_GRAPHS=out/plane_slam/factor_graphs.jsonl \
//!     cargo bench -p radarflow-plugin-plane-slam --bench solve_exported [--features factrs]
//!
//! PLANE_SLAM_BENCH_JSON=path writes the rows as JSON too;
//! PLANE_SLAM_SOLVERS=ours,ours_no_extrapolation,ours_before,factrs picks
//! the columns.

use radarflow_plugin_plane_slam::backend::factor::Values;
use radarflow_plugin_plane_slam::backend::factor_graph::FactorGraph;
use radarflow_plugin_plane_slam::backend::levenberg_marquardt::LevenbergMarquardt;
use radarflow_plugin_plane_slam::backend::solver::{GraphSolver, SolveError, SolveReport};
use radarflow_plugin_plane_slam::tools::graph_export::import_graph;
use std::time::Instant;

#[path = "solve_exported/dense_nalgebra_lm.rs"]
mod dense_nalgebra_lm;

const REPEATS: usize = 7;

/// Makes a fresh solver.
type SolverMaker = fn() -> Box<dyn GraphSolver>;

/// The solvers compared: a name and a maker of a fresh solver.
fn solvers() -> Vec<(&'static str, SolverMaker)> {
    #[allow(unused_mut)]
    let mut list: Vec<(&'static str, SolverMaker)> = vec![
        ("ours", || Box::new(LevenbergMarquardt::default())),
        ("ours_no_extrapolation", || {
            Box::new(LevenbergMarquardt {
                max_step_extrapolation: 1.0,
                ..LevenbergMarquardt::default()
            })
        }),
        ("ours_before", || {
            Box::new(dense_nalgebra_lm::DenseNalgebraLm(
                LevenbergMarquardt::default(),
            ))
        }),
    ];
    #[cfg(feature = "factrs")]
    list.push(("factrs", || {
        Box::new(
            radarflow_plugin_plane_slam::backend::factrs_solver::FactrsLevenbergMarquardt::default(
            ),
        )
    }));
    list
}

/// CPU time of the calling thread in ms (not advanced while the thread
/// waits for a core: on a machine shared with other builds the wall clock
/// is not).
fn thread_cpu_ms() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_THREAD_CPUTIME_ID is
    // supported on Linux, and on failure `ts` stays zero.
    unsafe {
        libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts);
    }
    ts.tv_sec as f64 * 1e3 + ts.tv_nsec as f64 * 1e-6
}

/// Median wall and thread-CPU times in ms over `REPEATS` solves from
/// `start`, and the last report.
fn timed(
    make: SolverMaker,
    graph: &FactorGraph,
    start: &Values,
) -> (f64, f64, Result<SolveReport, SolveError>) {
    let mut wall = Vec::new();
    let mut cpu = Vec::new();
    let mut last = Err(SolveError::EmptyGraph);
    for _ in 0..REPEATS {
        let mut values = start.clone();
        let c = thread_cpu_ms();
        let t = Instant::now();
        last = make().solve(graph, &mut values);
        wall.push(t.elapsed().as_secs_f64() * 1e3);
        cpu.push(thread_cpu_ms() - c);
    }
    wall.sort_by(f64::total_cmp);
    cpu.sort_by(f64::total_cmp);
    (wall[REPEATS / 2], cpu[REPEATS / 2], last)
}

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
    // PLANE_SLAM_SOLVERS=ours,factrs keeps only the named columns.
    let wanted = std::env::var("PLANE_SLAM_SOLVERS").ok();
    let solvers: Vec<_> = solvers()
        .into_iter()
        .filter(|(name, _)| {
            wanted
                .as_deref()
                .is_none_or(|w| w.split(',').any(|x| x.trim() == *name))
        })
        .collect();
    let mut totals = vec![(0.0, 0.0); solvers.len()];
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
        let mut row = serde_json::json!({"update": v["update"], "factors": graph.factors.len()});
        let mut line = format!(
            "update {:3}: {:4} factors",
            v["update"],
            graph.factors.len()
        );
        for (k, (name, make)) in solvers.iter().enumerate() {
            let (median, cpu, report) = timed(*make, &graph, &start);
            totals[k].0 += median;
            totals[k].1 += cpu;
            match report {
                Ok(r) => {
                    line += &format!(
                        " | {name} {median:8.3} ms (cpu {cpu:7.3}), error {:.4} -> {:.7} ({} it)",
                        r.initial_error, r.final_error, r.iterations
                    );
                    row[*name] = serde_json::json!({"ms": median, "cpu_ms": cpu, "initial_error": r.initial_error,
                        "final_error": r.final_error, "iterations": r.iterations});
                }
                Err(e) => {
                    eprintln!("update {}: {name}: {e}", v["update"]);
                    std::process::exit(1);
                }
            }
        }
        println!("{line}");
        rows.push(row);
    }
    for ((name, _), (wall, cpu)) in solvers.iter().zip(&totals) {
        println!(
            "total: {name} {wall:.2} ms wall, {cpu:.2} ms thread CPU over {} updates (medians of {REPEATS} each)",
            rows.len()
        );
    }
    if let Ok(out) = std::env::var("PLANE_SLAM_BENCH_JSON")
        && let Err(e) = std::fs::write(&out, serde_json::Value::Array(rows).to_string())
    {
        eprintln!("{out}: {e}");
    }
}
