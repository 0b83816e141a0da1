//! radarflow-plugin-sim: a physically grounded simulator of the cascade
//! radar, an OS1-64-like LiDAR and an IMU on a quadrotor-like rig flying
//! through procedural indoor scenes.

#![warn(missing_docs)]

pub mod lidar;
pub mod math;
pub mod radar;
pub mod scene;
pub mod trajectory;
pub mod plugin;
pub mod simulator;
pub mod writer;
mod cli;

pub use cli::cli_simulate;
pub use plugin::SimSource;
pub use scene::SceneKind;
pub use simulator::{SimOptions, Simulator};
pub use writer::{SimReport, simulate};
