//! radarflow-core: the runtime under radarflow. It knows tensors, ports,
//! graphs and plugins, and nothing of radar: the message kinds and the domain
//! code the stages share live in `radarflow-kinds`, one layer up.
//!
//! - [`message`]: typed N-d tensors in one buffer, shared without copying.
//! - [`plugin`], [`params`], [`node`], [`registry`]: what a stage implements
//!   and how the runtime finds it.
//! - [`testing`]: running a stage on a few messages without a graph.
//! - [`stage`]: typed stages (`#[derive(Params)]`, `#[derive(Ports)]`) over
//!   the same [`Plugin`] interface.
//! - [`abi`]: the versioned C ABI for plugins in shared libraries.
//! - [`graph`]: the TOML graph file, its validation and diagnostics.
//! - [`executor`]: running a graph, one thread per node.
//! - [`output_path`]: proving at start that a node's output path is writable.
//! - [`retained_heap`]: keeping freed memory for reuse (no page faults per frame).

#![warn(missing_docs)]

// The derives name `::radarflow_core`; this lets core's own tests use them.
extern crate self as radarflow_core;

pub mod abi;
pub mod executor;
pub mod graph;
pub mod message;
pub mod node;
pub mod output_path;
pub mod params;
pub mod plugin;
pub mod registry;
pub mod retained_heap;
pub mod stage;
pub mod testing;

/// `#[derive(Params)]` and `#[derive(Ports)]`: see [`stage`].
pub use radarflow_derive::{Params, Ports};

pub use message::Message;
pub use node::{Node, PluginFactory, PluginOrigin};
pub use plugin::{
    Flow, Inputs, NodeContext, Outputs, Plugin, PluginDescriptor, PluginError, PortSpec,
};
pub use registry::PluginRegistry;

/// The `tracing` crate, for plugins to log with (`radarflow_core::tracing::info!`):
/// in a shared-library plugin its events reach the host's log through the
/// ABI, inside the node's span.
pub use tracing;

/// Everything a plugin author needs, in one import.
pub mod prelude {
    pub use crate::message::{
        DType, Dim, Element, FrameId, Message, MessageHeader, OutputMessage, PortSchema, Shape,
        TensorSchema,
    };
    pub use crate::params::{ParamKind, ParamSpec, ParamValue, Params};
    pub use crate::plugin::{
        Flow, Inputs, NodeContext, Outputs, Plugin, PluginDescriptor, PluginError, PortSchemas,
        PortSpec,
    };
    pub use crate::stage::{Port, PortSet, Stage, input_tensor, schemas};
    pub use radarflow_derive::{Params, Ports};
}
