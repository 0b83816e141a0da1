//! `depth-eval`: scores an estimated depth image against the label.
//!
//! Per frame, over the pixels valid in **both** the estimate and the label
//! (a sparse method such as CFAR is scored only where it produced a value),
//! the errors of monodepth2's `compute_errors`, with `d` the estimate and
//! `d*` the label:
//!
//! - AbsRel = mean |d - d*| / d*, SqRel = mean (d - d*)^2 / d*,
//! - RMSE = sqrt(mean (d - d*)^2), RMSE_log = sqrt(mean (ln d - ln d*)^2),
//! - delta_k = fraction of pixels with max(d / d*, d* / d) < 1.25^k, k = 1, 2, 3.
//!
//! As in monodepth2 the estimate is clamped below at 1e-3 m before the
//! errors (so the log stays finite); label pixels need a positive depth.
//! **Coverage** is the fraction of valid label pixels the estimate covers,
//! and the validity mask is scored as a classifier of the label's in-range
//! mask: precision, recall and F-score over all pixels.
//!
//! **Aggregation per sequence** follows monodepth2: each frame's errors are
//! averaged over its pixels, then the per-frame values are averaged over the
//! frames that had at least one evaluated pixel (RMSE too: the mean of the
//! per-frame RMSEs). Coverage is likewise the mean of the per-frame
//! coverages (over frames with a valid label pixel). The F-score, precision
//! and recall pool the pixel counts of all frames. The JSON also carries the
//! pixel-pooled errors (every evaluated pixel of the sequence weighted
//! equally) under `pooled`, and every frame's figures under `per_frame`.
//!
//! On stop the node writes `output` (JSON) and `table` (Markdown, shaped like
//! the thesis' Table 5.2: one row per method and sequence). Rows already in
//! `output` for another method or sequence are kept, so several runs into
//! the same files build the method x sequence table.

#![warn(missing_docs)]

use radarflow_core::output_path::ensure_writable_file;
use radarflow_core::prelude::*;
use radarflow_kinds::DepthImage;
use serde_json::{Value, json};
use std::path::PathBuf;

/// Smallest estimated depth used in the errors, m (monodepth2's MIN_DEPTH).
pub const MIN_DEPTH: f64 = 1e-3;

/// The seven monodepth2 errors.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Metrics {
    /// Mean |d - d*| / d*.
    pub abs_rel: f64,
    /// Mean (d - d*)^2 / d*.
    pub sq_rel: f64,
    /// Root mean squared error, m.
    pub rmse: f64,
    /// Root mean squared log error.
    pub rmse_log: f64,
    /// Fraction with max ratio below 1.25, 1.25^2, 1.25^3.
    pub delta: [f64; 3],
}

impl Metrics {
    /// The errors in the order of Table 5.2.
    pub fn as_array(&self) -> [f64; 7] {
        [
            self.abs_rel,
            self.sq_rel,
            self.rmse,
            self.rmse_log,
            self.delta[0],
            self.delta[1],
            self.delta[2],
        ]
    }

    fn from_array(v: [f64; 7]) -> Metrics {
        Metrics {
            abs_rel: v[0],
            sq_rel: v[1],
            rmse: v[2],
            rmse_log: v[3],
            delta: [v[4], v[5], v[6]],
        }
    }
}

/// Running sums of per-pixel errors.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ErrorSums {
    /// Pixels.
    pub n: usize,
    abs_rel: f64,
    sq_rel: f64,
    sq: f64,
    sq_log: f64,
    delta: [usize; 3],
}

impl ErrorSums {
    /// Adds one pixel: estimate `d`, label `gt` (> 0).
    pub fn add(&mut self, d: f64, gt: f64) {
        let d = d.max(MIN_DEPTH);
        let diff = d - gt;
        self.n += 1;
        self.abs_rel += diff.abs() / gt;
        self.sq_rel += diff * diff / gt;
        self.sq += diff * diff;
        let dl = d.ln() - gt.ln();
        self.sq_log += dl * dl;
        let ratio = (d / gt).max(gt / d);
        for (k, c) in self.delta.iter_mut().enumerate() {
            if ratio < 1.25f64.powi(k as i32 + 1) {
                *c += 1;
            }
        }
    }

    /// Adds another set of sums.
    pub fn merge(&mut self, o: &ErrorSums) {
        self.n += o.n;
        self.abs_rel += o.abs_rel;
        self.sq_rel += o.sq_rel;
        self.sq += o.sq;
        self.sq_log += o.sq_log;
        for k in 0..3 {
            self.delta[k] += o.delta[k];
        }
    }

    /// The errors, `None` without pixels.
    pub fn metrics(&self) -> Option<Metrics> {
        if self.n == 0 {
            return None;
        }
        let n = self.n as f64;
        Some(Metrics {
            abs_rel: self.abs_rel / n,
            sq_rel: self.sq_rel / n,
            rmse: (self.sq / n).sqrt(),
            rmse_log: (self.sq_log / n).sqrt(),
            delta: self.delta.map(|c| c as f64 / n),
        })
    }
}

/// monodepth2's `compute_errors` over (estimate, label) pairs; `None` when
/// there are none.
pub fn compute_errors(pairs: impl IntoIterator<Item = (f64, f64)>) -> Option<Metrics> {
    let mut s = ErrorSums::default();
    for (d, gt) in pairs {
        s.add(d, gt);
    }
    s.metrics()
}

/// Precision, recall and F-score from pixel counts (`NaN` where undefined).
pub fn f_score(tp: usize, fp: usize, fn_: usize) -> (f64, f64, f64) {
    let p = tp as f64 / (tp + fp) as f64;
    let r = tp as f64 / (tp + fn_) as f64;
    let f = if tp == 0 {
        if fp + fn_ == 0 { f64::NAN } else { 0.0 }
    } else {
        2.0 * p * r / (p + r)
    };
    (p, r, f)
}

/// One frame's evaluation.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameEval {
    /// Header sequence number of the frame.
    pub sequence: u64,
    /// Per-pixel error sums over the pixels valid in both.
    pub sums: ErrorSums,
    /// Valid label pixels.
    pub label_pixels: usize,
    /// Valid estimate pixels.
    pub estimate_pixels: usize,
    /// Estimate valid and label valid.
    pub tp: usize,
    /// Estimate valid, label not.
    pub fp: usize,
    /// Label valid, estimate not.
    pub fn_: usize,
}

impl FrameEval {
    /// Fraction of valid label pixels the estimate covers (`None` without
    /// valid label pixels).
    pub fn coverage(&self) -> Option<f64> {
        (self.label_pixels > 0).then(|| self.tp as f64 / self.label_pixels as f64)
    }
}

/// Evaluates one frame; the four slices are row-major images of one size.
pub fn evaluate_frame(
    sequence: u64,
    est_depth: &[f32],
    est_valid: &[u8],
    label_depth: &[f32],
    label_valid: &[u8],
) -> FrameEval {
    let mut f = FrameEval {
        sequence,
        sums: ErrorSums::default(),
        label_pixels: 0,
        estimate_pixels: 0,
        tp: 0,
        fp: 0,
        fn_: 0,
    };
    for i in 0..label_depth.len() {
        let gt = f64::from(label_depth[i]);
        let d = f64::from(est_depth[i]);
        let l = label_valid[i] != 0 && gt > 0.0 && gt.is_finite();
        let e = est_valid[i] != 0 && d.is_finite();
        f.label_pixels += usize::from(l);
        f.estimate_pixels += usize::from(e);
        match (e, l) {
            (true, true) => {
                f.tp += 1;
                f.sums.add(d, gt);
            }
            (true, false) => f.fp += 1,
            (false, true) => f.fn_ += 1,
            (false, false) => {}
        }
    }
    f
}

/// A sequence's aggregate.
#[derive(Clone, Debug, PartialEq)]
pub struct Summary {
    /// Frames seen.
    pub frames: usize,
    /// Frames with at least one evaluated pixel.
    pub evaluated_frames: usize,
    /// Mean over evaluated frames of the per-frame errors (monodepth2).
    pub metrics: Option<Metrics>,
    /// Errors over all evaluated pixels pooled.
    pub pooled: Option<Metrics>,
    /// Evaluated pixels in all.
    pub pixels: usize,
    /// Mean per-frame coverage over frames with valid label pixels.
    pub coverage: Option<f64>,
    /// Pooled precision of the validity mask.
    pub precision: f64,
    /// Pooled recall of the validity mask.
    pub recall: f64,
    /// Pooled F-score of the validity mask.
    pub f_score: f64,
}

/// Aggregates frames as described in the crate docs.
pub fn summarize(frames: &[FrameEval]) -> Summary {
    let per: Vec<Metrics> = frames.iter().filter_map(|f| f.sums.metrics()).collect();
    let metrics = (!per.is_empty()).then(|| {
        let mut acc = [0.0; 7];
        for m in &per {
            for (a, v) in acc.iter_mut().zip(m.as_array()) {
                *a += v;
            }
        }
        Metrics::from_array(acc.map(|a| a / per.len() as f64))
    });
    let mut pooled = ErrorSums::default();
    let (mut tp, mut fp, mut fn_) = (0, 0, 0);
    for f in frames {
        pooled.merge(&f.sums);
        tp += f.tp;
        fp += f.fp;
        fn_ += f.fn_;
    }
    let cov: Vec<f64> = frames.iter().filter_map(FrameEval::coverage).collect();
    let (precision, recall, f) = f_score(tp, fp, fn_);
    Summary {
        frames: frames.len(),
        evaluated_frames: per.len(),
        metrics,
        pooled: pooled.metrics(),
        pixels: pooled.n,
        coverage: (!cov.is_empty()).then(|| cov.iter().sum::<f64>() / cov.len() as f64),
        precision,
        recall,
        f_score: f,
    }
}

const NAMES: [&str; 7] = [
    "abs_rel", "sq_rel", "rmse", "rmse_log", "delta1", "delta2", "delta3",
];

fn num(x: f64) -> Value {
    if x.is_finite() { json!(x) } else { Value::Null }
}

fn metrics_json(m: Option<Metrics>) -> Value {
    let mut o = serde_json::Map::new();
    for (i, name) in NAMES.iter().enumerate() {
        o.insert(
            name.to_string(),
            m.map_or(Value::Null, |m| num(m.as_array()[i])),
        );
    }
    Value::Object(o)
}

/// The JSON row of one method on one sequence.
pub fn row_json(method: &str, sequence: &str, s: &Summary, frames: &[FrameEval]) -> Value {
    let per_frame: Vec<Value> = frames
        .iter()
        .map(|f| {
            json!({
                "sequence": f.sequence,
                "pixels": f.sums.n,
                "label_pixels": f.label_pixels,
                "estimate_pixels": f.estimate_pixels,
                "coverage": f.coverage().map_or(Value::Null, num),
                "errors": metrics_json(f.sums.metrics()),
            })
        })
        .collect();
    json!({
        "method": method,
        "sequence": sequence,
        "frames": s.frames,
        "evaluated_frames": s.evaluated_frames,
        "pixels": s.pixels,
        "aggregation": "errors and coverage: mean over frames of per-frame means (monodepth2); mask scores: pooled pixels",
        "errors": metrics_json(s.metrics),
        "pooled": metrics_json(s.pooled),
        "coverage": s.coverage.map_or(Value::Null, num),
        "precision": num(s.precision),
        "recall": num(s.recall),
        "f_score": num(s.f_score),
        "per_frame": per_frame,
    })
}

/// Markdown table of rows (as [`row_json`] writes them), one per method
/// and sequence, columns as the thesis' Table 5.2 plus coverage and F-score,
/// after the frames each row was computed over (a row from a run cut short
/// shows it there).
pub fn markdown_table(rows: &[Value]) -> String {
    let mut s = String::from(
        "| Method | Sequence | Frames | AbsRel | SqRel | RMSE | RMSE_log | δ<1.25 | δ<1.25² | δ<1.25³ | Coverage | F-score |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    let cell = |v: &Value| v.as_f64().map_or("-".to_string(), |x| format!("{x:.3}"));
    for r in rows {
        s.push_str(&format!(
            "| {} | {} | {} |",
            r["method"].as_str().unwrap_or("?"),
            r["sequence"].as_str().unwrap_or("?"),
            r["frames"]
                .as_u64()
                .map_or("?".to_string(), |n| n.to_string())
        ));
        for name in NAMES {
            s.push_str(&format!(" {} |", cell(&r["errors"][name])));
        }
        s.push_str(&format!(
            " {} | {} |\n",
            cell(&r["coverage"]),
            cell(&r["f_score"])
        ));
    }
    s
}

/// The `depth-eval` plugin.
pub struct DepthEval {
    id: String,
    output: PathBuf,
    table: Option<PathBuf>,
    method: String,
    sequence: String,
    frames: Vec<FrameEval>,
}

/// Params of `depth-eval`.
#[derive(Params)]
pub struct DepthEvalParams {
    /// JSON file (relative to the graph file)
    #[param(default = "depth_eval.json")]
    output: String,
    /// Markdown table file; empty: none
    #[param(default = "")]
    table: String,
    /// method name of the table row
    #[param(default = "estimate")]
    method: String,
    /// sequence name of the table row
    #[param(default = "sequence")]
    sequence: String,
}

/// Ports of `depth-eval`.
#[derive(Ports)]
pub struct DepthEvalPorts {
    /// estimated depth
    #[input(schema = DepthImage::schema(None, None))]
    estimate: Port,
    /// label depth, valid = in range
    #[input(schema = DepthImage::schema(None, None))]
    label: Port,
}
const IO: DepthEvalPorts = DepthEvalPorts::PORTS;

impl Stage for DepthEval {
    const NAME: &'static str = "depth-eval";
    const SUMMARY: &'static str =
        "Depth errors (monodepth2), coverage and mask F-score against the label; JSON + Markdown.";
    const DOC: &'static str = "Inputs `estimate` and `label` (depth images of one size, synchronised by sequence). Per frame \
                  AbsRel, SqRel, RMSE, RMSE_log and delta<1.25^k over pixels valid in both, coverage = fraction \
                  of valid label pixels the estimate covers, and the estimate's mask scored against the label's \
                  (precision, recall, F-score). Per sequence: mean over frames of the per-frame errors (as \
                  monodepth2), mask scores over pooled pixels. On stop writes `output` (JSON; rows of other \
                  methods/sequences already there are kept) and `table` (Markdown, method x sequence).";
    const VERSION: &'static str = env!("CARGO_PKG_VERSION");
    type Params = DepthEvalParams;
    type Ports = DepthEvalPorts;

    fn new(params: DepthEvalParams, ctx: &NodeContext) -> Result<Self, PluginError> {
        let output = ctx.resolve_path(&params.output);
        let table = (!params.table.is_empty()).then(|| ctx.resolve_path(&params.table));
        // Checked now, not after the whole stream: an unwritable output would lose the run.
        radarflow_kinds::results_file::check_writable(&output)
            .map_err(|e| PluginError::new(format!("param `output`: {e}")))?;
        if let Some(t) = &table {
            ensure_writable_file(t).map_err(|e| PluginError::new(format!("param `table`: {e}")))?;
        }
        Ok(DepthEval {
            id: ctx.node_id.clone(),
            output,
            table,
            method: params.method,
            sequence: params.sequence,
            frames: Vec::new(),
        })
    }

    fn process(&mut self, inputs: &Inputs, _outputs: &mut Outputs) -> Result<Flow, PluginError> {
        let est_msg = inputs.require(IO.estimate)?;
        let est = DepthImage::view(est_msg)?;
        let label = DepthImage::view(inputs.require(IO.label)?)?;
        if est.dims() != label.dims() {
            return Err(PluginError::new(format!(
                "estimate {:?} and label {:?} differ in size",
                est.dims(),
                label.dims()
            )));
        }
        self.frames.push(evaluate_frame(
            est_msg.header().sequence,
            est.depth(),
            est.valid(),
            label.depth(),
            label.valid(),
        ));
        Ok(Flow::Continue)
    }

    fn stop(&mut self) -> Result<(), PluginError> {
        let s = summarize(&self.frames);
        let row = row_json(&self.method, &self.sequence, &s, &self.frames);
        let write = |p: &PathBuf, text: String| -> Result<(), PluginError> {
            if let Some(dir) = p.parent() {
                std::fs::create_dir_all(dir).map_err(|e| {
                    PluginError::new(format!("cannot create {}: {e}", dir.display()))
                })?;
            }
            std::fs::write(p, text)
                .map_err(|e| PluginError::new(format!("cannot write {}: {e}", p.display())))
        };
        // Under the results file's lock: another evaluator writing the same file at the same
        // moment neither loses its row nor overwrites the table with fewer rows.
        radarflow_kinds::results_file::add_row(
            &self.output,
            row,
            &["method", "sequence"],
            |rows| match &self.table {
                Some(t) => write(t, markdown_table(rows)),
                None => Ok(()),
            },
        )
        .map_err(|e| PluginError::new(e.to_string()))??;
        let m = s.metrics.map(|m| m.as_array());
        tracing::info!(node = %self.id, frames = s.frames, evaluated = s.evaluated_frames,
            "depth-eval: AbsRel/SqRel/RMSE/RMSE_log/d1/d2/d3 {:?}, coverage {:?}, F-score {}", m, s.coverage, s.f_score);
        Ok(())
    }
}

/// Registers this crate's plugins (`DepthEval`) in `registry`: what the
/// `radarflow` binary's `builtin_registry` calls for every plugin crate in its
/// `[dependencies]`.
pub fn register(registry: &mut radarflow_core::PluginRegistry) {
    registry.register::<DepthEval>();
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-12
    }

    #[test]
    fn errors_of_a_worked_example() {
        // Pairs (d, d*): (2, 1), (3, 4), (5, 5).
        // |d - d*| / d* = 1, 1/4, 0          -> AbsRel = 1.25 / 3
        // (d - d*)^2 / d* = 1, 1/4, 0        -> SqRel = 1.25 / 3
        // (d - d*)^2 = 1, 1, 0               -> RMSE = sqrt(2 / 3)
        // ln d - ln d* = ln 2, ln 3/4, 0     -> RMSE_log = sqrt((ln^2 2 + ln^2 0.75) / 3)
        // max ratio = 2, 4/3, 1: < 1.25 -> 1 of 3; < 1.5625 -> 2; < 1.953125 -> 2.
        let m = compute_errors([(2.0, 1.0), (3.0, 4.0), (5.0, 5.0)]).unwrap();
        assert!(close(m.abs_rel, 1.25 / 3.0));
        assert!(close(m.sq_rel, 1.25 / 3.0));
        assert!(close(m.rmse, (2.0f64 / 3.0).sqrt()));
        let l = (2f64.ln().powi(2) + 0.75f64.ln().powi(2)) / 3.0;
        assert!(close(m.rmse_log, l.sqrt()));
        assert!(close(m.delta[0], 1.0 / 3.0));
        assert!(close(m.delta[1], 2.0 / 3.0));
        assert!(close(m.delta[2], 2.0 / 3.0));
        // Ratio 1.9 (< 1.25^3 = 1.953125) counts for delta3 only.
        let m = compute_errors([(1.9, 1.0)]).unwrap();
        assert_eq!(m.delta, [0.0, 0.0, 1.0]);
        // A perfect estimate.
        let m = compute_errors([(1.5, 1.5), (7.0, 7.0)]).unwrap();
        assert_eq!(m.as_array(), [0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0]);
        assert!(compute_errors([]).is_none());
    }

    #[test]
    fn a_frame_scores_only_pixels_valid_in_both() {
        // 6 pixels:              0    1    2    3    4     5
        let est_d = [2.0, 3.0, 9.0, 1.0, 4.0, f32::NAN];
        let est_v = [1, 1, 1, 0, 1, 1];
        let lab_d = [1.0, 4.0, 10.0, 2.0, 4.0, 3.0];
        let lab_v = [1, 1, 0, 1, 0, 1];
        let f = evaluate_frame(7, &est_d, &est_v, &lab_d, &lab_v);
        // Both valid: pixels 0 and 1. Label valid: 0, 1, 3, 5 (4 pixels);
        // estimate valid: 0, 1, 2, 4 (5's NaN does not count).
        assert_eq!((f.sums.n, f.label_pixels, f.estimate_pixels), (2, 4, 4));
        assert_eq!((f.tp, f.fp, f.fn_), (2, 2, 2));
        assert_eq!(f.coverage(), Some(0.5));
        let m = f.sums.metrics().unwrap();
        // (2, 1), (3, 4): AbsRel = (1 + 0.25) / 2, RMSE = sqrt((1 + 1) / 2).
        assert!(close(m.abs_rel, 0.625) && close(m.rmse, 1.0));
        // Precision 2/4, recall 2/4: F = 0.5.
        let (p, r, fs) = f_score(f.tp, f.fp, f.fn_);
        assert!(close(p, 0.5) && close(r, 0.5) && close(fs, 0.5));
        // F-score with precision 1, recall 1/3: 2 * (1/3) / (4/3) = 0.5.
        assert!(close(f_score(1, 0, 2).2, 0.5));
        assert_eq!(f_score(0, 3, 0).2, 0.0);
        assert!(f_score(0, 0, 0).2.is_nan());
    }

    #[test]
    fn sequences_average_per_frame_as_monodepth2() {
        // Frame A: one pixel (2, 1) -> AbsRel 1, RMSE 1.
        // Frame B: three pixels, all exact -> AbsRel 0, RMSE 0.
        // Frame C: nothing valid in the estimate -> not in the error mean.
        // Per-frame mean: AbsRel 0.5, RMSE 0.5; pooled over 4 pixels:
        // AbsRel 0.25, RMSE sqrt(1/4) = 0.5.
        let a = evaluate_frame(0, &[2.0], &[1], &[1.0], &[1]);
        let b = evaluate_frame(1, &[1.0, 2.0, 3.0], &[1; 3], &[1.0, 2.0, 3.0], &[1; 3]);
        let c = evaluate_frame(2, &[5.0, 5.0], &[0, 0], &[5.0, 6.0], &[1, 1]);
        let s = summarize(&[a, b, c]);
        assert_eq!((s.frames, s.evaluated_frames, s.pixels), (3, 2, 4));
        let m = s.metrics.unwrap();
        assert!(close(m.abs_rel, 0.5) && close(m.rmse, 0.5));
        assert!(close(m.delta[0], 0.5));
        let p = s.pooled.unwrap();
        assert!(close(p.abs_rel, 0.25) && close(p.rmse, 0.5) && close(p.delta[0], 0.75));
        // Coverage per frame 1, 1, 0 -> mean 2/3; pooled mask: tp 4, fp 0,
        // fn 2 -> precision 1, recall 2/3, F = 0.8.
        assert!(close(s.coverage.unwrap(), 2.0 / 3.0));
        assert!(close(s.f_score, 0.8));
    }

    fn eval_params(output: &str, table: &str) -> Params {
        Params::new()
            .with("output", ParamValue::String(output.into()))
            .with("table", ParamValue::String(table.into()))
            .with("method", ParamValue::String("m".into()))
            .with("sequence", ParamValue::String("s".into()))
    }

    fn new_error(output: &str, table: &str) -> String {
        <DepthEval as Plugin>::new(&eval_params(output, table), &NodeContext::default())
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default()
    }

    #[test]
    fn unusable_outputs_are_refused_when_the_node_is_created() {
        let dir = tempfile::tempdir().unwrap();
        let plain = dir.path().join("plain");
        std::fs::write(&plain, "x").unwrap();
        let under_file = plain.join("eval.json").display().to_string();
        let e = new_error(&under_file, "");
        assert!(
            e.starts_with("param `output`: cannot create directory"),
            "{e}"
        );
        let e = new_error("/proc/radarflow-test/eval.json", "");
        assert!(
            e.starts_with("param `output`: cannot create directory /proc/radarflow-test"),
            "{e}"
        );
        // `/dev/full` was read without end at the end of the stream.
        let e = new_error("/dev/full", "");
        assert_eq!(
            e,
            "param `output`: /dev/full is not a results file (a character device, not a regular file); move it away or choose another output"
        );
        let ok = dir.path().join("eval.json").display().to_string();
        let e = new_error(&ok, &plain.join("t.md").display().to_string());
        assert!(
            e.starts_with("param `table`: cannot create directory"),
            "{e}"
        );
        assert_eq!(
            new_error(&ok, &dir.path().join("t.md").display().to_string()),
            ""
        );
    }

    #[test]
    fn a_short_row_shows_its_frames_in_the_table() {
        let f = evaluate_frame(0, &[2.0], &[1], &[1.0], &[1]);
        let full = vec![f.clone(); 400];
        let short = vec![f; 2];
        let rows = vec![
            row_json("net", "full", &summarize(&full), &full),
            row_json("net", "cut", &summarize(&short), &short),
        ];
        let t = markdown_table(&rows);
        assert!(
            t.starts_with("| Method | Sequence | Frames | AbsRel |"),
            "{t}"
        );
        assert!(t.contains("| net | full | 400 | 1.000 |"), "{t}");
        assert!(t.contains("| net | cut | 2 | 1.000 |"), "{t}");
        for line in t.lines() {
            assert_eq!(line.matches('|').count(), 13, "{line}");
        }
    }

    #[test]
    fn rows_render_as_a_table() {
        // (Merging rows into the results file is radarflow_kinds::results_file's, tested there.)
        let s = summarize(&[evaluate_frame(0, &[2.0], &[1], &[1.0], &[1])]);
        let rows = vec![
            row_json("CFAR", "hallway", &s, &[]),
            row_json("CFAR", "lab", &s, &[]),
        ];
        let t = markdown_table(&rows);
        assert_eq!(t.lines().count(), 4, "{t}");
        assert!(t.contains("| CFAR | hallway | 1 | 1.000 | 1.000 | 1.000 | 0.693 | 0.000 | 0.000 | 0.000 | 1.000 | 1.000 |"), "{t}");
    }
}
