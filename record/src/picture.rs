//! `radarflow record picture FILE.mcap OUT.png`: a top-down picture of a
//! recording, to see what a file holds without a viewer: the trajectory of
//! its first `pose` channel (red) over the points of its first
//! `point-cloud` channel (grey), each cloud placed in the world by the pose
//! of the same frame (header sequence). A cloud is in the frame its pose
//! places (the simulator's and ColoRadar's LiDAR are given in the cascade
//! frame, the pose is `T_world<-cascade`).

use crate::replay::{Recording, ReplayError};
use radarflow_kinds::picture::{Canvas, CanvasError};
use radarflow_kinds::{PointCloud, Pose};
use std::collections::BTreeMap;
use std::path::Path;

/// At most this many points per cloud are drawn (evenly taken).
pub const POINTS_PER_CLOUD: usize = 4000;

/// At most this many points are held for the whole picture: a long
/// recording draws fewer points of each cloud, so the memory the picture
/// takes does not grow with the recording.
pub const MAX_POINTS: usize = 2_000_000;

/// Why a picture could not be made.
#[derive(Debug)]
pub enum PictureError {
    /// The recording could not be read.
    Read(ReplayError),
    /// It has no channel of a kind the picture needs.
    NoChannel {
        /// The kind (`pose`, `point-cloud`).
        kind: &'static str,
        /// The topics it has.
        topics: Vec<String>,
    },
    /// The PNG could not be written.
    Write(CanvasError),
}

impl std::fmt::Display for PictureError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PictureError::Read(e) => write!(f, "{e}"),
            PictureError::NoChannel { kind, topics } => write!(
                f,
                "the recording has no `{kind}` channel to draw (its channels: {})",
                topics.join(", ")
            ),
            PictureError::Write(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for PictureError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            PictureError::Read(e) => Some(e),
            PictureError::Write(e) => Some(e),
            PictureError::NoChannel { .. } => None,
        }
    }
}

/// What [`picture`] drew.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Drawn {
    /// The pose channel drawn.
    pub poses_topic: String,
    /// The point-cloud channel drawn.
    pub points_topic: String,
    /// Poses on the trajectory.
    pub poses: usize,
    /// Points drawn (all clouds).
    pub points: usize,
    /// Clouds without a pose of the same frame (not drawn).
    pub unplaced: usize,
}

/// Draws the recording at `path` into `out` (about `size` pixels across).
pub fn picture(path: &Path, out: &Path, size: usize) -> Result<Drawn, PictureError> {
    let rec = Recording::open(path).map_err(PictureError::Read)?;
    let topics = rec.topics();
    let first_of = |kind: &'static str| -> Result<String, PictureError> {
        topics
            .iter()
            .find(|t| rec.schema(t).is_ok_and(|s| s.kind.as_deref() == Some(kind)))
            .cloned()
            .ok_or_else(|| PictureError::NoChannel {
                kind,
                topics: topics.clone(),
            })
    };
    let (pose_topic, cloud_topic) = (first_of("pose")?, first_of("point-cloud")?);
    let clouds_in_file = rec
        .channel(&cloud_topic)
        .map_or(1, |c| c.messages.max(1) as usize);
    let per_cloud = (MAX_POINTS / clouds_in_file).clamp(1, POINTS_PER_CLOUD);
    let mut poses: BTreeMap<u64, Pose> = BTreeMap::new();
    let mut clouds: BTreeMap<u64, Vec<[f64; 3]>> = BTreeMap::new();
    let mut messages = rec
        .messages(&[pose_topic.clone(), cloud_topic.clone()])
        .map_err(PictureError::Read)?;
    while messages
        .next_with(|which, m| {
            let seq = m.header.sequence;
            // A message the kinds' views refuse is left out of the picture.
            let Ok(msg) = m.to_message() else {
                return;
            };
            if which == 0 {
                if let Some(pose) = Pose::read(&msg)
                    .ok()
                    .and_then(|p| Pose::from_array(p.to_array()))
                {
                    poses.insert(seq, pose);
                }
            } else if let Ok(cloud) = PointCloud::view(&msg) {
                let step = cloud.len().div_ceil(per_cloud).max(1);
                let pts = cloud
                    .iter()
                    .step_by(step)
                    .map(|p| [p[0] as f64, p[1] as f64, p[2] as f64])
                    .filter(|p| p.iter().all(|x| x.is_finite()))
                    .collect();
                clouds.insert(seq, pts);
            }
        })
        .map_err(PictureError::Read)?
        .is_some()
    {}
    let mut world = Vec::new();
    let mut unplaced = 0;
    for (seq, pts) in &clouds {
        match poses.get(seq) {
            Some(pose) => world.extend(pts.iter().map(|p| {
                let q = pose.apply(*p);
                [q[0], q[1]]
            })),
            None => unplaced += 1,
        }
    }
    let track: Vec<[f64; 2]> = poses
        .values()
        .map(|p| [p.translation[0], p.translation[1]])
        .collect();
    let mut canvas = Canvas::fitting(world.iter().chain(&track).copied(), size);
    for p in &world {
        canvas.dot(*p, 0, [150, 150, 150]);
    }
    canvas.polyline(&track, 2, [220, 30, 30]);
    canvas.scale_bar();
    canvas.save(out).map_err(PictureError::Write)?;
    Ok(Drawn {
        poses_topic: pose_topic,
        points_topic: cloud_topic,
        poses: track.len(),
        points: world.len(),
        unplaced,
    })
}
