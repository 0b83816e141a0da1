//! `plane-slam`: SLAM with infinite planes (thesis section 6.3).

#![warn(missing_docs)]

pub mod association;
pub mod doppler_integration;
pub mod factor;
pub mod factor_graph;
pub mod graph_export;
pub mod levenberg_marquardt;
pub mod lie;
pub mod local_map;
pub mod octree_local_map;
pub mod plane;
pub mod plane_extraction;
pub mod plane_slam_system;
pub mod plugin;
pub mod robust_kernel;
pub mod solver;

pub use plugin::{PlaneDopplerSlamPlugin, PlaneSlamPlugin};
