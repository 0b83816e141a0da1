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

use radarflow_core::message::{
    Dim, Message, MessageError, MessageHeader, MessageLayout, OutputMessage, PooledBuffer,
    PortSchema, Shape, Storage,
};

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

/// A frozen message of `schema` laid out with `shapes` (one per tensor, in
/// schema order) and filled by `fill`: what the kinds' `message`
/// constructors build for tests, tools and `radarflow_core::testing::run_once`.
/// Panics when the shapes do not fit the schema (a caller's bug).
pub(crate) fn built(
    schema: &PortSchema,
    shapes: &[&[usize]],
    header: MessageHeader,
    fill: impl FnOnce(&mut OutputMessage) -> Result<(), MessageError>,
) -> Message {
    let layout = std::sync::Arc::new(
        MessageLayout::for_schema_with_shapes(schema, shapes)
            .unwrap_or_else(|e| panic!("a message of {schema}: {e}")),
    );
    let mut out = OutputMessage::new(
        header,
        layout.clone(),
        Storage::Pooled(PooledBuffer::unpooled(layout.total_bytes())),
    );
    fill(&mut out).unwrap_or_else(|e| panic!("a message of {schema}: {e}"));
    out.freeze()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn h(seq: u64) -> MessageHeader {
        MessageHeader {
            sequence: seq,
            stamp_ns: 1_000 * seq,
            ..MessageHeader::default()
        }
    }

    #[test]
    fn every_kinds_builder_reads_back_through_its_view() {
        let (az, el, rg) = ([-0.1f32, 0.1], [0.0f32], [1.0f32, 2.0, 3.0]);
        let heat: Vec<f32> = (0..12).map(|i| i as f32).collect();
        let m = RadarVolume::message(h(1), &heat, &az, &el, &rg);
        let v = RadarVolume::view(&m).unwrap();
        assert_eq!(v.dims(), (1, 2, 3));
        assert_eq!((v.intensity(0, 1, 2), v.doppler(0, 1, 2)), (10.0, 11.0));
        assert_eq!(m.header().sequence, 1);

        let pts = [[1.0, 2.0, 3.0, 0.5], [4.0, 5.0, 6.0, 0.25]];
        let m = PointCloud::message(h(2), &pts);
        assert_eq!(
            PointCloud::view(&m).unwrap().iter().collect::<Vec<_>>(),
            pts
        );

        let prob = [0.25f32, 0.25, 0.5, 0.0, 0.5, 0.5];
        let m = ProbabilityVolume::message(h(3), &prob, &rg, &az, &el);
        let p = ProbabilityVolume::view(&m).unwrap();
        assert_eq!((p.dims(), p.prob), ((3, 1, 2), &prob[..]));

        let pose = Pose::from_array([1.0, 2.0, 3.0, 0.0, 0.0, 0.0, 1.0]).unwrap();
        assert_eq!(Pose::read(&pose.message(h(4))).unwrap(), pose);

        let imu = Imu {
            accel: [0.0, 0.0, 9.81],
            gyro: [0.1, 0.0, -0.1],
        };
        assert_eq!(Imu::read(&imu.message(h(5))).unwrap(), imu);

        let vel = Velocity {
            velocity: [1.0, 0.0, 0.0],
            covariance: [[0.01, 0.0, 0.0], [0.0, 0.02, 0.0], [0.0, 0.0, 0.03]],
            inliers: 42,
            quality: VelocityQuality::Degenerate,
        };
        assert_eq!(Velocity::read(&vel.message(h(6))).unwrap(), vel);

        let planes = [(7, [0.0, 0.0, 1.0, -1.5]), (9, [1.0, 0.0, 0.0, 2.0])];
        let m = PlaneSet::message(h(7), &planes);
        let s = PlaneSet::view(&m).unwrap();
        assert_eq!((s.len(), s.plane(1)), (2, planes[1]));
    }
}
