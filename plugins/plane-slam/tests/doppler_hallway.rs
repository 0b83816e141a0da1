//! The Doppler translation factor against the failure it is for: an
//! odometry with a scale error along a featureless hallway, where walls,
//! floor and ceiling fix heading, height and lateral position but nothing
//! fixes the position along the hallway. Synthetic data: ray-cast corridor,
//! `noisy-odometry` with a pure 5 % scale error, and velocities from the
//! true motion plus deterministic 0.04 m/s noise (the Doppler estimator's
//! RMSE on simulated frames).

use nalgebra::{Isometry3, Matrix3, Vector3};
use radarflow_plugin_noisy_odometry::drift_model::{DriftParams, DriftingOdometry};
use radarflow_plugin_plane_slam::backend::factor::{Factor, FactorKind, Values};
use radarflow_plugin_plane_slam::backend::factor_graph::FactorGraph;
use radarflow_plugin_plane_slam::backend::levenberg_marquardt::LevenbergMarquardt;
use radarflow_plugin_plane_slam::backend::robust_kernel::RobustKernel;
use radarflow_plugin_plane_slam::backend::solver::GraphSolver;
use radarflow_plugin_plane_slam::frontend::doppler_integration::VelocitySample;
use radarflow_plugin_plane_slam::plane_slam_system::{PlaneSlam, SlamParams};
use radarflow_plugin_trajectory_eval::trajectory_error::trajectory_errors;

mod corridor_geometry;
use corridor_geometry::{corridor, depth_points, flight};

const FRAME_SECONDS: f64 = 0.2;
const VELOCITY_SIGMA: f64 = 0.04;

/// Deterministic noise in [-1, 1] (a hash of two integers).
fn noise(k: usize, axis: usize) -> f64 {
    let mut x = (k as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ ((axis as u64 + 1) * 0xBF58_476D);
    x ^= x >> 31;
    x = x.wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^= x >> 29;
    (x % 2001) as f64 / 1000.0 - 1.0
}

/// Each frame's sensor-frame velocity: central differences of the true
/// positions, plus noise with standard deviation about VELOCITY_SIGMA.
fn velocities(truth: &[Isometry3<f64>]) -> Vec<VelocitySample> {
    let n = truth.len();
    (0..n)
        .map(|k| {
            let (a, b) = (k.saturating_sub(1), (k + 1).min(n - 1));
            let world = (truth[b].translation.vector - truth[a].translation.vector)
                / (FRAME_SECONDS * (b - a) as f64);
            // Uniform on [-a, a] has sigma a / sqrt(3).
            let e = Vector3::from_fn(|i, _| noise(k, i) * VELOCITY_SIGMA * 3f64.sqrt());
            VelocitySample::new(
                truth[k].rotation.inverse() * world + e,
                Matrix3::identity() * VELOCITY_SIGMA * VELOCITY_SIGMA,
            )
            .unwrap()
        })
        .collect()
}

fn scale_error_odometry(truth: &[Isometry3<f64>]) -> Vec<Isometry3<f64>> {
    let mut odo = DriftingOdometry::new(DriftParams {
        scale_bias: 0.05,
        yaw_bias_per_metre: 0.0,
        rotation_scale_bias: 0.0,
        bias_random_walk: 0.0,
        translation_noise: 0.005,
        rotation_noise: 0.001,
        seed: 3,
    });
    truth.iter().map(|t| odo.step(*t)).collect()
}

/// RMS of the aligned-free position error along the hallway (x).
fn along_hallway_rms(est: &[Isometry3<f64>], truth: &[Isometry3<f64>]) -> f64 {
    let s: f64 = est
        .iter()
        .zip(truth)
        .map(|(e, t)| (e.translation.x - t.translation.x).powi(2))
        .sum();
    (s / est.len() as f64).sqrt()
}

#[test]
fn doppler_factors_remove_the_odometry_scale_error_along_a_featureless_hallway() {
    let walls = corridor(false);
    let truth = flight(120);
    let odometry = scale_error_odometry(&truth);
    let velocity = velocities(&truth);
    let mut planes_only = PlaneSlam::new(SlamParams::default());
    let mut with_doppler = PlaneSlam::new(SlamParams::default());
    for (k, (t, o)) in truth.iter().zip(&odometry).enumerate() {
        let pts = depth_points(&walls, t);
        planes_only.add_frame(*o, &pts).unwrap();
        with_doppler
            .add_frame_with_velocity(*o, &pts, FRAME_SECONDS * k as f64, Some(velocity[k]))
            .unwrap();
    }
    planes_only.finish().unwrap();
    with_doppler.finish().unwrap();
    let doppler_factors = with_doppler
        .updates()
        .iter()
        .filter(|u| u.doppler_factor)
        .count();
    assert_eq!(
        doppler_factors,
        with_doppler.updates().len() - 1,
        "every keyframe after the first gets one"
    );
    let (est_p, est_d) = (planes_only.trajectory(), with_doppler.trajectory());
    let e_odo = trajectory_errors(&odometry, &truth, 5);
    let e_p = trajectory_errors(&est_p, &truth, 5);
    let e_d = trajectory_errors(&est_d, &truth, 5);
    let along = (
        along_hallway_rms(&odometry, &truth),
        along_hallway_rms(&est_p, &truth),
        along_hallway_rms(&est_d, &truth),
    );
    eprintln!(
        "ATE odometry {:.3} planes {:.3} planes+doppler {:.3}; along-hallway RMS (unaligned) {along:.3?}",
        e_odo.ate_rmse, e_p.ate_rmse, e_d.ate_rmse
    );
    // The walls cannot see the scale error: planes alone leave most of it.
    assert!(
        along.1 > 0.5 * along.0,
        "planes only removed the scale error? {along:?}"
    );
    // The integrated velocity removes most of it (what is left, unaligned:
    // the first keyframe's odometry offset and the velocity noise's random
    // walk, ~0.1 m over 24 s).
    assert!(along.2 < 0.3 * along.0, "{along:?}");
    assert!(e_d.ate_rmse <= 0.5 * e_odo.ate_rmse, "{e_d:?} vs {e_odo:?}");
    assert!(e_d.ate_rmse < e_p.ate_rmse, "{e_d:?} vs {e_p:?}");
}

#[test]
fn in_a_bare_pose_chain_doppler_factors_outweigh_a_scaled_odometry() {
    // Poses 1 m apart along x; the odometry says 1.05 m per step (sigma
    // 5 cm), the Doppler factors 1.0 m (sigma 1 cm): the solution follows
    // the Doppler within its share of the information.
    let n = 6;
    let truth: Vec<Isometry3<f64>> = (0..n)
        .map(|i| Isometry3::translation(i as f64, 0.0, 0.0))
        .collect();
    let mut g = FactorGraph::default();
    g.add(Factor {
        kind: FactorKind::PosePrior {
            pose: 0,
            prior: truth[0],
        },
        sigmas: vec![1e-3; 6],
        kernel: RobustKernel::None,
    });
    for i in 1..n {
        g.add(Factor {
            kind: FactorKind::Odometry {
                from: i - 1,
                to: i,
                measured: Isometry3::translation(1.05, 0.0, 0.0),
            },
            sigmas: vec![0.05, 0.05, 0.05, 0.01, 0.01, 0.01],
            kernel: RobustKernel::None,
        });
        g.add(Factor {
            kind: FactorKind::DopplerTranslation {
                from: i - 1,
                to: i,
                measured: Vector3::new(1.0, 0.0, 0.0),
                sqrt_information: Matrix3::identity() / 0.01,
            },
            sigmas: vec![1.0; 3],
            kernel: RobustKernel::None,
        });
    }
    let mut values = Values {
        poses: (0..n)
            .map(|i| Isometry3::translation(1.05 * i as f64, 0.0, 0.0))
            .collect(),
        planes: vec![],
    };
    LevenbergMarquardt::default()
        .solve(&g, &mut values)
        .unwrap();
    // Information-weighted mean per step: (1.05/0.05^2 + 1.0/0.01^2) /
    // (1/0.05^2 + 1/0.01^2) = 1.0019 m.
    let step = (1.05 / 0.0025 + 1.0 / 0.0001) / (1.0 / 0.0025 + 1.0 / 0.0001);
    let last = values.poses[n - 1].translation.x;
    assert!(
        (last - step * (n - 1) as f64).abs() < 1e-6,
        "last pose at {last}"
    );
}
