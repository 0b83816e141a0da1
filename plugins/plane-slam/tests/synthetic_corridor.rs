//! End to end on synthetic geometry (no radar): a ray-cast corridor with
//! pillars seen by a 128 x 16 depth image along a 29 m flight, drifting
//! odometry from `noisy-odometry` (its default model), and the plane SLAM
//! system; the ATE must fall by at least half. Synthetic data.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use radarflow_plugin_noisy_odometry::drift_model::{DriftParams, DriftingOdometry};
use radarflow_plugin_plane_slam::plane_slam_system::{PlaneSlam, SlamParams};
use radarflow_plugin_trajectory_eval::trajectory_error::trajectory_errors;

/// Axis-aligned rectangle: `axis` fixed at `at`, the other two in bounds.
struct Wall {
    axis: usize,
    at: f64,
    lo: [f64; 3],
    hi: [f64; 3],
}

/// A 4 m wide corridor with pillars: 1.2 m deep fins across it from
/// alternating side walls every 7 m (what constrains motion along it).
fn corridor() -> Vec<Wall> {
    let (x0, x1, y0, y1, z0, z1) = (-3.0, 45.0, -2.0, 2.0, 0.0, 2.6);
    let lo = [x0, y0, z0];
    let hi = [x1, y1, z1];
    let fins = (0..6).map(|i| {
        let x = 4.0 + 7.0 * i as f64;
        let (a, b) = if i % 2 == 0 { (0.8, y1) } else { (y0, -0.8) };
        Wall {
            axis: 0,
            at: x,
            lo: [x, a, z0],
            hi: [x, b, z1],
        }
    });
    let mut walls = vec![
        Wall {
            axis: 2,
            at: z0,
            lo,
            hi,
        },
        Wall {
            axis: 2,
            at: z1,
            lo,
            hi,
        },
        Wall {
            axis: 1,
            at: y0,
            lo,
            hi,
        },
        Wall {
            axis: 1,
            at: y1,
            lo,
            hi,
        },
        Wall {
            axis: 0,
            at: x0,
            lo,
            hi,
        },
        Wall {
            axis: 0,
            at: x1,
            lo,
            hi,
        },
    ];
    walls.extend(fins);
    walls
}

fn cast(walls: &[Wall], o: &Vector3<f64>, d: &Vector3<f64>, max: f64) -> Option<f64> {
    walls
        .iter()
        .filter_map(|w| {
            if d[w.axis].abs() < 1e-9 {
                return None;
            }
            let t = (w.at - o[w.axis]) / d[w.axis];
            let p = o + d * t;
            let inside = (0..3).all(|k| k == w.axis || (p[k] >= w.lo[k] && p[k] <= w.hi[k]));
            (t > 0.05 && t <= max && inside).then_some(t)
        })
        .min_by(|a, b| a.total_cmp(b))
}

fn depth_points(walls: &[Wall], pose: &Isometry3<f64>) -> Vec<Point3<f64>> {
    let mut pts = Vec::new();
    for e in 0..16 {
        let el = (-15.0 + 2.0 * e as f64).to_radians();
        for a in 0..128 {
            let az = (-64.0 + a as f64).to_radians();
            let dir = Vector3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
            let world = pose.rotation * dir;
            if let Some(t) = cast(walls, &pose.translation.vector, &world, 7.5) {
                // 2 cm of range noise, deterministic.
                let r = t + 0.02 * ((a * 31 + e * 17) % 7) as f64 / 6.0 - 0.01;
                pts.push(Point3::from(dir * r));
            }
        }
    }
    pts
}

fn flight(frames: usize) -> Vec<Isometry3<f64>> {
    (0..frames)
        .map(|k| {
            let s = 0.24 * k as f64;
            Isometry3::from_parts(
                Translation3::new(s, 0.3 * (s * 0.3).sin(), 1.2 + 0.1 * (s * 0.5).sin()),
                UnitQuaternion::from_euler_angles(0.0, 0.0, 0.15 * (s * 0.3).cos()),
            )
        })
        .collect()
}

#[test]
fn plane_slam_halves_the_odometry_ate_in_a_synthetic_corridor() {
    let walls = corridor();
    let truth = flight(120);
    let mut odo = DriftingOdometry::new(DriftParams {
        seed: 4,
        ..DriftParams::default()
    });
    let odometry: Vec<Isometry3<f64>> = truth.iter().map(|t| odo.step(*t)).collect();
    let mut slam = PlaneSlam::new(SlamParams::default());
    for (t, o) in truth.iter().zip(&odometry) {
        slam.add_frame(*o, &depth_points(&walls, t)).unwrap();
    }
    slam.finish().unwrap();
    let est = slam.trajectory();
    let e_odo = trajectory_errors(&odometry, &truth, 5);
    let e_slam = trajectory_errors(&est, &truth, 5);
    eprintln!(
        "odometry {e_odo:?}\nslam {e_slam:?}\nplanes {}",
        slam.values().planes.len()
    );
    assert!(e_odo.ate_rmse > 0.3, "the odometry must drift: {e_odo:?}");
    assert!(
        e_slam.ate_rmse <= 0.5 * e_odo.ate_rmse,
        "ATE odometry {:.3} m, SLAM {:.3} m",
        e_odo.ate_rmse,
        e_slam.ate_rmse
    );
    // Six walls and six fins: the map must not be much larger (few
    // duplicates).
    let n = slam.values().planes.len();
    assert!((6..=24).contains(&n), "{n} planes");
    assert!(
        slam.updates()
            .iter()
            .all(|u| u.solve.final_error <= u.solve.initial_error)
    );
}
