//! `plane-slam`: SLAM with infinite planes (thesis section 6.3).

#![warn(missing_docs)]

pub mod association;
pub mod damped_cholesky;
pub mod doppler_integration;
pub mod factor;
pub mod factor_graph;
#[cfg(feature = "factrs")]
pub mod factrs_solver;
pub mod graph_export;
pub mod input_log;
pub mod levenberg_marquardt;
pub mod lie;
pub mod local_map;
pub mod normal_equations;
pub mod octree_local_map;
pub mod plane;
pub mod plane_extraction;
pub mod plane_slam_system;
pub mod plugin;
pub mod robust_kernel;
pub mod solver;

pub use plugin::{PlaneDopplerSlamPlugin, PlaneSlamPlugin};
