//! `trajectory-eval`: a sink that compares an estimated trajectory and an
//! odometry baseline with ground truth, frame by frame as they stream in,
//! and at the end writes the ATE (after SE(3) Umeyama alignment) and RPE of
//! both as a Markdown and JSON table, the three trajectories as TUM files,
//! and a top-down picture of them.
//!
//! The library parts ([`trajectory_error`], [`alignment`], [`tum`],
//! [`canvas`]) are used by `plane-slam` too.

#![warn(missing_docs)]

pub mod alignment;

pub mod report;
pub mod trajectory_error;

use nalgebra::Isometry3;
use radarflow_core::prelude::*;
use radarflow_kinds::{Pose, pose_isometry};
use std::path::PathBuf;

/// The `trajectory-eval` plugin.
pub struct TrajectoryEval {
    id: String,
    out_dir: PathBuf,
    sequence: String,
    rpe_delta: usize,
    stamps: Vec<f64>,
    truth: Vec<Isometry3<f64>>,
    odometry: Vec<Isometry3<f64>>,
    estimate: Vec<Isometry3<f64>>,
}

fn read(inputs: &Inputs, port: Port) -> Result<Isometry3<f64>, PluginError> {
    let pose = Pose::read(inputs.require(port)?)?;
    pose_isometry::isometry_of(&pose)
        .map_err(|e| PluginError::new(format!("input `{}`: {e}", port.name())))
}

/// Params of `trajectory-eval`.
#[derive(Params)]
pub struct TrajectoryEvalParams {
    /// folder of the results (relative to the graph file)
    #[param(default = "out/trajectory_eval")]
    out_dir: String,
    /// name of the sequence in the table
    #[param(default = "sequence")]
    sequence: String,
    /// RPE pair spacing, frames
    #[param(default = 5, range = 1..=1e6)]
    rpe_delta: usize,
}

/// Ports of `trajectory-eval`.
#[derive(Ports)]
pub struct TrajectoryEvalPorts {
    /// ground-truth T_world<-sensor
    #[input(schema = Pose::schema())]
    truth: Port,
    /// the odometry baseline
    #[input(schema = Pose::schema())]
    odometry: Port,
    /// the estimate under test (e.g. plane-slam/pose)
    #[input(schema = Pose::schema())]
    estimate: Port,
}
const IO: TrajectoryEvalPorts = TrajectoryEvalPorts::PORTS;

impl Stage for TrajectoryEval {
    const NAME: &'static str = "trajectory-eval";
    const SUMMARY: &'static str = "ATE and RPE of an estimate and an odometry baseline against ground truth; TUM files and a picture.";
    const DOC: &'static str = "Inputs are paired by sequence number (exact sync). At the end of the stream: \
             `<out_dir>/trajectory_eval.json` and `.md` (ATE RMSE/max after SE(3) alignment, RPE \
             translation/rotation RMSE over `rpe_delta` frames, unaligned final drift, for the \
             odometry and the estimate, and the ATE reduction), `truth.tum`, `odometry.tum`, \
             `estimate.tum`, and `trajectories.png` (top-down x-y: ground truth black, odometry \
             blue, estimate red, 1 m bar lower left).";
    const VERSION: &'static str = env!("CARGO_PKG_VERSION");
    type Params = TrajectoryEvalParams;
    type Ports = TrajectoryEvalPorts;

    fn new(params: TrajectoryEvalParams, ctx: &NodeContext) -> Result<Self, PluginError> {
        let out_dir = ctx.resolve_path(&params.out_dir);
        // Checked now, not after the whole stream: an unwritable folder would lose the run.
        radarflow_core::output_path::ensure_writable_dir(&out_dir)
            .map_err(|e| PluginError::new(format!("param `out_dir`: {e}")))?;
        Ok(TrajectoryEval {
            id: ctx.node_id.clone(),
            out_dir,
            sequence: params.sequence,
            rpe_delta: params.rpe_delta,
            stamps: Vec::new(),
            truth: Vec::new(),
            odometry: Vec::new(),
            estimate: Vec::new(),
        })
    }

    fn process(&mut self, inputs: &Inputs, _outputs: &mut Outputs) -> Result<Flow, PluginError> {
        let stamp = inputs.require(IO.truth)?.header().stamp_ns as f64 * 1e-9;
        self.truth.push(read(inputs, IO.truth)?);
        self.odometry.push(read(inputs, IO.odometry)?);
        self.estimate.push(read(inputs, IO.estimate)?);
        self.stamps.push(stamp);
        Ok(Flow::Continue)
    }

    fn stop(&mut self) -> Result<(), PluginError> {
        let r = report::evaluate(
            &self.sequence,
            &self.stamps,
            &self.truth,
            &self.odometry,
            &self.estimate,
            self.rpe_delta,
        );
        report::write_all(
            &self.out_dir,
            &r,
            &self.stamps,
            &self.truth,
            &self.odometry,
            &self.estimate,
        )
        .map_err(|e| PluginError::new(format!("{}: {e}", self.out_dir.display())))?;
        tracing::info!(
            node = %self.id,
            sequence = %self.sequence,
            frames = r.odometry.poses,
            "ATE odometry {:.3} m, estimate {:.3} m ({:+.1} %); results in {}",
            r.odometry.ate_rmse,
            r.estimate.ate_rmse,
            -100.0 * r.ate_reduction,
            self.out_dir.display()
        );
        Ok(())
    }
}

/// Registers this crate's plugins (`TrajectoryEval`) in `registry`: what the
/// `radarflow` binary's `builtin_registry` calls for every plugin crate in its
/// `[dependencies]`.
pub fn register(registry: &mut radarflow_core::PluginRegistry) {
    registry.register::<TrajectoryEval>();
}

#[cfg(test)]
mod tests {
    use super::*;

    fn new_error(out_dir: &str) -> String {
        let params = Params::new()
            .with("out_dir", ParamValue::String(out_dir.into()))
            .with("sequence", ParamValue::String("s".into()))
            .with("rpe_delta", ParamValue::Int(5));
        <TrajectoryEval as Plugin>::new(&params, &NodeContext::default())
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default()
    }

    #[test]
    fn an_unwritable_out_dir_is_refused_when_the_node_is_created() {
        let dir = tempfile::tempdir().unwrap();
        let plain = dir.path().join("plain");
        std::fs::write(&plain, "x").unwrap();
        let e = new_error(&plain.join("out").display().to_string());
        assert!(
            e.starts_with("param `out_dir`: cannot create directory"),
            "{e}"
        );
        let e = new_error("/proc/radarflow-test");
        assert!(
            e.starts_with("param `out_dir`: cannot create directory /proc/radarflow-test"),
            "{e}"
        );
        let e = new_error("/proc");
        assert!(
            e.starts_with("param `out_dir`: cannot write in /proc"),
            "{e}"
        );
        assert_eq!(new_error(&dir.path().join("out").display().to_string()), "");
    }
}
