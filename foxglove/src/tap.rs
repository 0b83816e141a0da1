//! [`LiveTap`]: the live view hung on a run's send tap, one Foxglove topic
//! per output port whose kind has a Foxglove mapping (`/node/port`, and its
//! sub-topics: see [`crate::Converted::suffix`]).

use crate::live::LiveView;
use radarflow_core::executor::{SendTap, TapChannelMetrics};
use radarflow_core::graph::Graph;
use radarflow_core::message::Message;
use radarflow_kinds::{DEPTH_IMAGE, PLANE_SET, POINT_CLOUD, POSE, RADAR_VOLUME};
use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};

/// The kinds the live view shows (those [`crate::convert`] converts).
pub const SHOWN_KINDS: [&str; 5] = [DEPTH_IMAGE, POINT_CLOUD, RADAR_VOLUME, POSE, PLANE_SET];

struct Port {
    topic: std::sync::Arc<str>,
    kind: &'static str,
    taken: AtomicU64,
    dropped: AtomicU64,
}

/// A [`SendTap`] that offers every message of a shown kind to a [`LiveView`].
pub struct LiveTap {
    live: LiveView,
    /// By `(node, port)`: the kind of each output port of a shown kind.
    kinds: HashMap<(String, String), &'static str>,
    ports: std::sync::RwLock<Vec<Port>>,
}

impl LiveTap {
    /// A tap showing the output ports of `graph` whose kind the live view
    /// shows, through `live`.
    pub fn new(graph: &Graph, live: LiveView) -> LiveTap {
        let mut kinds = HashMap::new();
        for node in &graph.nodes {
            for (port, schema) in &node.output_schemas {
                if let Some(kind) = schema
                    .kind
                    .as_deref()
                    .and_then(|k| SHOWN_KINDS.iter().find(|s| **s == k))
                {
                    kinds.insert((node.id.clone(), port.clone()), *kind);
                }
            }
        }
        LiveTap {
            live,
            kinds,
            ports: std::sync::RwLock::new(Vec::new()),
        }
    }

    /// The live view (its port, its counts).
    pub fn live(&self) -> &LiveView {
        &self.live
    }
}

impl SendTap for LiveTap {
    fn channel(&self, node: &str, port: &str) -> Option<usize> {
        let kind = *self.kinds.get(&(node.to_string(), port.to_string()))?;
        let mut ports = self.ports.write().unwrap_or_else(|e| e.into_inner());
        ports.push(Port {
            topic: format!("/{node}/{port}").into(),
            kind,
            taken: AtomicU64::new(0),
            dropped: AtomicU64::new(0),
        });
        Some(ports.len() - 1)
    }

    fn on_send(&self, channel: usize, message: &Message) {
        let ports = self.ports.read().unwrap_or_else(|e| e.into_inner());
        if let Some(p) = ports.get(channel) {
            if self.live.offer(&p.topic, p.kind, message) {
                p.taken.fetch_add(1, Ordering::Relaxed);
            } else {
                p.dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
    }

    fn report(&self) -> Vec<TapChannelMetrics> {
        let ports = self.ports.read().unwrap_or_else(|e| e.into_inner());
        ports
            .iter()
            .map(|p| TapChannelMetrics {
                topic: format!("live {}", p.topic),
                taken: p.taken.load(Ordering::Relaxed),
                dropped: p.dropped.load(Ordering::Relaxed),
            })
            .collect()
    }
}
