//! The live view: a Foxglove WebSocket server (the SDK's) fed from a graph.
//!
//! [`LiveView::offer`] is called where a message is sent (it only clones the
//! reference-counted message into a bounded queue, or counts it as dropped
//! when the queue is full); a worker thread converts what it takes from the
//! queue ([`crate::convert`]) and logs it on one Foxglove channel per topic
//! and type, with the message's stamp as log time. Once a topic's channels
//! are advertised, its messages are converted only while a viewer subscribes
//! to one of them. A slow viewer loses the oldest messages in the server's own
//! per-client queue ([`LiveView::start`]'s `backlog`); neither ever blocks the
//! caller of `offer`.

use crate::convert::{Converted, Converter};
use crossbeam_channel::{Receiver, Sender, TrySendError, bounded};
use foxglove::messages::{
    FrameTransform, PointCloud, PoseInFrame, PosesInFrame, RawImage, SceneUpdate,
};
use foxglove::{Channel, Context, WebSocketServer, WebSocketServerHandle};
use radarflow_core::message::Message;
use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;

/// Why the live view could not start.
#[derive(Debug)]
pub enum LiveError {
    /// The WebSocket server could not be started (address in use, ...).
    Server {
        /// `host:port` it was to listen on.
        address: String,
        /// The SDK's error.
        source: foxglove::FoxgloveError,
    },
    /// The worker thread could not be started.
    Thread(std::io::Error),
}

impl std::fmt::Display for LiveError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LiveError::Server { address, source } => {
                write!(f, "cannot serve the live view on {address}: {source}")
            }
            LiveError::Thread(e) => write!(f, "cannot start the live view's thread: {e}"),
        }
    }
}

impl std::error::Error for LiveError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            LiveError::Server { source, .. } => Some(source),
            LiveError::Thread(e) => Some(e),
        }
    }
}

/// What the live view did with the messages it was offered.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LiveStats {
    /// Messages offered.
    pub offered: u64,
    /// Offered messages dropped because the queue was full.
    pub dropped: u64,
    /// Messages converted and logged (to the channels of a subscribed topic).
    pub published: u64,
    /// Messages skipped because no viewer subscribed to their topic.
    pub unwatched: u64,
}

#[derive(Default)]
struct Counters {
    offered: AtomicU64,
    dropped: AtomicU64,
    published: AtomicU64,
    unwatched: AtomicU64,
}

struct Item {
    topic: Arc<str>,
    kind: &'static str,
    msg: Message,
}

/// What the worker takes from the queue.
enum Work {
    Show(Item),
    /// Publish nothing more: the run has ended.
    Stop,
}

/// A running live view: see the [module docs](self).
pub struct LiveView {
    queue: Sender<Work>,
    counters: Arc<Counters>,
    /// Taken by [`LiveView::finish`] (it may be called through a shared
    /// reference, from whoever holds the view when the run ends).
    worker: Mutex<Option<JoinHandle<()>>>,
    server: Mutex<Option<WebSocketServerHandle>>,
    port: u16,
}

/// Default depth of the queue between the graph and the worker, messages.
pub const DEFAULT_QUEUE: usize = 64;

impl LiveView {
    /// Serves on `host:port` (port 0: any free port, see [`LiveView::port`]),
    /// with a queue of `queue` messages before the worker and a per-viewer
    /// backlog of `backlog` messages in the server.
    pub fn start(
        host: &str,
        port: u16,
        queue: usize,
        backlog: usize,
    ) -> Result<LiveView, LiveError> {
        let ctx = Context::new();
        let server = WebSocketServer::new()
            .name("radarflow")
            .bind(host, port)
            .context(&ctx)
            .message_backlog_size(backlog.max(1))
            .start_blocking()
            .map_err(|source| LiveError::Server {
                address: format!("{host}:{port}"),
                source,
            })?;
        let port = server.port();
        let (tx, rx) = bounded(queue.max(1));
        let counters = Arc::new(Counters::default());
        let c = counters.clone();
        let worker = std::thread::Builder::new()
            .name("live-view".into())
            .spawn(move || work(ctx, rx, c))
            .map_err(LiveError::Thread)?;
        tracing::info!(port, "live view: connect Foxglove to ws://{host}:{port}");
        Ok(LiveView {
            queue: tx,
            counters,
            worker: Mutex::new(Some(worker)),
            server: Mutex::new(Some(server)),
            port,
        })
    }

    /// The port the server listens on.
    pub fn port(&self) -> u16 {
        self.port
    }

    /// Offers `msg`, a message of kind `kind`, for topic `topic`; false when
    /// it was dropped (the queue was full). Never blocks, and allocates
    /// nothing (the topic and the message are reference counts).
    pub fn offer(&self, topic: &Arc<str>, kind: &'static str, msg: &Message) -> bool {
        self.counters.offered.fetch_add(1, Ordering::Relaxed);
        let item = Work::Show(Item {
            topic: topic.clone(),
            kind,
            msg: msg.clone(),
        });
        match self.queue.try_send(item) {
            Ok(()) => true,
            Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => {
                self.counters.dropped.fetch_add(1, Ordering::Relaxed);
                false
            }
        }
    }

    /// The counts so far.
    pub fn stats(&self) -> LiveStats {
        let c = &self.counters;
        LiveStats {
            offered: c.offered.load(Ordering::Relaxed),
            dropped: c.dropped.load(Ordering::Relaxed),
            published: c.published.load(Ordering::Relaxed),
            unwatched: c.unwatched.load(Ordering::Relaxed),
        }
    }

    /// Publishes what is queued, stops the server and returns the counts;
    /// later offers are dropped (and counted). Calling it again only returns
    /// the counts.
    pub fn finish(&self) -> LiveStats {
        let worker = self.worker.lock().unwrap_or_else(|e| e.into_inner()).take();
        if let Some(w) = worker {
            // The worker is running, so the queue has room soon.
            let _ = self.queue.send(Work::Stop);
            let _ = w.join();
        }
        let server = self.server.lock().unwrap_or_else(|e| e.into_inner()).take();
        if let Some(s) = server {
            s.stop().wait_blocking();
        }
        self.stats()
    }
}

impl Drop for LiveView {
    fn drop(&mut self) {
        self.finish();
    }
}

/// The channels of one topic, made when a conversion of their type first
/// appears.
#[derive(Default)]
struct TopicChannels {
    image: Option<Channel<RawImage>>,
    cloud: Option<Channel<PointCloud>>,
    pose: Option<Channel<PoseInFrame>>,
    path: Option<Channel<PosesInFrame>>,
    transform: Option<Channel<FrameTransform>>,
    scene: Option<Channel<SceneUpdate>>,
}

impl TopicChannels {
    fn watched(&self) -> bool {
        self.image.as_ref().is_some_and(|c| c.has_sinks())
            || self.cloud.as_ref().is_some_and(|c| c.has_sinks())
            || self.pose.as_ref().is_some_and(|c| c.has_sinks())
            || self.path.as_ref().is_some_and(|c| c.has_sinks())
            || self.transform.as_ref().is_some_and(|c| c.has_sinks())
            || self.scene.as_ref().is_some_and(|c| c.has_sinks())
    }

    fn log(&mut self, ctx: &Arc<Context>, topic: &str, c: Converted, stamp_ns: u64) {
        let name = format!("{topic}{}", c.suffix());
        match c {
            Converted::Image(m) => chan(&mut self.image, ctx, name).log_with_time(&m, stamp_ns),
            Converted::Cloud(m) | Converted::DepthPoints(m) => {
                chan(&mut self.cloud, ctx, name).log_with_time(&m, stamp_ns)
            }
            Converted::Pose(m) => chan(&mut self.pose, ctx, name).log_with_time(&m, stamp_ns),
            Converted::Path(m) => chan(&mut self.path, ctx, name).log_with_time(&m, stamp_ns),
            Converted::Transform(m) => {
                chan(&mut self.transform, ctx, name).log_with_time(&m, stamp_ns)
            }
            Converted::Scene(m) => chan(&mut self.scene, ctx, name).log_with_time(&m, stamp_ns),
        }
    }
}

fn chan<'a, T: foxglove::Encode>(
    slot: &'a mut Option<Channel<T>>,
    ctx: &Arc<Context>,
    topic: String,
) -> &'a Channel<T> {
    slot.get_or_insert_with(|| ctx.channel_builder(topic).build::<T>())
}

fn work(ctx: Arc<Context>, rx: Receiver<Work>, counters: Arc<Counters>) {
    let mut topics: HashMap<Arc<str>, TopicChannels> = HashMap::new();
    let mut converter = Converter::new();
    for work in rx {
        let Work::Show(item) = work else {
            // Offers after the stop find no worker: their queue slots fill
            // and they count as dropped.
            break;
        };
        let known = topics.contains_key(&item.topic);
        let channels = topics.entry(item.topic.clone()).or_default();
        // A topic seen before is converted only while someone watches it; the
        // first message is converted anyway, to advertise its channels. Poses
        // are always taken (they are small), so a viewer that connects later
        // gets the whole trajectory.
        if known && !channels.watched() && item.kind != radarflow_kinds::POSE {
            counters.unwatched.fetch_add(1, Ordering::Relaxed);
            continue;
        }
        match converter.convert(&item.topic, item.kind, &item.msg) {
            Ok(converted) => {
                let stamp = item.msg.header().stamp_ns;
                let any = !converted.is_empty();
                for c in converted {
                    channels.log(&ctx, &item.topic, c, stamp);
                }
                if any {
                    counters.published.fetch_add(1, Ordering::Relaxed);
                }
            }
            Err(e) => tracing::warn!(topic = %item.topic, "live view: {e}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use radarflow_core::message::MessageHeader;
    use radarflow_kinds::{POINT_CLOUD, POSE, PointCloud, Pose};

    #[test]
    fn a_full_queue_drops_and_counts_and_never_blocks() {
        let live = LiveView::start("127.0.0.1", 0, 1, 4).unwrap();
        assert_ne!(live.port(), 0);
        let m = PointCloud::message(MessageHeader::default(), &[[1.0, 2.0, 3.0, 0.5]]);
        let start = std::time::Instant::now();
        let accepted = (0..10_000)
            .filter(|_| live.offer(&"/cloud".into(), POINT_CLOUD, &m))
            .count();
        assert!(start.elapsed() < std::time::Duration::from_secs(2));
        let s = live.finish();
        assert_eq!(s.offered, 10_000);
        assert_eq!(s.dropped as usize, 10_000 - accepted);
        assert!(s.dropped > 0, "a one-message queue overflows: {s:?}");
        // Without a viewer, only the first message of the topic is converted.
        assert_eq!(s.published, 1, "{s:?}");
        assert_eq!(s.unwatched as usize, accepted - 1);
        // Poses are always converted (the path of a viewer that connects later).
        let live = LiveView::start("127.0.0.1", 0, 64, 4).unwrap();
        let p = Pose::IDENTITY.message(MessageHeader::default());
        for _ in 0..10 {
            while !live.offer(&"/pose".into(), POSE, &p) {
                std::thread::yield_now();
            }
        }
        let s = live.finish();
        assert_eq!((s.published, s.unwatched), (10, 0), "{s:?}");
    }
}
