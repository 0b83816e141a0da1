//! radarflow-plugin-doppler-velocity: the sensor's velocity from the radar's
//! Doppler channel, indexed at a depth image (thesis section 6.2).
//!
//! The estimator is a library usable without the runtime:
//! [`measurement::extract`] turns a radar volume and a depth image into
//! [`Measurement`]s (direction, range rate), and a [`VelocityEstimator`]
//! fits them, by least squares (`lsq`, thesis eq. 6.2) or robustly
//! (`robust`: zero-velocity test, 3-point RANSAC, refit), with a 3x3
//! covariance and a quality flag; [`Extrinsics::to_body`] moves the
//! estimate to the body frame. [`DopplerVelocity`] and
//! [`DopplerVelocityImu`] are the plugins.
//!
//! Conventions: sensor frame x forward, y left, z up; a static target in
//! unit direction `u` seen from a sensor moving at `v` has range rate
//! `-u . v` (m/s, negative approaching); see [`convention`].

#![warn(missing_docs)]

pub mod body_frame;
pub mod convention;
pub mod estimator;
pub mod least_squares;
pub mod linalg;
pub mod measurement;
pub mod plugin;
pub mod ransac;
pub mod sampling;

pub use body_frame::Extrinsics;
pub use convention::DopplerConvention;
pub use estimator::{EstimatorConfig, LsqCovariance, Mode, VelocityEstimator};
pub use measurement::Measurement;
pub use plugin::{DopplerVelocity, DopplerVelocityImu};

/// Registers this crate's plugins (`DopplerVelocity`, `DopplerVelocityImu`) in `registry`: what the
/// `radarflow` binary's `builtin_registry` calls for every plugin crate in its
/// `[dependencies]`.
pub fn register(registry: &mut radarflow_core::PluginRegistry) {
    registry
        .register::<DopplerVelocity>()
        .register::<DopplerVelocityImu>();
}
