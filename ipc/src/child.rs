//! One node in its own process: `radarflow __node --graph FILE --node ID
//! --run-id R --report FILE`, started by the supervisor. It loads the same
//! graph with the same overrides, opens the services of its edges, runs the
//! node with the core executor's rules and writes its figures as JSON.

use crate::io::{CONNECT_TIMEOUT, InputBridge, ShmOutPort, ShmOutputs};
use crate::transport::{EdgeService, ServiceSpec, cleanup_dead_nodes, open_node};
use radarflow_core::executor::{
    NodeFailure, NodeMetrics, SingleInput, StopSignal, run_single_node,
};
use radarflow_core::graph::{Edge, Graph, QueuePolicy, RestartPolicy, ShmMemory, shm_memory};
use serde::{Deserialize, Serialize};
use std::path::Path;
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
    open: impl Fn(&ShmMemory) -> Result<Arc<EdgeService>, String>,
) -> Result<(Vec<ShmOutPort>, Vec<ReaderWait>), String> {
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
        ports.push(ShmOutPort::new(&p.name, schema, service, notify, restart)?);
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
    open: impl Fn(&ShmMemory) -> Result<Arc<EdgeService>, String>,
    done: Arc<AtomicBool>,
) -> Result<(InputBridge, SingleInput), String> {
    let m = services
        .iter()
        .find(|m| m.from_node == e.from_node && m.from_port == e.from_port)
        .ok_or_else(|| format!("input `{}` has no shared-memory service", e.port))?;
    let schema = graph.nodes[e.from_node]
        .output_schemas
        .get(&e.from_port)
        .cloned()
        .ok_or_else(|| format!("input `{}`: no schema for its producer", e.port))?;
    let (bridge, receiver) = InputBridge::start(
        open(m)?,
        schema,
        e.queue.depth,
        e.queue.spin,
        done,
        format!("{}/{}", graph.nodes[index].id, e.port),
    )?;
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
    /// Most samples taken in one wake-up.
    pub max_queued: u64,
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

/// Runs node `node_id` of `graph` in this process. Returns the exit code:
/// 0 when the node ended cleanly, 1 when it failed, 2 when it could not
/// start.
pub fn run_child(graph: &Graph, node_id: &str, run_id: &str, report: &Path) -> u8 {
    let Some(index) = graph.nodes.iter().position(|n| n.id == node_id) else {
        eprintln!("error: the graph has no node `{node_id}`");
        return 2;
    };
    let stop = StopSignal::new();
    let on_signal = stop.clone();
    // SIGINT (a terminal's Ctrl-C reaches the whole group) and SIGTERM (the
    // supervisor stopping sources): stop producing; the rest drains.
    if let Err(e) = ctrlc::set_handler(move || on_signal.request()) {
        tracing::warn!("signal handling unavailable: {e}");
    }
    match run(graph, index, run_id, stop) {
        Ok(r) => {
            let failed = r.failure.is_some();
            let written = std::fs::File::create(report)
                .map_err(|e| e.to_string())
                .and_then(|f| serde_json::to_writer(f, &r).map_err(|e| e.to_string()));
            if let Err(e) = written {
                eprintln!("error: cannot write {}: {e}", report.display());
                return 2;
            }
            u8::from(failed)
        }
        Err(e) => {
            eprintln!("error: node `{node_id}`: {e}");
            2
        }
    }
}

fn run(graph: &Graph, index: usize, run_id: &str, stop: StopSignal) -> Result<ChildReport, String> {
    let gnode = &graph.nodes[index];
    let node = open_node(&format!("rf-{}", gnode.id))?;
    let services = shm_memory(graph);
    let open = &|m: &ShmMemory| -> Result<Arc<EdgeService>, String> {
        EdgeService::open(&node, &spec_for(graph, run_id, m)).map(Arc::new)
    };

    // Publishers first, then inputs (each waits for its publisher), then
    // wait for our readers: no two children wait on each other.
    let desc = gnode.factory.descriptor();
    let (ports, waits) = output_ports(graph, index, &services, open)?;
    let done = Arc::new(AtomicBool::new(false));
    let mut bridges = Vec::new();
    let mut inputs = Vec::new();
    for e in &gnode.inputs {
        let bridge = input_bridge(graph, index, e, &services, open, done.clone())?;
        inputs.push(bridge.1);
        bridges.push((e.port.clone(), bridge.0));
    }

    for (s, n) in &waits {
        if !s.wait_for_readers(*n, CONNECT_TIMEOUT) {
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

    let single = run_single_node(graph, index, inputs, ShmOutputs { ports }, stop);

    done.store(true, Ordering::Release);
    let mut input_reports = Vec::new();
    for (port, b) in &mut bridges {
        b.join();
        input_reports.push(InputReport {
            port: port.clone(),
            dropped_full: b.counters.dropped_full.load(Ordering::Relaxed),
            dropped_unmatched: b.stats.dropped_unmatched.load(Ordering::Relaxed),
            sequence_gaps: b.counters.sequence_gaps.load(Ordering::Relaxed),
            max_queued: b.counters.max_queued.load(Ordering::Relaxed),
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
