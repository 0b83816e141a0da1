//! `key=value` overrides of the plane SLAM parameters for the examples
//! (comma-separated, e.g. `plane_sigma=0.02,huber=2`); the keys are the
//! plugin's param names where they exist.

use radarflow_plugin_plane_slam::plane_slam_system::{LocalMapKind, SlamParams};

/// Applies comma-separated `key=value` overrides (empty: none).
pub fn apply(p: &mut SlamParams, list: &str) -> Result<(), String> {
    list.split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .try_for_each(|kv| set(p, kv))
}

/// Applies one `key=value` override.
pub fn set(p: &mut SlamParams, kv: &str) -> Result<(), String> {
    let (k, v) = kv
        .split_once('=')
        .ok_or_else(|| format!("expected key=value, found `{kv}`"))?;
    let f: f64 = v.parse().map_err(|_| format!("`{v}` is not a number"))?;
    match k {
        "submap_frames" => p.submap_frames = f as usize,
        "voxel_size" => p.voxel_size = f,
        "octree" => {
            p.local_map = if f != 0.0 {
                LocalMapKind::Octree
            } else {
                LocalMapKind::VoxelPoints
            }
        }
        "max_range" => p.max_range = f,
        "ransac_threshold" => p.ransac.distance_threshold = f,
        "min_inliers" => p.ransac.min_inliers = f as usize,
        "min_extent" => p.ransac.min_extent = f,
        "max_planes" => p.ransac.max_planes = f as usize,
        "association_angle_deg" => p.association.max_angle = f.to_radians(),
        "association_distance" => p.association.max_distance = f,
        "structural_angle_deg" => p.structural_angle = f.to_radians(),
        "plane_sigma" => p.plane_sigma = f,
        "structural_sigma" => p.structural_sigma = f,
        "odometry_translation_sigma" => p.odometry_translation_sigma = f,
        "odometry_rotation_sigma" => p.odometry_rotation_sigma = f,
        "huber" => p.kernel = radarflow_plugin_plane_slam::robust_kernel::RobustKernel::Huber(f),
        "cauchy" => p.kernel = radarflow_plugin_plane_slam::robust_kernel::RobustKernel::Cauchy(f),
        "velocity_scale" => p.doppler.velocity_scale = f,
        "velocity_covariance_scale" => p.doppler.covariance_scale = f,
        "velocity_heading_sigma" => p.doppler.heading_sigma = f,
        "velocity_floor_sigma" => p.doppler.floor_sigma = f,
        "velocity_sigma_floor_x" => p.doppler.sensor_sigma_floor[0] = f,
        "velocity_sigma_floor_y" => p.doppler.sensor_sigma_floor[1] = f,
        "velocity_sigma_floor_z" => p.doppler.sensor_sigma_floor[2] = f,
        "max_iterations" => p.solver.max_iterations = f as usize,
        "seed" => p.ransac.seed = f as u64,
        _ => return Err(format!("unknown key `{k}`")),
    }
    Ok(())
}
