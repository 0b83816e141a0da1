//! Each node's params: checked against its plugin's declaration, with the
//! command line's overrides applied over the file's values and the
//! declared defaults filled in.

use super::Resolver;
use super::ids::NodeIds;
use crate::graph::diagnostic::did_you_mean;
use crate::graph::overrides::ParamOverride;
use crate::graph::parse::RawNode;
use crate::node::PluginFactory;
use crate::params::{ParamValue, Params};
use std::collections::{BTreeMap, HashMap};
use std::sync::Arc;

/// The params of each node whose plugin was found (`None`: no plugin, or a
/// param is wrong, which is reported). A node's overrides apply only to the
/// node that owns its id.
pub(super) fn params(
    r: &mut Resolver<'_, '_>,
    nodes: &[RawNode],
    factories: &[Option<Arc<dyn PluginFactory>>],
    ids: &NodeIds<'_>,
    overrides_of: &HashMap<&str, Vec<&ParamOverride>>,
) -> Vec<Option<Params>> {
    let n = nodes.len();
    let mut params: Vec<Option<Params>> = Vec::with_capacity(n);
    for (i, node) in nodes.iter().enumerate() {
        let Some(f) = &factories[i] else {
            params.push(None);
            continue;
        };
        let owns_id = node
            .id
            .as_ref()
            .is_some_and(|id| ids.owner.get(id.value.as_str()) == Some(&i));
        let node_overrides: &[&ParamOverride] = match (&node.id, owns_id) {
            (Some(id), true) => overrides_of
                .get(id.value.as_str())
                .map_or(&[], Vec::as_slice),
            _ => &[],
        };
        params.push(check_params(r, node, f.as_ref(), node_overrides));
    }
    params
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
