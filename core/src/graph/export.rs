//! Drawing a graph: Graphviz DOT and Mermaid flowcharts.
//!
//! Nodes are labelled with their id and plugin; edges with the ports they
//! join and their queue (`block/4`). Sources and sinks get their own shapes
//! and colours.

use super::model::{Edge, Graph, GraphNode, QueuePolicy};
use std::fmt::Write;

fn policy_name(p: QueuePolicy) -> &'static str {
    match p {
        QueuePolicy::Block => "block",
        QueuePolicy::DropOldest => "drop_oldest",
    }
}

/// `block/4`: the queue of an edge, as drawn and reported.
pub(crate) fn queue_label(e: &Edge) -> String {
    format!("{}/{}", policy_name(e.queue.policy), e.queue.depth)
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Role {
    Source,
    Sink,
    Stage,
}

fn role(node: &GraphNode) -> Role {
    let d = node.factory.descriptor();
    if d.is_source() {
        Role::Source
    } else if d.outputs.is_empty() {
        Role::Sink
    } else {
        Role::Stage
    }
}

fn dot_quote(s: &str) -> String {
    let mut out = String::with_capacity(s.len() + 2);
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

/// The graph as a Graphviz `digraph` (render with `dot -Tsvg`).
pub fn to_dot(graph: &Graph) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "digraph {} {{", dot_quote(&graph.name));
    s.push_str("    rankdir=LR;\n");
    s.push_str("    node [shape=box, style=\"rounded,filled\", fillcolor=\"#eef2f7\", fontname=\"Helvetica\"];\n");
    s.push_str("    edge [fontname=\"Helvetica\", fontsize=10];\n");
    for node in &graph.nodes {
        let label = dot_quote(&format!("{}\n({})", node.id, node.plugin_ref));
        let style = match role(node) {
            Role::Source => ", shape=invhouse, style=filled, fillcolor=\"#d9f2d9\"",
            Role::Sink => ", shape=house, style=filled, fillcolor=\"#f7dede\"",
            Role::Stage => "",
        };
        let _ = writeln!(s, "    {} [label={label}{style}];", dot_quote(&node.id));
    }
    for node in &graph.nodes {
        for e in &node.inputs {
            let from = &graph.nodes[e.from_node].id;
            let label = dot_quote(&format!(
                "{} -> {}\n{}",
                e.from_port,
                e.port,
                queue_label(e)
            ));
            let _ = writeln!(
                s,
                "    {} -> {} [label={label}];",
                dot_quote(from),
                dot_quote(&node.id)
            );
        }
    }
    s.push_str("}\n");
    s
}

fn mermaid_text(s: &str) -> String {
    s.replace('"', "#quot;")
}

/// The graph as a Mermaid `flowchart LR` (renders in GitHub Markdown).
///
/// Mermaid ids are `n0`, `n1`... (node ids may hold `-`, which Mermaid reads
/// as an arrow); the labels carry the real ids.
pub fn to_mermaid(graph: &Graph) -> String {
    let mut s = String::from("flowchart LR\n");
    for (i, node) in graph.nodes.iter().enumerate() {
        let label = mermaid_text(&format!("{}<br/>({})", node.id, node.plugin_ref));
        let shape = match role(node) {
            Role::Source => format!("n{i}([\"{label}\"])"),
            Role::Sink => format!("n{i}[[\"{label}\"]]"),
            Role::Stage => format!("n{i}[\"{label}\"]"),
        };
        let _ = writeln!(s, "    {shape}");
    }
    for (i, node) in graph.nodes.iter().enumerate() {
        for e in &node.inputs {
            let label = mermaid_text(&format!(
                "{} -> {}<br/>{}",
                e.from_port,
                e.port,
                queue_label(e)
            ));
            let _ = writeln!(s, "    n{} -->|\"{label}\"| n{i}", e.from_node);
        }
    }
    s.push_str("    classDef source fill:#d9f2d9,stroke:#4a8a4a;\n");
    s.push_str("    classDef sink fill:#f7dede,stroke:#a04a4a;\n");
    for (class, want) in [("source", Role::Source), ("sink", Role::Sink)] {
        let ids: Vec<String> = graph
            .nodes
            .iter()
            .enumerate()
            .filter(|(_, n)| role(n) == want)
            .map(|(i, _)| format!("n{i}"))
            .collect();
        if !ids.is_empty() {
            let _ = writeln!(s, "    class {} {class};", ids.join(","));
        }
    }
    s
}
