//! The fixed header every message carries.

use std::fmt;

/// Longest frame id a header can hold, in bytes.
pub const FRAME_ID_CAPACITY: usize = 32;

/// Name of the coordinate frame a message is expressed in (`"cascade"`, `"base"`).
///
/// Stored inline in a fixed 32-byte array so that a header is plain old data
/// and can sit in shared memory or cross the plugin ABI unchanged.
#[derive(Clone, Copy, PartialEq, Eq, Hash, Default)]
#[repr(C)]
pub struct FrameId {
    bytes: [u8; FRAME_ID_CAPACITY],
}

impl FrameId {
    /// A frame id from a name; `None` if it is longer than
    /// [`FRAME_ID_CAPACITY`] bytes or holds a NUL byte.
    pub fn new(name: &str) -> Option<FrameId> {
        if name.len() > FRAME_ID_CAPACITY || name.as_bytes().contains(&0) {
            return None;
        }
        let mut bytes = [0u8; FRAME_ID_CAPACITY];
        bytes[..name.len()].copy_from_slice(name.as_bytes());
        Some(FrameId { bytes })
    }

    /// The name, or `""` for an unset frame.
    pub fn as_str(&self) -> &str {
        let end = self
            .bytes
            .iter()
            .position(|&b| b == 0)
            .unwrap_or(FRAME_ID_CAPACITY);
        // A FrameId is only built from a &str cut at a NUL-free boundary, or
        // read back from such bytes; fall back to "" rather than panic.
        std::str::from_utf8(&self.bytes[..end]).unwrap_or("")
    }
}

impl fmt::Debug for FrameId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:?}", self.as_str())
    }
}

impl fmt::Display for FrameId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Sequence number, timestamp and frame of a message.
///
/// `sequence` counts messages of one stream from 0; a gap means messages were
/// dropped. `stamp_ns` is the acquisition time in nanoseconds (sensor clock or
/// Unix time), carried unchanged through processing stages so that outputs can
/// be matched with their inputs.
///
/// The end-to-end origin time (when the source sent the frame, on the
/// monotonic clock) is deliberately not here: plugins overwrite headers
/// wholesale, so the runtime keeps it beside the header
/// ([`Message::origin_ns`](crate::message::Message::origin_ns)) and across
/// processes in the shared-memory sample header.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
#[repr(C)]
pub struct MessageHeader {
    /// Position in the stream, from 0.
    pub sequence: u64,
    /// Acquisition time, nanoseconds.
    pub stamp_ns: u64,
    /// Coordinate frame of the data.
    pub frame_id: FrameId,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_ids_hold_up_to_capacity() {
        assert_eq!(FrameId::new("cascade").unwrap().as_str(), "cascade");
        assert!(FrameId::new(&"x".repeat(33)).is_none());
        assert!(FrameId::new("a\0b").is_none());
        assert_eq!(FrameId::default().as_str(), "");
    }
}
