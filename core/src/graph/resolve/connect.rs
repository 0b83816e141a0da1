//! Connections: each input's `"node/port"` resolved to a producer's output
//! (the port declared by the consumer's plugin, the producer there, not the
//! node itself, its output declared), and every declared input connected.

use super::ids::NodeIds;
use super::{RawEdge, Resolver, list};
use crate::graph::diagnostic::{MAX_CANDIDATES, Suggester, did_you_mean};
use crate::graph::parse::{RawInput, RawNode};
use crate::node::PluginFactory;
use crate::plugin::PluginDescriptor;
use std::collections::HashMap;
use std::sync::Arc;

/// The graph's edges, as far as they could be resolved.
pub(super) struct Connections {
    /// Every input that names an existing producer and output.
    pub(super) edges: Vec<RawEdge>,
    /// Each node's edges (indices in `edges`), for the passes after this
    /// one (a filter over every edge per node would be quadratic in the
    /// graph's size).
    pub(super) edges_of: Vec<Vec<usize>>,
    /// Whether each node's inputs are all connected and resolved.
    pub(super) inputs_ok: Vec<bool>,
}

/// What resolving a connection looks at: the nodes, their plugins, their
/// ids and every `"node/port"` output (for suggestions).
struct Wiring<'a> {
    nodes: &'a [RawNode],
    factories: &'a [Option<Arc<dyn PluginFactory>>],
    ids: &'a HashMap<&'a str, usize>,
    id_list: &'a [&'a str],
    all_outputs: Vec<String>,
}

/// Resolves every node's inputs; what is wrong is reported.
pub(super) fn connect(
    r: &mut Resolver<'_, '_>,
    nodes: &[RawNode],
    factories: &[Option<Arc<dyn PluginFactory>>],
    ids: &NodeIds<'_>,
) -> Connections {
    let n = nodes.len();
    let all_outputs: Vec<String> = nodes
        .iter()
        .enumerate()
        .filter_map(|(i, node)| Some((node.id.as_ref()?, factories[i].as_ref()?)))
        .flat_map(|(id, f)| {
            f.descriptor()
                .outputs
                .iter()
                .map(move |o| format!("{}/{}", id.value, o.name))
        })
        .collect();
    let wiring = Wiring {
        nodes,
        factories,
        ids: &ids.owner,
        id_list: &ids.sorted,
        all_outputs,
    };
    let mut edges: Vec<RawEdge> = Vec::new();
    let mut inputs_ok = vec![true; n];
    for (i, node) in nodes.iter().enumerate() {
        let desc = factories[i].as_ref().map(|f| f.descriptor());
        for input in &node.inputs {
            match wiring.input(r, i, desc, input) {
                Some(edge) => edges.push(edge),
                None => inputs_ok[i] = false,
            }
        }
        // Every declared input must be connected.
        if let Some(d) = desc
            && !wiring.all_connected(r, i, d)
        {
            inputs_ok[i] = false;
        }
    }

    // Each node's edges, for the passes below (a filter over every edge per
    // node would be quadratic in the graph's size).
    let mut edges_of: Vec<Vec<usize>> = vec![Vec::new(); n];
    for (k, e) in edges.iter().enumerate() {
        edges_of[e.consumer].push(k);
    }

    Connections {
        edges,
        edges_of,
        inputs_ok,
    }
}

impl Wiring<'_> {
    fn nearest_output(&self, s: &Suggester, text: &str) -> Option<String> {
        s.did_you_mean(text, self.all_outputs.iter().map(String::as_str))
    }

    /// The edge of input `input` of node `i` (`desc`: its plugin's
    /// declaration, if it has one), or `None` when it cannot be resolved
    /// (reported, except an input whose `from` the parser already refused).
    fn input(
        &self,
        r: &mut Resolver<'_, '_>,
        i: usize,
        desc: Option<&PluginDescriptor>,
        input: &RawInput,
    ) -> Option<RawEdge> {
        let node = &self.nodes[i];
        let ids = self.ids;
        let id_list = self.id_list;
        let key = node.key(&format!("inputs.{}", input.port));
        let from = input.from.as_ref()?;
        let what = format!(
            "{}: input `{}` = {:?}",
            node.label(),
            input.port,
            from.value
        );
        if let Some(d) = desc
            && !d.inputs.iter().any(|p| p.name == input.port)
        {
            let declared: Vec<String> = d.inputs.iter().map(|p| p.name.clone()).collect();
            let help = if declared.is_empty() {
                Some(format!(
                    "plugin `{}` is a source: it takes no inputs",
                    d.name
                ))
            } else {
                did_you_mean(&input.port, declared.iter().map(String::as_str))
                    .or_else(|| Some(format!("its inputs are: {}", list(&declared))))
            };
            r.push(
                input.port_span.clone(),
                key,
                format!(
                    "{}: plugin `{}` has no input `{}`",
                    node.label(),
                    d.name,
                    input.port
                ),
                help,
            );
            return None;
        }
        let parts = from
            .value
            .split_once('/')
            .filter(|(a, b)| !a.is_empty() && !b.is_empty() && !b.contains('/'));
        let Some((pnode, pport)) = parts else {
            let help = ids
                .get(from.value.as_str())
                .and_then(|&p| self.factories[p].as_ref())
                .and_then(|f| f.descriptor().outputs.first())
                .map(|o| format!("did you mean `{}/{}`?", from.value, o.name))
                .or_else(|| self.nearest_output(&r.suggest, &from.value));
            r.push(
                from.span.clone(),
                key,
                format!("{what}: expected \"node/port\""),
                help,
            );
            return None;
        };
        let Some(&p) = ids.get(pnode) else {
            let help = self
                .nearest_output(&r.suggest, &from.value)
                .or_else(|| r.suggest.did_you_mean(pnode, id_list.iter().copied()));
            r.push(
                from.span.clone(),
                key,
                format!("{what}: no node `{pnode}`"),
                help,
            );
            return None;
        };
        if p == i {
            r.push(
                from.span.clone(),
                key,
                format!("{what}: a node cannot feed itself"),
                Some("connect the input to another node's output".into()),
            );
            return None;
        }
        if let Some(pf) = &self.factories[p] {
            let pd = pf.descriptor();
            if !pd.outputs.iter().any(|o| o.name == pport) {
                let outs: Vec<String> = pd.outputs.iter().map(|o| o.name.clone()).collect();
                let help = if outs.is_empty() {
                    Some(format!("plugin `{}` is a sink: it has no outputs", pd.name))
                } else {
                    self.nearest_output(&r.suggest, &from.value)
                        .or_else(|| Some(format!("the outputs of `{pnode}` are: {}", list(&outs))))
                };
                r.push(
                    from.span.clone(),
                    key,
                    format!("{what}: node `{pnode}` has no output `{pport}`"),
                    help,
                );
                return None;
            }
        }
        Some(RawEdge {
            consumer: i,
            port: input.port.clone(),
            producer: p,
            from_port: pport.to_string(),
            from: from.value.clone(),
            span: from.span.clone(),
            queue: input.queue,
            timeout_ms: input.timeout_ms,
        })
    }

    /// Whether every input `d` declares is connected in node `i`; each one
    /// that is not is reported with a connection to offer.
    fn all_connected(&self, r: &mut Resolver<'_, '_>, i: usize, d: &PluginDescriptor) -> bool {
        let node = &self.nodes[i];
        let mut ok = true;
        for port in &d.inputs {
            if node.inputs.iter().any(|inp| inp.port == port.name) {
                continue;
            }
            ok = false;
            // The first compatible output among the first nodes: the
            // hint must not cost a pass over a huge graph per input.
            let candidate =
                self.nodes
                    .iter()
                    .enumerate()
                    .take(MAX_CANDIDATES)
                    .find_map(|(j, other)| {
                        let f = self.factories[j].as_ref().filter(|_| j != i)?;
                        let id = other.id.as_ref()?;
                        f.descriptor()
                            .outputs
                            .iter()
                            .find(|o| port.schema.check_accepts(&o.schema).is_ok())
                            .map(|o| format!("{}/{}", id.value, o.name))
                    });
            let help = match candidate {
                Some(c) => format!("connect it: `inputs = {{ {} = \"{c}\" }}`", port.name),
                None => format!("connect it: `inputs = {{ {} = \"node/port\" }}`", port.name),
            };
            r.push(
                node.inputs_span.clone().unwrap_or(node.header.clone()),
                node.key(&format!("inputs.{}", port.name)),
                format!(
                    "{}: input `{}` is not connected ({})",
                    node.label(),
                    port.name,
                    port.doc
                ),
                Some(help),
            );
        }
        ok
    }
}
