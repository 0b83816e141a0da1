//! The resolved nodes, once nothing is wrong: each node's plugin, params,
//! edges (in the order its plugin declares its inputs), schemas, run
//! settings and place in the file.

use super::connect::Connections;
use super::schemas::Schemas;
use crate::graph::diagnostic::SourceMap;
use crate::graph::model::{Edge, GraphNode, SourceLocation, SourceRate};
use crate::graph::parse::RawNode;
use crate::node::PluginFactory;
use crate::params::Params;
use std::sync::Arc;

/// The graph's nodes. Only called without diagnostics: every node has its
/// id, plugin, params and output schemas.
pub(super) fn graph_nodes(
    map: &SourceMap<'_>,
    nodes: &[RawNode],
    factories: &[Option<Arc<dyn PluginFactory>>],
    mut params: Vec<Option<Params>>,
    connections: &Connections,
    schemas: Schemas,
) -> Vec<GraphNode> {
    let n = nodes.len();
    let Connections {
        edges, edges_of, ..
    } = connections;
    let Schemas {
        mut outputs,
        inputs: mut input_schemas,
    } = schemas;
    let mut graph_nodes = Vec::with_capacity(n);
    for (i, node) in nodes.iter().enumerate() {
        let f = factories[i].clone().expect("no diagnostics");
        let d = f.descriptor();
        let mut inputs: Vec<Edge> = edges_of[i]
            .iter()
            .map(|&k| &edges[k])
            .map(|e| Edge {
                port: e.port.clone(),
                from_node: e.producer,
                from_port: e.from_port.clone(),
                queue: e.queue,
                timeout_ms: e.timeout_ms,
            })
            .collect();
        inputs.sort_by_key(|e| d.inputs.iter().position(|p| p.name == e.port));
        let (line, column) = map.line_col(node.header.start);
        graph_nodes.push(GraphNode {
            id: node.id.as_ref().expect("no diagnostics").value.clone(),
            plugin_ref: node.plugin.as_ref().expect("no diagnostics").value.clone(),
            factory: f.clone(),
            params: params[i].take().expect("no diagnostics"),
            inputs,
            input_schemas: std::mem::take(&mut input_schemas[i]),
            output_schemas: outputs[i].take().expect("no diagnostics"),
            rate: node
                .rate
                .as_ref()
                .map_or(SourceRate::Unlimited, |r| SourceRate::Hz(r.value)),
            sync: node.sync,
            restart: node.restart,
            isolate: node.isolate,
            deadline: node.deadline,
            location: SourceLocation {
                file: map.file().to_path_buf(),
                line,
                column,
            },
        });
    }
    graph_nodes
}
