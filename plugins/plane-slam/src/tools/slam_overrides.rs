//! `key=value` overrides of the plane SLAM parameters for the examples
//! (comma-separated, e.g. `plane_sigma=0.02,huber=2`). The keys are the
//! plugin's numeric param names (`max_planes_per_submap`, `plane_sigma`,
//! `velocity_scale`, ...), plus: `octree=1` for `local_map = "octree"`,
//! `huber=T` / `cauchy=T` / `no_kernel=1` for `robust_kernel` with its
//! threshold (`robust_threshold` alone changes the current kernel's), `velocity_sigma_floor_x|y|z` for the three entries of
//! `velocity_sigma_floor`. Values must be finite and not negative.

use crate::plane_slam_system::{LocalMapKind, SlamParams};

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
    if !(f.is_finite() && f >= 0.0) {
        return Err(format!("{k}: `{v}` is not a finite, non-negative number"));
    }
    let count = |f: f64| -> Result<usize, String> {
        if f >= 1.0 && f.fract() == 0.0 {
            Ok(f as usize)
        } else {
            Err(format!("{k}: `{v}` is not a whole number of at least 1"))
        }
    };
    let positive = |f: f64| -> Result<f64, String> {
        if f > 0.0 {
            Ok(f)
        } else {
            Err(format!("{k}: `{v}` must be above 0"))
        }
    };
    use crate::backend::robust_kernel::RobustKernel;
    match k {
        "submap_frames" => p.submap_frames = count(f)?,
        "voxel_size" => p.voxel_size = positive(f)?,
        "octree" => {
            p.local_map = if f != 0.0 {
                LocalMapKind::Octree
            } else {
                LocalMapKind::VoxelPoints
            }
        }
        "max_range" => p.max_range = f,
        "ransac_threshold" => p.ransac.distance_threshold = positive(f)?,
        "ransac_iterations" => p.ransac.iterations = count(f)?,
        "min_inliers" => p.ransac.min_inliers = count(f)?,
        "min_extent" => p.ransac.min_extent = f,
        "max_planes_per_submap" | "max_planes" => p.ransac.max_planes = count(f)?,
        "association_angle_deg" => p.association.max_angle = f.to_radians(),
        "association_distance" => p.association.max_distance = f,
        "structural_angle_deg" => p.structural_angle = f.to_radians(),
        "plane_sigma" => p.plane_sigma = positive(f)?,
        "structural_sigma" => p.structural_sigma = positive(f)?,
        "odometry_translation_sigma" => p.odometry_translation_sigma = positive(f)?,
        "odometry_rotation_sigma" => p.odometry_rotation_sigma = positive(f)?,
        "huber" => p.kernel = RobustKernel::Huber(positive(f)?),
        "cauchy" => p.kernel = RobustKernel::Cauchy(positive(f)?),
        "no_kernel" => p.kernel = RobustKernel::None,
        "robust_threshold" => {
            p.kernel = match p.kernel {
                RobustKernel::Huber(_) => RobustKernel::Huber(positive(f)?),
                RobustKernel::Cauchy(_) => RobustKernel::Cauchy(positive(f)?),
                RobustKernel::None => RobustKernel::None,
            }
        }
        "velocity_scale" => p.doppler.velocity_scale = positive(f)?,
        "velocity_covariance_scale" => p.doppler.covariance_scale = positive(f)?,
        "velocity_heading_sigma" => p.doppler.heading_sigma = f,
        "velocity_floor_sigma" => p.doppler.floor_sigma = positive(f)?,
        "velocity_sigma_floor_x" => p.doppler.sensor_sigma_floor[0] = f,
        "velocity_sigma_floor_y" => p.doppler.sensor_sigma_floor[1] = f,
        "velocity_sigma_floor_z" => p.doppler.sensor_sigma_floor[2] = f,
        "max_iterations" => p.solver.max_iterations = count(f)?,
        "seed" => p.ransac.seed = f as u64,
        _ => return Err(format!("unknown key `{k}`")),
    }
    Ok(())
}
