//! One node in its own process, started by the supervisor as `PROGRAM
//! __node --graph FILE --node ID --run-id R --report FILE ...` (see
//! [`ChildArgs`]). `PROGRAM` is the `radarflow` binary, or an embedding
//! program that calls [`crate::runner::Runner::serve_child_if_requested`]
//! first thing in its `main`, so the child has the embedder's registry. It
//! loads the resolved graph the supervisor wrote (overrides applied, a graph
//! built in code included), opens the services of its edges, runs the node
//! with the core executor's rules and writes its figures as JSON.

pub use crate::error::{ChildError, PortError};
use crate::io::{CONNECT_TIMEOUT, InputBridge, RESTART_CONNECT_TIMEOUT, ShmOutPort, ShmOutputs};
use crate::transport::{EdgeService, ServiceSpec, cleanup_dead_nodes, open_node};
use radarflow_core::PluginRegistry;
use radarflow_core::executor::{
    HungNode, NodeFailure, NodeMetrics, SingleInput, SingleNodeHooks, StopSignal,
    run_single_node_with,
};
use radarflow_core::graph::{Edge, Graph, QueuePolicy, RestartPolicy, ShmMemory, shm_memory};
use serde::{Deserialize, Serialize};
use std::ffi::OsString;
use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// The service name of a producing port, unique per run.
pub fn service_name(run_id: &str, node: &str, port: &str) -> String {
    format!("radarflow/{run_id}/{node}/{port}")
}

/// The spec of the service of one producing port.
pub fn spec_for(graph: &Graph, run_id: &str, m: &ShmMemory) -> ServiceSpec {
    let drop_oldest = m.readers.iter().all(|(n, port)| {
        graph.nodes[*n]
            .inputs
            .iter()
            .any(|e| &e.port == port && e.queue.policy == QueuePolicy::DropOldest)
    });
    ServiceSpec {
        name: service_name(run_id, &graph.nodes[m.from_node].id, &m.from_port),
        slot_bytes: m.slot_bytes.unwrap_or(0),
        readers: m.readers.len(),
        depth: m.depth,
        in_flight: m.in_flight,
        loans: radarflow_core::graph::SHM_LOANS,
        safe_overflow: drop_oldest,
    }
}

/// A service and how many readers it waits for at start.
pub type ReaderWait = (Arc<EdgeService>, usize);

/// The shared-memory ports of node `index`, one per declared output (a port
/// without a service publishes nowhere), and the services whose readers
/// to wait for with their number. `open` gives the service of a producing
/// port.
pub fn output_ports(
    graph: &Graph,
    index: usize,
    services: &[ShmMemory],
    open: impl Fn(&ShmMemory) -> Result<Arc<EdgeService>, PortError>,
) -> Result<(Vec<ShmOutPort>, Vec<ReaderWait>), PortError> {
    let gnode = &graph.nodes[index];
    let mut ports = Vec::new();
    let mut waits = Vec::new();
    for p in &gnode.factory.descriptor().outputs {
        let schema = gnode
            .output_schemas
            .get(&p.name)
            .cloned()
            .unwrap_or_else(|| p.schema.clone());
        let m = services
            .iter()
            .find(|m| m.from_node == index && m.from_port == p.name);
        let (service, notify, restart) = match m {
            Some(m) => {
                let readers: Vec<_> = m
                    .readers
                    .iter()
                    .map(|(n, port)| (&graph.nodes[*n], port))
                    .collect();
                let all_spin = readers
                    .iter()
                    .all(|(n, port)| n.inputs.iter().any(|e| &e.port == *port && e.queue.spin));
                let restart = readers
                    .iter()
                    .any(|(n, _)| matches!(n.restart, RestartPolicy::OnFailure { .. }));
                let s = open(m)?;
                waits.push((s.clone(), m.readers.len()));
                (Some(s), !all_spin, restart)
            }
            None => (None, false, false),
        };
        let port = ShmOutPort::new(&p.name, schema, service, notify, restart).map_err(|e| {
            PortError::Transport {
                port: format!("{}/{}", gnode.id, p.name),
                source: e,
            }
        })?;
        ports.push(port);
    }
    Ok((ports, waits))
}

/// Subscribes input `e` of node `index` to its producer's service and
/// starts the receiving thread; `done` (or the node's end) stops it.
pub fn input_bridge(
    graph: &Graph,
    index: usize,
    e: &Edge,
    services: &[ShmMemory],
    open: impl Fn(&ShmMemory) -> Result<Arc<EdgeService>, PortError>,
    done: Arc<AtomicBool>,
) -> Result<(InputBridge, SingleInput), PortError> {
    let input = format!("{}/{}", graph.nodes[index].id, e.port);
    let m = services
        .iter()
        .find(|m| m.from_node == e.from_node && m.from_port == e.from_port)
        .ok_or_else(|| PortError::NoService {
            port: input.clone(),
        })?;
    let schema = graph.nodes[e.from_node]
        .output_schemas
        .get(&e.from_port)
        .cloned()
        .ok_or_else(|| PortError::NoSchema {
            input: input.clone(),
        })?;
    let (bridge, receiver) = InputBridge::start(
        open(m)?,
        schema,
        e.queue.depth,
        e.queue.spin,
        done,
        input.clone(),
    )
    .map_err(|e| PortError::Transport {
        port: input,
        source: e,
    })?;
    let input = SingleInput {
        receiver,
        stats: bridge.stats.clone(),
    };
    Ok((bridge, input))
}

/// Per output port, what the child saw.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct PortReport {
    /// Port name.
    pub port: String,
    /// Messages sent.
    pub sent: u64,
    /// Time waiting for full readers, nanoseconds.
    pub blocked_ns: u64,
}

/// Per input port, what the child saw.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct InputReport {
    /// Port name.
    pub port: String,
    /// Overwritten before being read (`drop_oldest`).
    pub dropped_full: u64,
    /// Dropped by `exact` synchronisation.
    pub dropped_unmatched: u64,
    /// Frames missing from the header sequence.
    pub sequence_gaps: u64,
    /// Frames whose header sequence went back (see
    /// [`crate::io::InputCounters::sequence_repeats`]).
    #[serde(default)]
    pub sequence_repeats: u64,
    /// The first and the highest header sequence received, if any: where
    /// a restarted consumer's stream resumed, and where it stopped.
    #[serde(default)]
    pub sequence_span: Option<(u64, u64)>,
    /// Most samples taken in one wake-up.
    pub max_queued: u64,
    /// Silences longer than the input's `timeout_ms`.
    #[serde(default)]
    pub timeouts: u64,
}

/// What a child writes to its report file when it ends.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ChildReport {
    /// The node's figures.
    pub metrics: NodeMetrics,
    /// The failure that ended it.
    pub failure: Option<NodeFailure>,
    /// Output ports.
    pub outputs: Vec<PortReport>,
    /// Input ports.
    pub inputs: Vec<InputReport>,
}

/// The signal with which the supervisor tells a child to finish now (its
/// drain timeout passed): end every input, run the plugin's stop (which
/// writes its outputs) and exit, instead of being killed with its work.
pub const FINISH_SIGNAL: i32 = libc::SIGUSR1;

extern "C" fn on_finish_signal(_: libc::c_int) {
    // Only an atomic store: async-signal-safe.
    crate::transport::FINISHING.store(true, Ordering::Relaxed);
}

/// The file beside a child's report where it keeps its live counts (see
/// [`read_live_counts`]).
pub fn live_counts_path(report: &Path) -> PathBuf {
    report.with_extension("live")
}

/// The file beside a child's report where its watchdog writes why it
/// killed the child (see [`read_watchdog_note`]).
pub fn watchdog_note_path(report: &Path) -> PathBuf {
    report.with_extension("watchdog")
}

/// Why a child's watchdog killed it (`watchdog: stuck in process for N ms
/// on frame F ...`), if it did; the note is removed, so that a later
/// incarnation's death is not blamed on it.
pub fn read_watchdog_note(report: &Path) -> Option<String> {
    let path = watchdog_note_path(report);
    let note = std::fs::read_to_string(&path).ok()?;
    let _ = std::fs::remove_file(&path);
    let note = note.trim();
    (!note.is_empty()).then(|| note.to_string())
}

/// The child's reaction to its node being declared hung: leave the note
/// for the supervisor, then die as a crash does (the stuck thread cannot
/// be stopped, and a restart, if allowed, needs a fresh process).
fn die_hung(note: &Path, hung: &HungNode) -> ! {
    if let Err(e) = std::fs::write(note, hung.to_string()) {
        eprintln!("error: cannot write {}: {e}", note.display());
    }
    eprintln!(
        "error: node `{}` ({}): {hung}; killing this process",
        hung.node, hung.plugin
    );
    // SAFETY: kill(2) on our own pid with a valid signal number; SIGKILL
    // cannot be caught, so the call does not return.
    unsafe {
        libc::kill(libc::getpid(), libc::SIGKILL);
    }
    std::process::abort()
}

/// What a child had done when it was last seen (see [`read_live_counts`]).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct LiveCounts {
    /// Times `process` ran.
    pub fired: u64,
    /// Messages sent, per output port in the plugin's declared order.
    pub sent: Vec<u64>,
    /// Per input in the node's order, the first and highest header
    /// sequence received (see [`InputReport::sequence_span`]).
    pub spans: Vec<Option<(u64, u64)>>,
}

fn sequence_span(c: &crate::io::InputCounters) -> Option<(u64, u64)> {
    let first = c.first_seq_plus1.load(Ordering::Relaxed);
    let highest = c.highest_seq_plus1.load(Ordering::Relaxed);
    (first > 0 && highest > 0).then(|| (first - 1, highest - 1))
}

impl LiveCounts {
    /// The file's bytes: little-endian `u64`s, `fired`, `sent`, then per
    /// input the first and highest sequence plus one (0 for none).
    pub fn to_bytes(&self) -> Vec<u8> {
        let spans = self.spans.iter().flat_map(|s| match s {
            Some((a, b)) => [a.saturating_add(1), b.saturating_add(1)],
            None => [0, 0],
        });
        std::iter::once(self.fired)
            .chain(self.sent.iter().copied())
            .chain(spans)
            .flat_map(u64::to_le_bytes)
            .collect()
    }

    /// Reads [`LiveCounts::to_bytes`] of a node with `ports` outputs and
    /// `inputs` inputs; `None` for a file too short.
    pub fn from_bytes(b: &[u8], ports: usize, inputs: usize) -> Option<LiveCounts> {
        let word = |i: usize| -> Option<u64> {
            Some(u64::from_le_bytes(
                b.get(i * 8..i * 8 + 8)?.try_into().ok()?,
            ))
        };
        let spans = (0..inputs)
            .map(|k| {
                let (a, b) = (word(1 + ports + 2 * k)?, word(2 + ports + 2 * k)?);
                Some((a > 0 && b > 0).then(|| (a - 1, b - 1)))
            })
            .collect::<Option<_>>()?;
        Some(LiveCounts {
            fired: word(0)?,
            sent: (1..=ports).map(word).collect::<Option<_>>()?,
            spans,
        })
    }
}

/// What a child had done when it was last seen, read from its live-counts
/// file. Written after every firing (into the page cache, so it survives
/// the child being killed), it gives the figures of a child that died
/// without a report; `None` when it never fired.
pub fn read_live_counts(path: &Path, ports: usize, inputs: usize) -> Option<LiveCounts> {
    LiveCounts::from_bytes(&std::fs::read(path).ok()?, ports, inputs)
}

/// How a child's node ended (see [`run_child`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ChildOutcome {
    /// The node ended cleanly: exit status 0.
    Ended,
    /// The node failed (its failure is in the report): exit status 1.
    Failed,
}

impl ChildOutcome {
    /// The exit status of the child process.
    pub fn exit_code(self) -> u8 {
        match self {
            ChildOutcome::Ended => 0,
            ChildOutcome::Failed => 1,
        }
    }
}

/// The command line with which the supervisor starts a child: after the
/// program and [`ChildArgs::SUBCOMMAND`], `--graph FILE [--origin FILE]
/// --node ID --run-id R --report FILE --incarnation N [--plugin-path DIR]...`
/// and then any extra arguments of the parent (`--log` for the CLI). One
/// type writes it ([`ChildArgs::to_args`]) and reads it
/// ([`ChildArgs::parse`]), so the two cannot drift apart; the `radarflow`
/// CLI reads the same flags with clap.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ChildArgs {
    /// The resolved graph, as written by the supervisor
    /// ([`radarflow_core::graph::to_toml`]).
    pub graph: PathBuf,
    /// The file the graph was loaded from, if any: the base of its relative
    /// paths, and the file messages name. `None` for a graph built in code.
    pub origin: Option<PathBuf>,
    /// The node to run.
    pub node: String,
    /// The run, which names its shared-memory services.
    pub run_id: String,
    /// Where to write the node's figures (JSON).
    pub report: PathBuf,
    /// Processes that ran this node before in this run (a restart).
    pub incarnation: u32,
    /// Folders searched for shared-library plugins, before the registry's.
    pub plugin_paths: Vec<PathBuf>,
    /// Arguments this parser does not know, in order (the embedder's own).
    pub extra: Vec<OsString>,
}

/// What messages of a child call the graph when it was built in code (no
/// [`ChildArgs::origin`]).
pub const BUILT_IN_CODE: &str = "<graph built in code>";

impl ChildArgs {
    /// The first argument that marks a process as a node's child.
    pub const SUBCOMMAND: &'static str = "__node";

    /// The arguments after [`ChildArgs::SUBCOMMAND`].
    pub fn to_args(&self) -> Vec<OsString> {
        let mut a: Vec<OsString> = vec!["--graph".into(), self.graph.clone().into()];
        if let Some(o) = &self.origin {
            a.extend(["--origin".into(), o.clone().into()]);
        }
        a.extend([
            "--node".into(),
            self.node.clone().into(),
            "--run-id".into(),
            self.run_id.clone().into(),
            "--report".into(),
            self.report.clone().into(),
            "--incarnation".into(),
            self.incarnation.to_string().into(),
        ]);
        for p in &self.plugin_paths {
            a.extend(["--plugin-path".into(), p.clone().into()]);
        }
        a.extend(self.extra.iter().cloned());
        a
    }

    /// Reads the arguments after [`ChildArgs::SUBCOMMAND`]; unknown ones
    /// go to [`ChildArgs::extra`].
    pub fn parse(args: impl IntoIterator<Item = OsString>) -> Result<ChildArgs, ChildError> {
        let mut out = ChildArgs::default();
        let (mut graph, mut node, mut run_id, mut report) = (false, false, false, false);
        let mut it = args.into_iter();
        while let Some(a) = it.next() {
            let key = a.to_str().unwrap_or("");
            let known = matches!(
                key,
                "--graph"
                    | "--origin"
                    | "--node"
                    | "--run-id"
                    | "--report"
                    | "--incarnation"
                    | "--plugin-path"
            );
            if !known {
                out.extra.push(a);
                continue;
            }
            let value = it
                .next()
                .ok_or_else(|| ChildError::Usage(format!("{key} needs a value")))?;
            let text = || {
                value
                    .to_str()
                    .map(str::to_string)
                    .ok_or_else(|| ChildError::Usage(format!("{key}: not UTF-8")))
            };
            match key {
                "--graph" => (out.graph, graph) = (value.clone().into(), true),
                "--origin" => out.origin = Some(value.clone().into()),
                "--node" => (out.node, node) = (text()?, true),
                "--run-id" => (out.run_id, run_id) = (text()?, true),
                "--report" => (out.report, report) = (value.clone().into(), true),
                "--incarnation" => {
                    out.incarnation = text()?
                        .parse()
                        .map_err(|e| ChildError::Usage(format!("--incarnation: {e}")))?
                }
                _ => out.plugin_paths.push(value.clone().into()),
            }
        }
        for (given, key) in [
            (graph, "--graph"),
            (node, "--node"),
            (run_id, "--run-id"),
            (report, "--report"),
        ] {
            if !given {
                return Err(ChildError::Usage(format!(
                    "{} needs {key}",
                    ChildArgs::SUBCOMMAND
                )));
            }
        }
        Ok(out)
    }

    /// This process's own arguments when it was started as a child (its
    /// first argument is [`ChildArgs::SUBCOMMAND`]); `None` otherwise.
    pub fn from_env() -> Option<Result<ChildArgs, ChildError>> {
        let mut args = std::env::args_os().skip(1);
        if args.next()? != Self::SUBCOMMAND {
            return None;
        }
        Some(ChildArgs::parse(args))
    }

    /// Loads the graph the supervisor wrote, with `registry` (after adding
    /// [`ChildArgs::plugin_paths`] to its search path).
    pub fn load_graph(&self, registry: &mut PluginRegistry) -> Result<Graph, ChildError> {
        registry.prepend_search_path(self.plugin_paths.iter().cloned());
        let bytes = std::fs::read(&self.graph).map_err(|source| ChildError::ReadGraph {
            path: self.graph.clone(),
            source,
        })?;
        // The origin names the file in messages and is the base of relative
        // paths; a graph built in code has neither, and its relative paths
        // are the working folder's, as in the parent.
        let name = self
            .origin
            .clone()
            .unwrap_or_else(|| PathBuf::from(BUILT_IN_CODE));
        let mut g = radarflow_core::graph::load_graph_bytes(&bytes, &name, registry, &[])
            .map_err(ChildError::Graph)?;
        g.file = self.origin.clone().unwrap_or_default();
        Ok(g)
    }
}

/// Runs node `node_id` of `graph` in this process and writes its report to
/// `report`: how the node ended, or why it could not run (the process then
/// exits with [`ChildError::exit_code`]). `incarnation` counts the processes
/// that ran this node before in this run (0 at the first start).
pub fn run_child(
    graph: &Graph,
    node_id: &str,
    run_id: &str,
    report: &Path,
    incarnation: u32,
) -> Result<ChildOutcome, ChildError> {
    let Some(index) = graph.nodes.iter().position(|n| n.id == node_id) else {
        return Err(ChildError::NoSuchNode {
            node: node_id.to_string(),
        });
    };
    // Signals land on a thread of their own, never on one waiting in
    // iceoryx2 (see crate::signals).
    if let Err(e) =
        crate::signals::route_to_own_thread(&[libc::SIGINT, libc::SIGTERM, FINISH_SIGNAL])
    {
        tracing::warn!("{e}");
    }
    let stop = StopSignal::new();
    if let Some(dir) = report.parent() {
        stop.set_failure_marker(dir.join(crate::supervisor::FAILURE_MARKER));
    }
    let on_signal = stop.clone();
    // SIGINT (a terminal's Ctrl-C reaches the whole group) and SIGTERM (the
    // supervisor stopping sources): stop producing; the rest drains.
    if let Err(e) = ctrlc::set_handler(move || on_signal.request()) {
        tracing::warn!("signal handling unavailable: {e}");
    }
    // SAFETY: the handler only stores to an atomic, which is
    // async-signal-safe; it replaces no handler of this process.
    unsafe {
        libc::signal(
            FINISH_SIGNAL,
            on_finish_signal as extern "C" fn(libc::c_int) as libc::sighandler_t,
        );
    }
    let hooks = ChildHooks {
        live: live_counts_path(report),
        watchdog_note: watchdog_note_path(report),
        incarnation,
    };
    let r = run(graph, index, run_id, stop, &hooks)?;
    let failed = r.failure.is_some();
    let write_error = |source| ChildError::WriteReport {
        path: report.to_path_buf(),
        source,
    };
    let f = std::fs::File::create(report).map_err(write_error)?;
    serde_json::to_writer(f, &r).map_err(|e| write_error(e.into()))?;
    Ok(if failed {
        ChildOutcome::Failed
    } else {
        ChildOutcome::Ended
    })
}

/// The whole child side: loads the graph of `args` with `registry`, calls
/// `on_graph` with it (to set up logging at its `log_level`, say), runs the
/// node and returns the process's exit status: 0 when the node ended
/// cleanly, 1 when it failed, 2 when it could not run (the reason is
/// printed, naming the node).
pub fn serve(args: &ChildArgs, registry: &mut PluginRegistry, on_graph: impl FnOnce(&Graph)) -> u8 {
    let result = args.load_graph(registry).and_then(|g| {
        on_graph(&g);
        run_child(&g, &args.node, &args.run_id, &args.report, args.incarnation)
    });
    match result {
        Ok(outcome) => outcome.exit_code(),
        Err(ChildError::Graph(e)) => {
            eprintln!(
                "error: node `{}`: the graph does not load here:\n{e}",
                args.node
            );
            2
        }
        Err(e) => {
            eprintln!("error: node `{}`: {e}", args.node);
            e.exit_code()
        }
    }
}

struct ChildHooks {
    live: PathBuf,
    watchdog_note: PathBuf,
    incarnation: u32,
}

fn run(
    graph: &Graph,
    index: usize,
    run_id: &str,
    stop: StopSignal,
    hooks: &ChildHooks,
) -> Result<ChildReport, ChildError> {
    let gnode = &graph.nodes[index];
    let node = open_node(&format!("rf-{}", gnode.id)).map_err(|e| ChildError::Transport {
        node: gnode.id.clone(),
        source: e,
    })?;
    let services = shm_memory(graph);
    let open = &|m: &ShmMemory| -> Result<Arc<EdgeService>, PortError> {
        EdgeService::open(&node, &spec_for(graph, run_id, m))
            .map(Arc::new)
            .map_err(|e| PortError::Transport {
                port: format!("{}/{}", graph.nodes[m.from_node].id, m.from_port),
                source: e,
            })
    };
    let port_error = |source| ChildError::Port {
        node: gnode.id.clone(),
        source,
    };

    // Publishers first, then inputs (each waits for its publisher), then
    // wait for our readers: no two children wait on each other.
    let desc = gnode.factory.descriptor();
    let (ports, waits) = output_ports(graph, index, &services, open).map_err(port_error)?;
    let done = Arc::new(AtomicBool::new(false));
    let mut bridges = Vec::new();
    let mut inputs = Vec::new();
    for e in &gnode.inputs {
        let bridge =
            input_bridge(graph, index, e, &services, open, done.clone()).map_err(port_error)?;
        inputs.push(bridge.1);
        bridges.push((e.port.clone(), bridge.0));
    }

    for (s, n) in &waits {
        // Stop waiting when the run stops, or when every input has ended
        // already (a restart after its producers finished): the node has
        // nothing left to send to a reader that may be gone for good.
        let stopping = || {
            stop.is_requested()
                || crate::transport::FINISHING.load(Ordering::Relaxed)
                || (!bridges.is_empty() && bridges.iter().all(|(_, b)| b.ended()))
        };
        // A restarted instance waits briefly: live readers were connected
        // before and reconnect at once, and one that is gone for good (it
        // took the end of stream of an earlier instance) would never come.
        let limit = if hooks.incarnation > 0 {
            RESTART_CONNECT_TIMEOUT
        } else {
            CONNECT_TIMEOUT
        };
        if !s.wait_for_readers_unless(*n, limit, stopping) {
            tracing::warn!(
                service = %s.spec.name,
                "only {} of {n} consumers connected; going on",
                s.ready_readers()
            );
        }
    }
    let port_stats: Vec<_> = ports
        .iter()
        .map(|p| (p.sent.clone(), p.blocked_ns()))
        .collect();

    // Live counts after every firing, where the supervisor reads them if
    // this process dies without a report.
    let live = std::fs::File::create(&hooks.live).map_err(|source| ChildError::CreateFile {
        path: hooks.live.clone(),
        source,
    })?;
    let sent_counters: Vec<_> = port_stats.iter().map(|(s, _)| s.clone()).collect();
    let input_counters: Vec<_> = bridges.iter().map(|(_, b)| b.counters.clone()).collect();
    let on_fire: radarflow_core::executor::FireObserver = Arc::new(move |fired| {
        let counts = LiveCounts {
            fired,
            sent: sent_counters
                .iter()
                .map(|s| s.load(Ordering::Relaxed))
                .collect(),
            spans: input_counters.iter().map(|c| sequence_span(c)).collect(),
        };
        let _ = live.write_at(&counts.to_bytes(), 0);
    });
    // Told to finish now: end the inputs (the node then runs its stop and
    // closes its outputs) and stop a source.
    let node_ended = Arc::new(AtomicBool::new(false));
    let finisher = {
        let (done, stop, node_ended) = (done.clone(), stop.clone(), node_ended.clone());
        std::thread::Builder::new()
            .name("rf-finish".into())
            .spawn(move || {
                while !node_ended.load(Ordering::Acquire) {
                    if crate::transport::FINISHING.load(Ordering::Relaxed) {
                        tracing::warn!("told to finish now: ending the inputs");
                        done.store(true, Ordering::Release);
                        stop.request();
                        return;
                    }
                    std::thread::sleep(std::time::Duration::from_millis(20));
                }
            })
            .map_err(ChildError::Thread)?
    };

    let single = run_single_node_with(
        graph,
        index,
        inputs,
        ShmOutputs { ports },
        stop,
        SingleNodeHooks {
            earlier_starts: hooks.incarnation,
            on_fire: Some(on_fire),
            on_hung: Some({
                let note = hooks.watchdog_note.clone();
                Arc::new(move |h: &HungNode| die_hung(&note, h))
            }),
        },
    );
    node_ended.store(true, Ordering::Release);
    let _ = finisher.join();

    done.store(true, Ordering::Release);
    let mut input_reports = Vec::new();
    for (port, b) in &mut bridges {
        b.join();
        input_reports.push(InputReport {
            port: port.clone(),
            dropped_full: b.counters.dropped_full.load(Ordering::Relaxed),
            dropped_unmatched: b.stats.dropped_unmatched.load(Ordering::Relaxed),
            sequence_gaps: b.counters.sequence_gaps.load(Ordering::Relaxed),
            sequence_repeats: b.counters.sequence_repeats.load(Ordering::Relaxed),
            sequence_span: sequence_span(&b.counters),
            max_queued: b.counters.max_queued.load(Ordering::Relaxed),
            timeouts: b.stats.timeouts.load(Ordering::Relaxed),
        });
    }
    let outputs: Vec<PortReport> = desc
        .outputs
        .iter()
        .zip(&port_stats)
        .map(|(p, (sent, blocked))| PortReport {
            port: p.name.clone(),
            sent: sent.load(Ordering::Relaxed),
            blocked_ns: blocked.as_ref().map_or(0, |b| b.load(Ordering::Relaxed)),
        })
        .collect();
    let mut metrics = single.metrics;
    metrics.sent = outputs.iter().map(|p| p.sent).sum();
    drop(bridges);
    cleanup_dead_nodes(&node);
    Ok(ChildReport {
        metrics,
        failure: single.failure,
        outputs,
        inputs: input_reports,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn live_counts_read_back_what_was_written_and_refuse_a_short_file() {
        let c = LiveCounts {
            fired: 123,
            sent: vec![120, 7],
            spans: vec![Some((0, 122)), None, Some((40, 40))],
        };
        assert_eq!(LiveCounts::from_bytes(&c.to_bytes(), 2, 3), Some(c.clone()));
        assert_eq!(LiveCounts::from_bytes(&c.to_bytes()[..20], 2, 3), None);
        assert_eq!(LiveCounts::from_bytes(&c.to_bytes()[..60], 2, 3), None);
        assert_eq!(LiveCounts::from_bytes(&[], 0, 0), None);
    }
}

#[cfg(test)]
mod args_tests {
    use super::*;

    #[test]
    fn child_args_read_back_what_the_supervisor_writes() {
        let a = ChildArgs {
            graph: "/tmp/radarflow-1/graph.toml".into(),
            origin: Some("graphs/demo.toml".into()),
            node: "stats".into(),
            run_id: "abc".into(),
            report: "/tmp/radarflow-1/stats.2.json".into(),
            incarnation: 2,
            plugin_paths: vec!["/opt/plugins".into(), "lib".into()],
            extra: vec!["--log".into(), "debug".into()],
        };
        assert_eq!(ChildArgs::parse(a.to_args()).unwrap(), a);
        let built_in_code = ChildArgs {
            origin: None,
            plugin_paths: Vec::new(),
            extra: Vec::new(),
            ..a
        };
        assert_eq!(
            ChildArgs::parse(built_in_code.to_args()).unwrap(),
            built_in_code
        );
    }

    #[test]
    fn child_args_name_what_is_missing() {
        let e = ChildArgs::parse(["--graph".into(), "g.toml".into()]).unwrap_err();
        assert!(e.to_string().contains("needs --node"), "{e}");
        let e = ChildArgs::parse(["--node".into()]).unwrap_err();
        assert!(e.to_string().contains("--node needs a value"), "{e}");
    }
}
