//! Insertion throughput, ours against the real OctoMap (Debian liboctomap-dev
//! 1.9.7, `insertPointCloud`, single thread), in one run on the same
//! synthetic scans at 0.1 m: a radar-like 16 x 128 depth image (max range
//! 7.59 m) and a LiDAR-like 64 x 1024 scan (no limit). Also memory per
//! million known voxels. Prints a Markdown table.
//!
//!   cargo bench -p radarflow-plugin-occupancy-mapper --bench insert
//!
//! Environment: `INSERT_BENCH_REPEAT` (best of N, default 5),
//! `INSERT_BENCH_RADAR_FRAMES` (default 100), `INSERT_BENCH_LIDAR_FRAMES`
//! (default 20).

#[path = "../testsupport/mod.rs"]
mod testsupport;

use testsupport::octomap_reference::{OctomapReference, ReferenceBench, write_scans};
use testsupport::synthetic::{RayPattern, SyntheticScan, hallway_sequence};

use radarflow_plugin_occupancy_mapper::{MapStats, OccupancyMap, ScanIntegrator, SensorModel};
use std::time::Instant;

fn env_usize(name: &str, default: usize) -> usize {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// Best time of `repeat` runs building a fresh map from all scans, and the
/// final map's statistics (unpruned, then pruned).
fn ours(
    scans: &[SyntheticScan],
    range: Option<f64>,
    threads: usize,
    repeat: usize,
) -> (f64, MapStats, MapStats) {
    let mut best = f64::MAX;
    let mut stats = (MapStats::default(), MapStats::default());
    for _ in 0..repeat {
        let mut map = OccupancyMap::new(0.1, SensorModel::default()).expect("0.1 m is valid");
        let mut integrator = ScanIntegrator::new(threads);
        let t0 = Instant::now();
        for s in scans {
            integrator.insert(&mut map, s.origin, &s.points, range);
        }
        best = best.min(t0.elapsed().as_secs_f64());
        let raw = map.stats();
        map.prune();
        stats = (raw, map.stats());
    }
    (best, stats.0, stats.1)
}

fn main() {
    // `cargo bench` passes `--bench`; `cargo test --benches` does not: there
    // the bench only has to build, so it returns at once.
    if !std::env::args().any(|a| a == "--bench") {
        eprintln!("insert bench: run it with `cargo bench` (skipped)");
        return;
    }
    let repeat = env_usize("INSERT_BENCH_REPEAT", 5);
    let dir = tempfile::tempdir().expect("temp dir");
    let octomap = match OctomapReference::build(dir.path()) {
        Ok(o) => Some(o),
        Err(e) => {
            eprintln!("OctoMap reference not available ({e}): ours only");
            None
        }
    };
    let cases = [
        (
            "radar 16x128, max range 7.59 m",
            RayPattern::radar(),
            env_usize("INSERT_BENCH_RADAR_FRAMES", 100),
            Some(7.59),
        ),
        (
            "LiDAR 64x1024, no max range",
            RayPattern::lidar(),
            env_usize("INSERT_BENCH_LIDAR_FRAMES", 20),
            None,
        ),
    ];
    println!("synthetic hallway scans, resolution 0.1 m, best of {repeat} runs per row\n");
    println!(
        "| scans | implementation | ms / frame | points / s | vs OctoMap | known voxels | occupied voxels | memory (MB) | bytes / known voxel |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    for (name, pattern, frames, range) in cases {
        let scans = hallway_sequence(&pattern, frames);
        let points: usize = scans.iter().map(|s| s.points.len()).sum();
        let reference: Option<ReferenceBench> = octomap.as_ref().and_then(|o| {
            let file = dir.path().join("scans.bin");
            write_scans(&file, &scans).ok()?;
            match o.bench(&file, range, repeat as u32) {
                Ok(b) => Some(b),
                Err(e) => {
                    eprintln!("OctoMap bench failed: {e}");
                    None
                }
            }
        });
        let row = |label: &str, secs: f64, known: u64, occ: u64, mem: u64| {
            let speedup = reference
                .map(|r| format!("{:.2}x", r.seconds / secs))
                .unwrap_or_else(|| "-".into());
            println!(
                "| {name} | {label} | {:.3} | {:.0} | {speedup} | {known} | {occ} | {:.2} | {:.1} |",
                secs * 1e3 / frames as f64,
                points as f64 / secs,
                mem as f64 / 1e6,
                mem as f64 / known.max(1) as f64,
            );
        };
        if let Some(r) = reference {
            row(
                "OctoMap 1.9.7 insertPointCloud (1 thread)",
                r.seconds,
                r.known_voxels,
                r.occupied_voxels,
                r.memory_bytes,
            );
        }
        for threads in [1, 2] {
            let (secs, raw, pruned) = ours(&scans, range, threads, repeat);
            row(
                &format!("ours, {threads} thread(s), unpruned"),
                secs,
                raw.known_voxels,
                raw.occupied_voxels,
                raw.memory_bytes as u64,
            );
            if threads == 2 {
                println!(
                    "| {name} | ours after prune() | - | - | - | {} | {} | {:.2} | {:.1} |",
                    pruned.known_voxels,
                    pruned.occupied_voxels,
                    pruned.memory_bytes as f64 / 1e6,
                    pruned.memory_bytes as f64 / pruned.known_voxels.max(1) as f64,
                );
            }
        }
    }
}
