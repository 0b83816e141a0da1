//! The watchdog: a thread that watches how long each node has been inside
//! one `process` call, and declares a node hung when that passes its
//! `watchdog_ms` (see [`crate::graph::NodeDeadline::watchdog`]).
//!
//! A hung node's thread cannot be stopped or joined. In threads mode its
//! consumers are told that its edges are abandoned (they take the end of
//! what is queued as end of stream), its producers that it is gone (they no
//! longer wait on it), and the run is stopped with an error naming the node
//! and the frame, so the other nodes drain and run their `stop`. A child
//! process of process isolation reports the same and is killed, which its
//! supervisor handles as a crash.

use crate::executor::edge::EdgeStats;
use crate::executor::node_thread::NodeShared;
use crate::message::monotonic_now_ns;
use std::fmt;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::thread::JoinHandle;
use std::time::Duration;

/// A node the watchdog declared hung.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct HungNode {
    /// Node id.
    pub node: String,
    /// Plugin name.
    pub plugin: String,
    /// Header sequence of the frame the stuck call was given.
    pub frame: u64,
    /// How long the call had run (own time, without waits on full
    /// downstream queues) when it was declared hung, milliseconds.
    pub stuck_ms: u64,
    /// The node's watchdog time, milliseconds.
    pub watchdog_ms: u64,
}

impl fmt::Display for HungNode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "watchdog: stuck in process for {} ms on frame {} (watchdog_ms = {})",
            self.stuck_ms, self.frame, self.watchdog_ms
        )
    }
}

/// What the watchdog does with a hung node, after it is marked.
pub type OnHung = Box<dyn Fn(&HungNode) + Send>;

/// One node under watch.
pub(crate) struct Watched {
    pub shared: Arc<NodeShared>,
    pub limit: Duration,
    pub id: String,
    pub plugin: String,
    /// Edges the node feeds (abandoned when it hangs).
    pub outputs: Vec<Arc<EdgeStats>>,
    /// Edges that feed the node (their consumer is gone when it hangs).
    pub inputs: Vec<Arc<EdgeStats>>,
}

/// How often the watchdog looks: a tenth of the shortest limit, within
/// 5..=100 ms.
fn tick(watched: &[Watched]) -> Duration {
    let shortest = watched
        .iter()
        .map(|w| w.limit)
        .min()
        .unwrap_or(Duration::from_secs(1));
    (shortest / 10).clamp(Duration::from_millis(5), Duration::from_millis(100))
}

/// Looks once at `w`: if it has been in one call past its limit, marks it
/// hung (edges included) and returns what was found.
fn check(w: &Watched, now_ns: u64) -> Option<HungNode> {
    let (frame, own_ns) = w.shared.busy_for(now_ns)?;
    if own_ns <= w.limit.as_nanos() as u64 {
        return None;
    }
    let hung = HungNode {
        node: w.id.clone(),
        plugin: w.plugin.clone(),
        frame,
        stuck_ms: own_ns / 1_000_000,
        watchdog_ms: w.limit.as_millis() as u64,
    };
    if w.shared.hung.set(hung.clone()).is_err() {
        return None;
    }
    for e in &w.outputs {
        e.abandon_producer();
    }
    for e in &w.inputs {
        e.consumer_gone();
    }
    Some(hung)
}

/// Starts the watchdog over `watched` (nodes without a limit left out);
/// `None` when there is nothing to watch. It ends once every node has
/// ended or hung.
pub(crate) fn spawn(watched: Vec<Watched>, on_hung: OnHung) -> Option<JoinHandle<()>> {
    if watched.is_empty() {
        return None;
    }
    let every = tick(&watched);
    let spawned = std::thread::Builder::new()
        .name("rf-watchdog".into())
        .spawn(move || {
            loop {
                let now = monotonic_now_ns();
                let mut live = 0;
                for w in &watched {
                    if w.shared.ended.load(Ordering::Acquire) || w.shared.hung.get().is_some() {
                        continue;
                    }
                    live += 1;
                    if let Some(h) = check(w, now) {
                        tracing::error!(node = %h.node, plugin = %h.plugin, frame = h.frame, "{h}");
                        on_hung(&h);
                    }
                }
                if live == 0 {
                    return;
                }
                std::thread::sleep(every);
            }
        });
    match spawned {
        Ok(h) => Some(h),
        Err(e) => {
            tracing::warn!("cannot start the watchdog thread: {e}; hung nodes go undetected");
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn watched(limit_ms: u64) -> (Watched, Arc<EdgeStats>, Arc<EdgeStats>) {
        let (out, inp) = (Arc::new(EdgeStats::live()), Arc::new(EdgeStats::live()));
        let w = Watched {
            shared: Arc::new(NodeShared::default()),
            limit: Duration::from_millis(limit_ms),
            id: "n".into(),
            plugin: "p".into(),
            outputs: vec![out.clone()],
            inputs: vec![inp.clone()],
        };
        (w, out, inp)
    }

    #[test]
    fn a_call_past_its_limit_is_hung_once_and_its_edges_are_released() {
        let (w, out, inp) = watched(100);
        let t0 = 1_000_000_000;
        assert_eq!(check(&w, t0), None, "idle");
        w.shared.enter(t0, 7);
        assert_eq!(check(&w, t0 + 90_000_000), None, "within the limit");
        let h = check(&w, t0 + 150_000_000).expect("hung");
        assert_eq!((h.frame, h.stuck_ms, h.watchdog_ms), (7, 150, 100));
        assert!(out.producer_abandoned() && !inp.consumer_alive());
        assert_eq!(check(&w, t0 + 300_000_000), None, "reported once");
        assert_eq!(
            h.to_string(),
            "watchdog: stuck in process for 150 ms on frame 7 (watchdog_ms = 100)"
        );
    }

    #[test]
    fn time_waiting_on_a_full_queue_is_not_counted() {
        let (w, out, _) = watched(100);
        let t0 = 1_000_000_000;
        w.shared.enter(t0, 1);
        w.shared.sending(t0 + 10_000_000);
        // Blocked downstream for half a second: not hung.
        assert_eq!(check(&w, t0 + 500_000_000), None);
        w.shared.sent(t0 + 500_000_000);
        assert_eq!(check(&w, t0 + 550_000_000), None, "60 ms of its own");
        assert!(check(&w, t0 + 700_000_000).is_some(), "210 ms of its own");
        assert!(out.producer_abandoned());
    }
}
