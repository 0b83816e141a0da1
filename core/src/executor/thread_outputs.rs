//! The output side of a node in threads mode: lends pooled buffers and fans
//! sent messages out to every consumer without copying.

use crate::executor::ExternalOutputs;
use crate::executor::edge::EdgeSender;
use crate::executor::tap::PortTap;
use crate::message::{
    BufferPool, Message, MessageHeader, OutputMessage, PortLayouts, PortSchema, Storage,
};
use crate::plugin::{OutputBackend, PluginError};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

/// One output port of a node.
pub struct OutputPort {
    /// Its name, layouts and the fits check (shared with every transport).
    layouts: PortLayouts,
    pool: BufferPool,
    senders: Vec<EdgeSender>,
    /// Messages sent on this port.
    pub sent: Arc<AtomicU64>,
    /// The run's tap, when it took this port.
    tap: Option<PortTap>,
}

impl OutputPort {
    /// A port with its resolved schema and the edges it feeds.
    pub fn new(name: &str, schema: PortSchema, senders: Vec<EdgeSender>, pool_keep: usize) -> Self {
        OutputPort {
            layouts: PortLayouts::new(name, schema),
            pool: BufferPool::new(pool_keep),
            senders,
            sent: Arc::new(AtomicU64::new(0)),
            tap: None,
        }
    }

    /// The same port, with every message it sends also shown to `tap`.
    pub(crate) fn with_tap(mut self, tap: Option<PortTap>) -> Self {
        self.tap = tap;
        self
    }

    fn publish(&self, msg: Message) {
        for s in &self.senders {
            s.push(msg.clone());
        }
        self.sent.fetch_add(1, Ordering::Relaxed);
        if let Some(t) = &self.tap {
            t.tap.on_send(t.channel, &msg);
        }
    }
}

/// All output ports of a node; the [`OutputBackend`] of threads mode.
pub struct ThreadOutputs {
    /// Ports in the plugin's declared order.
    pub ports: Vec<OutputPort>,
}

impl crate::executor::NodeOutputs for ThreadOutputs {
    fn all_consumers_gone(&self) -> bool {
        self.feeds_any()
            && self
                .ports
                .iter()
                .flat_map(|p| &p.senders)
                .all(|s| !s.alive())
    }
}

impl ThreadOutputs {
    /// Whether some port feeds an in-process edge.
    fn feeds_any(&self) -> bool {
        self.ports.iter().any(|p| !p.senders.is_empty())
    }
}

/// The outputs of a node in a mixed run: the ports that feed another
/// process go to `external`, the others to the in-process channels.
pub struct RoutedOutputs {
    pub threads: ThreadOutputs,
    pub external: Box<dyn ExternalOutputs>,
}

impl RoutedOutputs {
    fn external(&self, port: usize) -> bool {
        self.external.serves(port)
    }
}

impl crate::executor::NodeOutputs for RoutedOutputs {
    fn all_consumers_gone(&self) -> bool {
        let (t, e) = (self.threads.feeds_any(), self.external.feeds_any());
        (t || e)
            && (!t || self.threads.all_consumers_gone())
            && (!e || self.external.all_consumers_gone())
    }
}

impl OutputBackend for RoutedOutputs {
    fn lend(
        &mut self,
        port: usize,
        shapes: Option<&[&[usize]]>,
        header: MessageHeader,
    ) -> Result<OutputMessage, PluginError> {
        if self.external(port) {
            self.external.lend(port, shapes, header)
        } else {
            self.threads.lend(port, shapes, header)
        }
    }

    fn send(&mut self, port: usize, message: OutputMessage) -> Result<(), PluginError> {
        if self.external(port) {
            self.external.send(port, message)
        } else {
            self.threads.send(port, message)
        }
    }

    fn forward(&mut self, port: usize, message: &Message) -> Result<(), PluginError> {
        if self.external(port) {
            self.external.forward(port, message)
        } else {
            self.threads.forward(port, message)
        }
    }
}

impl ThreadOutputs {
    fn port(&mut self, port: usize) -> Result<&mut OutputPort, PluginError> {
        self.ports
            .get_mut(port)
            .ok_or_else(|| PluginError::new(format!("no output port #{port}")))
    }
}

impl OutputBackend for ThreadOutputs {
    fn lend(
        &mut self,
        port: usize,
        shapes: Option<&[&[usize]]>,
        header: MessageHeader,
    ) -> Result<OutputMessage, PluginError> {
        let p = self.port(port)?;
        let layout = p.layouts.lend_layout(shapes)?;
        let buffer = p.pool.take(layout.total_bytes());
        Ok(OutputMessage::new(header, layout, Storage::Pooled(buffer)))
    }

    fn send(&mut self, port: usize, message: OutputMessage) -> Result<(), PluginError> {
        let p = self.port(port)?;
        p.layouts.check_send(message.layout())?;
        p.publish(message.freeze());
        Ok(())
    }

    fn forward(&mut self, port: usize, message: &Message) -> Result<(), PluginError> {
        let p = self.port(port)?;
        p.layouts.check_fits("forward", message.layout())?;
        p.publish(message.clone());
        Ok(())
    }
}
