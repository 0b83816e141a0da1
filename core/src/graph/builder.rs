//! Graphs built in code.
//!
//! [`GraphBuilder`] writes the tables a graph file would have and loads them
//! through the graph loader, so a graph built in code gets every check,
//! default, schema resolution and diagnostic that a file gets, and runs in
//! every mode (its text is what node processes load):
//!
//! ```no_run
//! # use radarflow_core::{PluginRegistry, graph::GraphBuilder};
//! # let mut registry = PluginRegistry::new();
//! let graph = GraphBuilder::new("demo")
//!     .runtime("mode", "processes")
//!     .node("source", "tensor-source")
//!     .param("frames", 20)
//!     .param("shape", vec![4])
//!     .node("sink", "stats-sink")
//!     .input("tensor", "source/tensor")
//!     .param("output", "out/stats.jsonl")
//!     .build(&mut registry)?;
//! # Ok::<(), radarflow_core::graph::GraphErrors>(())
//! ```
//!
//! Per-node settings (`param`, `input`, `set`) apply to the node added last.
//! Relative paths (plugin libraries, output files) are relative to the
//! process's working directory unless [`GraphBuilder::base_dir`] names
//! another folder, as a graph file's folder would be.

use super::diagnostic::GraphErrors;
use super::load::load_graph_str;
use super::model::Graph;
use super::serialize::param;
use crate::params::ParamValue;
use crate::registry::PluginRegistry;
use std::path::PathBuf;
use toml::{Table, Value};

/// A graph under construction: see the [module docs](self).
#[derive(Clone, Debug, Default)]
pub struct GraphBuilder {
    graph: Table,
    runtime: Table,
    nodes: Vec<Table>,
    base_dir: PathBuf,
}

impl GraphBuilder {
    /// An empty graph named `name` (its `[graph] name`).
    pub fn new(name: &str) -> GraphBuilder {
        let mut graph = Table::new();
        graph.insert("name".into(), Value::String(name.into()));
        GraphBuilder {
            graph,
            ..GraphBuilder::default()
        }
    }

    /// Sets `[graph] description`.
    pub fn description(mut self, text: &str) -> GraphBuilder {
        self.graph
            .insert("description".into(), Value::String(text.into()));
        self
    }

    /// Sets a `[runtime]` key (`mode`, `memory_budget`, `plugin_path`, ...),
    /// as the graph file takes it.
    pub fn runtime(mut self, key: &str, value: impl Into<ParamValue>) -> GraphBuilder {
        self.runtime.insert(key.into(), param(&value.into()));
        self
    }

    /// The folder relative paths are resolved against (default: the working
    /// directory).
    pub fn base_dir(mut self, dir: impl Into<PathBuf>) -> GraphBuilder {
        self.base_dir = dir.into();
        self
    }

    /// Adds node `id` made by plugin `plugin` (a registered name, or a
    /// library path as in a graph file).
    pub fn node(mut self, id: &str, plugin: &str) -> GraphBuilder {
        let mut t = Table::new();
        t.insert("id".into(), Value::String(id.into()));
        t.insert("plugin".into(), Value::String(plugin.into()));
        self.nodes.push(t);
        self
    }

    /// Sets param `key` of the last node.
    pub fn param(self, key: &str, value: impl Into<ParamValue>) -> GraphBuilder {
        self.in_table("params", key, param(&value.into()))
    }

    /// Connects input `port` of the last node to `from` (`"node/port"`).
    pub fn input(self, port: &str, from: &str) -> GraphBuilder {
        self.in_table("inputs", port, Value::String(from.into()))
    }

    /// Sets a node-level key of the last node as the graph file takes it
    /// (`isolate`, `restart`, `rate_hz`, `sync`, `deadline_ms`, ...).
    pub fn set(mut self, key: &str, value: impl Into<ParamValue>) -> GraphBuilder {
        if let Some(node) = self.nodes.last_mut() {
            node.insert(key.into(), param(&value.into()));
        } else {
            // Kept, and reported by the loader as a key outside any node.
            self.graph
                .insert(format!("orphan.{key}"), param(&value.into()));
        }
        self
    }

    fn in_table(mut self, table: &str, key: &str, value: Value) -> GraphBuilder {
        match self.nodes.last_mut() {
            Some(node) => {
                let entry = node
                    .entry(table.to_string())
                    .or_insert_with(|| Value::Table(Table::new()));
                if let Value::Table(t) = entry {
                    t.insert(key.into(), value);
                }
            }
            None => {
                self.graph.insert(format!("orphan.{table}.{key}"), value);
            }
        }
        self
    }

    /// The graph-file text of the graph so far.
    pub fn to_toml(&self) -> String {
        let mut doc = Table::new();
        doc.insert("graph".into(), Value::Table(self.graph.clone()));
        if !self.runtime.is_empty() {
            doc.insert("runtime".into(), Value::Table(self.runtime.clone()));
        }
        doc.insert(
            "node".into(),
            Value::Array(self.nodes.iter().cloned().map(Value::Table).collect()),
        );
        toml::to_string(&doc).unwrap_or_default()
    }

    /// Checks and resolves the graph as the loader checks a file, with the
    /// plugins of `registry`; the errors name the node, param or input (a
    /// misspelt param, a missing input, a value out of range ...).
    pub fn build(&self, registry: &mut PluginRegistry) -> Result<Graph, GraphErrors> {
        let name = self
            .graph
            .get("name")
            .and_then(Value::as_str)
            .unwrap_or("graph")
            .to_string();
        let path = self.base_dir.join(format!("{name} (built in code)"));
        let mut graph = load_graph_str(&self.to_toml(), &path, registry, &[])?;
        graph.file = PathBuf::new();
        Ok(graph)
    }
}

macro_rules! param_from {
    ($($t:ty => $v:ident),*) => {$(
        impl From<$t> for ParamValue {
            fn from(x: $t) -> ParamValue {
                ParamValue::$v(x.into())
            }
        }
    )*};
}
param_from!(bool => Bool, i64 => Int, i32 => Int, u32 => Int, f64 => Float, f32 => Float, String => String, &str => String);

impl<T: Into<ParamValue>> From<Vec<T>> for ParamValue {
    fn from(items: Vec<T>) -> ParamValue {
        ParamValue::List(items.into_iter().map(Into::into).collect())
    }
}
