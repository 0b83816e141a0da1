//! Stamps the origin time on what a node sends during one firing.
//!
//! Every transport goes through this wrapper, so the rule holds in threads
//! mode, in a child process and across the plugin ABI alike: a message a
//! source sends gets the time it is sent; a message any other node sends
//! gets the oldest origin among the inputs of the firing (unless it already
//! carries one, as a forwarded input does). See
//! [`Message::origin_ns`](crate::message::Message::origin_ns).

use crate::message::{Message, MessageHeader, OutputMessage, monotonic_now_ns};
use crate::plugin::{OutputBackend, PluginError};

/// A node's output backend for the duration of one firing, stamping origins.
pub struct OriginStamp<'a> {
    inner: &'a mut dyn OutputBackend,
    /// The firing's origin: the oldest input's; `None` for a source.
    origin_ns: Option<u64>,
}

impl<'a> OriginStamp<'a> {
    /// Wraps `inner` for a firing whose inputs' oldest origin is `origin_ns`
    /// (`None`: a source, whose messages start their own clock when sent).
    pub fn new(inner: &'a mut dyn OutputBackend, origin_ns: Option<u64>) -> Self {
        OriginStamp { inner, origin_ns }
    }
}

impl OutputBackend for OriginStamp<'_> {
    fn lend(
        &mut self,
        port: usize,
        shapes: Option<&[&[usize]]>,
        header: MessageHeader,
    ) -> Result<OutputMessage, PluginError> {
        self.inner.lend(port, shapes, header)
    }

    fn send(&mut self, port: usize, mut message: OutputMessage) -> Result<(), PluginError> {
        if message.origin_ns().is_none() {
            message.set_origin_ns(self.origin_ns.unwrap_or_else(monotonic_now_ns));
        }
        self.inner.send(port, message)
    }

    fn forward(&mut self, port: usize, message: &Message) -> Result<(), PluginError> {
        // A relayed message keeps its own origin (it is the input itself).
        self.inner.forward(port, message)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::message::{DType, MessageLayout, PooledBuffer, Storage};
    use std::sync::Arc;

    /// Keeps what was sent.
    #[derive(Default)]
    struct Capture(Vec<Option<u64>>);

    impl OutputBackend for Capture {
        fn lend(
            &mut self,
            _port: usize,
            _shapes: Option<&[&[usize]]>,
            header: MessageHeader,
        ) -> Result<OutputMessage, PluginError> {
            let layout = Arc::new(MessageLayout::new(&[("x", DType::F32, &[1])]));
            let n = layout.total_bytes();
            Ok(OutputMessage::new(
                header,
                layout,
                Storage::Pooled(PooledBuffer::unpooled(n)),
            ))
        }

        fn send(&mut self, _port: usize, message: OutputMessage) -> Result<(), PluginError> {
            self.0.push(message.origin_ns());
            Ok(())
        }

        fn forward(&mut self, _port: usize, message: &Message) -> Result<(), PluginError> {
            self.0.push(message.origin_ns());
            Ok(())
        }
    }

    #[test]
    fn consumers_inherit_the_firing_origin_and_forwards_keep_theirs() {
        let mut cap = Capture::default();
        let mut stamp = OriginStamp::new(&mut cap, Some(42));
        let out = stamp.lend(0, None, MessageHeader::default()).unwrap();
        stamp.send(0, out).unwrap();
        let mut relayed = stamp.lend(0, None, MessageHeader::default()).unwrap();
        relayed.set_origin_ns(7);
        let relayed = relayed.freeze();
        stamp.forward(0, &relayed).unwrap();
        assert_eq!(cap.0, vec![Some(42), Some(7)]);
    }

    #[test]
    fn sources_stamp_the_send_time() {
        let mut cap = Capture::default();
        let before = monotonic_now_ns();
        let mut stamp = OriginStamp::new(&mut cap, None);
        let out = stamp.lend(0, None, MessageHeader::default()).unwrap();
        stamp.send(0, out).unwrap();
        let after = monotonic_now_ns();
        let sent = cap.0[0].unwrap();
        assert!((before..=after).contains(&sent), "{before} {sent} {after}");
    }
}
