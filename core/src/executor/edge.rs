//! One edge between two nodes in threads mode: a bounded crossbeam channel of
//! shared messages, with the edge's queue policy applied on the producer side.

use crate::graph::{QueueConfig, QueuePolicy};
use crate::message::Message;
use crossbeam_channel::{Receiver, SendTimeoutError, Sender, TrySendError, bounded};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;

/// How often a producer waiting on a full queue looks whether its consumer
/// is still there (a consumer declared hung never reads again).
const FULL_QUEUE_POLL: Duration = Duration::from_millis(50);

/// Counters of one edge, shared by its two ends.
#[derive(Debug, Default)]
pub struct EdgeStats {
    /// Messages put on the queue.
    pub sent: AtomicU64,
    /// Messages dropped because the queue was full (`drop_oldest`).
    pub dropped_full: AtomicU64,
    /// Messages dropped by the consumer's synchronisation (no partner).
    pub dropped_unmatched: AtomicU64,
    /// Largest queue length seen.
    pub max_queued: AtomicU64,
    /// Time producers spent waiting on a full queue (`block`), nanoseconds.
    pub blocked_ns: AtomicU64,
    /// Times the consumer went longer than the input's `timeout_ms` without
    /// a message while the stream was open (once per silence).
    pub timeouts: AtomicU64,
    consumer_alive: AtomicBool,
    producer_abandoned: AtomicBool,
}

impl EdgeStats {
    /// Counters of an edge whose consumer is running (an edge fed by another
    /// transport, whose receiving end watches [`EdgeStats::consumer_alive`]).
    pub fn live() -> EdgeStats {
        EdgeStats {
            consumer_alive: AtomicBool::new(true),
            ..EdgeStats::default()
        }
    }

    /// Whether the consumer is still running.
    pub fn consumer_alive(&self) -> bool {
        self.consumer_alive.load(Ordering::Acquire)
    }

    /// Marks the consumer gone: later sends are skipped instead of queued.
    pub fn consumer_gone(&self) {
        self.consumer_alive.store(false, Ordering::Release);
    }

    /// Marks the producer abandoned: it is stuck in a call that never
    /// returns (the watchdog said so), so the consumer takes the end of
    /// the messages already queued as end of stream. (Its channel never
    /// disconnects: the sender is held by the stuck thread.)
    pub fn abandon_producer(&self) {
        self.producer_abandoned.store(true, Ordering::Release);
    }

    /// Whether the producer was abandoned (see [`EdgeStats::abandon_producer`]).
    pub fn producer_abandoned(&self) -> bool {
        self.producer_abandoned.load(Ordering::Acquire)
    }
}

/// The producer end of an edge.
pub struct EdgeSender {
    tx: Sender<Message>,
    /// Kept only under `drop_oldest`, to pop the oldest message when full.
    oldest: Option<Receiver<Message>>,
    stats: Arc<EdgeStats>,
}

/// Makes an edge: the producer end, the consumer's receiver and the counters.
pub fn edge(queue: QueueConfig) -> (EdgeSender, Receiver<Message>, Arc<EdgeStats>) {
    let (tx, rx) = bounded(queue.depth.max(1));
    let stats = Arc::new(EdgeStats::live());
    let oldest = (queue.policy == QueuePolicy::DropOldest).then(|| rx.clone());
    (
        EdgeSender {
            tx,
            oldest,
            stats: stats.clone(),
        },
        rx,
        stats,
    )
}

impl EdgeSender {
    /// The edge's counters.
    pub fn stats(&self) -> &Arc<EdgeStats> {
        &self.stats
    }

    /// Whether the consumer is still running.
    pub fn alive(&self) -> bool {
        self.stats.consumer_alive.load(Ordering::Acquire)
    }

    /// Queues `msg` under the edge's policy: waits while full under `block`,
    /// drops (and counts) the oldest queued message under `drop_oldest`.
    /// A message for a consumer that has ended is discarded.
    pub fn push(&self, msg: Message) {
        if !self.stats.consumer_alive.load(Ordering::Acquire) {
            return;
        }
        let mut msg = msg;
        match &self.oldest {
            None => match self.tx.try_send(msg) {
                Ok(()) => {}
                Err(TrySendError::Full(m)) => {
                    let t0 = std::time::Instant::now();
                    let sent = self.send_while_alive(m);
                    self.stats
                        .blocked_ns
                        .fetch_add(t0.elapsed().as_nanos() as u64, Ordering::Relaxed);
                    if !sent {
                        return;
                    }
                }
                Err(TrySendError::Disconnected(_)) => return,
            },
            Some(oldest) => loop {
                match self.tx.try_send(msg) {
                    Ok(()) => break,
                    Err(TrySendError::Full(m)) => {
                        if oldest.try_recv().is_ok() {
                            self.stats.dropped_full.fetch_add(1, Ordering::Relaxed);
                        }
                        msg = m;
                    }
                    Err(TrySendError::Disconnected(_)) => return,
                }
            },
        }
        self.stats.sent.fetch_add(1, Ordering::Relaxed);
        self.stats
            .max_queued
            .fetch_max(self.tx.len() as u64, Ordering::Relaxed);
    }

    /// Waits until the full queue takes `msg`; gives up (false) when the
    /// consumer ends or is declared gone while waiting.
    fn send_while_alive(&self, msg: Message) -> bool {
        let mut msg = msg;
        loop {
            match self.tx.send_timeout(msg, FULL_QUEUE_POLL) {
                Ok(()) => return true,
                Err(SendTimeoutError::Timeout(m)) if self.alive() => msg = m,
                Err(_) => return false,
            }
        }
    }
}
