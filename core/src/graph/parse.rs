//! First pass over a graph file: TOML syntax, then the shape of every table
//! (known keys, value types, enum values, required keys), into a raw model
//! that still carries the byte spans of what was written.
//!
//! Nothing here knows about plugins; [`super::resolve`] does the rest.

use super::diagnostic::{Diagnostic, SourceMap, did_you_mean};
use super::model::{QueueConfig, QueuePolicy, RestartPolicy, RuntimeMode, SyncKey, SyncPolicy};
use crate::params::ParamValue;
use std::ops::Range;
use toml::Spanned;
use toml::de::{DeTable, DeValue};

/// Deepest queue an edge may ask for: queues are allocated up front, and a
/// deeper one is almost always a typo.
pub const MAX_QUEUE_DEPTH: usize = 65_536;
/// Range of positive numbers such as `rate_hz`: one frame a day to a MHz.
const MIN_POSITIVE: f64 = 1e-5;
const MAX_POSITIVE: f64 = 1e6;

/// Byte range in the graph file.
pub(crate) type Span = Range<usize>;

/// A value with the span it was written at.
#[derive(Clone, Debug)]
pub(crate) struct At<T> {
    pub value: T,
    pub span: Span,
}

/// One entry of a node's `params`.
#[derive(Clone, Debug)]
pub(crate) struct RawParam {
    pub name: String,
    pub key_span: Span,
    /// `None` when the value could not be read (already reported).
    pub value: Option<ParamValue>,
    pub value_span: Span,
}

/// One entry of a node's `inputs`.
#[derive(Clone, Debug)]
pub(crate) struct RawInput {
    pub port: String,
    pub port_span: Span,
    /// The `"node/port"` text; `None` when missing or mistyped (reported).
    pub from: Option<At<String>>,
    pub queue: QueueConfig,
    /// `timeout_ms` of an inline input table.
    pub timeout_ms: Option<u64>,
}

/// A `[[node]]` table as written.
#[derive(Clone, Debug)]
pub(crate) struct RawNode {
    /// Position among the `[[node]]` tables.
    pub index: usize,
    /// Span of the table (its `[[node]]` header).
    pub header: Span,
    pub id: Option<At<String>>,
    pub plugin: Option<At<String>>,
    pub params: Vec<RawParam>,
    pub params_span: Option<Span>,
    pub inputs: Vec<RawInput>,
    pub inputs_span: Option<Span>,
    pub rate: Option<At<f64>>,
    pub sync: SyncPolicy,
    pub restart: RestartPolicy,
    pub isolate: bool,
    pub deadline: super::NodeDeadline,
}

impl RawNode {
    /// Prefix of messages about this node: ``node `radar` ``.
    pub fn label(&self) -> String {
        match &self.id {
            Some(id) => format!("node `{}`", id.value),
            None => format!("node[{}]", self.index),
        }
    }

    /// Key path of something in this node: `node "radar" inputs.tensor`.
    pub fn key(&self, sub: &str) -> String {
        node_key(self.id.as_ref().map(|i| i.value.as_str()), self.index, sub)
    }
}

fn node_key(id: Option<&str>, index: usize, sub: &str) -> String {
    match (id, sub.is_empty()) {
        (Some(id), true) => format!("node {id:?}"),
        (Some(id), false) => format!("node {id:?} {sub}"),
        (None, true) => format!("node[{index}]"),
        (None, false) => format!("node[{index}].{sub}"),
    }
}

/// The whole file as written.
#[derive(Clone, Debug, Default)]
pub(crate) struct RawGraph {
    pub name: String,
    pub description: String,
    pub mode: Option<RuntimeMode>,
    pub plugin_path: Vec<At<String>>,
    pub log_level: Option<String>,
    pub shm_budget: Option<u64>,
    /// `memory_budget` and its span.
    pub memory_budget: Option<At<u64>>,
    pub watchdog_ms: Option<u64>,
    /// `record` (a file path, as written) and its span.
    pub record: Option<At<String>>,
    /// `record_ports` entries (`"node/port"`) and their spans.
    pub record_ports: Vec<At<String>>,
    pub nodes: Vec<RawNode>,
}

/// `4096`, `"64KiB"`, `"512 MiB"`, `"2GiB"`, `"1.5GB"`: bytes.
pub(crate) fn parse_bytes(text: &str) -> Result<u64, String> {
    let t = text.trim();
    let split = t
        .find(|c: char| !(c.is_ascii_digit() || c == '.'))
        .unwrap_or(t.len());
    let (num, unit) = (t[..split].trim(), t[split..].trim());
    let x: f64 = num
        .parse()
        .map_err(|_| format!("found {text:?}, which does not start with a number"))?;
    let scale: f64 = match unit.to_ascii_lowercase().as_str() {
        "" | "b" => 1.0,
        "k" | "kib" => 1024.0,
        "m" | "mib" => 1024.0 * 1024.0,
        "g" | "gib" => 1024.0 * 1024.0 * 1024.0,
        "t" | "tib" => 1024.0f64.powi(4),
        "kb" => 1e3,
        "mb" => 1e6,
        "gb" => 1e9,
        "tb" => 1e12,
        _ => {
            return Err(format!(
                "unknown unit `{unit}` in {text:?} (B, KiB, MiB, GiB, KB, MB, GB)"
            ));
        }
    };
    let b = x * scale;
    if !b.is_finite() || b < 1.0 || b > u64::MAX as f64 {
        return Err(format!("{text:?} is not a positive size"));
    }
    Ok(b as u64)
}

/// Converts a TOML value to a param value (no tables or datetimes).
pub(crate) fn param_value(value: &DeValue<'_>) -> Result<ParamValue, String> {
    Ok(match value {
        DeValue::String(s) => ParamValue::String(s.to_string()),
        DeValue::Integer(i) => ParamValue::Int(
            i64::from_str_radix(i.as_str(), i.radix())
                .map_err(|_| format!("integer `{i}` does not fit in 64 bits"))?,
        ),
        DeValue::Float(x) => {
            ParamValue::Float(x.as_str().parse().map_err(|_| format!("bad float `{x}`"))?)
        }
        DeValue::Boolean(b) => ParamValue::Bool(*b),
        DeValue::Array(items) => ParamValue::List(
            items
                .iter()
                .map(|v| param_value(v.get_ref()))
                .collect::<Result<_, _>>()?,
        ),
        DeValue::Datetime(_) => {
            return Err("datetimes are not supported as params (quote it as a string)".into());
        }
        DeValue::Table(_) => return Err("tables are not supported as params".into()),
    })
}

/// Where diagnostics of one table go, and how they name its keys.
struct Scope<'a> {
    /// ``node `radar` `` or `[runtime]`.
    label: String,
    /// Key path function.
    key: Box<dyn Fn(&str) -> String + 'a>,
}

struct Reader<'m, 'f> {
    map: &'m SourceMap<'f>,
    diags: Vec<Diagnostic>,
}

/// A read field: missing, present but wrong (reported), or good.
enum Field<T> {
    Missing,
    Bad,
    Ok(At<T>),
}

impl<T> Field<T> {
    fn ok(self) -> Option<At<T>> {
        match self {
            Field::Ok(v) => Some(v),
            _ => None,
        }
    }
}

/// Whether the parser left this value in place of something it could not
/// parse (already reported as a syntax error).
fn recovered(v: &Spanned<DeValue<'_>>) -> bool {
    v.span().is_empty()
}

fn describe(v: &DeValue<'_>) -> String {
    match v {
        DeValue::String(s) => format!("string {s:?}"),
        DeValue::Integer(i) => format!("integer `{i}`"),
        DeValue::Float(x) => format!("float `{x}`"),
        DeValue::Boolean(b) => format!("boolean `{b}`"),
        DeValue::Datetime(d) => format!("datetime `{d}`"),
        DeValue::Array(_) => "an array".into(),
        DeValue::Table(_) => "a table".into(),
    }
}

impl<'m, 'f> Reader<'m, 'f> {
    fn push(&mut self, span: Span, key: String, message: String, help: Option<String>) {
        self.diags
            .push(self.map.at(span, key, message).with_help(help));
    }

    /// Reports every key of `table` not in `allowed`.
    fn check_keys(&mut self, table: &DeTable<'_>, allowed: &[&str], scope: &Scope<'_>) {
        for (k, _) in table.iter() {
            let name = k.get_ref().as_ref();
            if allowed.contains(&name) {
                continue;
            }
            let help = did_you_mean(name, allowed.iter().copied())
                .or_else(|| Some(format!("allowed keys: {}", allowed.join(", "))));
            self.push(
                k.span(),
                (scope.key)(name),
                format!("{}: unknown key `{name}`", scope.label),
                help,
            );
        }
    }

    fn wrong_type(&mut self, v: &Spanned<DeValue<'_>>, key: &str, scope: &Scope<'_>, want: &str) {
        if recovered(v) {
            return;
        }
        self.push(
            v.span(),
            (scope.key)(key),
            format!(
                "{}: `{key}` must be {want}, found {}",
                scope.label,
                describe(v.get_ref())
            ),
            None,
        );
    }

    fn string(&mut self, table: &DeTable<'_>, key: &str, scope: &Scope<'_>) -> Field<String> {
        let Some(v) = table.get(key) else {
            return Field::Missing;
        };
        match v.get_ref() {
            DeValue::String(s) => Field::Ok(At {
                value: s.to_string(),
                span: v.span(),
            }),
            _ => {
                self.wrong_type(v, key, scope, "a string");
                Field::Bad
            }
        }
    }

    fn boolean(&mut self, table: &DeTable<'_>, key: &str, scope: &Scope<'_>) -> Field<bool> {
        let Some(v) = table.get(key) else {
            return Field::Missing;
        };
        match v.get_ref() {
            DeValue::Boolean(b) => Field::Ok(At {
                value: *b,
                span: v.span(),
            }),
            _ => {
                self.wrong_type(v, key, scope, "`true` or `false`");
                Field::Bad
            }
        }
    }

    /// An integer in `min..=max`.
    fn integer(
        &mut self,
        table: &DeTable<'_>,
        key: &str,
        scope: &Scope<'_>,
        min: i64,
        max: i64,
    ) -> Field<i64> {
        let Some(v) = table.get(key) else {
            return Field::Missing;
        };
        let n = match v.get_ref() {
            DeValue::Integer(_) => param_value(v.get_ref()).ok(),
            _ => {
                self.wrong_type(v, key, scope, "an integer");
                return Field::Bad;
            }
        };
        match n {
            Some(ParamValue::Int(n)) if (min..=max).contains(&n) => Field::Ok(At {
                value: n,
                span: v.span(),
            }),
            _ => {
                let bound = if max >= i64::from(u32::MAX) {
                    format!(">= {min}")
                } else {
                    format!("in {min}..={max}")
                };
                self.push(
                    v.span(),
                    (scope.key)(key),
                    format!(
                        "{}: `{key}` must be {bound}, found {}",
                        scope.label,
                        describe(v.get_ref())
                    ),
                    None,
                );
                Field::Bad
            }
        }
    }

    /// A finite number greater than zero (integers accepted).
    fn positive(&mut self, table: &DeTable<'_>, key: &str, scope: &Scope<'_>) -> Field<f64> {
        let Some(v) = table.get(key) else {
            return Field::Missing;
        };
        let x = match param_value(v.get_ref()) {
            Ok(ParamValue::Int(i)) => i as f64,
            Ok(ParamValue::Float(x)) => x,
            _ => {
                self.wrong_type(v, key, scope, "a number");
                return Field::Bad;
            }
        };
        if x.is_finite() && (MIN_POSITIVE..=MAX_POSITIVE).contains(&x) {
            Field::Ok(At {
                value: x,
                span: v.span(),
            })
        } else {
            self.push(
                v.span(),
                (scope.key)(key),
                format!(
                    "{}: `{key}` must be a number in {MIN_POSITIVE}..={MAX_POSITIVE}, found `{x}`",
                    scope.label
                ),
                None,
            );
            Field::Bad
        }
    }

    /// A string among `allowed`.
    fn choice(
        &mut self,
        table: &DeTable<'_>,
        key: &str,
        scope: &Scope<'_>,
        allowed: &[&'static str],
    ) -> Field<&'static str> {
        let s = match self.string(table, key, scope) {
            Field::Ok(s) => s,
            Field::Missing => return Field::Missing,
            Field::Bad => return Field::Bad,
        };
        if let Some(c) = allowed.iter().find(|c| **c == s.value) {
            return Field::Ok(At {
                value: c,
                span: s.span,
            });
        }
        let list: Vec<String> = allowed.iter().map(|a| format!("{a:?}")).collect();
        let help = did_you_mean(&s.value, allowed.iter().copied());
        self.push(
            s.span,
            (scope.key)(key),
            format!(
                "{}: `{key}` = {:?} is not one of: {}",
                scope.label,
                s.value,
                list.join(", ")
            ),
            help,
        );
        Field::Bad
    }

    /// A sub-table (inline or not).
    fn table<'t, 'i>(
        &mut self,
        table: &'t DeTable<'i>,
        key: &str,
        scope: &Scope<'_>,
    ) -> Field<&'t DeTable<'i>> {
        let Some(v) = table.get(key) else {
            return Field::Missing;
        };
        match v.get_ref() {
            DeValue::Table(t) => Field::Ok(At {
                value: t,
                span: v.span(),
            }),
            _ => {
                self.wrong_type(v, key, scope, "a table");
                Field::Bad
            }
        }
    }

    /// `depth` and `policy` of a queue table (or an inline input table), over
    /// `base`.
    fn queue_fields(
        &mut self,
        table: &DeTable<'_>,
        scope: &Scope<'_>,
        base: QueueConfig,
    ) -> QueueConfig {
        let mut q = base;
        if let Field::Ok(d) = self.integer(table, "depth", scope, 1, MAX_QUEUE_DEPTH as i64) {
            q.depth = d.value as usize;
        }
        if let Field::Ok(p) = self.choice(table, "policy", scope, &["block", "drop_oldest"]) {
            q.policy = match p.value {
                "block" => QueuePolicy::Block,
                _ => QueuePolicy::DropOldest,
            };
        }
        if let Field::Ok(s) = self.boolean(table, "spin", scope) {
            q.spin = s.value;
        }
        q
    }

    fn graph_table(&mut self, root: &DeTable<'_>, raw: &mut RawGraph) {
        let scope = Scope {
            label: "[graph]".into(),
            key: Box::new(|k| format!("graph.{k}")),
        };
        match self.table(
            root,
            "graph",
            &Scope {
                label: "graph file".into(),
                key: Box::new(|k| k.to_string()),
            },
        ) {
            Field::Ok(t) => {
                self.check_keys(t.value, &["name", "description"], &scope);
                match self.string(t.value, "name", &scope) {
                    Field::Ok(n) => raw.name = n.value,
                    Field::Missing => self.push(
                        t.span,
                        "graph.name".into(),
                        "[graph]: missing required key `name`".into(),
                        Some("add `name = \"my-graph\"` under `[graph]`".into()),
                    ),
                    Field::Bad => {}
                }
                if let Field::Ok(d) = self.string(t.value, "description", &scope) {
                    raw.description = d.value;
                }
            }
            Field::Missing => self.push(
                0..0,
                "graph".into(),
                "missing `[graph]` table".into(),
                Some("start the file with `[graph]` and `name = \"my-graph\"`".into()),
            ),
            Field::Bad => {}
        }
    }

    fn runtime_table(&mut self, root: &DeTable<'_>, raw: &mut RawGraph) {
        let scope = Scope {
            label: "[runtime]".into(),
            key: Box::new(|k| format!("runtime.{k}")),
        };
        let top = Scope {
            label: "graph file".into(),
            key: Box::new(|k| k.to_string()),
        };
        let Field::Ok(t) = self.table(root, "runtime", &top) else {
            return;
        };
        let t = t.value;
        self.check_keys(
            t,
            &[
                "mode",
                "plugin_path",
                "log_level",
                "shm_budget",
                "memory_budget",
                "watchdog_ms",
                "record",
                "record_ports",
            ],
            &scope,
        );
        if let Field::Ok(m) = self.choice(t, "mode", &scope, &["threads", "processes"]) {
            raw.mode = Some(match m.value {
                "threads" => RuntimeMode::Threads,
                _ => RuntimeMode::Processes,
            });
        }
        if let Some(v) = t.get("plugin_path") {
            match v.get_ref() {
                DeValue::Array(items) => {
                    for item in items.iter() {
                        match item.get_ref() {
                            DeValue::String(s) => raw.plugin_path.push(At {
                                value: s.to_string(),
                                span: item.span(),
                            }),
                            _ => self.wrong_type(
                                item,
                                "plugin_path",
                                &scope,
                                "a folder path (string)",
                            ),
                        }
                    }
                }
                _ => self.wrong_type(v, "plugin_path", &scope, "an array of folder paths"),
            }
        }
        if let Field::Ok(l) = self.string(t, "log_level", &scope) {
            raw.log_level = Some(l.value);
        }
        if let Field::Ok(w) = self.integer(t, "watchdog_ms", &scope, 0, i64::MAX) {
            raw.watchdog_ms = Some(w.value as u64);
        }
        raw.shm_budget = self.bytes(t, "shm_budget", &scope).map(|b| b.value);
        raw.memory_budget = self.bytes(t, "memory_budget", &scope);
        if let Field::Ok(r) = self.string(t, "record", &scope) {
            raw.record = Some(r);
        }
        if let Some(v) = t.get("record_ports") {
            match v.get_ref() {
                DeValue::Array(items) => {
                    for item in items.iter() {
                        match item.get_ref() {
                            DeValue::String(s) => raw.record_ports.push(At {
                                value: s.to_string(),
                                span: item.span(),
                            }),
                            _ => self.wrong_type(
                                item,
                                "record_ports",
                                &scope,
                                "an output port as \"node/port\" (string)",
                            ),
                        }
                    }
                }
                _ => self.wrong_type(
                    v,
                    "record_ports",
                    &scope,
                    "an array of output ports (\"node/port\")",
                ),
            }
        }
    }

    /// A size in bytes: a positive integer or a string such as `"512MiB"`.
    fn bytes(&mut self, table: &DeTable<'_>, key: &str, scope: &Scope<'_>) -> Option<At<u64>> {
        let v = table.get(key)?;
        let bytes = match v.get_ref() {
            DeValue::Integer(_) => match param_value(v.get_ref()) {
                Ok(ParamValue::Int(n)) if n > 0 => Ok(n as u64),
                _ => Err(format!("found {}", describe(v.get_ref()))),
            },
            DeValue::String(s) => parse_bytes(s),
            other => Err(format!("found {}", describe(other))),
        };
        match bytes {
            Ok(b) => Some(At {
                value: b,
                span: v.span(),
            }),
            Err(e) => {
                if !recovered(v) {
                    self.push(
                        v.span(),
                        (scope.key)(key),
                        format!("{}: `{key}` must be a positive number of bytes or a size such as \"512MiB\": {e}", scope.label),
                        None,
                    );
                }
                None
            }
        }
    }

    fn node_table(&mut self, index: usize, v: &Spanned<DeValue<'_>>) -> Option<RawNode> {
        let DeValue::Table(t) = v.get_ref() else {
            self.push(
                v.span(),
                format!("node[{index}]"),
                format!(
                    "node[{index}] must be a table, found {}",
                    describe(v.get_ref())
                ),
                Some("write each node as a `[[node]]` table".into()),
            );
            return None;
        };
        // The id first: it names the node in every other message.
        let pre = Scope {
            label: format!("node[{index}]"),
            key: Box::new(move |k| node_key(None, index, k)),
        };
        let id_field = self.string(t, "id", &pre);
        let id_missing = matches!(id_field, Field::Missing);
        let id = id_field.ok();
        let id_text = id.as_ref().map(|i| i.value.clone());
        let scope = Scope {
            label: match &id_text {
                Some(id) => format!("node `{id}`"),
                None => format!("node[{index}]"),
            },
            key: Box::new(move |k| node_key(id_text.as_deref(), index, k)),
        };
        if id_missing {
            self.push(
                v.span(),
                (scope.key)("id"),
                format!("{}: missing required key `id`", scope.label),
                Some("add `id = \"my-node\"`".into()),
            );
        }
        if let Some(id) = &id {
            let bad = id.value.is_empty()
                || !id
                    .value
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
            if bad {
                self.push(
                    id.span.clone(),
                    (scope.key)("id"),
                    format!(
                        "{}: bad id {:?}: ids are letters, digits, `_` and `-` (no `/`)",
                        scope.label, id.value
                    ),
                    None,
                );
            }
        }
        self.check_keys(
            t,
            &[
                "id",
                "plugin",
                "params",
                "inputs",
                "rate_hz",
                "sync",
                "sync_key",
                "queue",
                "restart",
                "max_restarts",
                "restart_backoff_ms",
                "isolate",
                "deadline_ms",
                "on_deadline",
                "watchdog_ms",
            ],
            &scope,
        );
        let plugin = match self.string(t, "plugin", &scope) {
            Field::Ok(p) => Some(p),
            Field::Missing => {
                self.push(
                    v.span(),
                    (scope.key)("plugin"),
                    format!("{}: missing required key `plugin`", scope.label),
                    Some("add `plugin = \"name\"` (see `radarflow plugins`)".into()),
                );
                None
            }
            Field::Bad => None,
        };

        let mut params = Vec::new();
        let mut params_span = None;
        if let Field::Ok(p) = self.table(t, "params", &scope) {
            params_span = Some(p.span);
            for (k, pv) in p.value.iter() {
                let name = k.get_ref().to_string();
                let value = if recovered(pv) {
                    None
                } else {
                    match param_value(pv.get_ref()) {
                        Ok(value) => Some(value),
                        Err(e) => {
                            self.push(
                                pv.span(),
                                (scope.key)(&format!("params.{name}")),
                                format!("{}: param `{name}`: {e}", scope.label),
                                None,
                            );
                            None
                        }
                    }
                };
                params.push(RawParam {
                    name,
                    key_span: k.span(),
                    value,
                    value_span: pv.span(),
                });
            }
        }

        let mut queue = QueueConfig::default();
        if let Field::Ok(q) = self.table(t, "queue", &scope) {
            let qscope = Scope {
                label: scope.label.clone(),
                key: Box::new(|k| (scope.key)(&format!("queue.{k}"))),
            };
            self.check_keys(q.value, &["depth", "policy", "spin"], &qscope);
            queue = self.queue_fields(q.value, &qscope, queue);
        }

        let mut inputs = Vec::new();
        let mut inputs_span = None;
        if let Field::Ok(ins) = self.table(t, "inputs", &scope) {
            inputs_span = Some(ins.span);
            for (k, iv) in ins.value.iter() {
                let port = k.get_ref().to_string();
                let key = format!("inputs.{port}");
                let mut input = RawInput {
                    port: port.clone(),
                    port_span: k.span(),
                    from: None,
                    queue,
                    timeout_ms: None,
                };
                match iv.get_ref() {
                    DeValue::String(s) => {
                        input.from = Some(At {
                            value: s.to_string(),
                            span: iv.span(),
                        })
                    }
                    DeValue::Table(it) => {
                        let iscope = Scope {
                            label: format!("{}: input `{port}`", scope.label),
                            key: Box::new(|k| (scope.key)(&format!("{key}.{k}"))),
                        };
                        self.check_keys(
                            it,
                            &["from", "depth", "policy", "spin", "timeout_ms"],
                            &iscope,
                        );
                        input.timeout_ms = self
                            .integer(it, "timeout_ms", &iscope, 1, i64::MAX)
                            .ok()
                            .map(|t| t.value as u64);
                        match self.string(it, "from", &iscope) {
                            Field::Ok(f) => input.from = Some(f),
                            Field::Missing => self.push(
                                iv.span(),
                                (scope.key)(&key),
                                format!("{}: input `{port}`: missing required key `from`", scope.label),
                                Some(format!("write `{port} = {{ from = \"node/port\", depth = 8 }}`")),
                            ),
                            Field::Bad => {}
                        }
                        input.queue = self.queue_fields(it, &iscope, queue);
                    }
                    _ if recovered(iv) => {}
                    other => self.push(
                        iv.span(),
                        (scope.key)(&key),
                        format!(
                            "{}: input `{port}` must be \"node/port\" or {{ from = \"node/port\", depth = .., policy = .. }}, found {}",
                            scope.label,
                            describe(other)
                        ),
                        None,
                    ),
                }
                inputs.push(input);
            }
        }

        let rate = self.positive(t, "rate_hz", &scope).ok();

        let sync_kind = self.choice(t, "sync", &scope, &["exact", "latest"]);
        let sync_key = self.choice(t, "sync_key", &scope, &["sequence", "timestamp"]);
        let latest = matches!(&sync_kind, Field::Ok(s) if s.value == "latest");
        let sync = if latest {
            if let Field::Ok(k) = &sync_key {
                self.push(
                    k.span.clone(),
                    (scope.key)("sync_key"),
                    format!(
                        "{}: `sync_key` only applies with sync = \"exact\"",
                        scope.label
                    ),
                    Some("remove `sync_key`, or set `sync = \"exact\"`".into()),
                );
            }
            SyncPolicy::Latest
        } else {
            match sync_key {
                Field::Ok(k) if k.value == "timestamp" => SyncPolicy::Exact(SyncKey::Timestamp),
                _ => SyncPolicy::Exact(SyncKey::Sequence),
            }
        };

        let restart_kind = self.choice(t, "restart", &scope, &["never", "on-failure"]);
        let max_restarts = self.integer(t, "max_restarts", &scope, 0, i64::from(u32::MAX));
        let backoff = self.integer(t, "restart_backoff_ms", &scope, 0, i64::MAX);
        let on_failure = matches!(&restart_kind, Field::Ok(r) if r.value == "on-failure");
        let restart = if on_failure {
            RestartPolicy::OnFailure {
                max_restarts: max_restarts.ok().map_or(3, |m| m.value as u32),
                backoff_ms: backoff.ok().map_or(100, |b| b.value as u64),
            }
        } else {
            if !matches!(restart_kind, Field::Bad) {
                for (key, f) in [
                    ("max_restarts", max_restarts),
                    ("restart_backoff_ms", backoff),
                ] {
                    if let Field::Ok(f) = f {
                        self.push(
                            f.span,
                            (scope.key)(key),
                            format!(
                                "{}: `{key}` only applies with restart = \"on-failure\"",
                                scope.label
                            ),
                            Some("add `restart = \"on-failure\"`".into()),
                        );
                    }
                }
            }
            RestartPolicy::Never
        };

        let deadline_ms = self.integer(t, "deadline_ms", &scope, 1, i64::MAX).ok();
        let on_deadline = self.choice(t, "on_deadline", &scope, &super::DEADLINE_ACTIONS);
        let watchdog_ms = self.integer(t, "watchdog_ms", &scope, 0, i64::MAX).ok();
        if let (Field::Ok(a), None) = (&on_deadline, &deadline_ms) {
            self.push(
                a.span.clone(),
                (scope.key)("on_deadline"),
                format!(
                    "{}: `on_deadline` only applies with `deadline_ms`",
                    scope.label
                ),
                Some("add `deadline_ms = ...`".into()),
            );
        }
        let deadline = super::NodeDeadline {
            deadline_ms: deadline_ms.as_ref().map(|d| d.value as u64),
            on_deadline: on_deadline
                .ok()
                .and_then(|a| super::DeadlineAction::from_name(a.value))
                .unwrap_or_default(),
            watchdog_ms: watchdog_ms.as_ref().map(|w| w.value as u64),
        };
        if let Some((key, message, help)) =
            deadline.problem(matches!(restart, RestartPolicy::OnFailure { .. }))
        {
            let span = t.get(key).map_or(v.span(), |x| x.span());
            self.push(
                span,
                (scope.key)(key),
                format!("{}: {message}", scope.label),
                Some(help),
            );
        }

        let isolate = self
            .boolean(t, "isolate", &scope)
            .ok()
            .is_some_and(|b| b.value);

        Some(RawNode {
            index,
            header: v.span(),
            id,
            plugin,
            params,
            params_span,
            inputs,
            inputs_span,
            rate,
            sync,
            restart,
            isolate,
            deadline,
        })
    }
}

/// Parses `text` and checks the shape of every table. Returns the raw model
/// (as complete as the problems allow) and the problems.
pub(crate) fn parse(map: &SourceMap<'_>, text: &str) -> (RawGraph, Vec<Diagnostic>) {
    let (root, errors) = DeTable::parse_recoverable(text);
    let mut r = Reader {
        map,
        diags: Vec::new(),
    };
    // Recovery after one mistake often trips over the rest of its line:
    // keep the first syntax error of each line.
    let mut lines_seen = std::collections::HashSet::new();
    for e in &errors {
        let span = e.span().unwrap_or(0..0);
        let line = map.line_col(span.start).0;
        if !lines_seen.insert(line) {
            continue;
        }
        let message = e.message().trim_end().to_string();
        r.push(span, String::new(), format!("TOML syntax: {message}"), None);
    }
    let root = root.get_ref();
    let mut raw = RawGraph::default();
    let top = Scope {
        label: "graph file".into(),
        key: Box::new(|k| k.to_string()),
    };
    r.check_keys(root, &["graph", "runtime", "node"], &top);
    r.graph_table(root, &mut raw);
    r.runtime_table(root, &mut raw);
    match root.get("node") {
        Some(v) => match v.get_ref() {
            DeValue::Array(items) => {
                for (i, item) in items.iter().enumerate() {
                    if let Some(n) = r.node_table(i, item) {
                        raw.nodes.push(n);
                    }
                }
            }
            DeValue::Table(_) => r.push(
                v.span(),
                "node".into(),
                "`node` must be an array of tables".into(),
                Some("write `[[node]]` (double brackets), once per node".into()),
            ),
            _ => r.wrong_type(v, "node", &top, "an array of `[[node]]` tables"),
        },
        None if errors.is_empty() => {
            let span = root.get("graph").map_or(0..0, |g| g.span());
            r.push(
                span,
                "node".into(),
                "the graph has no nodes".into(),
                Some("add a `[[node]]` table with `id` and `plugin`".into()),
            );
        }
        None => {}
    }
    (raw, r.diags)
}
