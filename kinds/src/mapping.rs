//! How each message kind maps onto the common robotics message types, as
//! data: the Foxglove schemas a live view or an MCAP recording shows, and the
//! ROS 2 message types a bridge publishes. A converter reads this table
//! instead of knowing every plugin; a kind without an entry for an ecosystem
//! travels as its raw tensors.
//!
//! Field mappings name a target field and where its value comes from, in
//! the kind's own tensor names (see the crate's kind table). Frames: a
//! message's `header.frame_id` is the frame of its data (`frame_id` of a
//! Foxglove message, `header.frame_id` of a ROS 2 one); a `pose` is the child
//! frame in its parent, so it maps to a transform from the parent frame to
//! `header.frame_id`.

use crate::{
    DEPTH_IMAGE, IMU, PLANE_SET, POINT_CLOUD, POSE, RADAR_VOLUME, RANGE_PROBABILITY, VELOCITY,
};

/// A family of message types outside radarflow.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Ecosystem {
    /// Foxglove's schemas (`foxglove.RawImage`, ...), as in MCAP files and
    /// the Foxglove WebSocket protocol.
    Foxglove,
    /// ROS 2 message types (`sensor_msgs/msg/Image`, ...), CDR-encoded.
    Ros2,
}

/// One way to show or send a kind as an outside message type.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mapping {
    /// Which family the type belongs to.
    pub ecosystem: Ecosystem,
    /// The type's full name, e.g. `sensor_msgs/msg/Image`.
    pub type_name: &'static str,
    /// `(target field, source)` pairs; the source names the kind's tensors
    /// (`depth`, `pose[0..3]`, ...) or a constant.
    pub fields: &'static [(&'static str, &'static str)],
    /// What is lost or approximated on the way, if anything.
    pub note: &'static str,
}

/// A kind and its mappings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KindMappings {
    /// The kind's name (`depth-image`, ...).
    pub kind: &'static str,
    /// The mappings, preferred first within each ecosystem.
    pub mappings: &'static [Mapping],
}

const fn fox(
    type_name: &'static str,
    fields: &'static [(&'static str, &'static str)],
    note: &'static str,
) -> Mapping {
    Mapping {
        ecosystem: Ecosystem::Foxglove,
        type_name,
        fields,
        note,
    }
}

const fn ros(
    type_name: &'static str,
    fields: &'static [(&'static str, &'static str)],
    note: &'static str,
) -> Mapping {
    Mapping {
        ecosystem: Ecosystem::Ros2,
        type_name,
        fields,
        note,
    }
}

const CLOUD_FIELDS: &[(&str, &str)] = &[
    (
        "fields",
        "x, y, z, intensity: float32 at offsets 0, 4, 8, 12",
    ),
    ("point_stride", "16"),
    ("data", "points (row-major [n, 4] f32, little-endian)"),
];

const ROS_CLOUD_FIELDS: &[(&str, &str)] = &[
    ("height", "1"),
    ("width", "n"),
    (
        "fields",
        "x, y, z, intensity: FLOAT32 at offsets 0, 4, 8, 12",
    ),
    ("point_step", "16"),
    ("row_step", "16 * n"),
    ("is_dense", "false"),
    ("data", "points (row-major [n, 4] f32, little-endian)"),
];

/// Every kind of this crate and its mappings.
pub const KINDS: &[KindMappings] = &[
    KindMappings {
        kind: RADAR_VOLUME,
        mappings: &[
            fox(
                "foxglove.PointCloud",
                &[
                    (
                        "points",
                        "one per (elev, azim, range) cell: x = r cos(el) cos(az), y = r cos(el) sin(az), z = r sin(el)",
                    ),
                    ("fields", "x, y, z, intensity, doppler: float32"),
                ],
                "the dense volume as points; a converter may keep only cells above an intensity threshold",
            ),
            ros(
                "sensor_msgs/msg/PointCloud2",
                &[
                    ("fields", "x, y, z, intensity, doppler: FLOAT32"),
                    ("data", "one point per cell, positions as for Foxglove"),
                ],
                "as the Foxglove mapping",
            ),
        ],
    },
    KindMappings {
        kind: DEPTH_IMAGE,
        mappings: &[
            fox(
                "foxglove.RawImage",
                &[
                    ("width", "azim"),
                    ("height", "elev"),
                    ("encoding", "32FC1"),
                    ("step", "4 * azim"),
                    ("data", "depth (row-major [elev, azim] f32 metres)"),
                ],
                "`valid` goes as a second image (`mono8`, 255 where valid); azimuth increases to the right, a viewer shows the radar's left on the left only if the converter flips columns",
            ),
            ros(
                "sensor_msgs/msg/Image",
                &[
                    ("width", "azim"),
                    ("height", "elev"),
                    ("encoding", "32FC1"),
                    ("is_bigendian", "0"),
                    ("step", "4 * azim"),
                    ("data", "depth"),
                ],
                "`valid` as a second `mono8` image; the angle tables are not carried (send them once as a CameraInfo-like latched topic)",
            ),
        ],
    },
    KindMappings {
        kind: POINT_CLOUD,
        mappings: &[
            fox("foxglove.PointCloud", CLOUD_FIELDS, ""),
            ros("sensor_msgs/msg/PointCloud2", ROS_CLOUD_FIELDS, ""),
        ],
    },
    KindMappings {
        kind: POSE,
        mappings: &[
            fox(
                "foxglove.PoseInFrame",
                &[
                    ("frame_id", "the parent frame (the graph's world frame)"),
                    ("pose.position", "pose[0..3]"),
                    ("pose.orientation", "pose[3..7] (x, y, z, w)"),
                ],
                "",
            ),
            fox(
                "foxglove.FrameTransform",
                &[
                    ("parent_frame_id", "the parent frame"),
                    ("child_frame_id", "header.frame_id"),
                    ("translation", "pose[0..3]"),
                    ("rotation", "pose[3..7]"),
                ],
                "",
            ),
            ros(
                "nav_msgs/msg/Odometry",
                &[
                    ("header.frame_id", "the parent frame"),
                    ("child_frame_id", "header.frame_id"),
                    ("pose.pose.position", "pose[0..3]"),
                    ("pose.pose.orientation", "pose[3..7]"),
                ],
                "covariances unknown (zero, as ROS leaves them); a stage's `velocity` output fills `twist` when both are bridged together",
            ),
            ros(
                "tf2_msgs/msg/TFMessage",
                &[
                    ("transforms[0].header.frame_id", "the parent frame"),
                    ("transforms[0].child_frame_id", "header.frame_id"),
                    ("transforms[0].transform.translation", "pose[0..3]"),
                    ("transforms[0].transform.rotation", "pose[3..7]"),
                ],
                "",
            ),
        ],
    },
    KindMappings {
        kind: VELOCITY,
        mappings: &[ros(
            "geometry_msgs/msg/TwistWithCovarianceStamped",
            &[
                ("twist.twist.linear", "velocity"),
                ("twist.covariance[0..3, 0..3]", "covariance"),
                (
                    "twist.covariance (angular block)",
                    "-1 on the diagonal: not estimated",
                ),
            ],
            "`quality` (inliers, flag) has no field; a flagged estimate (not `good`) is not published",
        )],
    },
    KindMappings {
        kind: IMU,
        mappings: &[ros(
            "sensor_msgs/msg/Imu",
            &[
                ("linear_acceleration", "accel"),
                ("angular_velocity", "gyro"),
                ("orientation_covariance[0]", "-1 (no orientation)"),
            ],
            "",
        )],
    },
    KindMappings {
        kind: PLANE_SET,
        mappings: &[
            fox(
                "foxglove.SceneUpdate",
                &[
                    ("entities[i].id", "ids[i]"),
                    (
                        "entities[i].cubes[0]",
                        "a thin square patch on the plane n.x + d = 0, n = planes[i][0..3], d = planes[i][3]",
                    ),
                ],
                "the planes are infinite; the patch is drawn around the foot point -d n",
            ),
            ros(
                "visualization_msgs/msg/MarkerArray",
                &[
                    ("markers[i].id", "ids[i]"),
                    ("markers[i].type", "CUBE, thin, on the plane"),
                ],
                "as the Foxglove mapping",
            ),
        ],
    },
    KindMappings {
        kind: RANGE_PROBABILITY,
        mappings: &[],
    },
];

/// The mappings of `kind`, if it is one of this crate's kinds.
pub fn mappings_of(kind: &str) -> Option<&'static KindMappings> {
    KINDS.iter().find(|k| k.kind == kind)
}

/// The preferred mapping of `kind` into `ecosystem`, if there is one.
pub fn preferred(kind: &str, ecosystem: Ecosystem) -> Option<&'static Mapping> {
    mappings_of(kind)?
        .mappings
        .iter()
        .find(|m| m.ecosystem == ecosystem)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{
        DepthImage, Imu, PlaneSet, PointCloud, Pose, ProbabilityVolume, RadarVolume, Velocity,
    };

    #[test]
    fn every_kind_has_one_entry_and_the_common_ones_map_to_ros_2() {
        let kinds = [
            RadarVolume::schema(None, None, None),
            DepthImage::schema(None, None),
            ProbabilityVolume::schema(None, None, None),
            PointCloud::schema(None),
            Pose::schema(),
            Velocity::schema(),
            Imu::schema(),
            PlaneSet::schema(None),
        ];
        for s in &kinds {
            let kind = s.kind.as_deref().expect("a kind schema names its kind");
            assert_eq!(KINDS.iter().filter(|k| k.kind == kind).count(), 1, "{kind}");
        }
        assert_eq!(KINDS.len(), kinds.len());
        assert_eq!(
            preferred(DEPTH_IMAGE, Ecosystem::Ros2).map(|m| m.type_name),
            Some("sensor_msgs/msg/Image")
        );
        assert_eq!(
            preferred(POINT_CLOUD, Ecosystem::Foxglove).map(|m| m.type_name),
            Some("foxglove.PointCloud")
        );
        assert_eq!(
            preferred(POSE, Ecosystem::Ros2).map(|m| m.type_name),
            Some("nav_msgs/msg/Odometry")
        );
        assert_eq!(
            preferred(IMU, Ecosystem::Ros2).map(|m| m.type_name),
            Some("sensor_msgs/msg/Imu")
        );
        assert!(preferred(RANGE_PROBABILITY, Ecosystem::Foxglove).is_none());
        assert!(mappings_of("no-such-kind").is_none());
    }
}
