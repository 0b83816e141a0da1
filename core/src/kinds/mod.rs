//! The structured message kinds of a radar pipeline.
//!
//! Each kind is a [`PortSchema`](crate::message::PortSchema) over plain tensors
//! (so it crosses the plugin ABI and shared memory unchanged) plus a typed view
//! for readers. Ports of different kinds never connect; a port of a kind
//! accepts any message of that kind whose shapes fit.
//!
//! | kind | tensors |
//! |---|---|
//! | `radar-volume` | `heat` f32 [elev, azim, range, 2] (intensity, Doppler m/s; ColoRadar order), `azimuth` f32 [azim] rad, `elevation` f32 [elev] rad, `range` f32 [range] m |
//! | `depth-image` | `depth` f32 [elev, azim] m, `valid` u8 [elev, azim], `azimuth` f32 [azim], `elevation` f32 [elev] |
//! | `point-cloud` | `points` f32 [n, 4]: x, y, z, intensity |
//! | `pose` | `pose` f64 [7]: x, y, z, qx, qy, qz, qw (child in parent) |
//! | `velocity` | `velocity` f64 [3] m/s, `covariance` f64 [3, 3], `quality` u32 [2]: inliers, flag |
//! | `plane-set` | `planes` f64 [n, 4]: nx, ny, nz, d with n.x + d = 0, `ids` u32 [n] |

mod depth_image;
mod geometry;
mod point_cloud;
mod radar_volume;

#[cfg(feature = "nalgebra")]
pub mod pose_isometry;

pub use depth_image::{DEPTH_IMAGE, DepthImage};
pub use geometry::{PLANE_SET, POSE, PlaneSet, Pose, VELOCITY, Velocity, VelocityQuality};
pub use point_cloud::{POINT_CLOUD, PointCloud};
pub use radar_volume::{RADAR_VOLUME, RadarVolume};

use crate::message::{Dim, MessageError, Shape};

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
