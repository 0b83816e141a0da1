//! `stats-sink`: summarises every tensor of every message it receives.
//!
//! For each message: per tensor the element count, sum, min, max and mean
//! (computed in f64 whatever the dtype), and the header. Written as JSON lines
//! to `output` when set, logged every `every` frames, and totalled at the end
//! with the sequence gaps seen (messages lost upstream) and the repeats
//! (sequence numbers that went back: a producer restarted from an earlier
//! frame).
//!
//! The output is truncated when the node first starts in a run; an instance
//! started again in the same run (`restart = "on-failure"`, in-process or
//! as a new process) appends, so what earlier instances wrote survives.
//! Each frame's line is written whole when the frame is processed, so a
//! killed instance loses none it had processed.

use radarflow_core::prelude::*;
use std::fs::File;
use std::io::Write;

/// The `stats-sink` plugin.
pub struct StatsSink {
    /// The output, written a whole line per frame (no buffer a crash could
    /// lose).
    out: Option<(String, File)>,
    every: u64,
    frames: u64,
    last_seq: Option<u64>,
    gaps: u64,
    repeats: u64,
}

/// Summary of one tensor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TensorStats {
    /// Elements.
    pub count: usize,
    /// Sum.
    pub sum: f64,
    /// Minimum (`NaN` for an empty tensor).
    pub min: f64,
    /// Maximum (`NaN` for an empty tensor).
    pub max: f64,
}

impl TensorStats {
    fn of<T: Element>(data: &[T], to_f64: impl Fn(T) -> f64) -> TensorStats {
        let mut s = TensorStats {
            count: data.len(),
            sum: 0.0,
            min: f64::NAN,
            max: f64::NAN,
        };
        for &x in data {
            let v = to_f64(x);
            s.sum += v;
            s.min = if s.min.is_nan() { v } else { s.min.min(v) };
            s.max = if s.max.is_nan() { v } else { s.max.max(v) };
        }
        s
    }

    /// Mean (`NaN` for an empty tensor).
    pub fn mean(&self) -> f64 {
        self.sum / self.count as f64
    }
}

/// Summarises tensor `name` of `msg`, whatever its dtype.
pub fn tensor_stats(msg: &Message, name: &str) -> Result<TensorStats, PluginError> {
    let dtype = msg
        .layout()
        .tensor(name)
        .map(|t| t.dtype)
        .ok_or_else(|| PluginError::new(format!("no tensor `{name}`")))?;
    Ok(match dtype {
        DType::F32 => TensorStats::of(msg.tensor::<f32>(name)?.data(), f64::from),
        DType::F64 => TensorStats::of(msg.tensor::<f64>(name)?.data(), |x| x),
        DType::I16 => TensorStats::of(msg.tensor::<i16>(name)?.data(), f64::from),
        DType::U8 => TensorStats::of(msg.tensor::<u8>(name)?.data(), f64::from),
        DType::U16 => TensorStats::of(msg.tensor::<u16>(name)?.data(), f64::from),
        DType::U32 => TensorStats::of(msg.tensor::<u32>(name)?.data(), f64::from),
    })
}

fn json_num(x: f64) -> String {
    if x.is_finite() {
        format!("{x}")
    } else {
        "null".into()
    }
}

/// Opens the output: truncated at the node's first start in a run, appended
/// to when it is a restart (never losing what an earlier instance wrote).
fn open_output(path: &std::path::Path, restarted: bool) -> std::io::Result<File> {
    if restarted {
        std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
    } else {
        File::create(path)
    }
}

/// Params of `stats-sink`.
#[derive(Params)]
pub struct StatsParams {
    /// JSON-lines file to write (relative to the graph file); empty: none
    #[param(default = "")]
    output: String,
    /// log a line every N frames (0: only the total)
    #[param(default = 0, range = 0..=1e12)]
    every: u64,
}

/// Ports of `stats-sink`.
#[derive(Ports)]
pub struct StatsPorts {
    /// any message
    #[input]
    tensor: Port,
}
const IO: StatsPorts = StatsPorts::PORTS;

impl Stage for StatsSink {
    const NAME: &'static str = "stats-sink";
    const SUMMARY: &'static str = "Per-frame statistics of every tensor; JSON lines.";
    const VERSION: &'static str = env!("CARGO_PKG_VERSION");
    type Params = StatsParams;
    type Ports = StatsPorts;

    fn new(params: StatsParams, ctx: &NodeContext) -> Result<Self, PluginError> {
        let out = if params.output.is_empty() {
            None
        } else {
            let p = ctx.resolve_path(&params.output);
            if let Some(dir) = p.parent() {
                std::fs::create_dir_all(dir).map_err(|e| {
                    PluginError::new(format!("cannot create {}: {e}", dir.display()))
                })?;
            }
            let f = open_output(&p, radarflow_core::executor::node_restarts() > 0)
                .map_err(|e| PluginError::new(format!("cannot write {}: {e}", p.display())))?;
            Some((p.display().to_string(), f))
        };
        Ok(StatsSink {
            out,
            every: params.every,
            frames: 0,
            last_seq: None,
            gaps: 0,
            repeats: 0,
        })
    }

    fn process(&mut self, inputs: &Inputs, _outputs: &mut Outputs) -> Result<Flow, PluginError> {
        let msg = inputs.require(IO.tensor)?;
        let h = msg.header();
        if let Some(last) = self.last_seq {
            if h.sequence <= last {
                self.repeats += 1;
            } else {
                self.gaps += h.sequence - last - 1;
            }
        }
        // The highest sequence seen: a replay counts as repeats until it
        // passes what was seen before.
        self.last_seq = Some(self.last_seq.map_or(h.sequence, |l| l.max(h.sequence)));
        self.frames += 1;
        let mut line = format!(
            "{{\"sequence\":{},\"stamp_ns\":{},\"frame_id\":{:?},\"tensors\":{{",
            h.sequence,
            h.stamp_ns,
            h.frame_id.as_str()
        );
        for (i, t) in msg.layout().tensors().iter().enumerate() {
            let s = tensor_stats(msg, &t.name)?;
            if i > 0 {
                line.push(',');
            }
            line.push_str(&format!(
                "{:?}:{{\"dtype\":\"{}\",\"shape\":{:?},\"count\":{},\"sum\":{},\"min\":{},\"max\":{},\"mean\":{}}}",
                t.name, t.dtype, t.shape, s.count, json_num(s.sum), json_num(s.min), json_num(s.max), json_num(s.mean())
            ));
            if self.every > 0 && self.frames.is_multiple_of(self.every) {
                tracing::info!(seq = h.sequence, tensor = %t.name, "sum {} min {} max {}", s.sum, s.min, s.max);
            }
        }
        line.push_str("}}\n");
        if let Some((path, w)) = &mut self.out {
            w.write_all(line.as_bytes())
                .map_err(|e| PluginError::new(format!("cannot write {path}: {e}")))?;
        }
        Ok(Flow::Continue)
    }

    fn stop(&mut self) -> Result<(), PluginError> {
        if let Some((path, w)) = &mut self.out {
            w.flush()
                .map_err(|e| PluginError::new(format!("cannot write {path}: {e}")))?;
        }
        tracing::info!(
            frames = self.frames,
            gaps = self.gaps,
            repeats = self.repeats,
            "stats-sink done"
        );
        Ok(())
    }
}

/// Registers this crate's plugins (`StatsSink`) in `registry`: what the
/// `radarflow` binary's `builtin_registry` calls for every plugin crate in its
/// `[dependencies]`.
pub fn register(registry: &mut radarflow_core::PluginRegistry) {
    registry.register::<StatsSink>();
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_restarted_sink_appends_to_what_its_first_instance_wrote() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("out.jsonl");
        std::fs::write(&p, "old run\n").unwrap();
        let mut f = open_output(&p, false).unwrap();
        f.write_all(b"first instance\n").unwrap();
        drop(f);
        let mut f = open_output(&p, true).unwrap();
        f.write_all(b"restarted\n").unwrap();
        drop(f);
        assert_eq!(
            std::fs::read_to_string(&p).unwrap(),
            "first instance\nrestarted\n",
            "a first start truncates an earlier run's file, a restart appends"
        );
    }

    #[test]
    fn stats_of_a_small_tensor() {
        let s = TensorStats::of(&[1.0f32, -2.0, 4.0], f64::from);
        assert_eq!((s.count, s.sum, s.min, s.max), (3, 3.0, -2.0, 4.0));
        assert_eq!(s.mean(), 1.0);
        let e = TensorStats::of::<u8>(&[], f64::from);
        assert!(e.min.is_nan() && e.mean().is_nan());
    }
}
