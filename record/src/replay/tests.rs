//! What the recorder writes, read back by the replay reader byte for byte,
//! and a recorded source replayed into the same graph: the consumer sees
//! the same messages; and the refusals (another schema, a missing channel,
//! a file that is not a radarflow recording, one never finished).

use crate::replay::{Recording, ReplayError};
use crate::replay_node::{Pacing, ReplaceError, replace_nodes};
use crate::{RecordOptions, Recorder};
use radarflow_core::PluginRegistry;
use radarflow_core::executor::{self, RunOptions, StopSignal};
use radarflow_core::graph::{Graph, load_graph_str};
use radarflow_core::prelude::*;
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

fn vector(n: usize) -> PortSchema {
    PortSchema::tensors(vec![TensorSchema::new("v", DType::F32, Shape::fixed(&[n]))])
}

fn points() -> PortSchema {
    PortSchema::of_kind(
        "points",
        vec![
            TensorSchema::new("xyz", DType::F32, Shape::parse("[<=64, 3]").unwrap()),
            TensorSchema::new("id", DType::U16, Shape::parse("[<=64]").unwrap()),
        ],
    )
}

/// Per frame n (stamp 5 ms * (n + 1), sequence n, frame id "pair"): `a`
/// three f32 n*10+k; `b` n+1 points of varying count (an open axis).
struct Pair {
    frames: u64,
    n: u64,
}

impl Plugin for Pair {
    fn descriptor() -> PluginDescriptor {
        PluginDescriptor::new("pair", "test source")
            .param(ParamSpec::optional(
                "frames",
                ParamKind::Int,
                ParamValue::Int(6),
                "",
            ))
            .output(PortSpec::new("a", vector(3), ""))
            .output(PortSpec::new("b", points(), ""))
    }
    fn new(p: &Params, _: &NodeContext) -> Result<Self, PluginError> {
        Ok(Pair {
            frames: p.usize("frames")? as u64,
            n: 0,
        })
    }
    fn process(&mut self, _: &Inputs, o: &mut Outputs) -> Result<Flow, PluginError> {
        if self.n == self.frames {
            return Ok(Flow::EndOfStream);
        }
        let header = MessageHeader {
            sequence: self.n,
            stamp_ns: 5_000_000 * (self.n + 1),
            frame_id: FrameId::new("pair").unwrap(),
        };
        let mut a = o.lend("a")?;
        *a.header_mut() = header;
        for (k, x) in a.tensor_mut::<f32>("v")?.data_mut().iter_mut().enumerate() {
            *x = (self.n * 10 + k as u64) as f32;
        }
        o.send("a", a)?;
        let count = (self.n + 1) as usize;
        let mut b = o.lend_shaped("b", &[&[count, 3], &[count]])?;
        *b.header_mut() = header;
        for (k, x) in b
            .tensor_mut::<f32>("xyz")?
            .data_mut()
            .iter_mut()
            .enumerate()
        {
            *x = k as f32 * 0.5 - self.n as f32;
        }
        for (k, x) in b.tensor_mut::<u16>("id")?.data_mut().iter_mut().enumerate() {
            *x = (k as u16) << self.n;
        }
        o.send("b", b)?;
        self.n += 1;
        Ok(Flow::Continue)
    }
}

/// What a [`Capture`] saw: per `key` param, (port, header, buffer) in order.
type Seen = Vec<(String, MessageHeader, Vec<u8>)>;
static CAPTURED: Mutex<BTreeMap<String, Seen>> = Mutex::new(BTreeMap::new());

/// Keeps every message it gets, with its buffer's bytes.
struct Capture {
    key: String,
}

impl Plugin for Capture {
    fn descriptor() -> PluginDescriptor {
        PluginDescriptor::new("capture", "test sink")
            .param(ParamSpec::required("key", ParamKind::String, ""))
            .input(PortSpec::new("a", vector(3), ""))
            .input(PortSpec::new("b", points(), ""))
    }
    fn new(p: &Params, _: &NodeContext) -> Result<Self, PluginError> {
        Ok(Capture {
            key: p.str("key")?.to_string(),
        })
    }
    fn process(&mut self, inputs: &Inputs, _: &mut Outputs) -> Result<Flow, PluginError> {
        let mut all = CAPTURED.lock().unwrap();
        let seen = all.entry(self.key.clone()).or_default();
        for (port, m) in inputs.iter() {
            if let Some(m) = m {
                seen.push((port.to_string(), *m.header(), m.bytes().to_vec()));
            }
        }
        Ok(Flow::Continue)
    }
}

fn graph(key: &str) -> Graph {
    let mut reg = PluginRegistry::default();
    reg.register::<Pair>().register::<Capture>();
    let text = format!(
        "[graph]\nname = \"rep\"\n\n[[node]]\nid = \"src\"\nplugin = \"pair\"\n\n[[node]]\nid = \"sink\"\nplugin = \"capture\"\ninputs = {{ a = \"src/a\", b = \"src/b\" }}\nparams = {{ key = \"{key}\" }}\n"
    );
    load_graph_str(&text, Path::new("rep.toml"), &mut reg, &[]).unwrap()
}

fn run(g: &Graph, tap: Option<Arc<dyn executor::SendTap>>) -> executor::RunReport {
    let report = executor::start_with_options(g, StopSignal::new(), RunOptions { tap })
        .unwrap()
        .wait();
    assert!(report.succeeded(), "{report}");
    report
}

/// Runs the graph live, recording everything, into `dir/run.mcap`.
fn record(dir: &Path, key: &str) -> std::path::PathBuf {
    let path = dir.join("run.mcap");
    let g = graph(key);
    let rec = Recorder::create(&path, &g, &RecordOptions::default()).unwrap();
    run(&g, Some(rec.tap()));
    let summary = rec.finish().unwrap();
    assert_eq!((summary.written(), summary.dropped()), (12, 0));
    path
}

fn captured(key: &str) -> Seen {
    CAPTURED.lock().unwrap().remove(key).unwrap_or_default()
}

#[test]
fn the_reader_decodes_what_the_recorder_encoded_byte_for_byte() {
    let dir = tempfile::tempdir().unwrap();
    let path = record(dir.path(), "decode-live");
    let live = captured("decode-live");
    assert_eq!(live.len(), 12);
    let rec = Recording::open(&path).unwrap();
    assert_eq!(rec.topics(), vec!["src/a", "src/b"]);
    assert_eq!(rec.channel("src/b").unwrap().messages, 6);
    assert_eq!(rec.schema("src/b").unwrap(), points());
    rec.check_port("src", "a", &vector(3)).unwrap();
    let topics = vec!["src/a".to_string(), "src/b".to_string()];
    let mut m = rec.messages(&topics).unwrap();
    let mut read = Vec::new();
    while let Some(x) = m
        .next_with(|i, d| (topics[i].clone(), d.header, d.buffer.to_vec(), d.tensors))
        .unwrap()
    {
        read.push(x);
    }
    assert_eq!(m.counts(), &[6, 6]);
    // In the order sent: a then b, frame by frame; each buffer as it
    // reached the sink, padding included.
    assert_eq!(read.len(), 12);
    for (k, (topic, header, bytes, tensors)) in read.iter().enumerate() {
        let (port, live_header, live_bytes) = &live
            .iter()
            .filter(|(p, ..)| format!("src/{p}") == *topic)
            .nth(k / 2)
            .unwrap();
        assert_eq!(*topic, format!("src/{}", ["a", "b"][k % 2]), "{port}");
        assert_eq!(header, live_header);
        assert_eq!(header.sequence, (k / 2) as u64);
        assert_eq!(header.frame_id.as_str(), "pair");
        assert_eq!(bytes, live_bytes, "message {k} on {topic}");
        if k % 2 == 1 {
            let n = k / 2 + 1;
            assert_eq!(tensors[0].shape, vec![n, 3]);
            assert_eq!(tensors[1].shape, vec![n]);
        }
    }
    // Only the topics asked for.
    let mut only_b = rec.messages(&["src/b".to_string()]).unwrap();
    let mut n = 0;
    while only_b.next_with(|i, _| assert_eq!(i, 0)).unwrap().is_some() {
        n += 1;
    }
    assert_eq!(n, 6);
}

#[test]
fn a_replayed_source_feeds_the_graph_what_it_recorded_frame_by_frame() {
    let dir = tempfile::tempdir().unwrap();
    let path = record(dir.path(), "replay-live");
    let live = captured("replay-live");
    let rec = Arc::new(Recording::open(&path).unwrap());
    let mut g = graph("replay-again");
    let replaced = replace_nodes(&mut g, &rec, &[], Pacing::Fast).unwrap();
    assert_eq!(replaced, vec!["src"], "the sources by default");
    let src = g.node("src").unwrap();
    assert_eq!(src.factory.descriptor().name, "replay");
    assert_eq!(src.output_schemas["b"], points());
    let report = run(&g, None);
    let node = report.nodes.iter().find(|n| n.id == "src").unwrap();
    assert_eq!(node.fired, 6, "one firing per recorded frame: {report}");
    assert_eq!(node.plugin, "replay");
    let again = captured("replay-again");
    assert_eq!(again, live, "the same headers and bytes reach the sink");
}

#[test]
fn a_paced_replay_follows_the_recorded_stamps() {
    let dir = tempfile::tempdir().unwrap();
    let path = record(dir.path(), "paced-live");
    captured("paced-live");
    let rec = Arc::new(Recording::open(&path).unwrap());
    // Stamps 5 ms apart, 6 frames: 25 ms recorded, 125 ms at speed 0.2.
    let mut g = graph("paced");
    replace_nodes(
        &mut g,
        &rec,
        &["src".into()],
        Pacing::Recorded { speed: 0.2 },
    )
    .unwrap();
    let t0 = Instant::now();
    run(&g, None);
    let took = t0.elapsed();
    assert!(took >= Duration::from_millis(125), "{took:?}");
    assert_eq!(captured("paced").len(), 12);
}

#[test]
fn another_schema_a_missing_channel_and_foreign_files_are_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let path = record(dir.path(), "refusals");
    captured("refusals");
    let rec = Arc::new(Recording::open(&path).unwrap());

    let e = rec.check_port("src", "a", &vector(4)).unwrap_err();
    assert!(matches!(e, ReplayError::SchemaMismatch { .. }), "{e:?}");
    let text = e.to_string();
    for part in ["`src/a`", "v: f32 [3]", "v: f32 [4]", "run.mcap"] {
        assert!(text.contains(part), "{part} in: {text}");
    }
    let e = rec.check_port("src", "c", &vector(3)).unwrap_err();
    let text = e.to_string();
    assert!(
        text.contains("no channel `src/c`") && text.contains("src/a, src/b"),
        "{text}"
    );

    // A graph whose node has a port the file lacks, through replace_nodes:
    // named node and port, the channel list in the chain; nothing changed.
    let mut g = graph("unused");
    let e = replace_nodes(&mut g, &rec, &["sink".into()], Pacing::Fast).unwrap_err();
    assert!(matches!(e, ReplaceError::NoOutputs { .. }), "{e}");
    let e = replace_nodes(&mut g, &rec, &["nope".into()], Pacing::Fast).unwrap_err();
    assert!(e.to_string().contains("src, sink"), "{e}");
    assert_eq!(g.node("src").unwrap().factory.descriptor().name, "pair");

    // Not MCAP; MCAP of another profile; a radarflow file never finished.
    let junk = dir.path().join("junk.mcap");
    std::fs::write(&junk, b"hello, not mcap").unwrap();
    let e = Recording::open(&junk).unwrap_err();
    assert!(e.to_string().contains("not a readable MCAP file"), "{e}");
    let other = dir.path().join("other.mcap");
    let mut w = mcap::WriteOptions::new()
        .profile("ros2")
        .create(std::io::BufWriter::new(
            std::fs::File::create(&other).unwrap(),
        ))
        .unwrap();
    w.finish().unwrap();
    drop(w);
    let e = Recording::open(&other).unwrap_err();
    assert!(
        e.to_string().contains("not a radarflow recording") && e.to_string().contains("ros2"),
        "{e}"
    );
    let bytes = std::fs::read(&path).unwrap();
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let e = Recording::open(&cut).unwrap_err();
    assert!(matches!(e, ReplayError::NoSummary { .. }), "{e:?}");
    assert!(e.to_string().contains("did not finish"), "{e}");
}
