//! The validated, resolved graph that the executor runs.
//!
//! Produced by [`crate::graph::load_graph`] (from a TOML file) after every check
//! has passed; nothing here can be inconsistent: every input names an existing
//! node and port with a compatible schema, the graph is acyclic, and every
//! node's params are checked against its plugin's declaration.

use crate::node::PluginFactory;
use crate::params::Params;
use crate::plugin::PortSchemas;
use std::path::PathBuf;
use std::sync::Arc;

/// How nodes are placed in processes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RuntimeMode {
    /// Every node is a thread of this process.
    Threads,
    /// Every node is its own process (shared-memory transport).
    Processes,
}

/// What happens when a queue is full.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum QueuePolicy {
    /// The producer waits: nothing is lost (backpressure).
    Block,
    /// The oldest queued message is dropped and counted (freshness first).
    DropOldest,
}

/// Queue of one edge, on the consumer side.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct QueueConfig {
    /// Messages the queue holds.
    pub depth: usize,
    /// Full-queue behaviour.
    pub policy: QueuePolicy,
    /// Across processes: the consumer busy-polls shared memory instead of
    /// sleeping until an event wakes it (lowest latency, one core busy).
    pub spin: bool,
}

impl Default for QueueConfig {
    fn default() -> Self {
        QueueConfig {
            depth: 4,
            policy: QueuePolicy::Block,
            spin: false,
        }
    }
}

/// How a node with several inputs decides when to fire.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SyncPolicy {
    /// Fire when every input has a message with the same key; unmatched older
    /// messages are dropped and counted.
    Exact(SyncKey),
    /// Fire on every new message once every input has had one, with the latest
    /// message of each other input.
    Latest,
}

/// What `exact` synchronisation matches on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SyncKey {
    /// Header sequence numbers.
    Sequence,
    /// Header timestamps.
    Timestamp,
}

/// Restart behaviour of a node that fails.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RestartPolicy {
    /// A failure fails the run (after a clean shutdown of the rest).
    Never,
    /// Recreate the node up to `max_restarts` times, waiting `backoff_ms` before each,
    /// doubled for each failure in a row (see [`restart_delay_ms`]).
    OnFailure {
        /// Restarts allowed before the failure fails the run.
        max_restarts: u32,
        /// Initial wait before a restart.
        backoff_ms: u64,
    },
}

/// Longest wait before a restart, milliseconds (unless `backoff_ms` itself is longer):
/// a node that keeps failing is retried every 30 s, not after hours.
pub const MAX_RESTART_BACKOFF_MS: u64 = 30_000;

/// An instance that ran this long, milliseconds, was healthy: its failure starts the
/// doubling of the restart delay again from `backoff_ms`.
pub const RESTART_HEALTHY_MS: u64 = 10_000;

/// The wait before restarting a node after `failures_in_a_row` failures (1 for the first
/// of a series): `backoff_ms` doubled for each failure after the first, at most
/// [`MAX_RESTART_BACKOFF_MS`] (or `backoff_ms`, if longer). A failure of an instance that
/// ran [`RESTART_HEALTHY_MS`] or longer counts as the first of a new series, so a robot
/// running for hours with a rare crash keeps coming back within `backoff_ms`.
pub fn restart_delay_ms(backoff_ms: u64, failures_in_a_row: u32) -> u64 {
    let doublings = failures_in_a_row.saturating_sub(1).min(32);
    backoff_ms
        .saturating_mul(1u64 << doublings)
        .min(backoff_ms.max(MAX_RESTART_BACKOFF_MS))
}

/// Where a source fires.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SourceRate {
    /// As fast as downstream accepts.
    Unlimited,
    /// At this many frames per second.
    Hz(f64),
}

/// Where in the graph file something was written: for messages at run time.
#[derive(Clone, Debug, PartialEq, Eq, Default)]
pub struct SourceLocation {
    /// Graph file.
    pub file: PathBuf,
    /// 1-based line.
    pub line: usize,
    /// 1-based column.
    pub column: usize,
}

impl std::fmt::Display for SourceLocation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}:{}:{}", self.file.display(), self.line, self.column)
    }
}

/// One connected input of a node.
#[derive(Clone, Debug)]
pub struct Edge {
    /// Consumer port name (the key in `inputs`).
    pub port: String,
    /// Index of the producing node in [`Graph::nodes`].
    pub from_node: usize,
    /// Producer port name.
    pub from_port: String,
    /// Queue on this edge.
    pub queue: QueueConfig,
    /// Longest silence on this input (while its stream is open) before it is
    /// counted and logged as a timeout, milliseconds.
    pub timeout_ms: Option<u64>,
}

/// A node, resolved.
#[derive(Clone)]
pub struct GraphNode {
    /// Unique id from the graph file.
    pub id: String,
    /// The `plugin =` value as written.
    pub plugin_ref: String,
    /// The plugin that makes this node.
    pub factory: Arc<dyn PluginFactory>,
    /// Checked params, defaults filled in.
    pub params: Params,
    /// Connected inputs, in the plugin's declared input order (unconnected
    /// optional inputs are absent).
    pub inputs: Vec<Edge>,
    /// Schemas of the connected inputs (producer side), by consumer port.
    pub input_schemas: PortSchemas,
    /// Resolved output schemas, by port.
    pub output_schemas: PortSchemas,
    /// Source rate (only meaningful for sources).
    pub rate: SourceRate,
    /// Multi-input synchronisation.
    pub sync: SyncPolicy,
    /// Restart behaviour.
    pub restart: RestartPolicy,
    /// Whether this node runs in its own process (process isolation).
    pub isolate: bool,
    /// Deadline of `process` calls and the watchdog.
    pub deadline: super::NodeDeadline,
    /// Where the node's table starts in the graph file.
    pub location: SourceLocation,
}

impl std::fmt::Debug for GraphNode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GraphNode")
            .field("id", &self.id)
            .field("plugin", &self.plugin_ref)
            .field("params", &self.params)
            .field("inputs", &self.inputs)
            .finish()
    }
}

/// The `[runtime]` table.
#[derive(Clone, Debug)]
pub struct RuntimeConfig {
    /// Threads or processes.
    pub mode: RuntimeMode,
    /// Extra plugin folders (resolved against the graph's folder).
    pub plugin_path: Vec<PathBuf>,
    /// Log filter (`info`, `debug`, `radarflow=trace`...).
    pub log_level: String,
    /// Most shared memory the edges between processes may take, in bytes.
    pub shm_budget: Option<u64>,
    /// Default watchdog of every node, milliseconds (0: off).
    pub watchdog_ms: u64,
    /// Most memory the queues of the edges inside this process (threads
    /// mode; in a mixed run, the edges between two threads) may take, in
    /// bytes; `None`: [`DEFAULT_MEMORY_BUDGET`].
    pub memory_budget: Option<u64>,
    /// `[runtime] record`: the MCAP file to record the run to (resolved
    /// against the graph's folder), if any. `radarflow run --record`
    /// overrides it. Threads mode only, for now.
    pub record: Option<PathBuf>,
    /// `[runtime] record_ports`: the output ports to record, as
    /// `node/port` (each checked to exist when the graph loads); empty:
    /// every output port of every node.
    pub record_ports: Vec<String>,
}

/// Default of `[runtime] memory_budget`: 4 GiB. A fixed figure rather than a
/// share of this machine's memory, so that `radarflow check` gives the same
/// answer on a workstation and on the robot; a graph that needs more says so
/// with `memory_budget`.
pub const DEFAULT_MEMORY_BUDGET: u64 = 4 << 30;

impl RuntimeConfig {
    /// The memory budget in force: as written, or the default.
    pub fn memory_budget(&self) -> u64 {
        self.memory_budget.unwrap_or(DEFAULT_MEMORY_BUDGET)
    }
}

impl Default for RuntimeConfig {
    fn default() -> Self {
        RuntimeConfig {
            mode: RuntimeMode::Threads,
            plugin_path: Vec::new(),
            log_level: String::from("info"),
            shm_budget: None,
            memory_budget: None,
            watchdog_ms: super::DEFAULT_WATCHDOG_MS,
            record: None,
            record_ports: Vec::new(),
        }
    }
}

/// A validated graph.
#[derive(Clone, Debug)]
pub struct Graph {
    /// `[graph] name`.
    pub name: String,
    /// `[graph] description`.
    pub description: String,
    /// The file it was loaded from (empty for graphs built in code).
    pub file: PathBuf,
    /// `[runtime]`.
    pub runtime: RuntimeConfig,
    /// Nodes in file order.
    pub nodes: Vec<GraphNode>,
    /// Node indices in a topological order (producers before consumers).
    pub topo_order: Vec<usize>,
}

impl Graph {
    /// The node with id `id`.
    pub fn node(&self, id: &str) -> Option<&GraphNode> {
        self.nodes.iter().find(|n| n.id == id)
    }

    /// Whether node `i` runs in a process of its own.
    pub fn is_isolated(&self, i: usize) -> bool {
        self.runtime.mode == RuntimeMode::Processes || self.nodes[i].isolate
    }

    /// The watchdog time of node `i`, `None` when off (see
    /// [`super::NodeDeadline::watchdog`]).
    pub fn watchdog(&self, i: usize) -> Option<std::time::Duration> {
        self.nodes[i].deadline.watchdog(self.runtime.watchdog_ms)
    }

    /// Folder of the graph file, for resolving relative paths.
    pub fn dir(&self) -> PathBuf {
        self.file
            .parent()
            .map(|p| p.to_path_buf())
            .unwrap_or_default()
    }
}

#[cfg(test)]
mod restart_delay_tests {
    use super::*;

    #[test]
    fn the_restart_delay_doubles_in_a_series_and_is_capped() {
        assert_eq!(restart_delay_ms(100, 1), 100);
        assert_eq!(restart_delay_ms(100, 2), 200);
        assert_eq!(restart_delay_ms(100, 4), 800);
        // The soak's 14th kill in a row waited 819 s before this cap.
        assert_eq!(restart_delay_ms(100, 14), MAX_RESTART_BACKOFF_MS);
        assert_eq!(restart_delay_ms(100, u32::MAX), MAX_RESTART_BACKOFF_MS);
        assert_eq!(
            restart_delay_ms(60_000, 3),
            60_000,
            "a longer backoff_ms is kept"
        );
        assert_eq!(restart_delay_ms(0, 9), 0);
    }
}
