//! Running a graph in threads mode: one thread per node, a bounded crossbeam
//! channel per edge, messages shared by reference count (never copied).
//!
//! Sources fire at their `rate_hz` (or as fast as downstream accepts); other
//! nodes fire when their inputs are ready under the node's synchronisation
//! policy. When a source ends, its outputs close and end of stream flows down
//! the graph, so a finite pipeline stops by itself. A [`StopSignal`] (Ctrl-C)
//! stops the sources and lets everything in flight drain. A failed node
//! (error or panic) is reported by name; unless its restart policy brings it
//! back, the run stops the same clean way.

mod edge;
mod input_sync;
mod input_watch;
mod metrics;
mod node_thread;
mod origin_stamp;
mod reservoir;
pub(crate) mod stop_signal;
mod tap;
mod thread_outputs;
mod watchdog;

pub use edge::EdgeStats;
pub use metrics::{
    EdgeMetrics, LatencySummary, NodeFailure, NodeMetrics, NodeOutcome, RunReport,
    TapChannelMetrics,
};
pub use stop_signal::{CurrentRunGuard, StopSignal, run_has_failed, run_stop_requested};
pub use tap::{RunOptions, SendTap, TapSet};
pub use watchdog::HungNode;

use crate::graph::{Graph, RuntimeMode};
use crate::message::Message;
use crate::plugin::{NodeContext, OutputBackend};
use crossbeam_channel::Receiver;
use node_thread::{NodeResult, NodeShared, NodeTask, run_node};
use std::collections::BTreeMap;
use std::fmt;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::thread::JoinHandle;
use std::time::Instant;
use thread_outputs::{OutputPort, RoutedOutputs, ThreadOutputs};

/// The output side of a running node: a transport's [`OutputBackend`] that
/// also knows when no consumer is left. Threads mode and the shared-memory
/// transport of process isolation implement it.
pub trait NodeOutputs: OutputBackend {
    /// Whether this node feeds at least one edge and every consumer has
    /// ended: then there is no one left to produce for.
    fn all_consumers_gone(&self) -> bool;
}

/// One input of a node run by [`run_single_node`]: messages in arrival
/// order (the channel closes at end of stream) and the edge's counters.
pub struct SingleInput {
    /// Messages of the edge; disconnecting it is end of stream.
    pub receiver: Receiver<Message>,
    /// Counters of the edge (unmatched drops are counted here).
    pub stats: Arc<EdgeStats>,
}

/// What [`run_single_node`] reports.
#[derive(Clone, Debug)]
pub struct SingleNodeReport {
    /// The node's figures; `sent` is left at 0 for the transport to fill in.
    pub metrics: NodeMetrics,
    /// The failure that ended the node, if any.
    pub failure: Option<NodeFailure>,
}

/// What a transport that runs a node in a process of its own adds to
/// [`run_single_node`]: the node's history in earlier processes of the run,
/// and a live view of its firings that outlasts a crash of the process.
#[derive(Clone, Default)]
pub struct SingleNodeHooks {
    /// Times this node was started before in earlier processes of this run
    /// (the supervisor restarted it after a crash): a plugin reads the sum
    /// with its in-process restarts as [`node_restarts`].
    pub earlier_starts: u32,
    /// Called after every firing with the node's firings so far (in this
    /// process), so a supervisor can count the frames of a process that is
    /// killed before it can report.
    pub on_fire: Option<FireObserver>,
    /// Called (on the watchdog's thread) when the node has been stuck in
    /// one `process` call past its watchdog time. The node's thread cannot
    /// be stopped: a child process reports this and ends itself, so that
    /// its supervisor handles it as a crash. Without it, no watchdog runs.
    pub on_hung: Option<HungObserver>,
}

/// See [`SingleNodeHooks::on_fire`].
pub type FireObserver = Arc<dyn Fn(u64) + Send + Sync>;

/// See [`SingleNodeHooks::on_hung`].
pub type HungObserver = Arc<dyn Fn(&HungNode) + Send + Sync>;

/// Per input of `node`, its producer as `node/port`.
fn producers(graph: &Graph, node: &crate::graph::GraphNode) -> Vec<String> {
    node.inputs
        .iter()
        .map(|e| format!("{}/{}", graph.nodes[e.from_node].id, e.from_port))
        .collect()
}

pub use node_thread::node_restarts;

/// Runs node `index` of `graph` on the calling thread with the given inputs
/// (in the node's input order) and outputs, under the same rules as threads
/// mode (firing, synchronisation, in-process restarts, end of stream).
/// This is how a node runs in a child process of process isolation.
pub fn run_single_node<O: NodeOutputs>(
    graph: &Graph,
    index: usize,
    inputs: Vec<SingleInput>,
    outputs: O,
    stop: StopSignal,
) -> SingleNodeReport {
    run_single_node_with(
        graph,
        index,
        inputs,
        outputs,
        stop,
        SingleNodeHooks::default(),
    )
}

/// [`run_single_node`] with the [`SingleNodeHooks`] of a process restart.
pub fn run_single_node_with<O: NodeOutputs>(
    graph: &Graph,
    index: usize,
    inputs: Vec<SingleInput>,
    outputs: O,
    stop: StopSignal,
    hooks: SingleNodeHooks,
) -> SingleNodeReport {
    let node = &graph.nodes[index];
    let desc = node.factory.descriptor();
    let (receivers, input_stats): (Vec<_>, Vec<_>) =
        inputs.into_iter().map(|i| (i.receiver, i.stats)).unzip();
    let shared = Arc::new(NodeShared {
        on_fire: hooks.on_fire,
        earlier_starts: hooks.earlier_starts,
        ..NodeShared::default()
    });
    let task = NodeTask {
        node: node.clone(),
        ctx: NodeContext {
            node_id: node.id.clone(),
            graph_dir: graph.dir(),
            input_schemas: node.input_schemas.clone(),
            output_schemas: node.output_schemas.clone(),
        },
        input_names: node.inputs.iter().map(|e| e.port.clone()).collect(),
        output_names: desc.outputs.iter().map(|p| p.name.clone()).collect(),
        receivers,
        input_stats: input_stats.clone(),
        input_producers: producers(graph, node),
        sync_windows: node.inputs.iter().map(|e| e.queue.depth).collect(),
        outputs,
        stop: stop.clone(),
        shared: shared.clone(),
    };
    let (id, plugin) = (node.id.clone(), desc.name.clone());
    let watcher = match (graph.watchdog(index), hooks.on_hung) {
        (Some(limit), Some(on_hung)) => watchdog::spawn(
            vec![watchdog::Watched {
                shared: shared.clone(),
                limit,
                id: id.clone(),
                plugin: plugin.clone(),
                outputs: Vec::new(),
                inputs: input_stats.clone(),
            }],
            Box::new(move |h| on_hung(h)),
        ),
        _ => None,
    };
    let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| run_node(task)))
        .unwrap_or_else(|payload| {
            stop.fail();
            NodeResult::crashed(&id, &plugin, payload.as_ref())
        });
    shared.ended.store(true, Ordering::Release);
    if let Some(w) = watcher {
        let _ = w.join();
    }
    let failure = r.failure.clone();
    SingleNodeReport {
        metrics: node_metrics(id, plugin, r, &shared, &input_stats, 0),
        failure,
    }
}

fn summary(r: reservoir::Reservoir) -> LatencySummary {
    LatencySummary::from_samples(r.samples, r.seen, r.max)
}

fn node_metrics(
    id: String,
    plugin: String,
    r: NodeResult,
    shared: &NodeShared,
    inputs: &[Arc<EdgeStats>],
    sent: u64,
) -> NodeMetrics {
    let fired = shared.fired.load(Ordering::Relaxed);
    let active = match (r.first_fire, r.last_fire) {
        (Some(a), Some(b)) => b.duration_since(a).as_secs_f64(),
        _ => 0.0,
    };
    NodeMetrics {
        id,
        plugin,
        outcome: r.outcome,
        fired,
        sent,
        latency: summary(r.process),
        arrival_age: summary(r.arrival_age),
        completion_age: summary(r.completion_age),
        throughput_hz: if active > 0.0 && fired > 1 {
            (fired - 1) as f64 / active
        } else {
            0.0
        },
        restarts: r.restarts,
        errors: r.errors,
        deadline_misses: shared.deadline_misses.load(Ordering::Relaxed),
        input_timeouts: inputs
            .iter()
            .map(|s| s.timeouts.load(Ordering::Relaxed))
            .sum(),
    }
}

/// Why a run could not start.
#[derive(Debug)]
pub enum RunError {
    /// The graph asks for processes mode, which this executor (threads
    /// only) does not run: `radarflow_ipc::runner::Runner` runs every mode
    /// (core cannot depend on the shared-memory transport).
    UnsupportedMode(RuntimeMode),
    /// An input of a local node of a mixed run is fed from another
    /// process, and the boundary offered no transport for it.
    NoTransport {
        /// Node id.
        node: String,
        /// Input port.
        input: String,
    },
    /// The in-process queues would need more than `[runtime]
    /// memory_budget` (checked when the graph loads, and again here for a
    /// graph built in code): the total, the budget and the largest edges.
    MemoryBudget(String),
    /// A node thread could not be spawned.
    Spawn {
        /// Node id.
        node: String,
        /// OS error.
        reason: String,
    },
}

impl fmt::Display for RunError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RunError::UnsupportedMode(m) => write!(
                f,
                "[runtime] mode = {m:?} is not run by the threads executor; run the graph with radarflow_ipc::runner::Runner, or use mode = \"threads\""
            ),
            RunError::NoTransport { node, input } => write!(
                f,
                "input `{node}/{input}` comes from another process but has no transport"
            ),
            RunError::MemoryBudget(problem) => f.write_str(problem),
            RunError::Spawn { node, reason } => {
                write!(f, "cannot start a thread for node `{node}`: {reason}")
            }
        }
    }
}

impl std::error::Error for RunError {}

/// Progress of a running graph, for a progress bar.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Progress {
    /// Frames the slowest sink has processed (or the slowest source produced,
    /// in a graph without sinks).
    pub done: u64,
    /// Frames the finite sources will produce (the smallest), if known.
    pub total: Option<u64>,
}

struct EdgeInfo {
    from: String,
    to: String,
    stats: Arc<EdgeStats>,
}

/// A graph whose nodes are running.
pub struct RunningGraph {
    name: String,
    ids: Vec<String>,
    plugins: Vec<String>,
    threads: Vec<JoinHandle<NodeResult>>,
    shared: Vec<Arc<NodeShared>>,
    in_stats: Vec<Vec<Arc<EdgeStats>>>,
    sent: Vec<Vec<Arc<std::sync::atomic::AtomicU64>>>,
    sources: Vec<usize>,
    sinks: Vec<usize>,
    edges: Vec<EdgeInfo>,
    stop: StopSignal,
    started: Instant,
    tap: Option<Arc<dyn SendTap>>,
}

/// Starts every node of `graph` on its own thread.
///
/// Threads mode only: a graph with `[runtime] mode = "processes"` is
/// refused with [`RunError::UnsupportedMode`]. Nodes marked `isolate = true`
/// run as threads here too; `radarflow_ipc::runner::Runner` is the entry that
/// picks threads, processes or a mixed run from the graph.
pub fn start(graph: &Graph, stop: StopSignal) -> Result<RunningGraph, RunError> {
    start_with_options(graph, stop, RunOptions::default())
}

/// [`start`] with [`RunOptions`]: a [`SendTap`] (a recorder) on the output
/// ports. Threads mode only, as [`start`]; the nodes of a graph with
/// `isolate = true` nodes all run as threads here, so all are tapped.
pub fn start_with_options(
    graph: &Graph,
    stop: StopSignal,
    options: RunOptions,
) -> Result<RunningGraph, RunError> {
    if graph.runtime.mode != RuntimeMode::Threads {
        return Err(RunError::UnsupportedMode(graph.runtime.mode));
    }
    start_nodes(graph, stop, None, options.tap)
}

/// Output ports of an in-process node whose messages leave the process (a
/// mixed run: they feed an isolated node). The ports it serves bypass the
/// in-process channels.
pub trait ExternalOutputs: NodeOutputs + Send {
    /// Whether port `port` (index into the plugin's outputs) is served here.
    fn serves(&self, port: usize) -> bool;
    /// Whether some served port has a consumer.
    fn feeds_any(&self) -> bool;
}

/// The other side of a mixed run, as the threads executor sees it: which
/// nodes run here, and the inputs and outputs that cross to other
/// processes.
pub trait Boundary {
    /// Whether node `node` runs as a thread of this process.
    fn is_local(&self, node: usize) -> bool;
    /// Input number `input` (in the node's input order) of local node
    /// `node`, when it is fed by another transport; `None`: an in-process
    /// channel from its (local) producer.
    fn input(&mut self, node: usize, input: usize) -> Option<SingleInput>;
    /// The ports of local node `node` that feed other processes, if any.
    fn outputs(&mut self, node: usize) -> Option<Box<dyn ExternalOutputs>>;
}

/// Starts the local nodes of a mixed run on their own threads: edges
/// between local nodes are in-process channels, the rest come from
/// `boundary`. The report covers the local nodes and the in-process edges.
/// Inputs are asked for first (all of them, before any thread starts), then
/// outputs node by node.
pub fn start_with(
    graph: &Graph,
    stop: StopSignal,
    boundary: &mut dyn Boundary,
) -> Result<RunningGraph, RunError> {
    start_nodes(graph, stop, Some(boundary), None)
}

fn start_nodes(
    graph: &Graph,
    stop: StopSignal,
    mut boundary: Option<&mut dyn Boundary>,
    tap: Option<Arc<dyn SendTap>>,
) -> Result<RunningGraph, RunError> {
    // A graph from a file was checked when it loaded; one built in code
    // was not, and must not exhaust memory either.
    if let Some((problem, _)) = crate::graph::queue_memory_problem(graph) {
        return Err(RunError::MemoryBudget(problem));
    }
    let local: Vec<bool> = (0..graph.nodes.len())
        .map(|i| boundary.as_ref().is_none_or(|b| b.is_local(i)))
        .collect();
    let n = graph.nodes.len();
    // Producer ends per (node, output port), consumer ends per node.
    let mut senders: Vec<BTreeMap<String, Vec<edge::EdgeSender>>> =
        (0..n).map(|_| BTreeMap::new()).collect();
    let mut receivers: Vec<Vec<_>> = (0..n).map(|_| Vec::new()).collect();
    let mut in_stats: Vec<Vec<Arc<EdgeStats>>> = vec![Vec::new(); n];
    let mut edges = Vec::new();
    let mut pool_keep: Vec<BTreeMap<String, usize>> = vec![BTreeMap::new(); n];
    for (j, node) in graph.nodes.iter().enumerate() {
        if !local[j] {
            continue;
        }
        for (k, e) in node.inputs.iter().enumerate() {
            if let Some(input) = boundary.as_mut().and_then(|b| b.input(j, k)) {
                receivers[j].push(input.receiver);
                in_stats[j].push(input.stats);
                continue;
            }
            if !local[e.from_node] {
                stop.request();
                return Err(RunError::NoTransport {
                    node: node.id.clone(),
                    input: e.port.clone(),
                });
            }
            let (tx, rx, stats) = edge::edge(e.queue);
            senders[e.from_node]
                .entry(e.from_port.clone())
                .or_default()
                .push(tx);
            *pool_keep[e.from_node]
                .entry(e.from_port.clone())
                .or_default() += e.queue.depth + 1;
            receivers[j].push(rx);
            in_stats[j].push(stats.clone());
            edges.push(EdgeInfo {
                from: format!("{}/{}", graph.nodes[e.from_node].id, e.from_port),
                to: format!("{}/{}", node.id, e.port),
                stats,
            });
        }
    }
    let local_nodes = || graph.nodes.iter().enumerate().filter(|(i, _)| local[*i]);
    let mut running = RunningGraph {
        name: graph.name.clone(),
        ids: local_nodes().map(|(_, n)| n.id.clone()).collect(),
        plugins: local_nodes()
            .map(|(_, n)| n.factory.descriptor().name.clone())
            .collect(),
        threads: Vec::with_capacity(n),
        shared: Vec::with_capacity(n),
        in_stats: Vec::with_capacity(n),
        sent: Vec::with_capacity(n),
        sources: Vec::new(),
        sinks: Vec::new(),
        edges,
        stop: stop.clone(),
        started: Instant::now(),
        tap: tap.clone(),
    };
    let mut receivers = receivers.into_iter();
    let mut in_stats = in_stats.into_iter();
    let mut watched = Vec::new();
    for (i, node) in graph.nodes.iter().enumerate() {
        let node_receivers = receivers.next().unwrap_or_default();
        let node_in_stats = in_stats.next().unwrap_or_default();
        if !local[i] {
            continue;
        }
        let desc = node.factory.descriptor();
        let out_stats: Vec<Arc<EdgeStats>> = senders[i]
            .values()
            .flatten()
            .map(|tx| tx.stats().clone())
            .collect();
        let ports: Vec<OutputPort> = desc
            .outputs
            .iter()
            .map(|p| {
                let schema = node
                    .output_schemas
                    .get(&p.name)
                    .cloned()
                    .unwrap_or_else(|| p.schema.clone());
                let tx = senders[i].remove(&p.name).unwrap_or_default();
                let keep = pool_keep[i].get(&p.name).copied().unwrap_or(0) + 2;
                let port_tap = tap.as_ref().and_then(|t| {
                    t.channel(&node.id, &p.name).map(|channel| tap::PortTap {
                        tap: t.clone(),
                        channel,
                    })
                });
                OutputPort::new(&p.name, schema, tx, keep).with_tap(port_tap)
            })
            .collect();
        running
            .sent
            .push(ports.iter().map(|p| p.sent.clone()).collect());
        let shared = Arc::new(NodeShared::default());
        let position = running.shared.len();
        running.shared.push(shared.clone());
        running.in_stats.push(node_in_stats.clone());
        if let Some(limit) = graph.watchdog(i) {
            watched.push(watchdog::Watched {
                shared: shared.clone(),
                limit,
                id: node.id.clone(),
                plugin: desc.name.clone(),
                outputs: out_stats,
                inputs: node_in_stats.clone(),
            });
        }
        if node.inputs.is_empty() {
            running.sources.push(position);
        }
        if desc.outputs.is_empty() {
            running.sinks.push(position);
        }
        let threads = ThreadOutputs { ports };
        let external = boundary.as_mut().and_then(|b| b.outputs(i));
        let task = NodeTask {
            node: node.clone(),
            ctx: NodeContext {
                node_id: node.id.clone(),
                graph_dir: graph.dir(),
                input_schemas: node.input_schemas.clone(),
                output_schemas: node.output_schemas.clone(),
            },
            input_names: node.inputs.iter().map(|e| e.port.clone()).collect(),
            output_names: desc.outputs.iter().map(|p| p.name.clone()).collect(),
            receivers: node_receivers,
            input_stats: node_in_stats,
            input_producers: producers(graph, node),
            sync_windows: node.inputs.iter().map(|e| e.queue.depth).collect(),
            outputs: (),
            stop: stop.clone(),
            shared,
        };
        let handle = match external {
            None => spawn_node(task.with_outputs(threads), &stop),
            Some(external) => spawn_node(
                task.with_outputs(RoutedOutputs { threads, external }),
                &stop,
            ),
        };
        match handle {
            Ok(h) => running.threads.push(h),
            Err(e) => {
                // Close the edges of the nodes never started, so the ones
                // already running see end of stream, then let them drain.
                drop(senders);
                drop(receivers);
                drop(in_stats);
                let _ = running.wait();
                return Err(e);
            }
        }
    }
    // A node declared hung stops the run; its thread is left behind.
    let on_hung = stop.clone();
    watchdog::spawn(watched, Box::new(move |_| on_hung.fail()));
    Ok(running)
}

fn spawn_node<O: NodeOutputs + Send + 'static>(
    task: NodeTask<O>,
    stop: &StopSignal,
) -> Result<JoinHandle<NodeResult>, RunError> {
    let node_stop = stop.clone();
    let (id, plugin) = (
        task.node.id.clone(),
        task.node.factory.descriptor().name.clone(),
    );
    let node = id.clone();
    let shared = task.shared.clone();
    std::thread::Builder::new()
        .name(format!("rf-{id}"))
        .spawn(move || {
            // Plugin calls are guarded already; this catches a fault of the
            // runtime itself, so the rest of the graph still shuts down.
            let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| run_node(task)))
                .unwrap_or_else(|payload| {
                    node_stop.fail();
                    NodeResult::crashed(&id, &plugin, payload.as_ref())
                });
            shared.ended.store(true, Ordering::Release);
            r
        })
        .map_err(|e| {
            stop.request();
            RunError::Spawn {
                node,
                reason: e.to_string(),
            }
        })
}

/// Runs `graph` to its end and reports (threads mode only, as [`start`]).
pub fn run(graph: &Graph, stop: StopSignal) -> Result<RunReport, RunError> {
    Ok(start(graph, stop)?.wait())
}

impl RunningGraph {
    /// The signal that stops this run.
    pub fn stop_signal(&self) -> &StopSignal {
        &self.stop
    }

    /// Whether every node thread has ended, or was declared hung by the
    /// watchdog (its thread is never joined).
    pub fn is_finished(&self) -> bool {
        self.threads
            .iter()
            .zip(&self.shared)
            .all(|(t, s)| t.is_finished() || s.hung.get().is_some())
    }

    /// Frames done so far and expected in all.
    pub fn progress(&self) -> Progress {
        let fired = |i: &usize| self.shared[*i].fired.load(Ordering::Relaxed);
        let done = if self.sinks.is_empty() {
            self.sources.iter().map(fired).min()
        } else {
            self.sinks.iter().map(fired).min()
        }
        .unwrap_or(0);
        let total = self
            .sources
            .iter()
            .map(|i| self.shared[*i].expected.load(Ordering::Relaxed))
            .filter(|&e| e != u64::MAX)
            .min();
        Progress { done, total }
    }

    /// Waits for every node to end (or be declared hung: its thread is
    /// left behind, and ends with the process) and gathers the report.
    pub fn wait(self) -> RunReport {
        while !self.is_finished() {
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        let mut nodes = Vec::new();
        let mut failures = Vec::new();
        for (i, t) in self.threads.into_iter().enumerate() {
            let id = self.ids[i].clone();
            let plugin = self.plugins[i].clone();
            let r = match self.shared[i].hung.get() {
                // Joining would wait forever; dropping the handle detaches
                // it. (One that returned late is still the hung node.)
                Some(h) => {
                    if t.is_finished() {
                        let _ = t.join();
                    }
                    NodeResult::hung(h)
                }
                None => t
                    .join()
                    .unwrap_or_else(|payload| NodeResult::crashed(&id, &plugin, payload.as_ref())),
            };
            if let Some(f) = r.failure.clone() {
                failures.push(f);
            }
            let sent = self.sent[i].iter().map(|s| s.load(Ordering::Relaxed)).sum();
            nodes.push(node_metrics(
                id,
                plugin,
                r,
                &self.shared[i],
                &self.in_stats[i],
                sent,
            ));
        }
        let edges = self
            .edges
            .iter()
            .map(|e| EdgeMetrics {
                from: e.from.clone(),
                to: e.to.clone(),
                sent: e.stats.sent.load(Ordering::Relaxed),
                dropped_full: e.stats.dropped_full.load(Ordering::Relaxed),
                dropped_unmatched: e.stats.dropped_unmatched.load(Ordering::Relaxed),
                max_queued: e.stats.max_queued.load(Ordering::Relaxed),
                blocked_ms: e.stats.blocked_ns.load(Ordering::Relaxed) as f64 / 1e6,
                timeouts: e.stats.timeouts.load(Ordering::Relaxed),
                sequence_gaps: 0,
                sequence_repeats: 0,
            })
            .collect();
        let interrupted = self.stop.is_requested() && failures.is_empty();
        // Every node has ended: the tap has seen its last message.
        let recording = self.tap.map(|t| t.report()).unwrap_or_default();
        RunReport {
            graph: self.name,
            wall_s: RunReport::wall(self.started.elapsed()),
            interrupted,
            nodes,
            edges,
            failures,
            recording,
        }
    }
}

#[cfg(test)]
mod tests;
