//! A node's inputs and outputs over shared memory, in the shapes the core
//! executor drives: an [`OutputBackend`] whose lent buffers are loaned
//! iceoryx2 samples, and input channels of messages whose storage is the
//! received sample. Nothing is copied on either side.

use crate::error::{TransportError, TransportOp};
use crate::transport::{
    EdgeService, Loan, Received, ShmHeader, ShmPublisher, ShmSubscriber, fnv1a,
};
use crossbeam_channel::{Receiver, bounded};
use radarflow_core::executor::{EdgeStats, ExternalOutputs, NodeOutputs};
use radarflow_core::message::{
    BufferPool, ExternalStorage, LayoutError, Message, MessageError, MessageHeader, MessageLayout,
    OutputMessage, PortLayouts, PortSchema, Storage,
};
use radarflow_core::plugin::{OutputBackend, PluginError};
use std::any::Any;
use std::fmt;
use std::ops::ControlFlow;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;

/// A loaned sample as the storage of an [`OutputMessage`].
pub struct LoanStorage {
    sample: Loan,
    /// Which publisher lent it.
    owner: u64,
}

// SAFETY: the sample is only reached through `&self` (reads of its payload)
// or `&mut self`; iceoryx2's thread-safe service makes the sample `Send`.
// It lacks `Sync` only because it holds raw pointers into the segment.
unsafe impl Sync for LoanStorage {}

impl ExternalStorage for LoanStorage {
    fn bytes(&self) -> &[u8] {
        self.sample.payload()
    }
    fn bytes_mut(&mut self) -> Option<&mut [u8]> {
        Some(self.sample.payload_mut())
    }
}

/// A received sample as the storage of a [`Message`]: the message's bytes
/// are the shared memory the producer wrote. Dropping the last handle
/// returns the sample to the publisher.
pub struct SampleStorage(Received);

// SAFETY: shared access only reads the payload, which the publisher no
// longer writes once sent; the thread-safe service makes the sample `Send`.
unsafe impl Sync for SampleStorage {}

impl ExternalStorage for SampleStorage {
    fn bytes(&self) -> &[u8] {
        self.0.payload()
    }
    fn bytes_mut(&mut self) -> Option<&mut [u8]> {
        None
    }
}

/// How long the ends of an edge wait for each other at start.
pub const CONNECT_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(20);

/// How long a restarted node's outputs wait for their readers: they were
/// connected to the instance before and reconnect within milliseconds; a
/// reader still missing after this is gone (or restarting itself, and then
/// the frames it misses are reported as gaps).
pub const RESTART_CONNECT_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(2);

static NEXT_OWNER: AtomicU64 = AtomicU64::new(1);

/// One output port of an isolated node.
pub struct ShmOutPort {
    name: String,
    /// Its layouts and the fits check (shared with every transport).
    layouts: PortLayouts,
    /// `None` for a port nobody consumes (its messages go nowhere).
    publisher: Option<ShmPublisher>,
    owner: u64,
    pool: BufferPool,
    /// Service whose subscribers are this port's consumers.
    service: Option<Arc<EdgeService>>,
    /// Whether the port's consumers may come back after a crash (then a
    /// moment without subscribers does not mean they are gone).
    readers_restart: bool,
    /// Messages sent.
    pub sent: Arc<AtomicU64>,
}

impl ShmOutPort {
    /// A port publishing on `service` (or nowhere, for `None`).
    pub fn new(
        name: &str,
        schema: PortSchema,
        service: Option<Arc<EdgeService>>,
        notify: bool,
        readers_restart: bool,
    ) -> Result<ShmOutPort, TransportError> {
        let publisher = match &service {
            Some(s) => Some(ShmPublisher::new(s, fnv1a(&schema.to_string()), notify)?),
            None => None,
        };
        let sent = publisher
            .as_ref()
            .map_or_else(|| Arc::new(AtomicU64::new(0)), |p| p.sent.clone());
        Ok(ShmOutPort {
            name: name.to_string(),
            layouts: PortLayouts::new(name, schema),
            publisher,
            owner: NEXT_OWNER.fetch_add(1, Ordering::Relaxed),
            pool: BufferPool::new(2),
            service,
            readers_restart,
            sent,
        })
    }

    /// Time the publisher waited for full readers, nanoseconds.
    pub fn blocked_ns(&self) -> Option<Arc<AtomicU64>> {
        self.publisher.as_ref().map(|p| p.blocked_ns.clone())
    }

    /// Publishes bytes that are not a loan of this port: one copy into a
    /// fresh sample (a relay across processes, or foreign storage).
    fn publish_copy(
        &mut self,
        header: &MessageHeader,
        origin_ns: Option<u64>,
        layout: &MessageLayout,
        bytes: &[u8],
    ) -> Result<(), PluginError> {
        let Some(p) = self.publisher.as_mut() else {
            self.sent.fetch_add(1, Ordering::Relaxed);
            return Ok(());
        };
        let n = layout.total_bytes();
        let mut loan = p
            .loan(n)
            .map_err(|e| PluginError::new(format!("`{}`: {e}", self.name)))?;
        loan.payload_mut().copy_from_slice(&bytes[..n]);
        p.publish(loan, header, origin_ns, layout)
            .map_err(|e| PluginError::new(format!("`{}`: {e}", self.name)))
    }
}

impl Drop for ShmOutPort {
    fn drop(&mut self) {
        if let Some(p) = self.publisher.as_mut()
            && let Err(e) = p.send_eos()
        {
            tracing::warn!(port = %self.name, "cannot send end of stream: {e}");
        }
        if let Some(s) = &self.service {
            s.producer_ended.store(true, Ordering::Release);
        }
    }
}

/// All output ports of an isolated node: the [`OutputBackend`] in a child.
/// Dropping it publishes end of stream on every port.
pub struct ShmOutputs {
    /// Ports in the plugin's declared order.
    pub ports: Vec<ShmOutPort>,
}

impl ShmOutputs {
    fn port(&mut self, port: usize) -> Result<&mut ShmOutPort, PluginError> {
        self.ports
            .get_mut(port)
            .ok_or_else(|| PluginError::new(format!("no output port #{port}")))
    }
}

impl OutputBackend for ShmOutputs {
    fn lend(
        &mut self,
        port: usize,
        shapes: Option<&[&[usize]]>,
        header: MessageHeader,
    ) -> Result<OutputMessage, PluginError> {
        let p = self.port(port)?;
        let layout = p.layouts.lend_layout(shapes)?;
        let n = layout.total_bytes();
        let storage = match &p.publisher {
            Some(publisher) => {
                let sample = publisher
                    .loan(n)
                    .map_err(|e| PluginError::new(format!("output `{}`: {e}", p.name)))?;
                Storage::External(Box::new(LoanStorage {
                    sample,
                    owner: p.owner,
                }))
            }
            None => Storage::Pooled(p.pool.take(n)),
        };
        Ok(OutputMessage::new(header, layout, storage))
    }

    fn send(&mut self, port: usize, message: OutputMessage) -> Result<(), PluginError> {
        let p = self.port(port)?;
        p.layouts.check_send(message.layout())?;
        let origin = message.origin_ns();
        let (header, layout, storage) = message.into_parts();
        match storage {
            Storage::External(e)
                if (&*e as &dyn Any)
                    .downcast_ref::<LoanStorage>()
                    .is_some_and(|l| l.owner == p.owner) =>
            {
                let any: Box<dyn Any> = e;
                let Ok(loan) = any.downcast::<LoanStorage>() else {
                    unreachable!("checked just above");
                };
                let publisher = p.publisher.as_mut().expect("a loan implies a publisher");
                publisher
                    .publish(loan.sample, &header, origin, &layout)
                    .map_err(|e| PluginError::new(format!("output `{}`: {e}", p.name)))
            }
            Storage::External(e) => p.publish_copy(&header, origin, &layout, e.bytes()),
            Storage::Pooled(b) if p.publisher.is_some() => {
                p.publish_copy(&header, origin, &layout, b.bytes())
            }
            Storage::Pooled(_) => {
                p.sent.fetch_add(1, Ordering::Relaxed);
                Ok(())
            }
        }
    }

    fn forward(&mut self, port: usize, message: &Message) -> Result<(), PluginError> {
        let p = self.port(port)?;
        p.layouts.check_fits("forward", message.layout())?;
        p.publish_copy(
            message.header(),
            message.origin_ns(),
            message.layout(),
            message.bytes(),
        )
    }
}

impl NodeOutputs for ShmOutputs {
    fn all_consumers_gone(&self) -> bool {
        let mut connected = self
            .ports
            .iter()
            .filter_map(|p| p.service.as_ref().map(|s| (p, s)))
            .peekable();
        connected.peek().is_some()
            && connected.all(|(p, s)| !p.readers_restart && s.subscribers() == 0)
    }
}

impl ExternalOutputs for ShmOutputs {
    fn serves(&self, port: usize) -> bool {
        self.ports.get(port).is_some_and(|p| p.service.is_some())
    }

    fn feeds_any(&self) -> bool {
        self.ports.iter().any(|p| p.service.is_some())
    }
}

/// Why a received sample could not be turned into a message.
#[derive(Debug)]
pub enum DecodeError {
    /// The sample's schema fingerprint is not the producer's schema's (a
    /// sample of another graph, or a corrupt header).
    OtherSchema {
        /// The fingerprint in the sample.
        got: u64,
        /// The producer's schema's.
        want: u64,
    },
    /// The shapes the sample carries do not lay out the schema.
    Shapes(LayoutError),
    /// The payload is shorter than its layout.
    Torn(MessageError),
}

impl fmt::Display for DecodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DecodeError::OtherSchema { got, want } => write!(
                f,
                "a sample of another schema (fingerprint {got:#018x}, expected {want:#018x})"
            ),
            DecodeError::Shapes(_) => f.write_str("bad shapes in a sample"),
            DecodeError::Torn(_) => f.write_str("torn sample"),
        }
    }
}

impl std::error::Error for DecodeError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            DecodeError::OtherSchema { .. } => None,
            DecodeError::Shapes(e) => Some(e),
            DecodeError::Torn(e) => Some(e),
        }
    }
}

/// The receiving end of a port: turns a sample's header and payload into a
/// message laid out by the producer's schema. The receiving thread of every
/// shared-memory input uses it, and so does the `shm_message` fuzz target,
/// so what is fuzzed is what runs.
pub struct SampleDecoder {
    layouts: PortLayouts,
    want_hash: u64,
}

impl SampleDecoder {
    /// A decoder for samples of a producer whose resolved schema is `schema`.
    pub fn new(schema: PortSchema) -> SampleDecoder {
        SampleDecoder {
            want_hash: fnv1a(&schema.to_string()),
            layouts: PortLayouts::new("", schema),
        }
    }

    /// Checks the sample's schema fingerprint (before anything is counted).
    pub fn accepts(&self, h: &ShmHeader) -> Result<(), DecodeError> {
        if h.schema_hash == self.want_hash {
            Ok(())
        } else {
            Err(DecodeError::OtherSchema {
                got: h.schema_hash,
                want: self.want_hash,
            })
        }
    }

    /// The message of a sample that [`accepts`](Self::accepts) passed:
    /// laid out by the schema (with the shapes the header carries when the
    /// schema has open axes) around `storage`, the sample's payload.
    pub fn decode(&mut self, h: &ShmHeader, storage: Storage) -> Result<Message, DecodeError> {
        let layout = self
            .layouts
            .receive_layout(|| h.shapes())
            .map_err(DecodeError::Shapes)?;
        Message::from_storage_with_origin(h.message_header(), h.origin(), layout, storage)
            .map_err(DecodeError::Torn)
    }
}

/// What a receiving thread counted on one input.
#[derive(Debug, Default)]
pub struct InputCounters {
    /// Samples lost to overflow (`drop_oldest`): gaps in a publisher's
    /// edge sequence.
    pub dropped_full: AtomicU64,
    /// Frames missing in the header sequence numbers.
    pub sequence_gaps: AtomicU64,
    /// Samples whose header sequence was not above the last one seen (a
    /// restarted producer replaying from an earlier frame).
    pub sequence_repeats: AtomicU64,
    /// Most samples taken in one wake-up (a lower bound of the queue length).
    pub max_queued: AtomicU64,
    /// Samples received.
    pub received: AtomicU64,
    /// The first header sequence received, plus one (0: none yet).
    pub first_seq_plus1: AtomicU64,
    /// The highest header sequence received, plus one (0: none yet).
    pub highest_seq_plus1: AtomicU64,
}

/// One input of an isolated node: a thread that receives samples and hands
/// them to the node's thread as messages, without copying.
pub struct InputBridge {
    /// Counters.
    pub counters: Arc<InputCounters>,
    /// Counters the executor fills in (unmatched drops).
    pub stats: Arc<EdgeStats>,
    thread: Option<JoinHandle<()>>,
}

impl InputBridge {
    /// Subscribes to `service` with a buffer of `depth` and starts the
    /// receiving thread. `schema` is the producer's resolved schema, which
    /// lays out the bytes. Returns once the subscriber is connected, with
    /// the node's end of the hand-over channel.
    pub fn start(
        service: Arc<EdgeService>,
        schema: PortSchema,
        depth: usize,
        spin: bool,
        done: Arc<AtomicBool>,
        label: String,
    ) -> Result<(InputBridge, Receiver<Message>), TransportError> {
        let subscriber = ShmSubscriber::new(&service, depth, spin, CONNECT_TIMEOUT)?;
        let (tx, rx) = bounded::<Message>(1);
        let counters = Arc::new(InputCounters::default());
        let c = counters.clone();
        let stats = Arc::new(EdgeStats::live());
        let consumer = stats.clone();
        let mut decoder = SampleDecoder::new(schema);
        let thread = std::thread::Builder::new()
            .name(format!("rf-in-{label}"))
            .spawn(move || {
                let _keep = service;
                let mut origin = None;
                let mut last_edge_seq: Option<u64> = None;
                let mut last_seq: Option<u64> = None;
                let burst = std::cell::Cell::new(0u64);
                // End of stream seen: what is still queued (from another
                // publisher of the edge, such as the samples a crashed
                // producer sent before the supervisor's stand-in sent the
                // marker on its behalf) is taken, then the input ends.
                let ended = std::cell::Cell::new(false);
                let r = subscriber.receive_loop(
                    || {
                        c.max_queued.fetch_max(burst.replace(0), Ordering::Relaxed);
                        // The node ended (or the run): drop the subscriber
                        // so a blocking producer no longer waits for it.
                        !ended.get() && !done.load(Ordering::Acquire) && consumer.consumer_alive()
                    },
                    |sample| {
                        burst.set(burst.get() + 1);
                        let h = *sample.user_header();
                        if h.is_eos() {
                            ended.set(true);
                            return ControlFlow::Continue(());
                        }
                        if let Err(e) = decoder.accepts(&h) {
                            tracing::error!(input = %label, "{e}: skipped");
                            return ControlFlow::Continue(());
                        }
                        let from = sample.origin();
                        if origin != Some(from) {
                            // A new publisher (the producer restarted).
                            origin = Some(from);
                            last_edge_seq = None;
                        }
                        if let Some(l) = last_edge_seq
                            && h.edge_seq > l + 1
                        {
                            tracing::debug!(input = %label, after = l, next = h.edge_seq, "overflow gap");
                            c.dropped_full.fetch_add(h.edge_seq - l - 1, Ordering::Relaxed);
                        }
                        last_edge_seq = Some(h.edge_seq);
                        match last_seq {
                            Some(l) if h.sequence > l + 1 => {
                                c.sequence_gaps.fetch_add(h.sequence - l - 1, Ordering::Relaxed);
                            }
                            Some(l) if h.sequence <= l => {
                                tracing::debug!(input = %label, after = l, next = h.sequence, "sequence went back");
                                c.sequence_repeats.fetch_add(1, Ordering::Relaxed);
                            }
                            _ => {}
                        }
                        // The highest sequence seen: a replay counts as repeats
                        // until it passes what was seen before.
                        last_seq = Some(last_seq.map_or(h.sequence, |l| l.max(h.sequence)));
                        c.received.fetch_add(1, Ordering::Relaxed);
                        let _ = c.first_seq_plus1.compare_exchange(
                            0,
                            h.sequence.saturating_add(1),
                            Ordering::Relaxed,
                            Ordering::Relaxed,
                        );
                        c.highest_seq_plus1
                            .fetch_max(h.sequence.saturating_add(1), Ordering::Relaxed);
                        match decoder.decode(&h, Storage::External(Box::new(SampleStorage(sample)))) {
                            Ok(msg) => {
                                if tx.send(msg).is_err() {
                                    return ControlFlow::Break(());
                                }
                            }
                            Err(e) => tracing::error!(
                                input = %label,
                                "{e}: skipped: {}",
                                std::error::Error::source(&e).map(ToString::to_string).unwrap_or_default()
                            ),
                        }
                        ControlFlow::Continue(())
                    },
                );
                if let Err(e) = r {
                    tracing::error!(input = %label, "{e}");
                }
                // Dropping `tx` here is end of stream for the node.
            })
            .map_err(|e| {
                TransportError::caused_by(TransportOp::Spawn, "cannot start a receiving thread", e)
            })?;
        Ok((
            InputBridge {
                counters,
                stats,
                thread: Some(thread),
            },
            rx,
        ))
    }

    /// Whether the input has ended (end of stream seen, or `done`): its
    /// receiving thread has returned.
    pub fn ended(&self) -> bool {
        self.thread.as_ref().is_none_or(|t| t.is_finished())
    }

    /// Waits for the receiving thread (after the node has ended and `done`
    /// was raised).
    pub fn join(&mut self) {
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
