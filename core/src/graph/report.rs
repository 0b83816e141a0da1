//! `radarflow check`: the resolved graph in words, with the memory each edge's
//! queue needs.

use super::export::queue_label;
use super::model::{Graph, QueueConfig, RuntimeMode, SourceRate, SyncKey, SyncPolicy};
use crate::message::{MessageLayout, PortSchema, TENSOR_ALIGN};
use std::collections::{HashMap, HashSet};
use std::fmt::Write;

/// Size of one message on an edge.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MessageSize {
    /// Every axis is fixed: the exact buffer size, alignment padding included.
    Fixed(usize),
    /// Some axes are bounded (`<=N`): the largest payload, before padding.
    Max(usize),
    /// Some axis is unbounded (or the schema lists no tensors).
    Dynamic,
}

impl MessageSize {
    /// The size for `schema`.
    pub fn of(schema: &PortSchema) -> MessageSize {
        if let Ok(layout) = MessageLayout::for_schema(schema) {
            MessageSize::Fixed(layout.total_bytes())
        } else if let Some(max) = schema.max_payload_bytes() {
            MessageSize::Max(max)
        } else {
            MessageSize::Dynamic
        }
    }

    /// Bytes per message, when known (exactly or as a bound).
    pub fn bytes(self) -> Option<usize> {
        match self {
            MessageSize::Fixed(b) | MessageSize::Max(b) => Some(b),
            MessageSize::Dynamic => None,
        }
    }
}

/// Memory of one edge's queue.
#[derive(Clone, Debug, PartialEq)]
pub struct EdgeMemory {
    /// Producer node index in [`Graph::nodes`].
    pub from_node: usize,
    /// Producer port.
    pub from_port: String,
    /// Consumer node index.
    pub to_node: usize,
    /// Consumer port.
    pub port: String,
    /// The edge's queue.
    pub queue: QueueConfig,
    /// One message.
    pub message: MessageSize,
    /// `message x (depth + 1)`: the queued messages plus the one being
    /// processed; `None` when the message size is dynamic.
    pub queue_bytes: Option<usize>,
}

/// The memory of every edge, consumers in file order, inputs in declared
/// order.
pub fn edge_memory(graph: &Graph) -> Vec<EdgeMemory> {
    let mut out = Vec::new();
    for (to, node) in graph.nodes.iter().enumerate() {
        for e in &node.inputs {
            let message = graph.nodes[e.from_node]
                .output_schemas
                .get(&e.from_port)
                .or_else(|| node.input_schemas.get(&e.port))
                .map_or(MessageSize::Dynamic, MessageSize::of);
            out.push(EdgeMemory {
                from_node: e.from_node,
                from_port: e.from_port.clone(),
                to_node: to,
                port: e.port.clone(),
                queue: e.queue,
                message,
                queue_bytes: message.bytes().map(|b| b * (e.queue.depth + 1)),
            });
        }
    }
    out
}

/// The edges whose queues live in this process's memory (channels between
/// two threads: every edge in threads mode, none in processes mode), with
/// their sizes; the budget is `[runtime] memory_budget`.
pub fn in_process_edges(graph: &Graph) -> Vec<EdgeMemory> {
    let crossing = crossing_ports(graph);
    edge_memory(graph)
        .into_iter()
        .filter(|e| !crossing.contains(&(e.from_node, e.from_port.as_str())))
        .collect()
}

/// Most edges a memory problem lists by name (the largest).
const MAX_EDGES_LISTED: usize = 10;

/// `src/tensor -> stats/tensor 4 MiB x (4 + 1) = 20 MiB`.
fn edge_text(graph: &Graph, e: &EdgeMemory) -> String {
    let bytes = e.queue_bytes.unwrap_or(0);
    format!(
        "{}/{} -> {}/{} {} x ({} + 1) = {}",
        graph.nodes[e.from_node].id,
        e.from_port,
        graph.nodes[e.to_node].id,
        e.port,
        message_text(e.message),
        e.queue.depth,
        human_bytes(bytes)
    )
}

/// When the queues of the in-process edges need more than `[runtime]
/// memory_budget`: the problem with the numbers (the total, the budget, the
/// largest edges), and the index in `in_process_edges` of the largest edge.
pub fn queue_memory_problem(graph: &Graph) -> Option<(String, usize)> {
    let edges = in_process_edges(graph);
    let total = edges
        .iter()
        .filter_map(|e| e.queue_bytes)
        .fold(0u64, |t, b| t.saturating_add(b as u64));
    let budget = graph.runtime.memory_budget();
    if total <= budget {
        return None;
    }
    let mut sized: Vec<usize> = (0..edges.len())
        .filter(|&i| edges[i].queue_bytes.is_some())
        .collect();
    sized.sort_by_key(|&i| std::cmp::Reverse(edges[i].queue_bytes));
    let mut parts: Vec<String> = sized
        .iter()
        .take(MAX_EDGES_LISTED)
        .map(|&i| edge_text(graph, &edges[i]))
        .collect();
    if sized.len() > MAX_EDGES_LISTED {
        let rest: u64 = sized[MAX_EDGES_LISTED..]
            .iter()
            .filter_map(|&i| edges[i].queue_bytes)
            .fold(0u64, |t, b| t.saturating_add(b as u64));
        parts.push(format!(
            "and {} more edges, {}",
            sized.len() - MAX_EDGES_LISTED,
            human_bytes(rest as usize)
        ));
    }
    let which = if graph.runtime.memory_budget.is_some() {
        ""
    } else {
        ", the default"
    };
    Some((
        format!(
            "the queues of this process need {} ({total} B), over [runtime] memory_budget = {} ({budget} B{which}): {}",
            human_bytes(total as usize),
            human_bytes(budget as usize),
            parts.join(", ")
        ),
        sized[0],
    ))
}

/// Samples a consumer in another process may hold besides its queue: the one
/// being processed, one handed over to the node's thread, one being received.
pub const SHM_IN_FLIGHT: usize = 3;
/// Samples a producer may have lent at once.
pub const SHM_LOANS: usize = 2;

/// Shared memory of one producing port whose messages cross a process
/// boundary: one publish-subscribe service with one segment, sized up front.
#[derive(Clone, Debug, PartialEq)]
pub struct ShmMemory {
    /// Producer node index.
    pub from_node: usize,
    /// Producer port.
    pub from_port: String,
    /// Consumers `(node index, port)`.
    pub readers: Vec<(usize, String)>,
    /// Deepest queue among the readers (every reader's buffer has this size).
    pub depth: usize,
    /// Samples each reader may hold besides its queue.
    pub in_flight: usize,
    /// One message.
    pub message: MessageSize,
    /// Bytes of one sample's payload (the largest message, padding
    /// included), or `None` when the size is dynamic.
    pub slot_bytes: Option<usize>,
    /// Samples in the segment: `readers x (depth + in_flight) + loans`.
    pub slots: usize,
    /// `slot_bytes x slots`.
    pub bytes: Option<usize>,
}

/// Whether the messages of port `port` of node `node` cross a process
/// boundary: the node is isolated, or one of the port's consumers is.
pub fn crosses_processes(graph: &Graph, node: usize, port: &str) -> bool {
    graph.is_isolated(node)
        || graph.nodes.iter().enumerate().any(|(i, n)| {
            graph.is_isolated(i)
                && n.inputs
                    .iter()
                    .any(|e| e.from_node == node && e.from_port == port)
        })
}

/// Every port `(node index, port)` whose messages cross a process boundary
/// (see [`crosses_processes`]), found in one pass over the graph: for many
/// ports, cheaper than asking [`crosses_processes`] for each.
pub fn crossing_ports(graph: &Graph) -> HashSet<(usize, &str)> {
    let mut out = HashSet::new();
    for (i, n) in graph.nodes.iter().enumerate() {
        if graph.is_isolated(i) {
            for port in n.output_schemas.keys() {
                out.insert((i, port.as_str()));
            }
            for e in &n.inputs {
                out.insert((e.from_node, e.from_port.as_str()));
            }
        }
    }
    out
}

/// The shared memory of every port that feeds another process (in
/// processes mode: every connected port), producers in file order.
///
/// In a mixed run (threads mode with `isolate = true` nodes) only those
/// ports have shared memory; edges between two in-process nodes of other
/// ports are channels and take none. An in-process consumer of a port that
/// does feed another process reads the same samples (no copy), so it is one
/// of that segment's readers.
pub fn shm_memory(graph: &Graph) -> Vec<ShmMemory> {
    let mut out: Vec<ShmMemory> = Vec::new();
    let crossing = crossing_ports(graph);
    if crossing.is_empty() {
        return out;
    }
    // Where each port's entry is in `out`.
    let mut index: HashMap<(usize, String), usize> = HashMap::new();
    for e in edge_memory(graph) {
        if !crossing.contains(&(e.from_node, e.from_port.as_str())) {
            continue;
        }
        let consumer = &graph.nodes[e.to_node];
        let in_flight = SHM_IN_FLIGHT
            + if consumer.inputs.len() > 1 {
                e.queue.depth
            } else {
                0
            };
        let i = match index.get(&(e.from_node, e.from_port.clone())) {
            Some(&i) => i,
            None => {
                let schema = graph.nodes[e.from_node].output_schemas.get(&e.from_port);
                let tensors = schema
                    .and_then(|s| s.tensors.as_ref())
                    .map_or(0, |t| t.len());
                let slot_bytes = match e.message {
                    MessageSize::Fixed(b) => Some(b),
                    // Bounded: the payload plus the worst alignment padding.
                    MessageSize::Max(b) => Some(b + tensors * TENSOR_ALIGN),
                    MessageSize::Dynamic => None,
                };
                out.push(ShmMemory {
                    from_node: e.from_node,
                    from_port: e.from_port.clone(),
                    readers: Vec::new(),
                    depth: 0,
                    in_flight: 0,
                    message: e.message,
                    slot_bytes,
                    slots: 0,
                    bytes: None,
                });
                index.insert((e.from_node, e.from_port.clone()), out.len() - 1);
                out.len() - 1
            }
        };
        let s = &mut out[i];
        s.readers.push((e.to_node, e.port.clone()));
        s.depth = s.depth.max(e.queue.depth);
        s.in_flight = s.in_flight.max(in_flight);
    }
    for s in &mut out {
        s.slots = s.readers.len() * (s.depth + s.in_flight) + SHM_LOANS;
        s.bytes = s.slot_bytes.map(|b| b * s.slots);
    }
    out
}

/// Why the edges between processes cannot be laid out: a message of
/// dynamic size, or more shared memory than `[runtime] shm_budget`. Each
/// problem is one line with the numbers.
pub fn shm_problems(graph: &Graph) -> Vec<String> {
    let services = shm_memory(graph);
    let mut problems = Vec::new();
    for s in &services {
        if s.bytes.is_none() {
            problems.push(format!(
                "`{}/{}` feeds another process with messages of dynamic size: shared memory is sized up front, so give the port a bounded shape (`<=N`)",
                graph.nodes[s.from_node].id, s.from_port
            ));
        }
    }
    let total: usize = services.iter().filter_map(|s| s.bytes).sum();
    if let Some(budget) = graph.runtime.shm_budget
        && total as u64 > budget
    {
        let mut parts: Vec<(usize, String)> = services
            .iter()
            .filter_map(|s| {
                s.bytes.map(|b| {
                    (
                        b,
                        format!(
                            "{}/{} {}",
                            graph.nodes[s.from_node].id,
                            s.from_port,
                            human_bytes(b)
                        ),
                    )
                })
            })
            .collect();
        parts.sort_by_key(|p| std::cmp::Reverse(p.0));
        problems.push(format!(
            "the edges between processes need {} ({total} B) of shared memory, over [runtime] shm_budget = {} ({budget} B): {}; lower queue depths or message sizes, or raise the budget",
            human_bytes(total),
            human_bytes(budget as usize),
            parts
                .into_iter()
                .map(|p| p.1)
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }
    problems
}

fn shm_section(graph: &Graph, s: &mut String) {
    let services = shm_memory(graph);
    if services.is_empty() {
        return;
    }
    let _ = writeln!(
        s,
        "
shared memory (edges between processes):"
    );
    let rows: Vec<[String; 5]> = services
        .iter()
        .map(|m| {
            [
                format!("{}/{}", graph.nodes[m.from_node].id, m.from_port),
                m.readers
                    .iter()
                    .map(|(n, p)| format!("{}/{p}", graph.nodes[*n].id))
                    .collect::<Vec<_>>()
                    .join(", "),
                message_text(m.message),
                format!(
                    "{} x ({} + {}) + {SHM_LOANS} = {}",
                    m.readers.len(),
                    m.depth,
                    m.in_flight,
                    m.slots
                ),
                match m.bytes {
                    Some(b) => format!("{} ({b} B)", human_bytes(b)),
                    None => "dynamic".into(),
                },
            ]
        })
        .collect();
    let header = [
        "from",
        "to",
        "message",
        "samples: readers x (depth + in flight) + loans",
        "memory",
    ]
    .map(String::from);
    table(s, &header, &rows);
    let total: usize = services.iter().filter_map(|m| m.bytes).sum();
    let _ = write!(s, "total shared memory: {} ({total} B)", human_bytes(total));
    if let Some(b) = graph.runtime.shm_budget {
        let _ = write!(
            s,
            ", budget {} ({b} B){}",
            human_bytes(b as usize),
            if total as u64 > b { ": OVER" } else { "" }
        );
    }
    s.push('\n');
}

/// Widest a table column is padded to, in characters.
const MAX_COLUMN: usize = 80;

fn table<const N: usize>(s: &mut String, header: &[String; N], rows: &[[String; N]]) {
    // Columns are padded to their widest cell, up to MAX_COLUMN: a longer
    // cell (a node id of 65,536 characters) overflows its own row only, so
    // the table stays as large as its text.
    let mut widths = [0usize; N];
    for row in std::iter::once(header).chain(rows) {
        for (w, c) in widths.iter_mut().zip(row) {
            *w = (*w).max(c.chars().count().min(MAX_COLUMN));
        }
    }
    for row in std::iter::once(header).chain(rows) {
        let line: Vec<String> = row
            .iter()
            .zip(widths)
            .map(|(c, w)| pad_right(c, w))
            .collect();
        let _ = writeln!(s, "  {}", line.join("  ").trim_end());
    }
}

/// `text` followed by spaces up to `width` characters. Written out rather
/// than `format!("{c:<w$}")`: a format width above `u16::MAX` panics, and a
/// node id may be that long.
fn pad_right(text: &str, width: usize) -> String {
    let len = text.chars().count();
    let mut out = String::with_capacity(text.len() + width.saturating_sub(len));
    out.push_str(text);
    out.extend(std::iter::repeat_n(' ', width.saturating_sub(len)));
    out
}

/// `1 MiB`, `1.5 KiB`, `12 B`.
pub(crate) fn human_bytes(bytes: usize) -> String {
    const UNITS: [&str; 4] = ["KiB", "MiB", "GiB", "TiB"];
    if bytes < 1024 {
        return format!("{bytes} B");
    }
    let mut x = bytes as f64;
    let mut unit = "B";
    for u in UNITS {
        if x < 1024.0 {
            break;
        }
        x /= 1024.0;
        unit = u;
    }
    let text = format!("{x:.1}");
    let text = text.strip_suffix(".0").unwrap_or(&text);
    format!("{text} {unit}")
}

fn message_text(m: MessageSize) -> String {
    match m {
        MessageSize::Fixed(b) => human_bytes(b),
        MessageSize::Max(b) => format!("max {}", human_bytes(b)),
        MessageSize::Dynamic => "dynamic".into(),
    }
}

fn sync_text(s: SyncPolicy) -> &'static str {
    match s {
        SyncPolicy::Exact(SyncKey::Sequence) => "exact (sequence)",
        SyncPolicy::Exact(SyncKey::Timestamp) => "exact (timestamp)",
        SyncPolicy::Latest => "latest",
    }
}

/// The resolved graph for `radarflow check`: nodes with plugin, origin,
/// params (defaults included), inputs with their queues and output schemas;
/// then the edges with the memory their queues need, and the total.
pub fn check_report(graph: &Graph) -> String {
    let mut s = String::new();
    let edges = edge_memory(graph);
    let _ = writeln!(
        s,
        "graph `{}` ({}): {} node{}, {} edge{}",
        graph.name,
        graph.file.display(),
        graph.nodes.len(),
        if graph.nodes.len() == 1 { "" } else { "s" },
        edges.len(),
        if edges.len() == 1 { "" } else { "s" },
    );
    if !graph.description.is_empty() {
        let _ = writeln!(s, "  {}", graph.description);
    }
    let isolated = graph.nodes.iter().filter(|n| n.isolate).count();
    let mode = match graph.runtime.mode {
        RuntimeMode::Threads if isolated > 0 => format!(
            "threads, {isolated} node{} isolated in {} own process{} (mixed)",
            if isolated == 1 { "" } else { "s" },
            if isolated == 1 { "its" } else { "their" },
            if isolated == 1 { "" } else { "es" },
        ),
        RuntimeMode::Threads => "threads".into(),
        RuntimeMode::Processes => "processes".into(),
    };
    let _ = writeln!(
        s,
        "runtime: {mode}, log level `{}`",
        graph.runtime.log_level
    );
    for p in &graph.runtime.plugin_path {
        let _ = writeln!(s, "  plugin path: {}", p.display());
    }
    let order: Vec<&str> = graph
        .topo_order
        .iter()
        .map(|&i| graph.nodes[i].id.as_str())
        .collect();
    let _ = writeln!(s, "order: {}", order.join(", "));

    for node in &graph.nodes {
        let d = node.factory.descriptor();
        let _ = writeln!(
            s,
            "\nnode `{}` ({}:{}): plugin `{}` {} ({})",
            node.id,
            node.location.line,
            node.location.column,
            node.plugin_ref,
            d.version,
            node.factory.origin()
        );
        if d.is_source() {
            let rate = match node.rate {
                SourceRate::Unlimited => "as fast as downstream accepts".to_string(),
                SourceRate::Hz(hz) => format!("{hz} Hz"),
            };
            let _ = writeln!(s, "  rate: {rate}");
        }
        if node.inputs.len() > 1 {
            let _ = writeln!(s, "  sync: {}", sync_text(node.sync));
        }
        if let super::model::RestartPolicy::OnFailure {
            max_restarts,
            backoff_ms,
        } = node.restart
        {
            let _ = writeln!(
                s,
                "  restart: on failure, up to {max_restarts} times, backoff {backoff_ms} ms"
            );
        }
        if node.isolate {
            let _ = writeln!(s, "  isolated: own process");
        }
        if node.params.iter().next().is_some() {
            let _ = writeln!(s, "  params:");
            for (k, v) in node.params.iter() {
                let default = d
                    .params
                    .iter()
                    .find(|p| p.name == k)
                    .and_then(|p| p.default.as_ref())
                    .is_some_and(|dv| dv == v);
                let _ = writeln!(
                    s,
                    "    {k} = {v}{}",
                    if default { "  (default)" } else { "" }
                );
            }
        }
        if !node.inputs.is_empty() {
            let _ = writeln!(s, "  inputs:");
            for e in &node.inputs {
                let schema = node
                    .input_schemas
                    .get(&e.port)
                    .map(|p| p.to_string())
                    .unwrap_or_default();
                let _ = writeln!(
                    s,
                    "    {} <- {}/{}  queue {}  {schema}",
                    e.port,
                    graph.nodes[e.from_node].id,
                    e.from_port,
                    queue_label(e)
                );
            }
        }
        if !node.output_schemas.is_empty() {
            let _ = writeln!(s, "  outputs:");
            for (port, schema) in &node.output_schemas {
                let _ = writeln!(s, "    {port}: {schema}");
            }
        }
    }

    let _ = writeln!(s, "\nedges:");
    let rows: Vec<[String; 5]> = edges
        .iter()
        .map(|e| {
            [
                format!("{}/{}", graph.nodes[e.from_node].id, e.from_port),
                format!("{}/{}", graph.nodes[e.to_node].id, e.port),
                format!(
                    "{}/{}",
                    match e.queue.policy {
                        super::model::QueuePolicy::Block => "block",
                        super::model::QueuePolicy::DropOldest => "drop_oldest",
                    },
                    e.queue.depth
                ),
                message_text(e.message),
                match e.queue_bytes {
                    Some(b) => format!("{} ({b} B)", human_bytes(b)),
                    None => "dynamic".into(),
                },
            ]
        })
        .collect();
    let header = ["from", "to", "queue", "message", "queue memory"].map(String::from);
    table(&mut s, &header, &rows);
    let total: usize = edges.iter().filter_map(|e| e.queue_bytes).sum();
    let dynamic = edges.iter().filter(|e| e.queue_bytes.is_none()).count();
    let bounded = edges
        .iter()
        .any(|e| matches!(e.message, MessageSize::Max(_)));
    let _ = write!(s, "total queue memory: {} ({total} B)", human_bytes(total));
    if bounded {
        s.push_str(", at most");
    }
    if dynamic > 0 {
        let _ = write!(
            s,
            ", plus {dynamic} edge{} of dynamic size",
            if dynamic == 1 { "" } else { "s" }
        );
    }
    if graph.runtime.mode == RuntimeMode::Threads {
        let budget = graph.runtime.memory_budget();
        let _ = write!(
            s,
            "; memory budget {} ({budget} B{})",
            human_bytes(budget as usize),
            if graph.runtime.memory_budget.is_some() {
                ""
            } else {
                ", the default"
            }
        );
    }
    s.push('\n');
    shm_section(graph, &mut s);
    s
}
