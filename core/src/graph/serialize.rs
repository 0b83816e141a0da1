//! Writing a resolved graph back as graph-file text.
//!
//! A process that runs one node of a graph (processes mode, `isolate = true`)
//! needs the graph its parent runs. A graph loaded from a file could be
//! loaded again from it, but a graph built or changed in code has no file
//! that says what it is: [`to_toml`] writes one, which [`super::load_graph_str`]
//! turns back into the same graph, given a registry with the same plugins.

use super::model::{
    Graph, GraphNode, QueuePolicy, RestartPolicy, RuntimeMode, SourceRate, SyncKey, SyncPolicy,
};
use crate::params::ParamValue;
use toml::{Table, Value};

fn int(n: u64) -> Value {
    Value::Integer(i64::try_from(n).unwrap_or(i64::MAX))
}

pub(super) fn param(v: &ParamValue) -> Value {
    match v {
        ParamValue::Bool(b) => Value::Boolean(*b),
        ParamValue::Int(n) => Value::Integer(*n),
        ParamValue::Float(x) => Value::Float(*x),
        ParamValue::String(s) => Value::String(s.clone()),
        ParamValue::List(items) => Value::Array(items.iter().map(param).collect()),
    }
}

fn node_table(graph: &Graph, node: &GraphNode) -> Table {
    let mut t = Table::new();
    t.insert("id".into(), Value::String(node.id.clone()));
    // A node built in code may leave `plugin_ref` empty: its plugin's name
    // finds it in a registry.
    let plugin = if node.plugin_ref.is_empty() {
        node.factory.descriptor().name.clone()
    } else {
        node.plugin_ref.clone()
    };
    t.insert("plugin".into(), Value::String(plugin));
    if node.params.iter().next().is_some() {
        let params: Table = node
            .params
            .iter()
            .map(|(k, v)| (k.to_string(), param(v)))
            .collect();
        t.insert("params".into(), Value::Table(params));
    }
    if !node.inputs.is_empty() {
        let mut inputs = Table::new();
        for e in &node.inputs {
            let mut i = Table::new();
            let from = format!("{}/{}", graph.nodes[e.from_node].id, e.from_port);
            i.insert("from".into(), Value::String(from));
            i.insert("depth".into(), int(e.queue.depth as u64));
            let policy = match e.queue.policy {
                QueuePolicy::Block => "block",
                QueuePolicy::DropOldest => "drop_oldest",
            };
            i.insert("policy".into(), Value::String(policy.into()));
            i.insert("spin".into(), Value::Boolean(e.queue.spin));
            if let Some(ms) = e.timeout_ms {
                i.insert("timeout_ms".into(), int(ms));
            }
            inputs.insert(e.port.clone(), Value::Table(i));
        }
        t.insert("inputs".into(), Value::Table(inputs));
    }
    if let SourceRate::Hz(hz) = node.rate {
        t.insert("rate_hz".into(), Value::Float(hz));
    }
    match node.sync {
        SyncPolicy::Latest => {
            t.insert("sync".into(), Value::String("latest".into()));
        }
        SyncPolicy::Exact(key) => {
            t.insert("sync".into(), Value::String("exact".into()));
            let key = match key {
                SyncKey::Sequence => "sequence",
                SyncKey::Timestamp => "timestamp",
            };
            t.insert("sync_key".into(), Value::String(key.into()));
        }
    }
    if let RestartPolicy::OnFailure {
        max_restarts,
        backoff_ms,
    } = node.restart
    {
        t.insert("restart".into(), Value::String("on-failure".into()));
        t.insert("max_restarts".into(), int(u64::from(max_restarts)));
        t.insert("restart_backoff_ms".into(), int(backoff_ms));
    }
    if node.isolate {
        t.insert("isolate".into(), Value::Boolean(true));
    }
    if let Some(ms) = node.deadline.deadline_ms {
        t.insert("deadline_ms".into(), int(ms));
        t.insert(
            "on_deadline".into(),
            Value::String(node.deadline.on_deadline.as_str().into()),
        );
    }
    if let Some(ms) = node.deadline.watchdog_ms {
        t.insert("watchdog_ms".into(), int(ms));
    }
    t
}

/// The text of a graph file that loads back into `graph`: the same nodes in
/// the same order, each with every param (defaults and `--set` overrides
/// written out), its inputs with their queues, and the `[runtime]` table.
///
/// Load it with [`super::load_graph_str`] and the graph's own file as the
/// path (relative plugin libraries and param paths are resolved against its
/// folder, as they were the first time); `[runtime] plugin_path` is written
/// as absolute folders, so it does not depend on that path. Where a node's
/// table starts in the file ([`GraphNode::location`]) is not kept.
pub fn to_toml(graph: &Graph) -> String {
    let mut head = Table::new();
    head.insert("name".into(), Value::String(graph.name.clone()));
    if !graph.description.is_empty() {
        head.insert(
            "description".into(),
            Value::String(graph.description.clone()),
        );
    }
    let rt = &graph.runtime;
    let mut runtime = Table::new();
    let mode = match rt.mode {
        RuntimeMode::Threads => "threads",
        RuntimeMode::Processes => "processes",
    };
    runtime.insert("mode".into(), Value::String(mode.into()));
    if !rt.plugin_path.is_empty() {
        let dirs = rt
            .plugin_path
            .iter()
            .map(|p| {
                let p = std::path::absolute(p).unwrap_or_else(|_| p.clone());
                Value::String(p.to_string_lossy().into_owned())
            })
            .collect();
        runtime.insert("plugin_path".into(), Value::Array(dirs));
    }
    runtime.insert("log_level".into(), Value::String(rt.log_level.clone()));
    if let Some(b) = rt.shm_budget {
        runtime.insert("shm_budget".into(), int(b));
    }
    if let Some(b) = rt.memory_budget {
        runtime.insert("memory_budget".into(), int(b));
    }
    runtime.insert("watchdog_ms".into(), int(rt.watchdog_ms));
    if let Some(p) = &rt.record {
        let p = std::path::absolute(p).unwrap_or_else(|_| p.clone());
        runtime.insert(
            "record".into(),
            Value::String(p.to_string_lossy().into_owned()),
        );
    }
    if !rt.record_ports.is_empty() {
        let ports = rt
            .record_ports
            .iter()
            .map(|p| Value::String(p.clone()))
            .collect();
        runtime.insert("record_ports".into(), Value::Array(ports));
    }

    let mut root = Table::new();
    root.insert("graph".into(), Value::Table(head));
    root.insert("runtime".into(), Value::Table(runtime));
    let nodes = graph
        .nodes
        .iter()
        .map(|n| Value::Table(node_table(graph, n)))
        .collect();
    root.insert("node".into(), Value::Array(nodes));
    root.to_string()
}
