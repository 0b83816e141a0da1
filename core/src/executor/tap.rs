//! A tap on what nodes send: the hook a recorder hangs on.
//!
//! A [`SendTap`] given in [`RunOptions`] is asked once per output port,
//! when the run starts, whether it wants that port; a port it takes calls
//! [`SendTap::on_send`] on the sending node's thread with every message
//! sent there (after the message went to the port's consumers). A run
//! without a tap, and every port the tap did not take, pays nothing but one
//! branch per send. The tap gets the [`Message`] handle itself: keeping it
//! is a reference count, never a copy of the buffer.

use super::metrics::TapChannelMetrics;
use crate::message::Message;
use std::sync::Arc;

/// Sees the messages sent on the output ports it chose (see the module's
/// docs). Implementations must not block: `on_send` runs on the node's
/// thread, between its firings.
pub trait SendTap: Send + Sync {
    /// The tap's channel for output `port` of node `node`, or `None` to
    /// leave that port alone. Asked once per output port of every node
    /// before any node starts.
    fn channel(&self, node: &str, port: &str) -> Option<usize>;

    /// A message was sent on the port of `channel` (a number
    /// [`SendTap::channel`] returned).
    fn on_send(&self, channel: usize, message: &Message);

    /// What the tap did per channel, for the run's report
    /// ([`crate::executor::RunReport::recording`]); asked once, after
    /// every node has ended. Empty by default.
    fn report(&self) -> Vec<TapChannelMetrics> {
        Vec::new()
    }
}

/// Options of a threads-mode run beyond the graph itself.
#[derive(Clone, Default)]
pub struct RunOptions {
    /// A tap on the output ports (a recorder); `None`: no tap, no cost.
    pub tap: Option<Arc<dyn SendTap>>,
}

impl std::fmt::Debug for RunOptions {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RunOptions")
            .field("tap", &self.tap.as_ref().map(|_| "SendTap"))
            .finish()
    }
}

/// One tapped port: the tap and the channel it gave the port.
#[derive(Clone)]
pub(crate) struct PortTap {
    pub(crate) tap: Arc<dyn SendTap>,
    pub(crate) channel: usize,
}

/// Several taps on one run (a recorder and a live view, say): each is asked
/// for each port, and a port any of them takes is delivered to those that
/// took it.
pub struct TapSet {
    taps: Vec<Arc<dyn SendTap>>,
    /// Per channel of the set: (tap, that tap's channel) for each tap that
    /// took the port. Written while the run starts, read on every send.
    routes: std::sync::RwLock<Vec<Vec<(usize, usize)>>>,
}

impl TapSet {
    /// A tap made of `taps`.
    pub fn new(taps: Vec<Arc<dyn SendTap>>) -> TapSet {
        TapSet {
            taps,
            routes: std::sync::RwLock::new(Vec::new()),
        }
    }
}

impl SendTap for TapSet {
    fn channel(&self, node: &str, port: &str) -> Option<usize> {
        let takers: Vec<(usize, usize)> = self
            .taps
            .iter()
            .enumerate()
            .filter_map(|(i, t)| t.channel(node, port).map(|c| (i, c)))
            .collect();
        if takers.is_empty() {
            return None;
        }
        let mut routes = self.routes.write().unwrap_or_else(|e| e.into_inner());
        routes.push(takers);
        Some(routes.len() - 1)
    }

    fn on_send(&self, channel: usize, message: &Message) {
        let routes = self.routes.read().unwrap_or_else(|e| e.into_inner());
        for &(tap, c) in routes.get(channel).into_iter().flatten() {
            self.taps[tap].on_send(c, message);
        }
    }

    fn report(&self) -> Vec<TapChannelMetrics> {
        self.taps.iter().flat_map(|t| t.report()).collect()
    }
}
