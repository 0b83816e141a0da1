//! The recorder: a [`SendTap`] that queues each sent message (a reference
//! count, no copy) for a writer thread, which encodes it and writes it to a
//! chunked, zstd-compressed MCAP file with the `mcap` crate.
//!
//! The graph never waits on the recorder: when the queue is full the
//! message is dropped and counted on its channel. [`Recorder::finish`]
//! (after the run) writes what is queued, then the summary and index.

use crate::RecordError;
use crate::format::{self, MESSAGE_ENCODING, SCHEMA_ENCODING};
use crossbeam_channel::{Receiver, Sender, TrySendError, bounded};
use radarflow_core::executor::{SendTap, TapChannelMetrics};
use radarflow_core::graph::Graph;
use radarflow_core::message::Message;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

/// Messages the queue between the graph and the writer holds by default.
pub const DEFAULT_QUEUE_DEPTH: usize = 64;

/// How a [`Recorder`] is set up.
#[derive(Clone, Debug)]
pub struct RecordOptions {
    /// The output ports to record, as `node/port`; empty: every output
    /// port of every node.
    pub ports: Vec<String>,
    /// Messages the queue to the writer thread holds; past that, messages
    /// are dropped (and counted). At least 1.
    pub queue_depth: usize,
    /// Also write, for every recorded port of a kind with a Foxglove schema,
    /// the Foxglove channels the live view shows (`/node/port`, ...), so the
    /// file opens in Foxglove; converted on the writer thread.
    pub foxglove: bool,
    /// The source revision of the program recording (a git commit), for
    /// the file's and each channel's metadata (`revision`), if known.
    pub revision: Option<String>,
}

impl Default for RecordOptions {
    fn default() -> Self {
        RecordOptions {
            ports: Vec::new(),
            queue_depth: DEFAULT_QUEUE_DEPTH,
            foxglove: true,
            revision: None,
        }
    }
}

/// One recorded port.
struct Channel {
    topic: String,
    node: String,
    port: String,
    mcap_id: u16,
    taken: AtomicU64,
    dropped: AtomicU64,
}

enum Item {
    Message {
        channel: usize,
        publish_ns: u64,
        message: Message,
    },
    End,
}

/// The tap the executor calls: the send side of the queue.
struct Tap {
    channels: Vec<Channel>,
    /// Channel index per `node/port`.
    index: BTreeMap<String, usize>,
    queue: Sender<Item>,
    closed: AtomicBool,
}

impl SendTap for Tap {
    fn channel(&self, node: &str, port: &str) -> Option<usize> {
        self.index.get(&format!("{node}/{port}")).copied()
    }

    fn on_send(&self, channel: usize, message: &Message) {
        let Some(c) = self.channels.get(channel) else {
            return;
        };
        if self.closed.load(Ordering::Acquire) {
            c.dropped.fetch_add(1, Ordering::Relaxed);
            return;
        }
        let item = Item::Message {
            channel,
            publish_ns: unix_now_ns(),
            message: message.clone(),
        };
        match self.queue.try_send(item) {
            Ok(()) => c.taken.fetch_add(1, Ordering::Relaxed),
            // Full, or the writer stopped after an error: never wait.
            Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => {
                c.dropped.fetch_add(1, Ordering::Relaxed)
            }
        };
    }

    fn report(&self) -> Vec<TapChannelMetrics> {
        self.channels
            .iter()
            .map(|c| TapChannelMetrics {
                topic: c.topic.clone(),
                taken: c.taken.load(Ordering::Relaxed),
                dropped: c.dropped.load(Ordering::Relaxed),
            })
            .collect()
    }
}

fn unix_now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

/// What a finished recording holds, per channel.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ChannelSummary {
    /// `node/port`.
    pub topic: String,
    /// Messages written to the file.
    pub written: u64,
    /// Messages dropped (the queue was full, or the writer had stopped).
    pub dropped: u64,
}

/// What [`Recorder::finish`] reports.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RecordSummary {
    /// The file.
    pub path: PathBuf,
    /// Per channel, in the graph's order.
    pub channels: Vec<ChannelSummary>,
    /// The file's size in bytes.
    pub bytes: u64,
}

impl RecordSummary {
    /// Messages written, all channels.
    pub fn written(&self) -> u64 {
        self.channels.iter().map(|c| c.written).sum()
    }

    /// Messages dropped, all channels.
    pub fn dropped(&self) -> u64 {
        self.channels.iter().map(|c| c.dropped).sum()
    }
}

impl std::fmt::Display for RecordSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "recorded {} messages on {} channels to {} ({} bytes)",
            self.written(),
            self.channels.len(),
            self.path.display(),
            self.bytes
        )?;
        let dropped: Vec<String> = self
            .channels
            .iter()
            .filter(|c| c.dropped > 0)
            .map(|c| format!("{} {}", c.topic, c.dropped))
            .collect();
        if !dropped.is_empty() {
            write!(
                f,
                "; dropped {} (the recorder fell behind): {}",
                self.dropped(),
                dropped.join(", ")
            )?;
        }
        Ok(())
    }
}

type WriterResult = Result<Vec<u64>, RecordError>;

/// Records a threads-mode run to an MCAP file (see the module's docs).
///
/// Make it before the run with [`Recorder::create`], hand
/// [`Recorder::tap`] to the executor (or `Runner::send_tap`), and call
/// [`Recorder::finish`] after the run, whatever its outcome. A recorder
/// dropped without `finish` finishes the file in its `Drop`.
pub struct Recorder {
    tap: Arc<Tap>,
    writer: Option<JoinHandle<WriterResult>>,
    path: PathBuf,
}

/// Ends a recording from another thread (a second Ctrl-C): see
/// [`Recorder::closer`].
#[derive(Clone)]
pub struct RecordCloser {
    tap: Arc<Tap>,
    abort: Arc<AtomicBool>,
    done: Arc<AtomicBool>,
}

impl RecordCloser {
    /// Stops taking messages, tells the writer to skip what is still
    /// queued and finish the file (summary and index), and waits up to
    /// `wait` for it to be done. Returns whether it was.
    pub fn close_now(&self, wait: Duration) -> bool {
        self.abort.store(true, Ordering::Release);
        self.tap.closed.store(true, Ordering::Release);
        let _ = self.tap.queue.send_timeout(Item::End, wait);
        let t0 = std::time::Instant::now();
        while !self.done.load(Ordering::Acquire) && t0.elapsed() < wait {
            std::thread::sleep(Duration::from_millis(5));
        }
        self.done.load(Ordering::Acquire)
    }
}

impl Recorder {
    /// Creates the file at `path` and a channel per recorded output port of
    /// `graph` (topic `node/port`, the port's resolved schema, metadata
    /// graph / node / plugin / port), and starts the writer thread.
    ///
    /// Refuses a port of `options.ports` that is not an output port of the
    /// graph, and a graph that is not run in threads mode (recording
    /// across processes is not built yet).
    pub fn create(
        path: &Path,
        graph: &Graph,
        options: &RecordOptions,
    ) -> Result<Recorder, RecordError> {
        let (recorder, _) = Recorder::create_with_closer(path, graph, options)?;
        Ok(recorder)
    }

    /// [`Recorder::create`], with the [`RecordCloser`] that ends it from
    /// another thread.
    pub fn create_with_closer(
        path: &Path,
        graph: &Graph,
        options: &RecordOptions,
    ) -> Result<(Recorder, RecordCloser), RecordError> {
        if let Some(mode) = crate::unsupported_mode(graph) {
            return Err(RecordError::Mode(mode));
        }
        let mut all = Vec::new();
        for node in &graph.nodes {
            let desc = node.factory.descriptor();
            for p in &desc.outputs {
                let schema = node
                    .output_schemas
                    .get(&p.name)
                    .cloned()
                    .unwrap_or_else(|| p.schema.clone());
                all.push((node.id.clone(), desc.name.clone(), p.name.clone(), schema));
            }
        }
        let wanted: Vec<usize> = if options.ports.is_empty() {
            (0..all.len()).collect()
        } else {
            let mut w = Vec::new();
            for p in &options.ports {
                let i = all
                    .iter()
                    .position(|(n, _, port, _)| format!("{n}/{port}") == *p)
                    .ok_or_else(|| RecordError::UnknownPort {
                        port: p.clone(),
                        outputs: all.iter().map(|(n, _, o, _)| format!("{n}/{o}")).collect(),
                    })?;
                if !w.contains(&i) {
                    w.push(i);
                }
            }
            w.sort_unstable();
            w
        };
        let file = File::create(path).map_err(|source| RecordError::Create {
            path: path.to_path_buf(),
            source,
        })?;
        let mcap_err = |source| RecordError::Mcap {
            path: path.to_path_buf(),
            source,
        };
        let mut writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .profile("radarflow")
            // One thread: the writer must not take the cores the graph runs on.
            .compression_threads(1)
            .create(BufWriter::new(file))
            .map_err(mcap_err)?;
        let mut channels = Vec::new();
        let mut index = BTreeMap::new();
        // Per recorded channel: its kind and its Foxglove channels (suffix, id).
        let mut foxglove = Vec::new();
        for &i in &wanted {
            let (node, plugin, port, schema) = &all[i];
            let schema_id = writer
                .add_schema(
                    &format::schema_name(schema),
                    SCHEMA_ENCODING,
                    &format::encode_schema(schema),
                )
                .map_err(mcap_err)?;
            let topic = format!("{node}/{port}");
            let mut metadata = BTreeMap::from([
                ("graph".to_string(), graph.name.clone()),
                ("node".to_string(), node.clone()),
                ("plugin".to_string(), plugin.clone()),
                ("port".to_string(), port.clone()),
            ]);
            if let Some(r) = &options.revision {
                metadata.insert("revision".to_string(), r.clone());
            }
            let mcap_id = writer
                .add_channel(schema_id, &topic, MESSAGE_ENCODING, &metadata)
                .map_err(mcap_err)?;
            let mut fox = Vec::new();
            if options.foxglove
                && let Some(kind) = schema.kind.as_deref()
            {
                for spec in radarflow_foxglove::channels_of(kind) {
                    let w = &spec.wire;
                    let sid = writer
                        .add_schema(&w.schema_name, &w.schema_encoding, &w.schema)
                        .map_err(mcap_err)?;
                    let fox_topic = format!("/{topic}{}", spec.suffix);
                    let id = writer
                        .add_channel(sid, &fox_topic, &w.message_encoding, &metadata)
                        .map_err(mcap_err)?;
                    fox.push((spec.suffix, id));
                }
            }
            foxglove.push((schema.kind.clone().unwrap_or_default(), fox));
            index.insert(topic.clone(), channels.len());
            channels.push(Channel {
                topic,
                node: node.clone(),
                port: port.clone(),
                mcap_id,
                taken: AtomicU64::new(0),
                dropped: AtomicU64::new(0),
            });
        }
        writer
            .write_metadata(&mcap::records::Metadata {
                name: "radarflow".into(),
                metadata: BTreeMap::from_iter(
                    [
                        ("graph".to_string(), graph.name.clone()),
                        ("graph_file".to_string(), graph.file.display().to_string()),
                        ("message_encoding".to_string(), MESSAGE_ENCODING.into()),
                        (
                            "radarflow_version".to_string(),
                            env!("CARGO_PKG_VERSION").into(),
                        ),
                    ]
                    .into_iter()
                    .chain(
                        options
                            .revision
                            .clone()
                            .map(|r| ("revision".to_string(), r)),
                    ),
                ),
            })
            .map_err(mcap_err)?;
        let (tx, rx) = bounded(options.queue_depth.max(1));
        let ids: Vec<u16> = channels.iter().map(|c| c.mcap_id).collect();
        let topics: Vec<String> = channels.iter().map(|c| c.topic.clone()).collect();
        let tap = Arc::new(Tap {
            channels,
            index,
            queue: tx,
            closed: AtomicBool::new(false),
        });
        let abort = Arc::new(AtomicBool::new(false));
        let done = Arc::new(AtomicBool::new(false));
        let job = WriterJob {
            writer,
            rx,
            ids,
            foxglove,
            topics,
            converter: radarflow_foxglove::Converter::new(),
            abort: abort.clone(),
            done: done.clone(),
            path: path.to_path_buf(),
        };
        let handle = std::thread::Builder::new()
            .name("rf-record".into())
            .spawn(move || job.run())
            .map_err(|source| RecordError::Create {
                path: path.to_path_buf(),
                source,
            })?;
        let closer = RecordCloser {
            tap: tap.clone(),
            abort,
            done,
        };
        Ok((
            Recorder {
                tap,
                writer: Some(handle),
                path: path.to_path_buf(),
            },
            closer,
        ))
    }

    /// The tap to give the executor (`RunOptions::tap`, `Runner::send_tap`).
    pub fn tap(&self) -> Arc<dyn SendTap> {
        self.tap.clone()
    }

    /// The recorded topics (`node/port`), in the graph's order.
    pub fn topics(&self) -> Vec<String> {
        self.tap.channels.iter().map(|c| c.topic.clone()).collect()
    }

    /// Ends the recording once the run is over: stops taking messages,
    /// writes everything queued, then the summary and index, and closes the
    /// file. A writer that failed (a full disk) reports its error here.
    pub fn finish(mut self) -> Result<RecordSummary, RecordError> {
        self.finish_inner()
    }

    fn finish_inner(&mut self) -> Result<RecordSummary, RecordError> {
        let Some(handle) = self.writer.take() else {
            return Err(RecordError::Finished);
        };
        self.tap.closed.store(true, Ordering::Release);
        // Blocks while the queue is full: the writer is draining it (or
        // has stopped, and then the send fails at once).
        let _ = self.tap.queue.send(Item::End);
        let written = handle.join().map_err(|_| RecordError::WriterPanicked)??;
        let bytes = std::fs::metadata(&self.path).map(|m| m.len()).unwrap_or(0);
        Ok(RecordSummary {
            path: self.path.clone(),
            channels: self
                .tap
                .channels
                .iter()
                .zip(written)
                .map(|(c, written)| ChannelSummary {
                    topic: c.topic.clone(),
                    written,
                    // Taken but never written: skipped by an abort.
                    dropped: c.dropped.load(Ordering::Relaxed)
                        + c.taken.load(Ordering::Relaxed).saturating_sub(written),
                })
                .collect(),
            bytes,
        })
    }

    /// The node and port of each recorded channel, in the graph's order.
    pub fn ports(&self) -> Vec<(String, String)> {
        self.tap
            .channels
            .iter()
            .map(|c| (c.node.clone(), c.port.clone()))
            .collect()
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        if self.writer.is_some()
            && let Err(e) = self.finish_inner()
        {
            tracing::warn!("recording {}: {e}", self.path.display());
        }
    }
}

/// A recorded channel's kind and its Foxglove channels (suffix, MCAP id).
type FoxgloveChannels = (String, Vec<(&'static str, u16)>);

struct WriterJob {
    writer: mcap::Writer<BufWriter<File>>,
    rx: Receiver<Item>,
    ids: Vec<u16>,
    foxglove: Vec<FoxgloveChannels>,
    /// The raw topic of each recorded channel (the converter's paths are
    /// per topic).
    topics: Vec<String>,
    converter: radarflow_foxglove::Converter,
    abort: Arc<AtomicBool>,
    done: Arc<AtomicBool>,
    path: PathBuf,
}

impl WriterJob {
    /// The Foxglove messages of `message` (recorded on `channel`), on their
    /// channels, with the raw record's times.
    fn write_foxglove(
        &mut self,
        channel: usize,
        message: &Message,
        raw: &mcap::records::MessageHeader,
    ) -> Result<(), mcap::McapError> {
        let (kind, fox) = &self.foxglove[channel];
        if fox.is_empty() {
            return Ok(());
        }
        let converted = match self.converter.convert(&self.topics[channel], kind, message) {
            Ok(c) => c,
            Err(e) => {
                tracing::warn!(
                    "recording {}: no Foxglove view of this {kind} message: {e}",
                    self.topics[channel]
                );
                return Ok(());
            }
        };
        for c in converted {
            let Some(&(_, id)) = fox.iter().find(|(s, _)| *s == c.suffix()) else {
                continue;
            };
            let header = mcap::records::MessageHeader {
                channel_id: id,
                ..*raw
            };
            self.writer
                .write_to_known_channel(&header, &c.encode().data)?;
        }
        Ok(())
    }

    fn run(mut self) -> WriterResult {
        let r = self.write_all();
        self.done.store(true, Ordering::Release);
        r
    }

    fn write_all(&mut self) -> WriterResult {
        let mut written = vec![0u64; self.ids.len()];
        let mut scratch = Vec::new();
        let mut failure = None;
        // Until End (or every sender is gone).
        while let Ok(Item::Message {
            channel,
            publish_ns,
            message,
        }) = self.rx.recv()
        {
            if failure.is_some() || self.abort.load(Ordering::Acquire) {
                continue; // drained, not written (counted in finish)
            }
            scratch.clear();
            format::encode_message(&message, &mut scratch);
            let header = mcap::records::MessageHeader {
                channel_id: self.ids[channel],
                // MCAP's sequence is 32 bits: the count on this channel
                // (the message's own sequence is in the record).
                sequence: written[channel] as u32,
                log_time: message.header().stamp_ns,
                publish_time: publish_ns,
            };
            match self.writer.write_to_known_channel(&header, &scratch) {
                Ok(()) => written[channel] += 1,
                Err(e) => failure = Some(e),
            }
            if let Err(e) = self.write_foxglove(channel, &message, &header) {
                failure = Some(e);
            }
            drop(message);
        }
        let path = self.path.clone();
        let mcap_err = |source| RecordError::Mcap { path, source };
        if let Some(e) = failure {
            // The summary would fail the same way; what was written before
            // is readable up to its last complete chunk.
            let _ = self.writer.finish();
            return Err(mcap_err(e));
        }
        self.writer.finish().map_err(mcap_err)?;
        Ok(written)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use radarflow_core::message::{
        DType, FrameId, MessageHeader, MessageLayout, OutputMessage, PooledBuffer, Storage,
    };

    fn tap_with(depth: usize) -> (Arc<Tap>, Receiver<Item>) {
        let (tx, rx) = bounded(depth);
        let channel = |t: &str| Channel {
            topic: t.into(),
            node: "n".into(),
            port: "p".into(),
            mcap_id: 1,
            taken: AtomicU64::new(0),
            dropped: AtomicU64::new(0),
        };
        let tap = Tap {
            channels: vec![channel("a/out"), channel("b/out")],
            index: BTreeMap::from([("a/out".to_string(), 0), ("b/out".to_string(), 1)]),
            queue: tx,
            closed: AtomicBool::new(false),
        };
        (Arc::new(tap), rx)
    }

    fn message(sequence: u64) -> Message {
        let layout = Arc::new(MessageLayout::new(&[("v", DType::F32, &[3])]));
        let storage = Storage::Pooled(PooledBuffer::unpooled(layout.total_bytes()));
        let header = MessageHeader {
            sequence,
            stamp_ns: sequence * 100,
            frame_id: FrameId::default(),
        };
        OutputMessage::new(header, layout, storage).freeze()
    }

    #[test]
    fn a_full_queue_drops_and_counts_per_channel_without_waiting() {
        let (tap, rx) = tap_with(2);
        assert_eq!(tap.channel("a", "out"), Some(0));
        assert_eq!(tap.channel("a", "in"), None);
        let m = message(0);
        let t0 = std::time::Instant::now();
        for _ in 0..5 {
            tap.on_send(0, &m);
        }
        tap.on_send(1, &m);
        assert!(t0.elapsed() < Duration::from_secs(1), "the tap never waits");
        let report = tap.report();
        assert_eq!((report[0].taken, report[0].dropped), (2, 3));
        assert_eq!((report[1].taken, report[1].dropped), (0, 1));
        // The queue holds the message itself, not a copy.
        match rx.try_recv().unwrap() {
            Item::Message { message, .. } => assert!(message.same_buffer(&m)),
            Item::End => panic!("expected a message"),
        }
        // Room again: taken.
        tap.on_send(1, &m);
        assert_eq!(tap.report()[1].taken, 1);
        // A writer gone: dropped, still no wait.
        drop(rx);
        tap.on_send(1, &m);
        assert_eq!(tap.report()[1].dropped, 2);
        // Closed: dropped.
        tap.closed.store(true, Ordering::Release);
        tap.on_send(0, &m);
        assert_eq!(tap.report()[0].dropped, 4);
    }
}
