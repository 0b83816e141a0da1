//! Doppler ego-velocity end to end on the simulator: `sim` -> `lidar-depth`
//! (oracle depth) -> `doppler-velocity` -> `velocity-eval`, scored against
//! the simulator's ground truth. Checks the Doppler sign convention: the
//! default (`doppler_sign = +1`, range rate negative approaching) recovers
//! the true velocity; the opposite sign recovers its negative.

use crate::support::{rows, run, run_graph};
use serde_json::Value;

const GRAPH: &str = r#"
[graph]
name = "doppler-e2e"

[[node]]
id = "radar"
plugin = "sim"
params = { scene = "hallway", seed = 3 SIM_EXTRA }

[[node]]
id = "depth"
plugin = "lidar-depth"
inputs = { lidar = "radar/lidar", radar = "radar/radar" }

[[node]]
id = "vel"
plugin = "doppler-velocity-imu"
inputs = { radar = "radar/radar", depth = "depth/depth", imu = "radar/imu" }
params = { mode = "MODE", doppler_sign = SIGN, extrinsics = [0.08, 0.0, -0.05, 0.0, 0.0, 0.0, 1.0] }

[[node]]
id = "eval"
plugin = "velocity-eval"
inputs = { estimate = "vel/velocity", truth = "radar/gt_velocity" }
params = { output = "eval.json", table = "eval.md", plot = "plot.png", method = "MODE SIGN", sequence = "hallway 3" }
"#;

/// The graph with `mode`, `sign` and the extra sim params run in `dir`: the
/// evaluator's row of this run.
fn run_mode(dir: &std::path::Path, mode: &str, sign: &str, sim_extra: &str) -> Value {
    let text = GRAPH
        .replace("MODE", mode)
        .replace("SIGN", sign)
        .replace("SIM_EXTRA", sim_extra);
    run(&text, &dir.join("g.toml"));
    let want = format!("{mode} {sign}");
    rows(&dir.join("eval.json"))
        .into_iter()
        .find(|r| r["method"] == want.as_str())
        .unwrap()
}

fn axes(v: &Value) -> [f64; 3] {
    ["vx", "vy", "vz"].map(|k| v[k].as_f64().unwrap())
}

#[test]
fn the_default_sign_recovers_the_simulated_velocity_and_the_opposite_sign_does_not() {
    let dir = tempfile::tempdir().unwrap();
    let mut robust_error = 0.0;
    for mode in ["lsq", "robust"] {
        let row = run_mode(dir.path(), mode, "1.0", ", frames = 4");
        assert_eq!(row["frames"], 4);
        assert_eq!(row["flagged"], 0, "{row}");
        let rmse = axes(&row["rmse"]);
        eprintln!("{mode}: RMSE {rmse:?}");
        assert!(rmse.iter().all(|&e| e < 0.15), "{mode}: {row}");
        robust_error = row["rmse"]["mean_error_norm"].as_f64().unwrap();
    }
    // The opposite convention estimates -v: the error is 2|v|. The rig is
    // still speeding up over these first frames (0.1-0.7 s of a 2 s ramp,
    // about 0.1-0.5 m/s), so compare with the right sign's error.
    let row = run_mode(dir.path(), "robust", "-1.0", ", frames = 4");
    let flipped = row["rmse_all"]["mean_error_norm"].as_f64().unwrap();
    assert!(
        flipped > 0.2 && flipped > 3.0 * robust_error,
        "flipped {flipped}, right sign {robust_error}: {row}"
    );
    assert!(dir.path().join("plot.png").exists());
    assert!(
        std::fs::read_to_string(dir.path().join("eval.md"))
            .unwrap()
            .contains("| robust 1.0 | hallway 3 | 4 | 0 |")
    );
}

#[test]
fn with_people_in_view_ransac_beats_least_squares_on_the_oracle_depth() {
    // Two people walking ahead and a door (movers = 3), frames 0-5. Plain
    // least squares also suffers from oracle pixels whose radar return is
    // weak (their Doppler is noise); RANSAC drops both kinds of outlier.
    let dir = tempfile::tempdir().unwrap();
    let err = |mode: &str| {
        let row = run_mode(dir.path(), mode, "1.0", ", movers = 3, frames = 6");
        eprintln!("{mode}: {}", row["rmse"]);
        row["rmse"]["mean_error_norm"].as_f64().unwrap()
    };
    let (lsq, robust) = (err("lsq"), err("robust"));
    assert!(robust < 0.6 * lsq, "robust {robust} vs lsq {lsq}");
}

#[test]
fn the_body_frame_velocity_with_the_gyro_is_the_simulated_base_velocity() {
    use radarflow_kinds::{Velocity, VelocityQuality};
    use radarflow_plugin_doppler_velocity::Extrinsics;
    use radarflow_plugin_sim::{SceneKind, SimOptions, Simulator};
    // The exact cascade velocity (what a perfect Doppler fit returns), the
    // rig's extrinsics and its noise-free gyro give the base's velocity in
    // its own frame; without the gyro the lever arm is missing in turns.
    let sim = Simulator::new(SceneKind::Hallway, 4, &SimOptions::default()).unwrap();
    let b = sim.calib.base_to_cascade;
    let ext = Extrinsics::from_values(&[
        b.translation[0],
        b.translation[1],
        b.translation[2],
        b.rotation[0],
        b.rotation[1],
        b.rotation[2],
        b.rotation[3],
    ])
    .unwrap();
    let (mut worst_with, mut worst_without) = (0.0f64, 0.0f64);
    for k in 0..600 {
        let t = 0.1 * k as f64;
        let radar = Velocity {
            velocity: sim.cascade_velocity(t),
            covariance: [[0.0; 3]; 3],
            inliers: 100,
            quality: VelocityQuality::Good,
        };
        let (_, gyro) = sim.trajectory.imu_ideal(t);
        let truth = sim
            .trajectory
            .pose(t)
            .inverse()
            .rotate(sim.trajectory.velocity(t));
        let dist = |v: [f64; 3]| {
            ((v[0] - truth[0]).powi(2) + (v[1] - truth[1]).powi(2) + (v[2] - truth[2]).powi(2))
                .sqrt()
        };
        worst_with = worst_with.max(dist(ext.to_body(&radar, gyro).velocity));
        worst_without = worst_without.max(dist(ext.to_body(&radar, [0.0; 3]).velocity));
    }
    assert!(worst_with < 1e-3, "with the gyro: {worst_with}");
    assert!(
        worst_without > 0.02,
        "the lever arm matters in turns: {worst_without}"
    );
}

#[test]
fn velocity_from_the_simulated_poses_matches_the_ground_truth_velocity() {
    // What a ColoRadar evaluation uses for its truth (poses only), checked
    // against the simulator's exact velocity.
    let dir = tempfile::tempdir().unwrap();
    let text = r#"
[graph]
name = "pose-velocity"

[[node]]
id = "radar"
plugin = "sim"
params = { scene = "office", seed = 2, frames = 5 }

[[node]]
id = "from_poses"
plugin = "pose-velocity"
inputs = { pose = "radar/pose" }

[[node]]
id = "eval"
plugin = "velocity-eval"
inputs = { estimate = "from_poses/velocity", truth = "radar/gt_velocity" }
params = { output = "eval.json", method = "pose differences", sequence = "office 2" }
"#;
    let report = run_graph(text, &dir.path().join("g.toml"));
    assert!(report.succeeded(), "{report}");
    let row = &rows(&dir.path().join("eval.json"))[0];
    // The last pose has no successor: 4 velocities for 5 poses.
    assert_eq!(row["frames"], 4, "{row}");
    let rmse = axes(&row["rmse"]);
    assert!(rmse.iter().all(|&e| e < 0.03), "{row}");
}

#[test]
fn a_written_and_replayed_sequence_keeps_the_doppler_convention() {
    // `radarflow simulate` writes the ColoRadar layout; the `coloradar`
    // source replays it and `pose-velocity` derives the truth from the
    // interpolated poses, as for a real recording.
    use radarflow_plugin_sim::{SceneKind, SimOptions, simulate};
    let dir = tempfile::tempdir().unwrap();
    let seq = simulate(
        SceneKind::Hallway,
        5,
        8,
        dir.path(),
        &SimOptions::default(),
        &|_| {},
    )
    .unwrap()
    .sequence_dir;
    let text = format!(
        r#"
[graph]
name = "replayed"

[[node]]
id = "replay"
plugin = "coloradar"
params = {{ sequence = "{}", rate = "fast" }}

[[node]]
id = "depth"
plugin = "lidar-depth"
inputs = {{ lidar = "replay/lidar", radar = "replay/radar" }}

[[node]]
id = "velocity"
plugin = "doppler-velocity"
inputs = {{ radar = "replay/radar", depth = "depth/depth" }}

[[node]]
id = "truth"
plugin = "pose-velocity"
inputs = {{ pose = "replay/pose" }}

[[node]]
id = "eval"
plugin = "velocity-eval"
inputs = {{ estimate = "velocity/velocity", truth = "truth/velocity" }}
params = {{ output = "eval.json", method = "robust", sequence = "replayed" }}
"#,
        seq.display()
    );
    let report = run_graph(&text, &dir.path().join("g.toml"));
    assert!(report.succeeded(), "{report}");
    let row = &rows(&dir.path().join("eval.json"))[0];
    assert_eq!(row["frames"], 7, "{row}");
    let rmse = axes(&row["rmse"]);
    assert!(rmse.iter().all(|&e| e < 0.15), "{row}");
}
