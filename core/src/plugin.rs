//! The plugin interface: what a stage author implements.
//!
//! A stage is a type implementing [`Plugin`]. The same implementation runs
//! linked into the `radarflow` binary, loaded from a shared library built out of
//! tree (export it with [`crate::export_plugin!`]), or in a child process: the
//! runtime hides which, because a plugin only sees [`Inputs`] and [`Outputs`].
//!
//! ```
//! use radarflow_core::prelude::*;
//!
//! /// Multiplies every element of a 1-D tensor by `gain`.
//! struct Gain { gain: f32 }
//!
//! impl Plugin for Gain {
//!     fn descriptor() -> PluginDescriptor {
//!         let tensor = PortSchema::tensors(vec![TensorSchema::new("data", DType::F32, Shape::parse("[*]").unwrap())]);
//!         PluginDescriptor::new("gain", "Scales a tensor.")
//!             .param(ParamSpec::optional("gain", ParamKind::Float, ParamValue::Float(2.0), "factor"))
//!             .input(PortSpec::new("in", tensor.clone(), "values"))
//!             .output(PortSpec::new("out", tensor, "scaled values"))
//!     }
//!     fn output_schemas(_params: &Params, inputs: &PortSchemas) -> Result<PortSchemas, String> {
//!         // Same shape out as in.
//!         Ok(PortSchemas::from([("out".to_string(), inputs["in"].clone())]))
//!     }
//!     fn new(params: &Params, _ctx: &NodeContext) -> Result<Self, PluginError> {
//!         Ok(Gain { gain: params.f64("gain")? as f32 })
//!     }
//!     fn process(&mut self, inputs: &Inputs, outputs: &mut Outputs) -> Result<Flow, PluginError> {
//!         let x = inputs.require("in")?.tensor::<f32>("data")?;
//!         let mut out = outputs.lend_shaped("out", &[x.shape()])?;
//!         for (o, i) in out.tensor_mut::<f32>("data")?.data_mut().iter_mut().zip(x.data()) {
//!             *o = i * self.gain;
//!         }
//!         outputs.send("out", out)?;
//!         Ok(Flow::Continue)
//!     }
//! }
//! ```

use crate::message::{
    LayoutError, Message, MessageError, MessageHeader, OutputMessage, PortSchema,
};
use crate::params::{ParamError, ParamSpec, Params};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt;
use std::path::PathBuf;

/// Resolved schemas by port name.
pub type PortSchemas = BTreeMap<String, PortSchema>;

/// A named port with its schema and documentation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PortSpec {
    /// Port name, as used in `inputs = { name = "node/port" }`.
    pub name: String,
    /// What the port carries.
    pub schema: PortSchema,
    /// One line for `radarflow plugins NAME`.
    pub doc: String,
}

impl PortSpec {
    /// A port from its parts.
    pub fn new(name: &str, schema: PortSchema, doc: &str) -> PortSpec {
        PortSpec {
            name: name.to_string(),
            schema,
            doc: doc.to_string(),
        }
    }
}

/// Everything the runtime and users know about a plugin before creating it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PluginDescriptor {
    /// Registered name, used as `plugin = "name"` in graphs.
    pub name: String,
    /// Plugin version (its crate version, typically).
    pub version: String,
    /// One-line summary.
    pub summary: String,
    /// Longer documentation (Markdown).
    pub doc: String,
    /// Declared parameters.
    pub params: Vec<ParamSpec>,
    /// Input ports; a plugin without inputs is a source.
    pub inputs: Vec<PortSpec>,
    /// Output ports; a plugin without outputs is a sink.
    pub outputs: Vec<PortSpec>,
}

impl PluginDescriptor {
    /// A descriptor with a name and summary and nothing else yet.
    pub fn new(name: &str, summary: &str) -> PluginDescriptor {
        PluginDescriptor {
            name: name.to_string(),
            version: String::from("0.0.0"),
            summary: summary.to_string(),
            doc: String::new(),
            params: Vec::new(),
            inputs: Vec::new(),
            outputs: Vec::new(),
        }
    }

    /// Sets the version.
    pub fn version(mut self, version: &str) -> Self {
        self.version = version.to_string();
        self
    }

    /// Sets the long documentation.
    pub fn doc(mut self, doc: &str) -> Self {
        self.doc = doc.to_string();
        self
    }

    /// Adds a parameter.
    pub fn param(mut self, spec: ParamSpec) -> Self {
        self.params.push(spec);
        self
    }

    /// Adds an input port.
    pub fn input(mut self, port: PortSpec) -> Self {
        self.inputs.push(port);
        self
    }

    /// Adds an output port.
    pub fn output(mut self, port: PortSpec) -> Self {
        self.outputs.push(port);
        self
    }

    /// Whether this plugin has no inputs.
    pub fn is_source(&self) -> bool {
        self.inputs.is_empty()
    }

    /// The declared output schemas, by port name.
    pub fn declared_outputs(&self) -> PortSchemas {
        self.outputs
            .iter()
            .map(|p| (p.name.clone(), p.schema.clone()))
            .collect()
    }
}

/// What a node learns about its place in the graph when it is created.
#[derive(Clone, Debug, Default)]
pub struct NodeContext {
    /// The node's `id` in the graph.
    pub node_id: String,
    /// Folder of the graph file, against which relative paths in params resolve.
    pub graph_dir: PathBuf,
    /// Schemas of the connected inputs (producer side).
    pub input_schemas: PortSchemas,
    /// Resolved schemas of the outputs.
    pub output_schemas: PortSchemas,
}

impl NodeContext {
    /// Resolves a path given in a parameter against the graph's folder.
    pub fn resolve_path(&self, path: &str) -> PathBuf {
        let p = PathBuf::from(path);
        if p.is_absolute() {
            p
        } else {
            self.graph_dir.join(p)
        }
    }
}

/// What a node tells the runtime after a call to [`Plugin::process`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Flow {
    /// Keep going.
    Continue,
    /// This node has no more output (a finite source ran out, a sink has seen
    /// enough): its outputs close and end of stream flows downstream.
    EndOfStream,
}

/// An error raised by a plugin; it fails the node, naming it.
#[derive(Clone, Debug, PartialEq)]
pub struct PluginError {
    message: String,
    panicked: bool,
}

impl PluginError {
    /// An error with a message for the user.
    pub fn new(message: impl Into<String>) -> PluginError {
        PluginError {
            message: message.into(),
            panicked: false,
        }
    }

    /// The error of a plugin that panicked with `message` (caught at the
    /// boundary by the runtime).
    pub fn panicked(message: impl Into<String>) -> PluginError {
        PluginError {
            message: message.into(),
            panicked: true,
        }
    }

    /// The message.
    pub fn message(&self) -> &str {
        &self.message
    }

    /// Whether the plugin panicked (rather than returning an error).
    pub fn is_panic(&self) -> bool {
        self.panicked
    }
}

impl fmt::Display for PluginError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.panicked {
            write!(f, "panicked: {}", self.message)
        } else {
            f.write_str(&self.message)
        }
    }
}

impl std::error::Error for PluginError {}

impl From<ParamError> for PluginError {
    fn from(e: ParamError) -> Self {
        PluginError::new(e.0)
    }
}

impl From<MessageError> for PluginError {
    fn from(e: MessageError) -> Self {
        PluginError::new(e.to_string())
    }
}

impl From<LayoutError> for PluginError {
    fn from(e: LayoutError) -> Self {
        PluginError::new(e.to_string())
    }
}

impl From<std::io::Error> for PluginError {
    fn from(e: std::io::Error) -> Self {
        PluginError::new(e.to_string())
    }
}

impl From<String> for PluginError {
    fn from(message: String) -> Self {
        PluginError::new(message)
    }
}

impl From<&str> for PluginError {
    fn from(message: &str) -> Self {
        PluginError::new(message)
    }
}

/// A pipeline stage. Implement this, then register it with
/// [`crate::PluginRegistry::register`] or export it with
/// [`crate::export_plugin!`].
pub trait Plugin: Send + Sized + 'static {
    /// Name, docs, parameters and ports. Called without an instance.
    fn descriptor() -> PluginDescriptor;

    /// Concrete output schemas for the given (checked) params and the schemas
    /// of the connected inputs. Called when the graph loads, before any node is
    /// created, so that shapes are checked end to end. The default returns the
    /// declared output schemas.
    fn output_schemas(params: &Params, inputs: &PortSchemas) -> Result<PortSchemas, String> {
        let _ = (params, inputs);
        Ok(Self::descriptor().declared_outputs())
    }

    /// Creates the node from its checked params (defaults filled in).
    fn new(params: &Params, ctx: &NodeContext) -> Result<Self, PluginError>;

    /// Called once on the node's thread before the first `process`.
    fn start(&mut self) -> Result<(), PluginError> {
        Ok(())
    }

    /// Turns one set of inputs into outputs. Sources (no inputs) are called
    /// once per tick.
    fn process(&mut self, inputs: &Inputs, outputs: &mut Outputs) -> Result<Flow, PluginError>;

    /// Called once after the last `process`, also after end of stream.
    fn stop(&mut self) -> Result<(), PluginError> {
        Ok(())
    }

    /// For finite sources: how many frames they will produce (for progress).
    fn expected_frames(&self) -> Option<u64> {
        None
    }
}

/// What names a port for [`Inputs`] and [`Outputs`]: its name as a string,
/// or a typed [`crate::stage::Port`] handle (which also knows its position).
pub trait PortId {
    /// The port's name.
    fn port_name(&self) -> &str;
    /// Its position in `names` (the ports of one side, in their order).
    fn position_in(&self, names: &[String]) -> Option<usize> {
        let name = self.port_name();
        names.iter().position(|n| n == name)
    }
}

impl PortId for str {
    fn port_name(&self) -> &str {
        self
    }
}

impl PortId for String {
    fn port_name(&self) -> &str {
        self
    }
}

impl PortId for crate::stage::Port {
    fn port_name(&self) -> &str {
        self.name()
    }
    fn position_in(&self, names: &[String]) -> Option<usize> {
        // Outputs are in declared order, so the index is right; inputs are
        // the connected ones only, so the name decides when it is not.
        match names.get(self.index()) {
            Some(n) if n == self.name() => Some(self.index()),
            _ => names.iter().position(|n| n == self.name()),
        }
    }
}

impl<T: PortId + ?Sized> PortId for &T {
    fn port_name(&self) -> &str {
        (**self).port_name()
    }
    fn position_in(&self, names: &[String]) -> Option<usize> {
        (**self).position_in(names)
    }
}

/// The inputs of one firing: one message per connected port (or `None` for an
/// unconnected or not yet filled port under `latest` synchronisation).
pub struct Inputs<'a> {
    names: &'a [String],
    messages: &'a [Option<Message>],
}

impl<'a> Inputs<'a> {
    /// Inputs from parallel slices of port names and messages.
    pub fn new(names: &'a [String], messages: &'a [Option<Message>]) -> Inputs<'a> {
        Inputs { names, messages }
    }

    /// No inputs (what a source sees).
    pub fn empty() -> Inputs<'static> {
        Inputs {
            names: &[],
            messages: &[],
        }
    }

    /// The message on `port` (a name or a [`crate::stage::Port`]), if there is one.
    pub fn get(&self, port: impl PortId) -> Option<&'a Message> {
        let i = port.position_in(self.names)?;
        self.messages[i].as_ref()
    }

    /// The message on `port`, or an error naming the port.
    pub fn require(&self, port: impl PortId) -> Result<&'a Message, PluginError> {
        self.get(&port)
            .ok_or_else(|| PluginError::new(format!("no message on input `{}`", port.port_name())))
    }

    /// Port names with their messages, in declaration order.
    pub fn iter(&self) -> impl Iterator<Item = (&'a str, Option<&'a Message>)> + '_ {
        self.names
            .iter()
            .zip(self.messages)
            .map(|(n, m)| (n.as_str(), m.as_ref()))
    }

    /// The first present message (for stamping outputs).
    pub fn first(&self) -> Option<&'a Message> {
        self.messages.iter().flatten().next()
    }
}

/// Where a node's outputs go: implemented by each transport (threads, the
/// plugin ABI, shared memory). Plugins use [`Outputs`], not this.
pub trait OutputBackend {
    /// Lends a buffer for port `port` (index into the descriptor's outputs),
    /// laid out from the resolved schema, or with explicit shapes.
    fn lend(
        &mut self,
        port: usize,
        shapes: Option<&[&[usize]]>,
        header: MessageHeader,
    ) -> Result<OutputMessage, PluginError>;
    /// Publishes a filled buffer on `port`.
    fn send(&mut self, port: usize, message: OutputMessage) -> Result<(), PluginError>;
    /// Publishes an existing message unchanged on `port` (a zero-copy relay).
    fn forward(&mut self, port: usize, message: &Message) -> Result<(), PluginError>;
}

/// A node's outputs during one call to [`Plugin::process`].
pub struct Outputs<'a> {
    names: &'a [String],
    backend: &'a mut dyn OutputBackend,
    header: MessageHeader,
}

impl<'a> Outputs<'a> {
    /// Outputs over a backend; `header` is the default header of lent buffers
    /// (the triggering input's, or the source tick's).
    pub fn new(
        names: &'a [String],
        backend: &'a mut dyn OutputBackend,
        header: MessageHeader,
    ) -> Outputs<'a> {
        Outputs {
            names,
            backend,
            header,
        }
    }

    fn index(&self, port: &impl PortId) -> Result<usize, PluginError> {
        port.position_in(self.names).ok_or_else(|| {
            PluginError::new(format!(
                "no output port `{}` (the plugin declares: {})",
                port.port_name(),
                self.names.join(", ")
            ))
        })
    }

    /// The header lent buffers start with.
    pub fn default_header(&self) -> MessageHeader {
        self.header
    }

    /// Lends a buffer for `port` laid out from its resolved (fixed) schema.
    pub fn lend(&mut self, port: impl PortId) -> Result<OutputMessage, PluginError> {
        let i = self.index(&port)?;
        self.backend.lend(i, None, self.header)
    }

    /// Lends a buffer for `port` with explicit shapes, one per tensor of the
    /// schema in order (for outputs whose size is known only now).
    pub fn lend_shaped(
        &mut self,
        port: impl PortId,
        shapes: &[&[usize]],
    ) -> Result<OutputMessage, PluginError> {
        let i = self.index(&port)?;
        self.backend.lend(i, Some(shapes), self.header)
    }

    /// Sends a filled buffer.
    pub fn send(&mut self, port: impl PortId, message: OutputMessage) -> Result<(), PluginError> {
        let i = self.index(&port)?;
        self.backend.send(i, message)
    }

    /// Sends an input message on unchanged, without copying it.
    pub fn forward(&mut self, port: impl PortId, message: &Message) -> Result<(), PluginError> {
        let i = self.index(&port)?;
        self.backend.forward(i, message)
    }
}
