//! The memory budget: the queues between threads of this process against
//! `[runtime] memory_budget`, checked on the built graph so that `check` and
//! `run` refuse the same graphs; reported at the input with the largest
//! queue.

use super::Resolver;
use super::connect::Connections;
use crate::graph::model::Graph;
use crate::graph::parse::{At, RawNode};
use crate::graph::report::{in_process_edges, queue_memory_problem};

/// Reports the graph's queue memory when it is over the budget
/// (`memory_budget`: the one the file sets, if any); returns whether it was.
pub(super) fn queue_memory_refused(
    r: &mut Resolver<'_, '_>,
    graph: &Graph,
    nodes: &[RawNode],
    connections: &Connections,
    memory_budget: Option<&At<u64>>,
) -> bool {
    let Connections {
        edges, edges_of, ..
    } = connections;
    let Some((message, largest)) = queue_memory_problem(graph) else {
        return false;
    };
    let e = &in_process_edges(graph)[largest];
    let span = edges_of[e.to_node]
        .iter()
        .map(|&k| &edges[k])
        .find(|raw| raw.port == e.port)
        .map_or(nodes[e.to_node].header.clone(), |raw| raw.span.clone());
    let node = &nodes[e.to_node];
    let budget_help = match memory_budget {
        Some(_) => "or raise `memory_budget` under [runtime]",
        None => "or set `memory_budget = \"8GiB\"` (say) under [runtime]",
    };
    r.push(
        span,
        node.key(&format!("inputs.{}", e.port)),
        message,
        Some(format!(
            "lower the queue depths or message sizes (the largest queue is this input's), {budget_help}"
        )),
    );
    true
}
