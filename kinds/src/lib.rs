//! radarflow's shared vocabulary: what every stage stands on, between the
//! runtime (`radarflow-core`, which knows nothing of radar) and the plugins
//! (which depend on this crate, never on each other).
//!
//! **Message kinds.** Each kind is a [`PortSchema`] over plain tensors (so it
//! crosses the plugin ABI and shared memory unchanged), a typed view for
//! readers, a typed writer for producers, and `dims_of(schema)` for a stage
//! that sizes its outputs from an input's schema. Ports of different kinds
//! never connect; a port of a kind accepts any message of that kind whose
//! shapes fit. [`mapping`] says, as data, how each kind maps onto the common
//! robotics message types (Foxglove, ROS 2), for the converters that record,
//! show or bridge a run.
//!
//! | kind | tensors |
//! |---|---|
//! | `radar-volume` | `heat` f32 [elev, azim, range, 2] (intensity, Doppler m/s; ColoRadar order), `azimuth` f32 [azim] rad, `elevation` f32 [elev] rad, `range` f32 [range] m |
//! | `depth-image` | `depth` f32 [elev, azim] m, `valid` u8 [elev, azim], `azimuth` f32 [azim], `elevation` f32 [elev] |
//! | `range-probability` | `prob` f32 [range, elev, azim], `range` f32 [range], `azimuth` f32 [azim], `elevation` f32 [elev] |
//! | `point-cloud` | `points` f32 [n, 4]: x, y, z, intensity |
//! | `pose` | `pose` f64 [7]: x, y, z, qx, qy, qz, qw (child in parent) |
//! | `velocity` | `velocity` f64 [3] m/s, `covariance` f64 [3, 3], `quality` u32 [2]: inliers, flag |
//! | `imu` | `accel` f64 [3] m/s^2, `gyro` f64 [3] rad/s |
//! | `plane-set` | `planes` f64 [n, 4]: nx, ny, nz, d with n.x + d = 0, `ids` u32 [n] |
//!
//! **Domain code shared by several stages.**
//! - [`Pose`]: the one rigid transform (the `pose` kind, the ColoRadar
//!   calibration transforms, the mapper's sensor placement), with
//!   [`pose_isometry`] for nalgebra;
//! - [`coloradar`]: the ColoRadar dataset layout, read and written;
//! - [`lidar`]: the LiDAR-to-radar-grid projection;
//! - [`occupancy`]: the OctoMap-compatible occupancy map and its `.bt` files;
//! - [`tum`]: TUM trajectory files;
//! - [`picture`]: the one PNG raster, a top-down canvas and colour maps;
//! - [`results_file`]: result tables that several evaluators add rows to.

#![warn(missing_docs)]

pub mod coloradar;
mod depth_image;
mod geometry;
mod imu;
pub mod lidar;
pub mod mapping;
pub mod occupancy;
pub mod picture;
mod point_cloud;
mod pose;
pub mod pose_isometry;
mod probability_volume;
mod radar_volume;
pub mod results_file;
pub mod tum;

pub use depth_image::{DEPTH_IMAGE, DepthImage};
pub use geometry::{PLANE_SET, PlaneSet, VELOCITY, Velocity, VelocityQuality};
pub use imu::{IMU, Imu};
pub use point_cloud::{POINT_CLOUD, PointCloud};
pub use pose::{POSE, Pose, slerp};
pub use probability_volume::{ProbabilityVolume, RANGE_PROBABILITY};
pub use radar_volume::{RADAR_VOLUME, RadarVolume};

use radarflow_core::message::{Dim, MessageError, PortSchema, Shape};

/// `Shape` from optional fixed lengths (`None` = `*`).
pub(crate) fn dims(d: &[Option<usize>]) -> Shape {
    Shape(d.iter().map(|x| x.map_or(Dim::Any, Dim::Fixed)).collect())
}

/// The error for a message whose tensors contradict its kind.
pub(crate) fn inconsistent(kind: &str, what: String) -> MessageError {
    MessageError::Inconsistent {
        kind: kind.to_string(),
        what,
    }
}

/// The length of the 1-D table `tensor` (a bin-centre table such as
/// `azimuth`) in `schema`, if the schema fixes it (`None` for a wildcard, a
/// missing tensor, or no schema).
pub(crate) fn table_len(schema: Option<&PortSchema>, tensor: &str) -> Option<usize> {
    let t = schema?.tensor(tensor)?;
    t.shape.concrete().and_then(|s| s.first().copied())
}
