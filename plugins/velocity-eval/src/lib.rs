//! radarflow-plugin-velocity-eval: scores velocity estimates against ground
//! truth: RMSE per axis in the shape of the thesis' Table 6.1 (JSON and
//! Markdown) and a PNG plot of estimated vs true velocity over time; and
//! `pose-velocity`, the ground-truth velocity from a pose stream for
//! sources without one (ColoRadar).
//!
//! Frames whose estimate is flagged `TooFewPoints` or `Degenerate` carry a
//! placeholder zero, not a velocity: the headline RMSE excludes them (and
//! says how many there were); `rmse_all` counts them as zero.

#![warn(missing_docs)]

pub mod plot;
pub mod plugin;
pub mod pose_velocity;
pub mod report;
pub mod rmse;

pub use plugin::VelocityEval;
pub use pose_velocity::PoseVelocity;
pub use rmse::{FrameRecord, Rmse, rmse};

/// Registers this crate's plugins (`VelocityEval`, `PoseVelocity`) in `registry`: what the
/// `radarflow` binary's `builtin_registry` calls for every plugin crate in its
/// `[dependencies]`.
pub fn register(registry: &mut radarflow_core::PluginRegistry) {
    registry
        .register::<VelocityEval>()
        .register::<PoseVelocity>();
}
