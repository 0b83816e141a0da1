//! End to end on synthetic geometry (no radar): a ray-cast corridor with
//! pillars seen by a 128 x 16 depth image along a 29 m flight, drifting
//! odometry from `noisy-odometry` (its default model), and the plane SLAM
//! system; the ATE must fall by at least half. Synthetic data.

use nalgebra::Isometry3;
use radarflow_plugin_noisy_odometry::drift_model::{DriftParams, DriftingOdometry};
use radarflow_plugin_plane_slam::plane_slam_system::{PlaneSlam, SlamParams};
use radarflow_plugin_trajectory_eval::trajectory_error::trajectory_errors;

mod corridor_geometry;
use corridor_geometry::{corridor, depth_points, flight};

#[test]
fn plane_slam_halves_the_odometry_ate_in_a_synthetic_corridor() {
    let walls = corridor(true);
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

    // Every detection is recorded with its viewing geometry: one new
    // sighting per plane, the rest associations; the side walls are seen
    // at grazing angles, the fins across the corridor nearly head-on, and
    // the inliers hug their planes (2 cm range noise, odometry smear): the
    // median RMS distance is well below the 4.6 cm of points spread evenly
    // over the 8 cm RANSAC band.
    let sightings = slam.sightings();
    let detected: usize = slam.updates().iter().map(|u| u.detected).sum();
    let associated: usize = slam.updates().iter().map(|u| u.associated).sum();
    assert_eq!(sightings.len(), detected);
    assert_eq!(sightings.iter().filter(|s| s.new).count(), n);
    assert_eq!(sightings.iter().filter(|s| !s.new).count(), associated);
    assert!(sightings.iter().all(|s| s.plane < n
        && s.range > 0.0
        && (0.0..=std::f64::consts::FRAC_PI_2).contains(&s.incidence)
        && s.rms_distance > 0.0
        && s.rms_distance <= 0.08));
    let deg =
        |s: &&radarflow_plugin_plane_slam::plane_slam_system::Sighting| s.incidence.to_degrees();
    assert!(sightings.iter().any(|s| deg(&s) > 60.0), "side walls");
    assert!(sightings.iter().any(|s| deg(&s) < 30.0), "fins");
}
