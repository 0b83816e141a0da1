//! radarflow: the command-line runner and the plugins it links in.
//!
//! The binary `radarflow` runs, checks, draws and documents TOML graphs. This
//! library part exposes [`builtin_registry`], the registry of every plugin
//! built in this workspace, so tests, benchmarks and embedding programs see
//! the same plugins as the CLI.

#![warn(missing_docs)]

pub mod cli;
pub mod describe;

use radarflow_core::PluginRegistry;

/// A registry with every plugin of this workspace linked in, and the search
/// path from `RADARFLOW_PLUGIN_PATH` for shared-library plugins.
pub fn builtin_registry() -> PluginRegistry {
    let mut r = PluginRegistry::new();
    r.register::<radarflow_plugin_tensor_source::TensorSource>()
        .register::<radarflow_plugin_affine::Affine>()
        .register::<radarflow_plugin_stats_sink::StatsSink>()
        .register::<radarflow_plugin_coloradar::ColoradarSource>()
        .register::<radarflow_plugin_lidar_depth::LidarDepth>()
        .register::<radarflow_plugin_cascade_dsp::CascadeDsp>()
        .register::<radarflow_plugin_render::RenderSink>()
        .register::<radarflow_plugin_render::DepthPictures>()
        .register::<radarflow_plugin_sim::SimSource>()
        .register::<radarflow_plugin_cfar::CfarNode>()
        .register::<radarflow_plugin_depth_eval::DepthEval>()
        .register::<radarflow_plugin_occupancy_mapper::OccupancyMapper>()
        .register::<radarflow_plugin_occupancy_mapper::MapEval>()
        .register::<radarflow_plugin_doppler_velocity::DopplerVelocity>()
        .register::<radarflow_plugin_doppler_velocity::DopplerVelocityImu>()
        .register::<radarflow_plugin_velocity_eval::VelocityEval>()
        .register::<radarflow_plugin_velocity_eval::PoseVelocity>()
        .register::<radarflow_plugin_noisy_odometry::NoisyOdometry>()
        .register::<radarflow_plugin_plane_slam::PlaneSlamPlugin>()
        .register::<radarflow_plugin_plane_slam::PlaneDopplerSlamPlugin>()
        .register::<radarflow_plugin_trajectory_eval::TrajectoryEval>()
        .register::<radarflow_plugin_depth_net::DepthNetNode>()
        .register::<radarflow_plugin_depth_net::RangeClassifierNode>();
    r
}
