//! Second pass: plugins, params, connections, cycles and schemas, from the
//! raw model of [`super::parse`] to a [`Graph`].
//!
//! Every check runs even after others failed, but a check that depends on a
//! node that already failed is skipped, so one mistake gives one message.

use super::diagnostic::{
    Diagnostic, MAX_CANDIDATES, SourceMap, Suggester, did_you_mean, short_list,
};
use super::model::{
    Edge, Graph, GraphNode, RuntimeConfig, RuntimeMode, SourceLocation, SourceRate,
};
use super::overrides::ParamOverride;
use super::parse::{RawGraph, RawNode, Span};
use super::report::{in_process_edges, queue_memory_problem};
use crate::node::PluginFactory;
use crate::params::{ParamValue, Params};
use crate::plugin::PortSchemas;
use crate::registry::{PluginRegistry, ResolveError, failed_text};
use std::cmp::Reverse;
use std::collections::{BTreeMap, BinaryHeap, HashMap};
use std::path::PathBuf;
use std::sync::Arc;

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

    // [runtime] plugin_path, before any plugin is looked up.
    let plugin_path: Vec<PathBuf> = raw
        .plugin_path
        .iter()
        .map(|p| base_dir.join(&p.value))
        .collect();
    // A folder that is not there finds no plugin: an error, not a silence.
    for (p, dir) in raw.plugin_path.iter().zip(&plugin_path) {
        let problem = match std::fs::metadata(dir) {
            Ok(m) if m.is_dir() => continue,
            Ok(_) => "is not a folder".to_string(),
            Err(e) => format!("cannot be read: {e}"),
        };
        r.push(
            p.span.clone(),
            "runtime.plugin_path".into(),
            format!(
                "[runtime]: plugin_path folder {:?} ({}) {problem}",
                p.value,
                dir.display()
            ),
            Some("plugin_path folders are relative to the graph file's folder".into()),
        );
    }
    registry.prepend_search_path(plugin_path.clone());

    // Ids: the first node with an id owns it.
    let mut ids: HashMap<&str, usize> = HashMap::new();
    for (i, node) in nodes.iter().enumerate() {
        let Some(id) = &node.id else { continue };
        if let Some(&first) = ids.get(id.value.as_str()) {
            let first_line = nodes[first]
                .id
                .as_ref()
                .map_or(0, |f| map.line_col(f.span.start).0);
            r.push(
                id.span.clone(),
                node.key("id"),
                format!(
                    "duplicate node id `{}` (first defined at line {first_line})",
                    id.value
                ),
                Some("node ids must be unique: rename one of them".into()),
            );
        } else {
            ids.insert(id.value.as_str(), i);
        }
    }
    let mut id_list: Vec<&str> = ids.keys().copied().collect();
    id_list.sort_unstable();

    // Overrides of unknown nodes.
    let mut overrides_of: HashMap<&str, Vec<&ParamOverride>> = HashMap::new();
    for o in overrides {
        if ids.contains_key(o.node.as_str()) {
            overrides_of.entry(o.node.as_str()).or_default().push(o);
        } else {
            let help = r
                .suggest
                .did_you_mean(&o.node, id_list.iter().copied())
                .or_else(|| {
                    Some(format!(
                        "the nodes are: {}",
                        short_list(id_list.iter().copied(), MAX_LISTED)
                    ))
                });
            r.push_cli(
                o.key(),
                format!("`{}`: no node `{}`", o.key(), o.node),
                help,
            );
        }
    }

    // Plugins.
    let mut cache: HashMap<&str, Result<Arc<dyn PluginFactory>, ResolveError>> = HashMap::new();
    let mut factories: Vec<Option<Arc<dyn PluginFactory>>> = Vec::with_capacity(n);
    for node in nodes {
        let Some(p) = &node.plugin else {
            factories.push(None);
            continue;
        };
        let res = cache
            .entry(p.value.as_str())
            .or_insert_with(|| registry.resolve(&p.value, &base_dir))
            .clone();
        match res {
            Ok(f) => factories.push(Some(f)),
            Err(ResolveError::UnknownName {
                name,
                known,
                failed,
            }) => {
                let known_text = if known.is_empty() {
                    "no plugins are registered".to_string()
                } else {
                    format!("known plugins: {}", known.join(", "))
                };
                // A library that failed to load may be the plugin asked
                // for: say so before suggesting another name.
                let mut message =
                    format!("{}: unknown plugin `{name}` ({known_text})", node.label());
                if !failed.is_empty() {
                    message.push_str("; ");
                    message.push_str(&failed_text(&failed));
                }
                let help = if failed.is_empty() {
                    did_you_mean(&name, known.iter().map(String::as_str))
                } else {
                    Some(format!(
                        "if `{name}` is one of the libraries that failed to load, rebuild it against this radarflow{}",
                        did_you_mean(&name, known.iter().map(String::as_str))
                            .map_or(String::new(), |d| format!("; else {d}"))
                    ))
                };
                r.push(p.span.clone(), node.key("plugin"), message, help);
                factories.push(None);
            }
            Err(ResolveError::Load(e)) => {
                r.push(
                    p.span.clone(),
                    node.key("plugin"),
                    format!("{}: {e}", node.label()),
                    None,
                );
                factories.push(None);
            }
        }
    }

    // Params.
    let mut params: Vec<Option<Params>> = Vec::with_capacity(n);
    for (i, node) in nodes.iter().enumerate() {
        let Some(f) = &factories[i] else {
            params.push(None);
            continue;
        };
        let owns_id = node
            .id
            .as_ref()
            .is_some_and(|id| ids.get(id.value.as_str()) == Some(&i));
        let node_overrides: &[&ParamOverride] = match (&node.id, owns_id) {
            (Some(id), true) => overrides_of
                .get(id.value.as_str())
                .map_or(&[], Vec::as_slice),
            _ => &[],
        };
        params.push(check_params(&mut r, node, f.as_ref(), node_overrides));
    }

    // rate_hz on a node with inputs.
    for (i, node) in nodes.iter().enumerate() {
        if let (Some(rate), Some(f)) = (&node.rate, &factories[i]) {
            let d = f.descriptor();
            if !d.is_source() {
                r.push(
                    rate.span.clone(),
                    node.key("rate_hz"),
                    format!(
                        "{}: `rate_hz` only applies to sources, and plugin `{}` has inputs",
                        node.label(),
                        d.name
                    ),
                    Some("remove `rate_hz`: this node runs when its inputs arrive".into()),
                );
            }
        }
    }

    // Connections.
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
    let nearest_output =
        |s: &Suggester, text: &str| s.did_you_mean(text, all_outputs.iter().map(String::as_str));
    let mut edges: Vec<RawEdge> = Vec::new();
    let mut inputs_ok = vec![true; n];
    for (i, node) in nodes.iter().enumerate() {
        let desc = factories[i].as_ref().map(|f| f.descriptor());
        for input in &node.inputs {
            let key = node.key(&format!("inputs.{}", input.port));
            let Some(from) = &input.from else {
                inputs_ok[i] = false;
                continue;
            };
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
                inputs_ok[i] = false;
                continue;
            }
            let parts = from
                .value
                .split_once('/')
                .filter(|(a, b)| !a.is_empty() && !b.is_empty() && !b.contains('/'));
            let Some((pnode, pport)) = parts else {
                let help = ids
                    .get(from.value.as_str())
                    .and_then(|&p| factories[p].as_ref())
                    .and_then(|f| f.descriptor().outputs.first())
                    .map(|o| format!("did you mean `{}/{}`?", from.value, o.name))
                    .or_else(|| nearest_output(&r.suggest, &from.value));
                r.push(
                    from.span.clone(),
                    key,
                    format!("{what}: expected \"node/port\""),
                    help,
                );
                inputs_ok[i] = false;
                continue;
            };
            let Some(&p) = ids.get(pnode) else {
                let help = nearest_output(&r.suggest, &from.value)
                    .or_else(|| r.suggest.did_you_mean(pnode, id_list.iter().copied()));
                r.push(
                    from.span.clone(),
                    key,
                    format!("{what}: no node `{pnode}`"),
                    help,
                );
                inputs_ok[i] = false;
                continue;
            };
            if p == i {
                r.push(
                    from.span.clone(),
                    key,
                    format!("{what}: a node cannot feed itself"),
                    Some("connect the input to another node's output".into()),
                );
                inputs_ok[i] = false;
                continue;
            }
            if let Some(pf) = &factories[p] {
                let pd = pf.descriptor();
                if !pd.outputs.iter().any(|o| o.name == pport) {
                    let outs: Vec<String> = pd.outputs.iter().map(|o| o.name.clone()).collect();
                    let help = if outs.is_empty() {
                        Some(format!("plugin `{}` is a sink: it has no outputs", pd.name))
                    } else {
                        nearest_output(&r.suggest, &from.value).or_else(|| {
                            Some(format!("the outputs of `{pnode}` are: {}", list(&outs)))
                        })
                    };
                    r.push(
                        from.span.clone(),
                        key,
                        format!("{what}: node `{pnode}` has no output `{pport}`"),
                        help,
                    );
                    inputs_ok[i] = false;
                    continue;
                }
            }
            edges.push(RawEdge {
                consumer: i,
                port: input.port.clone(),
                producer: p,
                from_port: pport.to_string(),
                from: from.value.clone(),
                span: from.span.clone(),
                queue: input.queue,
                timeout_ms: input.timeout_ms,
            });
        }
        // Every declared input must be connected.
        if let Some(d) = desc {
            for port in &d.inputs {
                if node.inputs.iter().any(|inp| inp.port == port.name) {
                    continue;
                }
                inputs_ok[i] = false;
                // The first compatible output among the first nodes: the
                // hint must not cost a pass over a huge graph per input.
                let candidate =
                    nodes
                        .iter()
                        .enumerate()
                        .take(MAX_CANDIDATES)
                        .find_map(|(j, other)| {
                            let f = factories[j].as_ref().filter(|_| j != i)?;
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
        }
    }

    // Each node's edges, for the passes below (a filter over every edge per
    // node would be quadratic in the graph's size).
    let mut edges_of: Vec<Vec<usize>> = vec![Vec::new(); n];
    for (k, e) in edges.iter().enumerate() {
        edges_of[e.consumer].push(k);
    }

    // Cycles.
    let in_cycle = report_cycles(&mut r, nodes, &edges, &edges_of);

    // Topological order (ties in file order); nodes on cycles never get in.
    let topo = topo_order(n, &edges);

    // Schemas, producers first.
    let mut outputs: Vec<Option<PortSchemas>> = vec![None; n];
    let mut input_schemas: Vec<PortSchemas> = vec![PortSchemas::new(); n];
    for &i in &topo {
        let node = &nodes[i];
        let Some(f) = &factories[i] else { continue };
        let d = f.descriptor();
        let mut ok = inputs_ok[i] && !in_cycle[i] && params[i].is_some();
        for e in edges_of[i].iter().map(|&k| &edges[k]) {
            let Some(given) = outputs[e.producer]
                .as_ref()
                .and_then(|o| o.get(&e.from_port))
            else {
                ok = false;
                continue;
            };
            let want = &d
                .inputs
                .iter()
                .find(|p| p.name == e.port)
                .expect("checked above")
                .schema;
            match want.check_accepts(given) {
                Ok(()) => {
                    input_schemas[i].insert(e.port.clone(), given.clone());
                }
                Err(msg) => {
                    r.push(
                        e.span.clone(),
                        node.key(&format!("inputs.{}", e.port)),
                        format!(
                            "{}: input `{}` {msg} (from {:?})",
                            node.label(),
                            e.port,
                            e.from
                        ),
                        Some(format!(
                            "`{}` sends {given}; input `{}` of plugin `{}` accepts {want}",
                            e.from, e.port, d.name
                        )),
                    );
                    ok = false;
                }
            }
        }
        if !ok {
            continue;
        }
        let p = params[i].as_ref().expect("checked above");
        match f.output_schemas(p, &input_schemas[i]) {
            Ok(mut s) => {
                for declared in &d.outputs {
                    s.entry(declared.name.clone())
                        .or_insert_with(|| declared.schema.clone());
                }
                let too_large: Vec<String> = s
                    .iter()
                    .filter_map(|(port, schema)| {
                        schema
                            .check_size()
                            .err()
                            .map(|e| format!("output `{port}`: {e}"))
                    })
                    .collect();
                if too_large.is_empty() {
                    outputs[i] = Some(s);
                } else {
                    r.push(
                        node.header.clone(),
                        node.key("params"),
                        format!("{}: {}", node.label(), too_large.join("; ")),
                        Some("check the shape params of this node".to_string()),
                    );
                }
            }
            Err(e) => r.push(
                node.header.clone(),
                node.key(""),
                format!(
                    "{}: plugin `{}` cannot work out its outputs: {e}",
                    node.label(),
                    d.name
                ),
                None,
            ),
        }
    }

    if !r.diags.is_empty() {
        return Err(r.diags);
    }

    // Everything checked: build the graph.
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
        },
        nodes: graph_nodes,
        topo_order: topo,
    };

    // Queue memory inside this process, against the budget: refused here
    // so that check and run refuse the same graphs.
    if let Some((message, largest)) = queue_memory_problem(&graph) {
        let e = &in_process_edges(&graph)[largest];
        let span = edges_of[e.to_node]
            .iter()
            .map(|&k| &edges[k])
            .find(|raw| raw.port == e.port)
            .map_or(nodes[e.to_node].header.clone(), |raw| raw.span.clone());
        let node = &nodes[e.to_node];
        let budget_help = match &raw.memory_budget {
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
        return Err(r.diags);
    }
    Ok(graph)
}

/// Checks a node's params against its plugin's declaration, with overrides
/// applied; returns them with defaults filled in, or `None` if any is wrong.
fn check_params(
    r: &mut Resolver<'_, '_>,
    node: &RawNode,
    factory: &dyn PluginFactory,
    overrides: &[&ParamOverride],
) -> Option<Params> {
    let d = factory.descriptor();
    let declared: Vec<&str> = d.params.iter().map(|p| p.name.as_str()).collect();
    let unknown_help = |name: &str| {
        did_you_mean(name, declared.iter().copied()).or_else(|| {
            Some(if declared.is_empty() {
                format!("plugin `{}` takes no params", d.name)
            } else {
                format!("its params are: {}", declared.join(", "))
            })
        })
    };
    let mut ok = true;
    let mut values: BTreeMap<&str, ParamValue> = BTreeMap::new();
    let mut seen: Vec<&str> = Vec::new();
    for p in &node.params {
        seen.push(&p.name);
        let Some(spec) = d.params.iter().find(|s| s.name == p.name) else {
            r.push(
                p.key_span.clone(),
                node.key(&format!("params.{}", p.name)),
                format!(
                    "{}: plugin `{}` has no param `{}`",
                    node.label(),
                    d.name,
                    p.name
                ),
                unknown_help(&p.name),
            );
            ok = false;
            continue;
        };
        if overrides.iter().any(|o| o.param == p.name) {
            continue;
        }
        let Some(value) = &p.value else {
            ok = false;
            continue;
        };
        match spec.check(value) {
            Ok(v) => {
                values.insert(&spec.name, v);
            }
            Err(msg) => {
                r.push(
                    p.value_span.clone(),
                    node.key(&format!("params.{}", p.name)),
                    format!("{}: {msg}", node.label()),
                    value_help(spec, value),
                );
                ok = false;
            }
        }
    }
    for o in overrides {
        let Some(spec) = d.params.iter().find(|s| s.name == o.param) else {
            r.push_cli(
                o.key(),
                format!(
                    "`{}`: plugin `{}` has no param `{}`",
                    o.key(),
                    d.name,
                    o.param
                ),
                unknown_help(&o.param),
            );
            ok = false;
            continue;
        };
        seen.push(&o.param);
        match spec.check(&o.value) {
            Ok(v) => {
                values.insert(&spec.name, v);
            }
            Err(msg) => {
                r.push_cli(
                    o.key(),
                    format!("`{}`: {msg}", o.key()),
                    value_help(spec, &o.value),
                );
                ok = false;
            }
        }
    }
    for spec in &d.params {
        if values.contains_key(spec.name.as_str()) || seen.contains(&spec.name.as_str()) {
            continue;
        }
        match &spec.default {
            Some(v) => {
                values.insert(&spec.name, v.clone());
            }
            None => {
                r.push(
                    node.params_span.clone().unwrap_or(node.header.clone()),
                    node.key(&format!("params.{}", spec.name)),
                    format!(
                        "{}: missing required param `{}` ({}: {})",
                        node.label(),
                        spec.name,
                        spec.kind.name(),
                        spec.doc
                    ),
                    Some(format!("add `{} = ...` to the node's `params`", spec.name)),
                );
                ok = false;
            }
        }
    }
    ok.then(|| {
        let mut p = Params::new();
        for (k, v) in values {
            p.insert(k, v);
        }
        p
    })
}

/// Help for a rejected value: the nearest allowed choice, else the doc.
fn value_help(spec: &crate::params::ParamSpec, value: &ParamValue) -> Option<String> {
    if let ParamValue::String(s) = value
        && let Some(h) = did_you_mean(s, spec.choices.iter().map(String::as_str))
    {
        return Some(h);
    }
    (!spec.doc.is_empty()).then(|| format!("`{}`: {}", spec.name, spec.doc))
}

/// Reports one cycle per strongly connected component; returns which nodes
/// are on one. `edges_of[i]`: the indices in `edges` of node `i`'s inputs.
fn report_cycles(
    r: &mut Resolver<'_, '_>,
    nodes: &[RawNode],
    edges: &[RawEdge],
    edges_of: &[Vec<usize>],
) -> Vec<bool> {
    let n = nodes.len();
    let mut succ: Vec<Vec<usize>> = vec![Vec::new(); n];
    for e in edges {
        succ[e.producer].push(e.consumer);
    }
    let comp = tarjan(&succ);
    let mut in_cycle = vec![false; n];
    let mut members: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
    for (i, &c) in comp.iter().enumerate() {
        members.entry(c).or_default().push(i);
    }
    let mut cycles: Vec<Vec<usize>> = members.into_values().filter(|m| m.len() > 1).collect();
    cycles.sort();
    for scc in cycles {
        for &i in &scc {
            in_cycle[i] = true;
        }
        // Shortest path start -> ... -> start inside the component.
        let start = scc[0];
        let mut prev: HashMap<usize, usize> = HashMap::new();
        let mut queue = std::collections::VecDeque::from([start]);
        let mut last = None;
        'bfs: while let Some(u) = queue.pop_front() {
            for &v in &succ[u] {
                if comp[v] != comp[start] {
                    continue;
                }
                if v == start {
                    last = Some(u);
                    break 'bfs;
                }
                if let std::collections::hash_map::Entry::Vacant(e) = prev.entry(v) {
                    e.insert(u);
                    queue.push_back(v);
                }
            }
        }
        let Some(last) = last else { continue };
        let mut path = vec![last];
        while let Some(&p) = prev.get(path.last().expect("non-empty")) {
            path.push(p);
        }
        if *path.last().expect("non-empty") != start {
            path.push(start);
        }
        path.reverse();
        let label = |i: usize| nodes[i].id.as_ref().map_or("?", |id| id.value.as_str());
        let mut text: Vec<&str> = path.iter().map(|&i| label(i)).collect();
        text.push(label(start));
        let closing = edges_of[start]
            .iter()
            .map(|&k| &edges[k])
            .find(|e| e.producer == last)
            .expect("edge on the path");
        let node = &nodes[start];
        r.push(
            closing.span.clone(),
            node.key(&format!("inputs.{}", closing.port)),
            format!(
                "{}: input `{}` = {:?} closes a cycle: {}",
                node.label(),
                closing.port,
                closing.from,
                text.join(" -> ")
            ),
            Some(
                "a graph must be acyclic: remove or redirect one of the inputs on this cycle"
                    .into(),
            ),
        );
    }
    in_cycle
}

/// Component number of each node (Tarjan's algorithm, iterative).
fn tarjan(succ: &[Vec<usize>]) -> Vec<usize> {
    let n = succ.len();
    let mut index = vec![usize::MAX; n];
    let mut low = vec![0; n];
    let mut on_stack = vec![false; n];
    let mut stack = Vec::new();
    let mut comp = vec![usize::MAX; n];
    let mut next = 0;
    let mut ncomp = 0;
    for root in 0..n {
        if index[root] != usize::MAX {
            continue;
        }
        let mut call: Vec<(usize, usize)> = vec![(root, 0)];
        index[root] = next;
        low[root] = next;
        next += 1;
        stack.push(root);
        on_stack[root] = true;
        while let Some(&mut (v, ref mut k)) = call.last_mut() {
            if let Some(&w) = succ[v].get(*k) {
                *k += 1;
                if index[w] == usize::MAX {
                    index[w] = next;
                    low[w] = next;
                    next += 1;
                    stack.push(w);
                    on_stack[w] = true;
                    call.push((w, 0));
                } else if on_stack[w] {
                    low[v] = low[v].min(index[w]);
                }
                continue;
            }
            call.pop();
            if let Some(&(parent, _)) = call.last() {
                low[parent] = low[parent].min(low[v]);
            }
            if low[v] == index[v] {
                while let Some(w) = stack.pop() {
                    on_stack[w] = false;
                    comp[w] = ncomp;
                    if w == v {
                        break;
                    }
                }
                ncomp += 1;
            }
        }
    }
    comp
}

/// Kahn's algorithm, taking the earliest node in file order when several
/// are ready.
fn topo_order(n: usize, edges: &[RawEdge]) -> Vec<usize> {
    let mut indegree = vec![0usize; n];
    let mut succ: Vec<Vec<usize>> = vec![Vec::new(); n];
    for e in edges {
        indegree[e.consumer] += 1;
        succ[e.producer].push(e.consumer);
    }
    let mut ready: BinaryHeap<Reverse<usize>> =
        (0..n).filter(|&i| indegree[i] == 0).map(Reverse).collect();
    let mut order = Vec::with_capacity(n);
    while let Some(Reverse(u)) = ready.pop() {
        order.push(u);
        for &v in &succ[u] {
            indegree[v] -= 1;
            if indegree[v] == 0 {
                ready.push(Reverse(v));
            }
        }
    }
    order
}
