//! `plane-slam`: SLAM with infinite planes (thesis section 6.3).
//!
//! - [`backend`]: the estimation problem (poses and planes on their
//!   manifolds, factors, robust kernels) and its solvers (normal equations,
//!   Cholesky, Levenberg-Marquardt, the [`backend::solver`] interface);
//! - [`frontend`]: submaps, plane extraction, association, Doppler
//!   integration: measurements for the back end;
//! - [`plane_slam_system`]: the two joined, frames in, poses and planes out,
//!   without the dataflow plumbing;
//! - [`plugin`]: the `plane-slam` and `plane-doppler-slam` dataflow stages
//!   around it;
//! - [`tools`]: the input log, the factor-graph export and the examples'
//!   helpers.
//!
//! The modules' earlier flat paths (`radarflow_plugin_plane_slam::factor`,
//! `::input_log`, ...) are re-exported below, so code written against them
//! keeps building.

#![warn(missing_docs)]

pub mod backend;
pub mod frontend;
pub mod plane_slam_system;
pub mod plugin;
pub mod tools;

#[cfg(feature = "factrs")]
pub use backend::factrs_solver;
pub use backend::{
    damped_cholesky, factor, factor_graph, levenberg_marquardt, lie, normal_equations, plane,
    robust_kernel, solver,
};
pub use frontend::{
    association, doppler_integration, local_map, octree_local_map, plane_extraction,
};
pub use plugin::{PlaneDopplerSlamPlugin, PlaneSlamPlugin};
pub use tools::{graph_export, input_log};

/// Registers this crate's plugins (`PlaneSlamPlugin`, `PlaneDopplerSlamPlugin`) in `registry`: what the
/// `radarflow` binary's `builtin_registry` calls for every plugin crate in its
/// `[dependencies]`.
pub fn register(registry: &mut radarflow_core::PluginRegistry) {
    registry
        .register::<PlaneSlamPlugin>()
        .register::<PlaneDopplerSlamPlugin>();
}
