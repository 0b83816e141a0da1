//! Plane SLAM on generated sequences without synthesising the radar (the
//! expensive part of the `sim` plugin): the same LiDAR scans, the same
//! `lidar-depth` projection onto the radar's angle tables (the oracle depth
//! of graphs/plane_slam.toml), the same `noisy-odometry` model. For tuning
//! and for the evaluation table over several sequences. Synthetic data.
//!
//! cargo run --release -p radarflow-plugin-plane-slam --example sequence_eval -- \
//!     [--frames N] [--odometry-seed S] [--out FILE.md] [--export GRAPHS.jsonl] SCENE:SEED...
//!
//! `--export` writes the factor graph of every update of the first sequence
//! (for benches/gtsam_plane_slam.py).
//!
//! Environment: `PLANE_SLAM_SET="key=value,..."` overrides SLAM parameters
//! (comma-separated; the keys and their checks are
//! `radarflow_plugin_plane_slam::tools::slam_overrides`, e.g.
//! `plane_sigma=0.02,huber=2`; `octree=1` builds the submaps in the
//! occupancy octree). Unset or empty: the defaults. A bad list stops the
//! example with exit status 2. Only this example reads it (docs/plane_slam.md).

use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion};
use radarflow_kinds::lidar::project;
use radarflow_plugin_noisy_odometry::drift_model::{DriftParams, DriftingOdometry};
use radarflow_plugin_plane_slam::plane_slam_system::{PlaneSlam, SlamParams};
use radarflow_plugin_plane_slam::tools::slam_overrides;
use radarflow_plugin_sim::simulator::{SimOptions, Simulator};
use radarflow_plugin_trajectory_eval::report::{EvaluationReport, evaluate, markdown};

fn iso(t: [f64; 3], q: [f64; 4]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(t[0], t[1], t[2]),
        UnitQuaternion::from_quaternion(Quaternion::new(q[3], q[0], q[1], q[2])),
    )
}

fn run(
    scene: &str,
    seed: u64,
    frames: u64,
    odo_seed: u64,
    params: &SlamParams,
    export: Option<&str>,
) -> Result<(EvaluationReport, EvaluationReport, f64), String> {
    let sim = Simulator::new(scene.parse()?, seed, &SimOptions::default())?;
    let az = sim.radar.azimuth().to_vec();
    let el = sim.radar.elevation()[8..24].to_vec();
    let r_max = sim.radar.ranges().last().copied().unwrap_or(0.0);
    let c_from_l = sim.cascade_from_lidar();
    let mut odo = DriftingOdometry::new(DriftParams {
        seed: odo_seed,
        ..DriftParams::default()
    });
    let mut params = params.clone();
    params.record_graphs = export.is_some();
    let mut slam = PlaneSlam::new(params);
    let (mut truth, mut odometry, mut online, mut stamps) = (vec![], vec![], vec![], vec![]);
    let (mut depth, mut valid) = (
        vec![0f32; az.len() * el.len()],
        vec![0u8; az.len() * el.len()],
    );
    for k in 0..frames {
        let t = Simulator::radar_time(k);
        let scan = sim.lidar_scan(t, (1 << 40) | k);
        let pts = scan.iter().map(|p| {
            let q = c_from_l.apply([p[0] as f64, p[1] as f64, p[2] as f64]);
            [q[0] as f32, q[1] as f32, q[2] as f32, p[3]]
        });
        project(pts, &az, &el, r_max, 10.0, &mut depth, &mut valid);
        let mut points = Vec::new();
        for (e, &elv) in el.iter().enumerate() {
            for (a, &azv) in az.iter().enumerate() {
                let i = e * az.len() + a;
                if valid[i] != 0 {
                    let r = depth[i] as f64;
                    let (elv, azv) = (elv as f64, azv as f64);
                    points.push(Point3::new(
                        r * elv.cos() * azv.cos(),
                        r * elv.cos() * azv.sin(),
                        r * elv.sin(),
                    ));
                }
            }
        }
        let gt = sim.cascade_pose(t);
        let gt = iso(gt.translation, gt.rotation);
        let o = odo.step(gt);
        online.push(slam.add_frame(o, &points).map_err(|e| e.to_string())?);
        truth.push(gt);
        odometry.push(o);
        stamps.push(t);
    }
    slam.finish().map_err(|e| e.to_string())?;
    if let Some(path) = export {
        let lines: Vec<String> = slam
            .exported_graphs()
            .iter()
            .map(|g| g.to_string())
            .collect();
        std::fs::write(path, lines.join("\n") + "\n").map_err(|e| format!("{path}: {e}"))?;
    }
    let name = format!("{scene}_seed{seed}");
    let solve_ms: Vec<f64> = slam
        .updates()
        .iter()
        .map(|u| u.solve.seconds * 1e3)
        .collect();
    let mean_ms = solve_ms.iter().sum::<f64>() / solve_ms.len().max(1) as f64;
    Ok((
        evaluate(
            &format!("{name} (online)"),
            &stamps,
            &truth,
            &odometry,
            &online,
            5,
        ),
        evaluate(
            &format!("{name} (smoothed)"),
            &stamps,
            &truth,
            &odometry,
            &slam.trajectory(),
            5,
        ),
        mean_ms,
    ))
}

fn main() {
    let mut args = std::env::args().skip(1);
    let (mut frames, mut odo_seed, mut out, mut seqs) = (150u64, 1u64, None, vec![]);
    let mut export: Option<String> = None;
    while let Some(a) = args.next() {
        match a.as_str() {
            "--frames" => frames = args.next().and_then(|v| v.parse().ok()).unwrap_or(frames),
            "--odometry-seed" => {
                odo_seed = args.next().and_then(|v| v.parse().ok()).unwrap_or(odo_seed)
            }
            "--out" => out = args.next(),
            "--export" => export = args.next(),
            s => seqs.push(s.to_string()),
        }
    }
    let mut params = SlamParams::default();
    if let Err(e) = slam_overrides::apply(
        &mut params,
        &std::env::var("PLANE_SLAM_SET").unwrap_or_default(),
    ) {
        eprintln!("PLANE_SLAM_SET: {e}");
        std::process::exit(2);
    }
    let mut reports = Vec::new();
    for s in &seqs {
        let Some((scene, seed)) = s
            .split_once(':')
            .and_then(|(a, b)| Some((a, b.parse().ok()?)))
        else {
            eprintln!("expected SCENE:SEED, found `{s}`");
            std::process::exit(2);
        };
        match run(
            scene,
            seed,
            frames,
            odo_seed,
            &params,
            export.take().as_deref(),
        ) {
            Ok((online, smoothed, ms)) => {
                eprintln!(
                    "{s}: ATE odometry {:.3} online {:.3} ({:.0} %) smoothed {:.3} ({:.0} %), solve {ms:.2} ms mean",
                    online.odometry.ate_rmse,
                    online.estimate.ate_rmse,
                    100.0 * online.ate_reduction,
                    smoothed.estimate.ate_rmse,
                    100.0 * smoothed.ate_reduction
                );
                reports.push(online);
                reports.push(smoothed);
            }
            Err(e) => {
                eprintln!("{s}: {e}");
                std::process::exit(1);
            }
        }
    }
    let md = markdown(&reports);
    print!("{md}");
    if let Some(path) = out
        && let Err(e) = std::fs::write(&path, md)
    {
        eprintln!("cannot write {path}: {e}");
        std::process::exit(1);
    }
}
