//! From radarflow messages to Foxglove messages, by kind (the table of
//! `radarflow_kinds::mapping`, as code):
//!
//! | kind | Foxglove |
//! |---|---|
//! | `depth-image` | `foxglove.RawImage` (`32FC1` metres, invalid pixels 0) and `foxglove.PointCloud` of the valid pixels, in the sensor frame |
//! | `point-cloud` | `foxglove.PointCloud` (x, y, z, intensity float32) |
//! | `radar-volume` | `foxglove.PointCloud` of the cells within [`RADAR_DYNAMIC_RANGE_DB`] of the frame's peak (x, y, z, intensity, doppler) |
//! | `pose` | `foxglove.PoseInFrame` in the parent frame and `foxglove.FrameTransform` parent -> `header.frame_id`; with a [`Converter`], also `foxglove.PosesInFrame`, the trajectory so far (at most [`MAX_PATH_POSES`], evenly thinned) |
//! | `plane-set` | `foxglove.SceneUpdate`: one thin square per plane around its foot point |
//!
//! The parent frame of poses is [`WORLD_FRAME`]. Other kinds convert to
//! nothing (they travel as raw tensors in a recording).

use foxglove::messages::{
    Color, CubePrimitive, FrameTransform, PackedElementField, PointCloud as FoxCloud,
    Pose as FoxPose, PoseInFrame, PosesInFrame, Quaternion, RawImage, SceneEntity, SceneUpdate,
    Timestamp, Vector3, packed_element_field::NumericType,
};
use radarflow_core::message::{Message, MessageError};
use radarflow_kinds::{
    DEPTH_IMAGE, DepthImage, PLANE_SET, POINT_CLOUD, POSE, PlaneSet, PointCloud, Pose,
    RADAR_VOLUME, RadarVolume,
};

/// The parent frame of `pose` messages (the graph's world frame).
pub const WORLD_FRAME: &str = "world";

/// Radar cells more than this far below the frame's strongest cell are left
/// out of its point cloud, dB (intensity is power).
pub const RADAR_DYNAMIC_RANGE_DB: f32 = 20.0;

/// A converted message, one of the Foxglove types a kind maps onto.
#[derive(Clone, Debug, PartialEq)]
pub enum Converted {
    /// A depth image.
    Image(RawImage),
    /// Points (a point cloud's, a radar volume's cells).
    Cloud(FoxCloud),
    /// The valid pixels of a depth image as points, beside its image.
    DepthPoints(FoxCloud),
    /// A pose in its parent frame.
    Pose(PoseInFrame),
    /// The trajectory of a pose port so far (see [`Converter`]).
    Path(PosesInFrame),
    /// The same pose as a transform, for the 3D view's frame tree.
    Transform(FrameTransform),
    /// Planes as scene entities.
    Scene(SceneUpdate),
}

impl Converted {
    /// The sub-topic this conversion is published on, beside the port's
    /// topic (`""` for the main one): a depth image's points go on
    /// `<port>/points`, a pose's transform on `<port>/tf`.
    pub fn suffix(&self) -> &'static str {
        match self {
            Converted::Image(_)
            | Converted::Cloud(_)
            | Converted::Pose(_)
            | Converted::Scene(_) => "",
            Converted::DepthPoints(_) => "/points",
            Converted::Path(_) => "/path",
            Converted::Transform(_) => "/tf",
        }
    }
}

/// A converted message in its wire form, for a writer that is not the SDK's
/// (an MCAP recorder writing its own channels beside these).
#[derive(Clone, Debug, PartialEq)]
pub struct Encoded {
    /// The schema's name (`foxglove.RawImage`, ...).
    pub schema_name: String,
    /// The schema's encoding (`protobuf`).
    pub schema_encoding: String,
    /// The schema (a protobuf `FileDescriptorSet`).
    pub schema: Vec<u8>,
    /// The message encoding (`protobuf`).
    pub message_encoding: String,
    /// The message.
    pub data: Vec<u8>,
}

/// The schema and encodings of `T`, with no message.
fn wire<T: foxglove::Encode>() -> Encoded {
    let schema = T::get_schema();
    Encoded {
        schema_name: schema.as_ref().map(|s| s.name.clone()).unwrap_or_default(),
        schema_encoding: schema
            .as_ref()
            .map(|s| s.encoding.clone())
            .unwrap_or_default(),
        schema: schema.map(|s| s.data.into_owned()).unwrap_or_default(),
        message_encoding: T::get_message_encoding(),
        data: Vec::new(),
    }
}

fn encoded<T: foxglove::Encode>(m: &T) -> Encoded {
    let mut e = wire::<T>();
    e.data.reserve(m.encoded_len().unwrap_or(256));
    // Encoding into a Vec only fails when the buffer cannot grow.
    let _ = m.encode(&mut e.data);
    e
}

/// A Foxglove channel a kind's messages go to: the sub-topic beside the
/// port's topic and the schema, for a writer that declares its channels
/// before the first message (an MCAP recorder).
#[derive(Clone, Debug, PartialEq)]
pub struct ChannelSpec {
    /// Appended to the port's topic (see [`Converted::suffix`]).
    pub suffix: &'static str,
    /// The schema and encodings (`data` is empty).
    pub wire: Encoded,
}

fn spec<T: foxglove::Encode>(suffix: &'static str) -> ChannelSpec {
    ChannelSpec {
        suffix,
        wire: wire::<T>(),
    }
}

/// The Foxglove channels [`convert`] fills for messages of `kind`, in the
/// order it returns them; empty for a kind it does not convert.
pub fn channels_of(kind: &str) -> Vec<ChannelSpec> {
    match kind {
        DEPTH_IMAGE => vec![spec::<RawImage>(""), spec::<FoxCloud>("/points")],
        POINT_CLOUD | RADAR_VOLUME => vec![spec::<FoxCloud>("")],
        POSE => vec![
            spec::<PoseInFrame>(""),
            spec::<FrameTransform>("/tf"),
            spec::<PosesInFrame>("/path"),
        ],
        PLANE_SET => vec![spec::<SceneUpdate>("")],
        _ => Vec::new(),
    }
}

impl Converted {
    /// The message in its wire form with its schema.
    pub fn encode(&self) -> Encoded {
        match self {
            Converted::Image(m) => encoded(m),
            Converted::Cloud(m) | Converted::DepthPoints(m) => encoded(m),
            Converted::Pose(m) => encoded(m),
            Converted::Path(m) => encoded(m),
            Converted::Transform(m) => encoded(m),
            Converted::Scene(m) => encoded(m),
        }
    }
}

/// The Foxglove timestamp of `stamp_ns`.
pub fn timestamp(stamp_ns: u64) -> Timestamp {
    let sec = u32::try_from(stamp_ns / 1_000_000_000).unwrap_or(u32::MAX);
    Timestamp::new(sec, (stamp_ns % 1_000_000_000) as u32)
}

/// Most poses a trajectory ([`Converted::Path`]) holds: past that, every
/// other kept pose is dropped and half as many are kept from then on, so a
/// path of an hour-long run stays this long, evenly spread over the run.
pub const MAX_PATH_POSES: usize = 1024;

/// The trajectory of one pose port.
#[derive(Debug, Default)]
struct Path {
    kept: Vec<FoxPose>,
    /// Keep one pose in `stride`.
    stride: usize,
    seen: usize,
}

impl Path {
    fn push(&mut self, p: FoxPose) -> Vec<FoxPose> {
        self.stride = self.stride.max(1);
        if self.seen.is_multiple_of(self.stride) {
            if self.kept.len() == MAX_PATH_POSES {
                self.kept = self.kept.iter().step_by(2).cloned().collect();
                self.stride *= 2;
            }
            self.kept.push(p);
        }
        self.seen += 1;
        let mut poses = self.kept.clone();
        if poses.last() != Some(&p) {
            poses.push(p); // the latest always ends the path
        }
        poses
    }
}

/// [`convert`] with the state some views need: the trajectory of each pose
/// topic ([`Converted::Path`] after a pose's `PoseInFrame` and transform).
#[derive(Debug, Default)]
pub struct Converter {
    paths: std::collections::HashMap<String, Path>,
}

impl Converter {
    /// A converter with no history.
    pub fn new() -> Converter {
        Converter::default()
    }

    /// The Foxglove messages of `msg` (kind `kind`) on topic `topic`.
    pub fn convert(
        &mut self,
        topic: &str,
        kind: &str,
        msg: &Message,
    ) -> Result<Vec<Converted>, MessageError> {
        let mut out = convert(kind, msg)?;
        let latest = out.iter().find_map(|c| match c {
            Converted::Pose(p) => Some((p.timestamp, p.pose)),
            _ => None,
        });
        if let Some((timestamp, Some(pose))) = latest {
            let poses = self.paths.entry(topic.to_string()).or_default().push(pose);
            out.push(Converted::Path(PosesInFrame {
                timestamp,
                frame_id: WORLD_FRAME.into(),
                poses,
            }));
        }
        Ok(out)
    }
}

/// The Foxglove messages of `msg`, a message of kind `kind` (the port's
/// schema kind); empty for a kind without a Foxglove schema.
pub fn convert(kind: &str, msg: &Message) -> Result<Vec<Converted>, MessageError> {
    let h = msg.header();
    let (stamp, frame) = (Some(timestamp(h.stamp_ns)), h.frame_id.as_str().to_string());
    Ok(match kind {
        DEPTH_IMAGE => {
            let d = DepthImage::view(msg)?;
            let (ne, na) = d.dims();
            let mut data = Vec::with_capacity(ne * na * 4);
            for (x, v) in d.depth().iter().zip(d.valid()) {
                let x = if *v != 0 { *x } else { 0.0 };
                data.extend_from_slice(&x.to_le_bytes());
            }
            let image = RawImage {
                timestamp: stamp,
                frame_id: frame.clone(),
                width: na as u32,
                height: ne as u32,
                encoding: "32FC1".into(),
                step: (4 * na) as u32,
                data: data.into(),
            };
            let points: Vec<[f32; 4]> = d.points().map(|p| [p[0], p[1], p[2], 1.0]).collect();
            vec![
                Converted::Image(image),
                Converted::DepthPoints(cloud(stamp, frame, &points, &["x", "y", "z", "intensity"])),
            ]
        }
        POINT_CLOUD => {
            let c = PointCloud::view(msg)?;
            let points: Vec<[f32; 4]> = c.iter().collect();
            vec![Converted::Cloud(cloud(
                stamp,
                frame,
                &points,
                &["x", "y", "z", "intensity"],
            ))]
        }
        RADAR_VOLUME => {
            let v = RadarVolume::view(msg)?;
            vec![Converted::Cloud(radar_cloud(&v, stamp, frame))]
        }
        POSE => {
            let p = Pose::read(msg)?;
            let (t, q) = (p.translation, p.rotation);
            let position = Vector3 {
                x: t[0],
                y: t[1],
                z: t[2],
            };
            let orientation = Quaternion {
                x: q[0],
                y: q[1],
                z: q[2],
                w: q[3],
            };
            vec![
                Converted::Pose(PoseInFrame {
                    timestamp: stamp,
                    frame_id: WORLD_FRAME.into(),
                    pose: Some(FoxPose {
                        position: Some(position),
                        orientation: Some(orientation),
                    }),
                }),
                Converted::Transform(FrameTransform {
                    timestamp: stamp,
                    parent_frame_id: WORLD_FRAME.into(),
                    child_frame_id: frame,
                    translation: Some(position),
                    rotation: Some(orientation),
                }),
            ]
        }
        PLANE_SET => {
            let s = PlaneSet::view(msg)?;
            let entities = (0..s.len())
                .map(|i| {
                    let (id, plane) = s.plane(i);
                    plane_entity(stamp, &frame, id, plane)
                })
                .collect();
            vec![Converted::Scene(SceneUpdate {
                deletions: Vec::new(),
                entities,
            })]
        }
        _ => Vec::new(),
    })
}

/// A float32 point cloud with the named fields, one `[f32; N]` row per
/// point (`N` = the number of names).
fn cloud<const N: usize>(
    timestamp: Option<Timestamp>,
    frame_id: String,
    points: &[[f32; N]],
    names: &[&str; N],
) -> FoxCloud {
    let fields = names
        .iter()
        .enumerate()
        .map(|(i, name)| PackedElementField {
            name: (*name).into(),
            offset: (4 * i) as u32,
            r#type: NumericType::Float32 as i32,
        })
        .collect();
    let mut data = Vec::with_capacity(points.len() * 4 * N);
    for p in points {
        for x in p {
            data.extend_from_slice(&x.to_le_bytes());
        }
    }
    FoxCloud {
        timestamp,
        frame_id,
        pose: None,
        point_stride: (4 * N) as u32,
        fields,
        data: data.into(),
    }
}

/// The cells of a radar volume within [`RADAR_DYNAMIC_RANGE_DB`] of its peak,
/// at their bin centres.
fn radar_cloud(v: &RadarVolume<'_>, stamp: Option<Timestamp>, frame: String) -> FoxCloud {
    let (ne, na, nr) = v.dims();
    let mut peak = 0.0f32;
    for e in 0..ne {
        for a in 0..na {
            for r in 0..nr {
                peak = peak.max(v.intensity(e, a, r));
            }
        }
    }
    let floor = peak * 10f32.powf(-RADAR_DYNAMIC_RANGE_DB / 10.0);
    let mut points = Vec::new();
    for e in 0..ne {
        let el = v.elevation()[e];
        for a in 0..na {
            let az = v.azimuth()[a];
            for r in 0..nr {
                let i = v.intensity(e, a, r);
                if peak > 0.0 && i >= floor {
                    let range = v.range()[r];
                    points.push([
                        range * el.cos() * az.cos(),
                        range * el.cos() * az.sin(),
                        range * el.sin(),
                        i,
                        v.doppler(e, a, r),
                    ]);
                }
            }
        }
    }
    cloud(
        stamp,
        frame,
        &points,
        &["x", "y", "z", "intensity", "doppler"],
    )
}

/// Side of the square drawn for a plane, metres (a plane is infinite).
const PLANE_PATCH: f64 = 2.0;

/// A thin square on the plane `n.x + d = 0`, centred on its foot point `-d n`.
fn plane_entity(stamp: Option<Timestamp>, frame: &str, id: u32, p: [f64; 4]) -> SceneEntity {
    let n = [p[0], p[1], p[2]];
    let norm = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt().max(1e-12);
    let n = n.map(|x| x / norm);
    let d = p[3] / norm;
    // The rotation taking z onto n: about z x n, by acos(n_z).
    let (ax, ay) = (-n[1], n[0]);
    let s = (ax * ax + ay * ay).sqrt();
    let angle = n[2].clamp(-1.0, 1.0).acos();
    let (sx, sy) = if s > 1e-12 {
        (ax / s, ay / s)
    } else {
        (1.0, 0.0)
    };
    let half = angle / 2.0;
    let orientation = Quaternion {
        x: sx * half.sin(),
        y: sy * half.sin(),
        z: 0.0,
        w: half.cos(),
    };
    SceneEntity {
        timestamp: stamp,
        frame_id: frame.into(),
        id: format!("plane {id}"),
        cubes: vec![CubePrimitive {
            pose: Some(FoxPose {
                position: Some(Vector3 {
                    x: -d * n[0],
                    y: -d * n[1],
                    z: -d * n[2],
                }),
                orientation: Some(orientation),
            }),
            size: Some(Vector3 {
                x: PLANE_PATCH,
                y: PLANE_PATCH,
                z: 0.01,
            }),
            color: Some(Color {
                r: 0.2,
                g: 0.6,
                b: 1.0,
                a: 0.5,
            }),
        }],
        ..SceneEntity::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use radarflow_core::message::{FrameId, MessageHeader};

    fn header(frame: &str) -> MessageHeader {
        MessageHeader {
            sequence: 3,
            stamp_ns: 2_500_000_000,
            frame_id: FrameId::new(frame).unwrap(),
        }
    }

    fn floats(bytes: &[u8]) -> Vec<f32> {
        bytes
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect()
    }

    #[test]
    fn a_depth_image_becomes_an_image_and_its_valid_pixels_points() {
        let m = DepthImage::message(
            header("cascade"),
            &[-0.5, 0.0, 0.5],
            &[0.0],
            &[2.0, 3.0, 4.0],
            &[1, 1, 0],
        );
        let out = convert(DEPTH_IMAGE, &m).unwrap();
        let Converted::Image(img) = &out[0] else {
            panic!("{out:?}")
        };
        assert_eq!((img.width, img.height, img.step), (3, 1, 12));
        assert_eq!(img.encoding, "32FC1");
        assert_eq!(floats(&img.data), [2.0, 3.0, 0.0], "invalid pixels are 0");
        assert_eq!(img.frame_id, "cascade");
        assert_eq!(img.timestamp, Some(Timestamp::new(2, 500_000_000)));
        let Converted::DepthPoints(c) = &out[1] else {
            panic!("{out:?}")
        };
        assert_eq!(out[1].suffix(), "/points");
        let xyz = floats(&c.data);
        assert_eq!(xyz.len(), 2 * 4, "two valid pixels");
        // The straight-ahead pixel at 3 m is (3, 0, 0).
        assert!((xyz[4] - 3.0).abs() < 1e-6 && xyz[5].abs() < 1e-6);
    }

    #[test]
    fn a_pose_is_a_pose_in_the_world_and_a_transform_to_its_frame() {
        let p = Pose::from_array([1.0, 2.0, 3.0, 0.0, 0.0, 0.0, 1.0]).unwrap();
        let out = convert(POSE, &p.message(header("cascade"))).unwrap();
        let Converted::Transform(t) = &out[1] else {
            panic!("{out:?}")
        };
        assert_eq!(
            (t.parent_frame_id.as_str(), t.child_frame_id.as_str()),
            ("world", "cascade")
        );
        assert_eq!(
            t.translation.map(|v| (v.x, v.y, v.z)),
            Some((1.0, 2.0, 3.0))
        );
        assert!(matches!(&out[0], Converted::Pose(p) if p.frame_id == "world"));
    }

    #[test]
    fn a_paths_length_stays_bounded_and_ends_at_the_latest_pose() {
        let mut c = Converter::new();
        let n = 5 * MAX_PATH_POSES + 3;
        let mut last = Vec::new();
        for i in 0..n {
            let p = Pose::from_array([i as f64, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]).unwrap();
            last = c
                .convert("/sim/pose", POSE, &p.message(header("cascade")))
                .unwrap();
        }
        assert_eq!(last.len(), 3, "pose, transform, path");
        assert_eq!(last[2].suffix(), "/path");
        let Converted::Path(path) = &last[2] else {
            panic!("{last:?}")
        };
        let xs: Vec<f64> = path.poses.iter().map(|p| p.position.unwrap().x).collect();
        assert!(xs.len() <= MAX_PATH_POSES + 1, "{}", xs.len());
        assert!(xs.len() > MAX_PATH_POSES / 2, "{}", xs.len());
        assert_eq!(xs[0], 0.0, "it starts at the first pose");
        assert_eq!(
            *xs.last().unwrap(),
            (n - 1) as f64,
            "and ends at the latest"
        );
        assert!(xs.windows(2).all(|w| w[0] < w[1]), "in order, each once");
        // Another topic has its own path.
        let other = c
            .convert("/slam/pose", POSE, &Pose::IDENTITY.message(header("x")))
            .unwrap();
        assert!(matches!(&other[2], Converted::Path(p) if p.poses.len() == 1));
    }

    #[test]
    fn radar_cells_below_the_dynamic_range_are_left_out() {
        let (az, el, rg) = ([0.0f32], [0.0f32], [1.0f32, 2.0, 3.0]);
        // Intensities 1000, 5 (-23 dB: out), 100 (-10 dB: in); Doppler -1, 0, 2.
        let heat = [1000.0, -1.0, 5.0, 0.0, 100.0, 2.0];
        let m = RadarVolume::message(header("cascade"), &heat, &az, &el, &rg);
        let out = convert(RADAR_VOLUME, &m).unwrap();
        let Converted::Cloud(c) = &out[0] else {
            panic!("{out:?}")
        };
        assert_eq!(c.point_stride, 20);
        let v = floats(&c.data);
        assert_eq!(v, [1.0, 0.0, 0.0, 1000.0, -1.0, 3.0, 0.0, 0.0, 100.0, 2.0]);
    }

    #[test]
    fn a_plane_is_a_square_on_it_and_other_kinds_convert_to_nothing() {
        let m = PlaneSet::message(header("world"), &[(4, [0.0, 0.0, 1.0, -1.5])]);
        let out = convert(PLANE_SET, &m).unwrap();
        let Converted::Scene(s) = &out[0] else {
            panic!("{out:?}")
        };
        let cube = &s.entities[0].cubes[0];
        let pos = cube.pose.as_ref().unwrap().position.unwrap();
        assert_eq!(
            (pos.x, pos.y, pos.z),
            (0.0, 0.0, 1.5),
            "the foot point of z = 1.5"
        );
        assert_eq!(s.entities[0].id, "plane 4");
        let velocity = radarflow_kinds::Velocity {
            velocity: [1.0, 0.0, 0.0],
            covariance: [[0.0; 3]; 3],
            inliers: 9,
            quality: radarflow_kinds::VelocityQuality::Good,
        };
        let specs = channels_of(PLANE_SET);
        assert_eq!(specs.len(), out.len());
        assert_eq!(specs[0].wire.schema_name, "foxglove.SceneUpdate");
        assert_eq!(channels_of(DEPTH_IMAGE)[1].suffix, "/points");
        let e = out[0].encode();
        assert_eq!(
            (e.schema_name.as_str(), e.schema_encoding.as_str()),
            ("foxglove.SceneUpdate", "protobuf")
        );
        assert!(!e.schema.is_empty() && !e.data.is_empty());
        let m = velocity.message(header("cascade"));
        assert!(convert(radarflow_kinds::VELOCITY, &m).unwrap().is_empty());
    }
}
