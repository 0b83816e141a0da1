//! A recorded SLAM run for the examples: a node's input log
//! (`inputs.rfslam`) with the ground truth beside it (`truth.tum`, written
//! by trajectory-eval into the same folder), matched frame by frame by
//! stamp, and its replay through the SLAM system.

use crate::plane_slam_system::{PlaneSlam, SlamParams};
use crate::tools::input_log::{InputLog, read_input_log};
use nalgebra::Isometry3;
use radarflow_kinds::tum::read_tum;
use std::path::Path;

/// The log and the true pose of each of its frames.
pub struct RecordedRun {
    /// What the node was fed.
    pub log: InputLog,
    /// Ground truth, one pose per logged frame.
    pub truth: Vec<Isometry3<f64>>,
}

/// Reads `dir/inputs.rfslam` and `dir/truth.tum`; an error names the file
/// and the first frame whose stamps disagree (TUM prints microseconds).
pub fn load(dir: &Path) -> Result<RecordedRun, String> {
    let log = read_input_log(&dir.join("inputs.rfslam")).map_err(|e| e.to_string())?;
    let truth_path = dir.join("truth.tum");
    let (stamps, truth) = read_tum(&truth_path)?;
    if stamps.len() != log.frames.len() {
        return Err(format!(
            "{}: {} poses, but the input log has {} frames",
            truth_path.display(),
            stamps.len(),
            log.frames.len()
        ));
    }
    if let Some((i, (t, f))) = stamps
        .iter()
        .zip(&log.frames)
        .enumerate()
        .find(|(_, (t, f))| (**t - f.stamp).abs() > 1e-4)
    {
        return Err(format!(
            "{}: frame {i} is stamped {t:.6} s, the input log's {:.6} s",
            truth_path.display(),
            f.stamp
        ));
    }
    Ok(RecordedRun { log, truth })
}

/// Feeds the run's frames to a SLAM system with `params` (as the node did,
/// with velocities where the node had them) and ends it; returns the system
/// and each frame's streamed pose.
pub fn replay(
    run: &RecordedRun,
    params: &SlamParams,
) -> Result<(PlaneSlam, Vec<Isometry3<f64>>), String> {
    let mut slam = PlaneSlam::new(params.clone());
    let mut online = Vec::with_capacity(run.log.frames.len());
    for (k, f) in run.log.frames.iter().enumerate() {
        let points = f.points_f64();
        let pose = if run.log.with_velocity {
            slam.add_frame_with_velocity(f.odometry, &points, f.stamp, f.velocity)
        } else {
            slam.add_frame(f.odometry, &points)
        }
        .map_err(|e| format!("frame {k}: {e}"))?;
        online.push(pose);
    }
    slam.finish().map_err(|e| format!("end of stream: {e}"))?;
    Ok((slam, online))
}
