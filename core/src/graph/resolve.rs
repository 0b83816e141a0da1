//! Second pass: plugins, params, connections, cycles and schemas, from the
//! raw model of [`super::parse`] to a [`Graph`].
//!
//! Every check runs even after others failed, but a check that depends on a
//! node that already failed is skipped, so one mistake gives one message.
//!
//! [`resolve`] runs the steps in this order (the order of the diagnostics):
//!
//! 1. [`plugins::search_path`]: `[runtime] plugin_path`, before any plugin is
//!    looked up;
//! 2. [`ids`]: node ids (the first node with an id owns it), then the
//!    command line's overrides sorted by node;
//! 3. [`plugins::factories`]: each node's plugin;
//! 4. [`node_params`]: each node's params, overrides applied, defaults filled
//!    in; then [`plugins::check_source_rates`] (`rate_hz` on sources only);
//! 5. [`connect`]: inputs to producers' outputs, and every declared input
//!    connected;
//! 6. [`cycles`]: one diagnostic per cycle, and the topological order;
//! 7. [`schemas`]: schemas propagated producers first, each input checked;
//! 8. [`build`]: the [`Graph`] out of it all, when nothing is wrong;
//! 9. [`memory`]: the queue memory inside this process against the budget.

mod build;
mod connect;
mod cycles;
mod ids;
mod memory;
mod node_params;
mod plugins;
mod schemas;

use super::diagnostic::{Diagnostic, SourceMap, Suggester};
use super::model::{Graph, RuntimeConfig, RuntimeMode};
use super::overrides::ParamOverride;
use super::parse::{RawGraph, Span};
use crate::registry::PluginRegistry;
use std::path::PathBuf;

/// A connection that names an existing producer node.
struct RawEdge {
    consumer: usize,
    port: String,
    producer: usize,
    from_port: String,
    /// The `"node/port"` text and its span.
    from: String,
    span: Span,
    queue: super::model::QueueConfig,
    timeout_ms: Option<u64>,
}

struct Resolver<'m, 'f> {
    map: &'m SourceMap<'f>,
    diags: Vec<Diagnostic>,
    /// Suggestions among the graph's own names (ids, outputs), whose number
    /// grows with the graph: one budget for the whole load.
    suggest: Suggester,
}

/// Most names a help line lists ("the nodes are: ...").
const MAX_LISTED: usize = 20;

impl Resolver<'_, '_> {
    fn push(&mut self, span: Span, key: String, message: String, help: Option<String>) {
        self.diags
            .push(self.map.at(span, key, message).with_help(help));
    }

    fn push_cli(&mut self, key: String, message: String, help: Option<String>) {
        self.diags
            .push(self.map.command_line(key, message).with_help(help));
    }
}

fn list(names: &[String]) -> String {
    names
        .iter()
        .map(|n| format!("`{n}`"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// `[runtime] record_ports`: each entry must name an output port of a node
/// whose plugin was found (a node whose plugin is missing is reported
/// already).
fn record_ports(
    r: &mut Resolver<'_, '_>,
    entries: &[super::parse::At<String>],
    nodes: &[super::parse::RawNode],
    factories: &[Option<std::sync::Arc<dyn crate::node::PluginFactory>>],
) {
    if entries.is_empty() {
        return;
    }
    let mut outputs = Vec::new();
    let mut unresolved = Vec::new();
    for (node, f) in nodes.iter().zip(factories) {
        let Some(id) = &node.id else { continue };
        match f {
            Some(f) => outputs.extend(
                f.descriptor()
                    .outputs
                    .iter()
                    .map(|o| format!("{}/{}", id.value, o.name)),
            ),
            None => unresolved.push(id.value.as_str()),
        }
    }
    for e in entries {
        let node = e.value.split_once('/').map(|(n, _)| n);
        if outputs.contains(&e.value) || node.is_some_and(|n| unresolved.contains(&n)) {
            continue;
        }
        let help = super::diagnostic::did_you_mean(&e.value, outputs.iter().map(String::as_str))
            .or_else(|| Some(format!("the output ports are: {}", list(&outputs))));
        r.push(
            e.span.clone(),
            "runtime.record_ports".into(),
            format!(
                "[runtime]: record_ports entry {:?} is not an output port (\"node/port\")",
                e.value
            ),
            help,
        );
    }
}

/// Checks everything that needs plugins and builds the graph when nothing is
/// wrong. `diags` holds the problems of the first pass; the graph is built
/// only when, at the end, there are none at all.
pub(crate) fn resolve(
    map: &SourceMap<'_>,
    raw: RawGraph,
    registry: &mut PluginRegistry,
    overrides: &[ParamOverride],
    diags: Vec<Diagnostic>,
) -> Result<Graph, Vec<Diagnostic>> {
    let mut r = Resolver {
        map,
        diags,
        suggest: Suggester::new(),
    };
    let base_dir = map.file().parent().map(PathBuf::from).unwrap_or_default();
    let nodes = &raw.nodes;
    let n = nodes.len();

    let plugin_path = plugins::search_path(&mut r, &raw.plugin_path, &base_dir, registry);
    let ids = ids::NodeIds::collect(&mut r, nodes);
    let overrides_of = ids.overrides_by_node(&mut r, overrides);
    let factories = plugins::factories(&mut r, nodes, registry, &base_dir);
    let params = node_params::params(&mut r, nodes, &factories, &ids, &overrides_of);
    plugins::check_source_rates(&mut r, nodes, &factories);
    let connections = connect::connect(&mut r, nodes, &factories, &ids);
    record_ports(&mut r, &raw.record_ports, nodes, &factories);
    let in_cycle = cycles::report_cycles(&mut r, nodes, &connections);
    // Topological order (ties in file order); nodes on cycles never get in.
    let topo = cycles::topo_order(n, &connections.edges);
    let schemas = schemas::propagate(
        &mut r,
        nodes,
        &factories,
        &params,
        &connections,
        &in_cycle,
        &topo,
    );

    if !r.diags.is_empty() {
        return Err(r.diags);
    }

    // Everything checked: build the graph.
    let graph_nodes = build::graph_nodes(map, nodes, &factories, params, &connections, schemas);
    let graph = Graph {
        name: raw.name,
        description: raw.description,
        file: map.file().to_path_buf(),
        runtime: RuntimeConfig {
            mode: raw.mode.unwrap_or(RuntimeMode::Threads),
            plugin_path,
            log_level: raw
                .log_level
                .unwrap_or_else(|| RuntimeConfig::default().log_level),
            shm_budget: raw.shm_budget,
            memory_budget: raw.memory_budget.as_ref().map(|b| b.value),
            watchdog_ms: raw.watchdog_ms.unwrap_or(super::DEFAULT_WATCHDOG_MS),
            record: raw.record.as_ref().map(|p| base_dir.join(&p.value)),
            record_ports: raw.record_ports.iter().map(|p| p.value.clone()).collect(),
        },
        nodes: graph_nodes,
        topo_order: topo,
    };

    // Queue memory inside this process, against the budget: refused here
    // so that check and run refuse the same graphs.
    if memory::queue_memory_refused(
        &mut r,
        &graph,
        nodes,
        &connections,
        raw.memory_budget.as_ref(),
    ) {
        return Err(r.diags);
    }
    Ok(graph)
}
