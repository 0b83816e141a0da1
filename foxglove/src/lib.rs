//! radarflow's messages in Foxglove: [`convert`] turns each kind that has a
//! Foxglove schema (see `radarflow_kinds::mapping`) into the SDK's message
//! types, and [`live`] serves them over the Foxglove WebSocket protocol, so a
//! running graph can be watched in the Foxglove app (3D view of depth points,
//! detections, poses and planes; images of the depth).
//!
//! The live view never slows the graph: messages go through a bounded queue
//! to a worker thread that converts and publishes them; what does not fit is
//! dropped and counted, and a channel without a connected viewer costs a
//! queue push and nothing else (no conversion).

#![warn(missing_docs)]

pub mod convert;
pub mod live;
pub mod tap;

pub use convert::{ChannelSpec, Converted, Converter, Encoded, channels_of, convert};
pub use live::{LiveError, LiveStats, LiveView};
pub use tap::LiveTap;
