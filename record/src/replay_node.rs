//! Replay as a source: a node of a loaded graph replaced by what a
//! recording holds of its output ports, the rest of the graph live.
//!
//! [`replace_nodes`] swaps the named nodes' plugins for a
//! [`ReplayFactory`]: its descriptor has exactly the node's output ports
//! with their resolved schemas (each checked against the recorded one), no
//! inputs and no params; the node keeps its id, and its consumers their
//! edges. Each firing of the replaying node emits the next recorded
//! **frame**: the node's recorded messages with the same header sequence,
//! in the order they were recorded, each on its port with its header
//! (sequence, stamp, frame id) as recorded and its buffer byte for byte
//! (copied once, from the decompressed chunk into the runtime's aligned
//! buffer of the port); after the last frame, end of stream.
//!
//! Pacing ([`Pacing`]) follows the recorded stamps at real time (scaled by
//! a speed), or none: as fast as downstream takes. The node waits inside
//! its `process` call, so its watchdog is turned off (a long gap in the
//! recording is not a hang) and it polls the run's stop signal while it
//! waits, so Ctrl-C is not held up.

use crate::format::Decoded;
use crate::replay::{Messages, Recording, ReplayError};
use radarflow_core::executor::run_stop_requested;
use radarflow_core::graph::{Graph, NodeDeadline, RestartPolicy, SourceRate};
use radarflow_core::message::{MessageLayout, OutputMessage, PooledBuffer, PortSchema, Storage};
use radarflow_core::node::{Node, PluginFactory, PluginOrigin, guard};
use radarflow_core::params::Params;
use radarflow_core::plugin::{
    Flow, Inputs, NodeContext, Outputs, PluginDescriptor, PluginError, PortSchemas, PortSpec,
};
use std::fmt;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// The plugin name a replaced node reports.
pub const REPLAY_PLUGIN: &str = "replay";

/// Longest single sleep of a paced replay: the stop signal is asked at
/// least this often while it waits.
const PACE_SLICE: Duration = Duration::from_millis(20);

/// How fast a replay emits its frames.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Pacing {
    /// Frame k is emitted `(stamp_k - stamp_0) / speed` after the first
    /// (1.0: real time, 2.0: twice as fast); a frame stamped earlier than
    /// the first goes at once.
    Recorded {
        /// Factor over real time, > 0.
        speed: f64,
    },
    /// As fast as downstream takes (no waits).
    Fast,
}

/// Why nodes of a graph cannot be replaced by a recording.
#[derive(Debug)]
pub enum ReplaceError {
    /// No node of the graph has this id.
    UnknownNode {
        /// As given.
        node: String,
        /// The graph's node ids.
        nodes: Vec<String>,
    },
    /// The node has no output ports: nothing of it to replay.
    NoOutputs {
        /// The node.
        node: String,
    },
    /// The graph has no source to replace by default.
    NoSources,
    /// A port of the node cannot be replayed from the recording (missing
    /// channel, another schema, not a radarflow channel).
    Port {
        /// The node.
        node: String,
        /// The port.
        port: String,
        /// Why.
        source: Box<ReplayError>,
    },
}

impl fmt::Display for ReplaceError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ReplaceError::UnknownNode { node, nodes } => write!(
                f,
                "--replace {node}: no such node; the graph's nodes are: {}",
                nodes.join(", ")
            ),
            ReplaceError::NoOutputs { node } => write!(
                f,
                "cannot replay node `{node}`: it has no output ports"
            ),
            ReplaceError::NoSources => {
                f.write_str("the graph has no source (node without inputs) to replay; name the nodes with --replace")
            }
            ReplaceError::Port { node, port, .. } => {
                write!(f, "replaying node `{node}` (its output `{port}`)")
            }
        }
    }
}

impl std::error::Error for ReplaceError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            ReplaceError::Port { source, .. } => Some(source.as_ref()),
            _ => None,
        }
    }
}

/// Replaces nodes of `graph` by what `recording` holds of their output
/// ports (see the module's docs): the nodes named in `nodes`, or every
/// source (node without inputs) when `nodes` is empty. Every output port of
/// each must have been recorded, with the schema the graph resolves for it.
/// Returns the ids replaced, in graph order. Nothing changes on an error.
pub fn replace_nodes(
    graph: &mut Graph,
    recording: &Arc<Recording>,
    nodes: &[String],
    pacing: Pacing,
) -> Result<Vec<String>, ReplaceError> {
    let ids: Vec<String> = graph.nodes.iter().map(|n| n.id.clone()).collect();
    let chosen: Vec<usize> = if nodes.is_empty() {
        let sources: Vec<usize> = (0..graph.nodes.len())
            .filter(|&i| graph.nodes[i].inputs.is_empty())
            .collect();
        if sources.is_empty() {
            return Err(ReplaceError::NoSources);
        }
        sources
    } else {
        let mut chosen = Vec::new();
        for name in nodes {
            let i =
                ids.iter()
                    .position(|id| id == name)
                    .ok_or_else(|| ReplaceError::UnknownNode {
                        node: name.clone(),
                        nodes: ids.clone(),
                    })?;
            if !chosen.contains(&i) {
                chosen.push(i);
            }
        }
        chosen.sort_unstable();
        chosen
    };
    // Check everything before changing anything.
    let mut factories = Vec::new();
    for &i in &chosen {
        let node = &graph.nodes[i];
        let desc = node.factory.descriptor();
        if desc.outputs.is_empty() {
            return Err(ReplaceError::NoOutputs {
                node: node.id.clone(),
            });
        }
        let mut ports = Vec::new();
        let mut expected = 0u64;
        for p in &desc.outputs {
            let schema = node
                .output_schemas
                .get(&p.name)
                .cloned()
                .unwrap_or_else(|| p.schema.clone());
            let channel = recording
                .check_port(&node.id, &p.name, &schema)
                .map_err(|source| ReplaceError::Port {
                    node: node.id.clone(),
                    port: p.name.clone(),
                    source: Box::new(source),
                })?;
            expected = expected.max(channel.messages);
            ports.push(PortSpec::new(
                &p.name,
                schema,
                &format!("`{}/{}` as recorded", node.id, p.name),
            ));
        }
        factories.push(Arc::new(ReplayFactory::new(
            recording.clone(),
            &node.id,
            ports,
            pacing,
            expected,
        )));
    }
    for (&i, factory) in chosen.iter().zip(factories) {
        let node = &mut graph.nodes[i];
        node.output_schemas = factory.descriptor.declared_outputs();
        node.factory = factory;
        node.plugin_ref = REPLAY_PLUGIN.to_string();
        node.params = Params::default();
        node.inputs.clear();
        node.input_schemas.clear();
        node.rate = SourceRate::Unlimited;
        // A fresh instance would start the file over: no restarts. Its
        // waits are pacing, not hangs: no watchdog, no deadline.
        node.restart = RestartPolicy::Never;
        node.deadline = NodeDeadline {
            watchdog_ms: Some(0),
            ..NodeDeadline::default()
        };
    }
    Ok(chosen.into_iter().map(|i| ids[i].clone()).collect())
}

/// Makes the replaying node of one replaced node (see the module's docs).
pub struct ReplayFactory {
    recording: Arc<Recording>,
    node: String,
    descriptor: PluginDescriptor,
    pacing: Pacing,
    expected: u64,
}

impl ReplayFactory {
    /// The factory replaying `ports` (the node's output ports in order,
    /// with their resolved schemas) of node `node` from `recording`;
    /// `expected`: frames for the progress bar (the most messages on one
    /// of its channels).
    pub fn new(
        recording: Arc<Recording>,
        node: &str,
        ports: Vec<PortSpec>,
        pacing: Pacing,
        expected: u64,
    ) -> ReplayFactory {
        let mut descriptor = PluginDescriptor::new(
            REPLAY_PLUGIN,
            &format!(
                "Replays node `{node}` from the recording {}.",
                recording.path().display()
            ),
        )
        .version(env!("CARGO_PKG_VERSION"));
        descriptor.outputs = ports;
        ReplayFactory {
            recording,
            node: node.to_string(),
            descriptor,
            pacing,
            expected,
        }
    }
}

impl PluginFactory for ReplayFactory {
    fn descriptor(&self) -> &PluginDescriptor {
        &self.descriptor
    }

    fn origin(&self) -> PluginOrigin {
        PluginOrigin::Builtin
    }

    fn output_schemas(&self, _: &Params, _: &PortSchemas) -> Result<PortSchemas, String> {
        Ok(self.descriptor.declared_outputs())
    }

    fn create(&self, _: &Params, _: &NodeContext) -> Result<Box<dyn Node>, PluginError> {
        let topics: Vec<String> = self
            .descriptor
            .outputs
            .iter()
            .map(|p| format!("{}/{}", self.node, p.name))
            .collect();
        let messages = self
            .recording
            .messages(&topics)
            .map_err(|e| PluginError::new(error_chain(&e)))?;
        Ok(Box::new(ReplayNode {
            messages,
            topics,
            names: self
                .descriptor
                .outputs
                .iter()
                .map(|p| p.name.clone())
                .collect(),
            schemas: self
                .descriptor
                .outputs
                .iter()
                .map(|p| p.schema.clone())
                .collect(),
            carry: None,
            pacing: self.pacing,
            clock: None,
            expected: self.expected,
        }))
    }
}

/// An error and its sources, `: `-joined.
fn error_chain(e: &dyn std::error::Error) -> String {
    let mut text = e.to_string();
    let mut source = e.source();
    while let Some(s) = source {
        text.push_str(&format!(": {s}"));
        source = s.source();
    }
    text
}

/// The running replay of one node.
struct ReplayNode {
    messages: Messages,
    /// Per output port (in order), its topic.
    topics: Vec<String>,
    /// Per output port, its name.
    names: Vec<String>,
    /// Per output port, its schema.
    schemas: Vec<PortSchema>,
    /// The first message of the next frame, read at the end of the last
    /// firing: its port and the filled buffer.
    carry: Option<(usize, OutputMessage)>,
    pacing: Pacing,
    /// When the first frame went out, and its stamp.
    clock: Option<(Instant, u64)>,
    expected: u64,
}

impl ReplayNode {
    /// Waits until the frame stamped `stamp_ns` is due; `false` when the
    /// run was asked to stop meanwhile.
    fn pace(&mut self, stamp_ns: u64) -> bool {
        let Pacing::Recorded { speed } = self.pacing else {
            return true;
        };
        let Some((t0, first)) = self.clock else {
            self.clock = Some((Instant::now(), stamp_ns));
            return true;
        };
        let after = stamp_ns.saturating_sub(first) as f64 / 1e9 / speed;
        let due = t0 + Duration::try_from_secs_f64(after).unwrap_or(Duration::MAX / 4);
        loop {
            let now = Instant::now();
            if now >= due {
                return true;
            }
            if run_stop_requested() {
                return false;
            }
            std::thread::sleep((due - now).min(PACE_SLICE));
        }
    }

    fn fire(&mut self, outputs: &mut Outputs) -> Result<Flow, PluginError> {
        let mut frame = None;
        if let Some((port, m)) = self.carry.take() {
            if !self.pace(m.header().stamp_ns) {
                return Ok(Flow::Continue); // the run stops before the next firing
            }
            frame = Some(m.header().sequence);
            outputs.send(self.names[port].as_str(), m)?;
        }
        loop {
            let (topics, names, schemas) = (&self.topics, &self.names, &self.schemas);
            let next = self
                .messages
                .next_with(|i, d| {
                    fill(outputs, &names[i], &topics[i], &schemas[i], &d).map(|m| (i, m))
                })
                .map_err(|e| PluginError::new(error_chain(&e)))?;
            let Some(filled) = next else {
                return Ok(Flow::EndOfStream);
            };
            let (port, m) = filled?;
            let sequence = m.header().sequence;
            match frame {
                Some(f) if f != sequence => {
                    self.carry = Some((port, m));
                    return Ok(Flow::Continue);
                }
                Some(_) => {}
                None => {
                    if !self.pace(m.header().stamp_ns) {
                        return Ok(Flow::Continue);
                    }
                    frame = Some(sequence);
                }
            }
            outputs.send(self.names[port].as_str(), m)?;
        }
    }
}

/// A buffer of output `port` filled with the recorded message `d`: lent
/// from the port with the recorded shapes when its tensors are the
/// schema's, in order (the usual case), else laid out from the record; the
/// layout must come out as recorded, then the buffer is copied whole.
fn fill(
    outputs: &mut Outputs,
    port: &str,
    topic: &str,
    schema: &PortSchema,
    d: &Decoded<'_>,
) -> Result<OutputMessage, PluginError> {
    let as_schema = schema.tensors.as_ref().is_some_and(|ts| {
        ts.len() == d.tensors.len()
            && ts
                .iter()
                .zip(&d.tensors)
                .all(|(s, t)| s.name == t.name && s.dtype == t.dtype)
    });
    let mut m = if as_schema {
        let shapes: Vec<&[usize]> = d.tensors.iter().map(|t| t.shape.as_slice()).collect();
        outputs
            .lend_shaped(port, &shapes)
            .map_err(|e| PluginError::new(format!("replaying `{topic}`: {e}")))?
    } else {
        let parts: Vec<(&str, _, &[usize])> = d
            .tensors
            .iter()
            .map(|t| (t.name.as_str(), t.dtype, t.shape.as_slice()))
            .collect();
        let layout = MessageLayout::try_new(&parts)
            .map_err(|e| PluginError::new(format!("replaying `{topic}`: {e}")))?;
        let total = layout.total_bytes();
        OutputMessage::new(
            d.header,
            Arc::new(layout),
            Storage::Pooled(PooledBuffer::unpooled(total)),
        )
    };
    let same = m.layout().total_bytes() == d.buffer.len()
        && m.layout().tensors().len() == d.tensors.len()
        && m.layout().tensors().iter().zip(&d.tensors).all(|(l, t)| {
            (l.name.as_str(), l.dtype, &l.shape, l.offset, l.len)
                == (t.name.as_str(), t.dtype, &t.shape, t.offset, t.len)
        });
    if !same {
        return Err(PluginError::new(format!(
            "replaying `{topic}`: a recorded message (sequence {}) is not laid out as this runtime lays out its tensors",
            d.header.sequence
        )));
    }
    m.bytes_mut()?.copy_from_slice(d.buffer);
    *m.header_mut() = d.header;
    Ok(m)
}

impl Node for ReplayNode {
    fn start(&mut self) -> Result<(), PluginError> {
        Ok(())
    }

    fn process(&mut self, _inputs: &Inputs, outputs: &mut Outputs) -> Result<Flow, PluginError> {
        guard(|| self.fire(outputs))
    }

    fn stop(&mut self) -> Result<(), PluginError> {
        Ok(())
    }

    fn expected_frames(&self) -> Option<u64> {
        (self.expected > 0).then_some(self.expected)
    }
}
