//! Each node's plugin: the `[runtime] plugin_path` folders searched first,
//! the plugins looked up by name or library path (one look-up per distinct
//! reference), and the one check on a node that needs only its plugin
//! (`rate_hz` applies to sources only).

use super::Resolver;
use crate::graph::diagnostic::did_you_mean;
use crate::graph::parse::{At, RawNode};
use crate::node::PluginFactory;
use crate::registry::{PluginRegistry, ResolveError, failed_text};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// `[runtime] plugin_path`, before any plugin is looked up: the folders,
/// relative to `base_dir`, put first in `registry`'s search path; a folder
/// that is not there is reported. Returns the folders.
pub(super) fn search_path(
    r: &mut Resolver<'_, '_>,
    raw_path: &[At<String>],
    base_dir: &Path,
    registry: &mut PluginRegistry,
) -> Vec<PathBuf> {
    let plugin_path: Vec<PathBuf> = raw_path.iter().map(|p| base_dir.join(&p.value)).collect();
    // A folder that is not there finds no plugin: an error, not a silence.
    for (p, dir) in raw_path.iter().zip(&plugin_path) {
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
    plugin_path
}

/// Each node's plugin factory (`None`: no plugin named, or it was not
/// found or did not load, which is reported).
pub(super) fn factories(
    r: &mut Resolver<'_, '_>,
    nodes: &[RawNode],
    registry: &PluginRegistry,
    base_dir: &Path,
) -> Vec<Option<Arc<dyn PluginFactory>>> {
    let n = nodes.len();
    let mut cache: HashMap<&str, Result<Arc<dyn PluginFactory>, ResolveError>> = HashMap::new();
    let mut factories: Vec<Option<Arc<dyn PluginFactory>>> = Vec::with_capacity(n);
    for node in nodes {
        let Some(p) = &node.plugin else {
            factories.push(None);
            continue;
        };
        let res = cache
            .entry(p.value.as_str())
            .or_insert_with(|| registry.resolve(&p.value, base_dir))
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
    factories
}

/// `rate_hz` on a node with inputs.
pub(super) fn check_source_rates(
    r: &mut Resolver<'_, '_>,
    nodes: &[RawNode],
    factories: &[Option<Arc<dyn PluginFactory>>],
) {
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
}
