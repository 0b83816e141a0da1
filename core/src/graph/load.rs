//! Loading a graph file: both passes, with every problem collected.

use super::diagnostic::{GraphErrors, SourceMap};
use super::model::Graph;
use super::overrides::ParamOverride;
use super::{parse, resolve};
use crate::registry::PluginRegistry;
use std::path::Path;

/// Reads, parses and validates the graph file at `path`.
///
/// `[runtime] plugin_path` folders are added to the front of `registry`'s
/// search path before plugins are looked up; `overrides` (`--set`) replace
/// params before they are checked. On failure the error holds every problem
/// found, each with its file, line, column and key.
pub fn load_graph(
    path: &Path,
    registry: &mut PluginRegistry,
    overrides: &[ParamOverride],
) -> Result<Graph, GraphErrors> {
    match std::fs::read_to_string(path) {
        Ok(text) => load_graph_str(&text, path, registry, overrides),
        Err(e) => {
            let map = SourceMap::new(path, "");
            let d = map.command_line(
                "",
                format!("cannot read graph file {}: {e}", path.display()),
            );
            Err(GraphErrors {
                file: path.to_path_buf(),
                diagnostics: vec![d],
            })
        }
    }
}

/// Parses and validates graph text; `path` names the file in messages and its
/// folder is the base of relative paths (plugin libraries, `plugin_path`).
pub fn load_graph_str(
    text: &str,
    path: &Path,
    registry: &mut PluginRegistry,
    overrides: &[ParamOverride],
) -> Result<Graph, GraphErrors> {
    let map = SourceMap::new(path, text);
    let (raw, diags) = parse::parse(&map, text);
    resolve::resolve(&map, raw, registry, overrides, diags).map_err(|mut diagnostics| {
        // File order; command-line problems last.
        diagnostics.sort_by_key(|d| (d.line == 0, d.line, d.column));
        GraphErrors {
            file: path.to_path_buf(),
            diagnostics,
        }
    })
}
