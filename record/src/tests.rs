//! A recorder on a real (small) threads-mode run, and [`info`] on what it
//! wrote, whole and cut short.

use crate::{RecordOptions, Recorder, format, info};
use radarflow_core::PluginRegistry;
use radarflow_core::executor::{self, RunOptions, StopSignal};
use radarflow_core::graph::load_graph_str;
use radarflow_core::prelude::*;
use std::path::Path;

fn vector() -> PortSchema {
    PortSchema::tensors(vec![TensorSchema::new("v", DType::F32, Shape::fixed(&[3]))])
}

/// Emits `frames` messages; element k of frame n = n * 10 + k; stamp n ms.
struct Count {
    frames: u64,
    n: u64,
}

impl Plugin for Count {
    fn descriptor() -> PluginDescriptor {
        PluginDescriptor::new("count", "test source")
            .param(ParamSpec::optional(
                "frames",
                ParamKind::Int,
                ParamValue::Int(5),
                "",
            ))
            .output(PortSpec::new("out", vector(), ""))
            .output(PortSpec::new("side", vector(), ""))
    }
    fn new(p: &Params, _: &NodeContext) -> Result<Self, PluginError> {
        Ok(Count {
            frames: p.usize("frames")? as u64,
            n: 0,
        })
    }
    fn process(&mut self, _: &Inputs, o: &mut Outputs) -> Result<Flow, PluginError> {
        if self.n == self.frames {
            return Ok(Flow::EndOfStream);
        }
        let mut m = o.lend("out")?;
        for (k, x) in m.tensor_mut::<f32>("v")?.data_mut().iter_mut().enumerate() {
            *x = (self.n * 10 + k as u64) as f32;
        }
        m.header_mut().sequence = self.n;
        m.header_mut().stamp_ns = 1_000_000 * (self.n + 1);
        o.send("out", m)?;
        self.n += 1;
        Ok(Flow::Continue)
    }
}

/// Takes anything.
struct Sink;

impl Plugin for Sink {
    fn descriptor() -> PluginDescriptor {
        PluginDescriptor::new("sink", "test sink").input(PortSpec::new("in", PortSchema::any(), ""))
    }
    fn new(_: &Params, _: &NodeContext) -> Result<Self, PluginError> {
        Ok(Sink)
    }
    fn process(&mut self, _: &Inputs, _: &mut Outputs) -> Result<Flow, PluginError> {
        Ok(Flow::Continue)
    }
}

fn graph(extra: &str) -> radarflow_core::graph::Graph {
    let mut reg = PluginRegistry::default();
    reg.register::<Count>().register::<Sink>();
    let text = format!(
        "[graph]\nname = \"rec\"\n{extra}\n[[node]]\nid = \"src\"\nplugin = \"count\"\nparams = {{ frames = 20 }}\n\n[[node]]\nid = \"sink\"\nplugin = \"sink\"\ninputs = {{ in = \"src/out\" }}\n"
    );
    load_graph_str(&text, Path::new("rec.toml"), &mut reg, &[]).unwrap()
}

#[test]
fn a_run_is_recorded_and_read_back_whole_and_cut_short() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.mcap");
    let g = graph("");
    let rec = Recorder::create(&path, &g, &RecordOptions::default()).unwrap();
    assert_eq!(rec.topics(), vec!["src/out", "src/side"]);
    let options = RunOptions {
        tap: Some(rec.tap()),
    };
    let report = executor::start_with_options(&g, StopSignal::new(), options)
        .unwrap()
        .wait();
    assert!(report.succeeded(), "{report}");
    assert_eq!(report.recording[0].taken + report.recording[0].dropped, 20);
    let summary = rec.finish().unwrap();
    assert_eq!(
        summary.dropped(),
        0,
        "a queue of 64 keeps up with 20 tiny messages"
    );
    assert_eq!(summary.written(), 20);

    let i = info(&path).unwrap();
    assert_eq!(i.cut_short, None, "{i}");
    assert_eq!(i.profile, "radarflow");
    assert_eq!(i.compression, vec!["zstd".to_string()]);
    assert_eq!(i.span_ns, Some((1_000_000, 20_000_000)));
    let topics: Vec<(&str, &str, u64)> = i
        .channels
        .iter()
        .map(|c| (c.topic.as_str(), c.schema.as_str(), c.messages))
        .collect();
    assert_eq!(
        topics,
        vec![
            ("src/out", "radarflow.tensors", 20),
            ("src/side", "radarflow.tensors", 0)
        ]
    );
    assert_eq!(i.channels[0].metadata["plugin"], "count");
    assert_eq!(i.channels[0].metadata["graph"], "rec");
    assert_eq!(i.channels[0].message_encoding, format::MESSAGE_ENCODING);
    let text = i.to_string();
    assert!(text.contains("status: complete"), "{text}");

    // Every message decodes to what was sent.
    let bytes = std::fs::read(&path).unwrap();
    let mut seqs = Vec::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let d = format::decode_message(&m.data).unwrap();
        let v: Vec<f32> = d
            .tensor_bytes("v")
            .unwrap()
            .chunks(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        let n = d.header.sequence;
        assert_eq!(
            v,
            vec![n as f32 * 10., n as f32 * 10. + 1., n as f32 * 10. + 2.]
        );
        assert_eq!(m.log_time, d.header.stamp_ns);
        let schema = m.channel.schema.as_ref().unwrap();
        assert_eq!(format::decode_schema(&schema.data).unwrap(), vector());
        seqs.push(n);
    }
    assert_eq!(seqs, (0..20).collect::<Vec<_>>());

    // Cut short: the summary is gone, the chunks before the cut are read.
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let i = info(&cut).unwrap();
    let why = i.cut_short.clone().unwrap();
    assert!(i.to_string().contains("CUT SHORT"), "{i}");
    assert!(i.messages() <= 20, "{why}");
    // Cut inside the only chunk: nothing readable, and said so.
    let tiny = dir.path().join("tiny.mcap");
    std::fs::write(&tiny, &bytes[..200.min(bytes.len())]).unwrap();
    let i = info(&tiny).unwrap();
    assert!(i.cut_short.is_some());
    // Not MCAP at all: an error.
    let junk = dir.path().join("junk.mcap");
    std::fs::write(&junk, b"hello").unwrap();
    assert!(info(&junk).is_err());
}

#[test]
fn unknown_ports_and_processes_mode_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("x.mcap");
    let options = RecordOptions {
        ports: vec!["src/nope".into()],
        ..RecordOptions::default()
    };
    let e = Recorder::create(&path, &graph(""), &options).err().unwrap();
    assert!(e.to_string().contains("src/out, src/side"), "{e}");
    assert!(!path.exists(), "no file for a refused recording");
    let e = Recorder::create(
        &path,
        &graph("[runtime]\nmode = \"processes\"\n"),
        &RecordOptions::default(),
    )
    .err()
    .unwrap();
    assert!(e.to_string().contains("threads mode only"), "{e}");
    let only = RecordOptions {
        ports: vec!["src/side".into()],
        ..RecordOptions::default()
    };
    let rec = Recorder::create(&path, &graph(""), &only).unwrap();
    assert_eq!(rec.topics(), vec!["src/side"]);
    assert_eq!(rec.finish().unwrap().written(), 0);
    assert_eq!(info(&path).unwrap().channels.len(), 1);
}
