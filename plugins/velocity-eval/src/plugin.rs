//! The `velocity-eval` sink plugin.

use crate::plot::{scale_of, write_plot};
use crate::report::{markdown_table, row_json};
use crate::rmse::FrameRecord;
use radarflow_core::output_path::ensure_writable_file;
use radarflow_core::prelude::*;
use radarflow_kinds::Velocity;
use std::path::{Path, PathBuf};

/// The plugin: collects (estimate, truth) pairs, writes the report on stop.
pub struct VelocityEval {
    output: PathBuf,
    table: Option<PathBuf>,
    plot: Option<PathBuf>,
    method: String,
    sequence: String,
    first_stamp: Option<u64>,
    frames: Vec<FrameRecord>,
}

fn optional_path(p: &str, ctx: &NodeContext) -> Option<PathBuf> {
    (!p.is_empty()).then(|| ctx.resolve_path(p))
}

fn prepare(path: &Path) -> Result<(), PluginError> {
    match path.parent() {
        Some(dir) if !dir.as_os_str().is_empty() => std::fs::create_dir_all(dir)
            .map_err(|e| PluginError::new(format!("{}: {e}", dir.display()))),
        _ => Ok(()),
    }
}

impl VelocityEval {
    /// The frames collected so far.
    pub fn frames(&self) -> &[FrameRecord] {
        &self.frames
    }
}

/// Params of `velocity-eval`.
#[derive(Params)]
pub struct VelocityEvalParams {
    /// JSON file
    output: String,
    /// Markdown file
    #[param(default = "")]
    table: String,
    /// PNG file
    #[param(default = "")]
    plot: String,
    /// row label: method
    #[param(default = "estimate")]
    method: String,
    /// row label: sequence
    #[param(default = "sequence")]
    sequence: String,
}

/// Ports of `velocity-eval`.
#[derive(Ports)]
pub struct VelocityEvalPorts {
    /// estimated velocity
    #[input(schema = Velocity::schema())]
    estimate: Port,
    /// ground-truth velocity, same frame
    #[input(schema = Velocity::schema())]
    truth: Port,
}
const IO: VelocityEvalPorts = VelocityEvalPorts::PORTS;

impl Stage for VelocityEval {
    const NAME: &'static str = "velocity-eval";
    const SUMMARY: &'static str =
        "RMSE per axis of a velocity estimate against ground truth, and a plot.";
    const DOC: &'static str = "Pairs `estimate` with `truth` (same sequence), both `velocity` messages in the same frame. On stop \
                 writes `output` (JSON: RMSE of vx, vy, vz and the mean error norm over usable frames, the same \
                 over all frames with flagged estimates as zero, frame counts; rows of other method/sequence \
                 pairs already in the file are kept), `table` (Markdown in the shape of the thesis' Table 6.1) \
                 and `plot` (PNG: three panels vx, vy, vz over time, truth black, estimate red, flagged frames \
                 blue at the bottom). Empty `table` or `plot`: not written.";
    const VERSION: &'static str = env!("CARGO_PKG_VERSION");
    type Params = VelocityEvalParams;
    type Ports = VelocityEvalPorts;

    fn new(params: VelocityEvalParams, ctx: &NodeContext) -> Result<Self, PluginError> {
        let output = ctx.resolve_path(&params.output);
        let table = optional_path(&params.table, ctx);
        let plot = optional_path(&params.plot, ctx);
        // Checked now, not after the whole stream: an unwritable output would lose the run.
        radarflow_kinds::results_file::check_writable(&output)
            .map_err(|e| PluginError::new(format!("param `output`: {e}")))?;
        for (name, path) in [("table", &table), ("plot", &plot)] {
            if let Some(p) = path {
                ensure_writable_file(p)
                    .map_err(|e| PluginError::new(format!("param `{name}`: {e}")))?;
            }
        }
        Ok(VelocityEval {
            output,
            table,
            plot,
            method: params.method,
            sequence: params.sequence,
            first_stamp: None,
            frames: Vec::new(),
        })
    }

    fn process(&mut self, inputs: &Inputs, _outputs: &mut Outputs) -> Result<Flow, PluginError> {
        let est_msg = inputs.require(IO.estimate)?;
        let estimate = Velocity::read(est_msg)?;
        let truth = Velocity::read(inputs.require(IO.truth)?)?;
        let stamp = est_msg.header().stamp_ns;
        let t0 = *self.first_stamp.get_or_insert(stamp);
        let time = stamp.saturating_sub(t0) as f64 * 1e-9;
        self.frames.push(FrameRecord::new(time, &estimate, &truth));
        Ok(Flow::Continue)
    }

    fn stop(&mut self) -> Result<(), PluginError> {
        let scale = scale_of(&self.frames);
        let row = row_json(&self.method, &self.sequence, &self.frames, scale);
        // Under the results file's lock: another evaluator writing the same file at the same
        // moment neither loses its row nor overwrites the table with fewer rows.
        let table = self.table.clone();
        radarflow_kinds::results_file::add_row(
            &self.output,
            row.clone(),
            &["method", "sequence"],
            |rows| match &table {
                Some(t) => {
                    prepare(t)?;
                    std::fs::write(t, markdown_table(rows))
                        .map_err(|e| PluginError::new(format!("{}: {e}", t.display())))
                }
                None => Ok(()),
            },
        )
        .map_err(|e| PluginError::new(e.to_string()))??;
        if let Some(p) = &self.plot {
            prepare(p)?;
            write_plot(&self.frames, p).map_err(PluginError::new)?;
        }
        let r = &row["rmse"];
        tracing::info!(frames = self.frames.len(), usable = %r["frames"],
            "velocity-eval: {} on {}: RMSE vx {} vy {} vz {} m/s; results in {}",
            self.method, self.sequence, r["vx"], r["vy"], r["vz"], self.output.display());
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn new_error(output: &str, table: &str, plot: &str) -> String {
        let s = |x: &str| ParamValue::String(x.into());
        let params = Params::new()
            .with("output", s(output))
            .with("table", s(table))
            .with("plot", s(plot))
            .with("method", s("m"))
            .with("sequence", s("s"));
        <VelocityEval as Plugin>::new(&params, &NodeContext::default())
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default()
    }

    #[test]
    fn unusable_outputs_are_refused_when_the_node_is_created() {
        let dir = tempfile::tempdir().unwrap();
        let plain = dir.path().join("plain");
        std::fs::write(&plain, "x").unwrap();
        let under = |name: &str| plain.join(name).display().to_string();
        let ok = |name: &str| dir.path().join(name).display().to_string();
        let e = new_error(&under("v.json"), "", "");
        assert!(
            e.starts_with("param `output`: cannot create directory"),
            "{e}"
        );
        let e = new_error("/dev/full", "", "");
        assert!(
            e.contains("/dev/full is not a results file (a character device"),
            "{e}"
        );
        let e = new_error("/proc/radarflow-test/v.json", "", "");
        assert!(
            e.starts_with("param `output`: cannot create directory /proc/radarflow-test"),
            "{e}"
        );
        let e = new_error(&ok("v.json"), &under("t.md"), "");
        assert!(
            e.starts_with("param `table`: cannot create directory"),
            "{e}"
        );
        let e = new_error(&ok("v.json"), "", &under("p.png"));
        assert!(
            e.starts_with("param `plot`: cannot create directory"),
            "{e}"
        );
        assert_eq!(new_error(&ok("v.json"), &ok("t.md"), &ok("p.png")), "");
    }
}
