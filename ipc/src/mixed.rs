//! The parent's own nodes in a mixed run: threads mode with some nodes
//! `isolate = true`. The isolated nodes are children (see [`crate::supervisor`]);
//! every other node is a thread of the parent, run by the core executor.
//! Edges between two threads are crossbeam channels; a port that feeds a
//! child publishes on its iceoryx2 service, so the producing plugin writes
//! straight into the loaned sample, and a thread that consumes such a port
//! (a child's, or a parent port that also feeds a child) receives the
//! samples themselves as messages, through a receiving thread as in a
//! child. Nothing is copied across the boundary.

use crate::child::{InputReport, PortReport, input_bridge, output_ports};
pub use crate::error::MixedError;
use crate::error::PortError;
use crate::io::{CONNECT_TIMEOUT, InputBridge, ShmOutputs};
use crate::transport::EdgeService;
use radarflow_core::executor::{
    Boundary, ExternalOutputs, RunReport, SingleInput, StopSignal, start_with,
};
use radarflow_core::graph::{Graph, ShmMemory};
use std::collections::BTreeMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

/// What the parent's threads did.
pub struct LocalRun {
    /// The threads executor's report: the parent's nodes and the edges
    /// between them.
    pub report: RunReport,
    /// `(node index, port)` of every parent port with a service.
    pub outputs: Vec<(usize, PortReport)>,
    /// `(node index, input)` of every parent input fed over shared memory.
    pub inputs: Vec<(usize, InputReport)>,
}

struct Prepared {
    local: Vec<bool>,
    outputs: BTreeMap<usize, ShmOutputs>,
    inputs: BTreeMap<(usize, usize), SingleInput>,
}

impl Boundary for Prepared {
    fn is_local(&self, node: usize) -> bool {
        self.local[node]
    }

    fn input(&mut self, node: usize, input: usize) -> Option<SingleInput> {
        self.inputs.remove(&(node, input))
    }

    fn outputs(&mut self, node: usize) -> Option<Box<dyn ExternalOutputs>> {
        self.outputs
            .remove(&node)
            .map(|o| Box::new(o) as Box<dyn ExternalOutputs>)
    }
}

type PortCounters = (usize, String, Arc<AtomicU64>, Option<Arc<AtomicU64>>);

/// Runs every node of `graph` that is not isolated as a thread of this
/// process, until they end. `services` are the run's shared-memory
/// services by producing port (opened by the supervisor); `children_done`
/// is raised once every child has ended for good, which ends the inputs
/// fed by children even where no end of stream could be sent.
pub fn run_local(
    graph: &Graph,
    memory: &[ShmMemory],
    services: &[(usize, String, Arc<EdgeService>)],
    stop: StopSignal,
    children_done: Arc<AtomicBool>,
) -> Result<LocalRun, MixedError> {
    let r = prepare_and_run(graph, memory, services, &stop, children_done);
    if r.is_err() {
        stop.request();
    }
    r
}

fn prepare_and_run(
    graph: &Graph,
    memory: &[ShmMemory],
    services: &[(usize, String, Arc<EdgeService>)],
    stop: &StopSignal,
    children_done: Arc<AtomicBool>,
) -> Result<LocalRun, MixedError> {
    let open = &|m: &ShmMemory| -> Result<Arc<EdgeService>, PortError> {
        services
            .iter()
            .find(|(n, p, _)| *n == m.from_node && *p == m.from_port)
            .map(|(_, _, s)| s.clone())
            .ok_or_else(|| PortError::NoService {
                port: format!("{}/{}", graph.nodes[m.from_node].id, m.from_port),
            })
    };
    let port_error = |i: usize| {
        move |source| MixedError::Port {
            node: graph.nodes[i].id.clone(),
            source,
        }
    };
    let local: Vec<bool> = (0..graph.nodes.len())
        .map(|i| !graph.is_isolated(i))
        .collect();
    let crossing = |node: usize, port: &str| {
        memory
            .iter()
            .any(|m| m.from_node == node && m.from_port == port)
    };

    // As in a child: publishers first, then inputs (each waits for its
    // publisher), then wait for the readers of our publishers.
    let mut outputs = BTreeMap::new();
    let mut waits = Vec::new();
    let mut port_counters: Vec<PortCounters> = Vec::new();
    for (i, node) in graph.nodes.iter().enumerate() {
        let desc = node.factory.descriptor();
        if !local[i] || !desc.outputs.iter().any(|p| crossing(i, &p.name)) {
            continue;
        }
        let (ports, w) = output_ports(graph, i, memory, open).map_err(port_error(i))?;
        for (p, d) in ports.iter().zip(&desc.outputs) {
            if crossing(i, &d.name) {
                port_counters.push((i, d.name.clone(), p.sent.clone(), p.blocked_ns()));
            }
        }
        waits.extend(w);
        outputs.insert(i, ShmOutputs { ports });
    }
    let local_done = Arc::new(AtomicBool::new(false));
    let mut inputs = BTreeMap::new();
    let mut bridges: Vec<(usize, String, InputBridge)> = Vec::new();
    for (i, node) in graph.nodes.iter().enumerate() {
        if !local[i] {
            continue;
        }
        for (k, e) in node.inputs.iter().enumerate() {
            if !crossing(e.from_node, &e.from_port) {
                continue;
            }
            let done = if local[e.from_node] {
                local_done.clone()
            } else {
                children_done.clone()
            };
            let (bridge, input) =
                input_bridge(graph, i, e, memory, open, done).map_err(port_error(i))?;
            inputs.insert((i, k), input);
            bridges.push((i, e.port.clone(), bridge));
        }
    }
    for (s, n) in &waits {
        let stopping =
            || stop.is_requested() || crate::transport::FINISHING.load(Ordering::Relaxed);
        if !s.wait_for_readers_unless(*n, CONNECT_TIMEOUT, stopping) {
            tracing::warn!(
                service = %s.spec.name,
                "only {} of {n} consumers connected; going on",
                s.ready_readers()
            );
        }
    }

    let mut boundary = Prepared {
        local,
        outputs,
        inputs,
    };
    let running = start_with(graph, stop.clone(), &mut boundary).map_err(MixedError::Start);
    let report = running.map(|r| r.wait());
    // Every thread has ended (or none started): the receiving threads stop
    // as their consumer is gone; raise `done` for the ones of nodes that
    // never started.
    drop(boundary);
    local_done.store(true, Ordering::Release);
    let mut input_reports = Vec::new();
    for (node, port, mut b) in bridges {
        b.join();
        input_reports.push((
            node,
            InputReport {
                port,
                dropped_full: b.counters.dropped_full.load(Ordering::Relaxed),
                dropped_unmatched: b.stats.dropped_unmatched.load(Ordering::Relaxed),
                sequence_gaps: b.counters.sequence_gaps.load(Ordering::Relaxed),
                sequence_repeats: b.counters.sequence_repeats.load(Ordering::Relaxed),
                sequence_span: None,
                max_queued: b.counters.max_queued.load(Ordering::Relaxed),
                timeouts: b.stats.timeouts.load(Ordering::Relaxed),
            },
        ));
    }
    let output_reports = port_counters
        .into_iter()
        .map(|(node, port, sent, blocked)| {
            (
                node,
                PortReport {
                    port,
                    sent: sent.load(Ordering::Relaxed),
                    blocked_ns: blocked.map_or(0, |b| b.load(Ordering::Relaxed)),
                },
            )
        })
        .collect();
    Ok(LocalRun {
        report: report?,
        outputs: output_reports,
        inputs: input_reports,
    })
}
