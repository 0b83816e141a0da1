//! radarflow-plugin-sim: a physically grounded simulator of the cascade
//! radar, an OS1-64-like LiDAR and an IMU on a quadrotor-like rig flying
//! through procedural indoor scenes.

#![warn(missing_docs)]

mod cli;
pub mod lidar;
pub mod math;
pub mod movers;
pub mod plugin;
pub mod radar;
pub mod scene;
pub mod simulator;
pub mod trajectory;
pub mod writer;

pub use cli::cli_simulate;
pub use plugin::SimSource;
pub use scene::SceneKind;
pub use simulator::{SimOptions, Simulator};
pub use writer::{SimReport, simulate};

/// Registers this crate's plugins (`SimSource`) in `registry`: what the
/// `radarflow` binary's `builtin_registry` calls for every plugin crate in its
/// `[dependencies]`.
pub fn register(registry: &mut radarflow_core::PluginRegistry) {
    registry.register::<SimSource>();
}
