//! Loading a graph file: both passes, with every problem collected.

use super::diagnostic::{GraphErrors, SourceMap};
use super::model::Graph;
use super::overrides::ParamOverride;
use super::{parse, resolve};
use crate::registry::PluginRegistry;
use std::path::Path;

/// Largest graph file read, in bytes: a 100,000-node graph is about 8 MB,
/// and a path such as `/dev/zero` must not be read until memory runs out.
pub const MAX_GRAPH_FILE_BYTES: u64 = 64 << 20;

/// One error that is about the file as a whole, not a place in it.
fn whole_file_error(path: &Path, message: String) -> GraphErrors {
    let map = SourceMap::new(path, "");
    GraphErrors {
        file: path.to_path_buf(),
        diagnostics: vec![map.command_line("", message)],
    }
}

/// The bytes of the graph file at `path`, at most [`MAX_GRAPH_FILE_BYTES`].
fn read_bytes(path: &Path) -> Result<Vec<u8>, GraphErrors> {
    use std::io::Read;
    let io = |e: std::io::Error| {
        whole_file_error(
            path,
            format!("cannot read graph file {}: {e}", path.display()),
        )
    };
    let file = std::fs::File::open(path).map_err(io)?;
    let mut bytes = Vec::new();
    file.take(MAX_GRAPH_FILE_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(io)?;
    if bytes.len() as u64 > MAX_GRAPH_FILE_BYTES {
        return Err(whole_file_error(
            path,
            format!(
                "graph file {} is larger than {} MiB: not a graph file",
                path.display(),
                MAX_GRAPH_FILE_BYTES >> 20
            ),
        ));
    }
    Ok(bytes)
}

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
    let bytes = read_bytes(path)?;
    load_graph_bytes(&bytes, path, registry, overrides)
}

/// Decodes, parses and validates the bytes of a graph file, as
/// [`load_graph`] does after reading them: bytes that are not UTF-8 are one
/// diagnostic at the line and column of the first bad byte, with its value
/// and byte offset. Never panics, whatever the bytes (the entry point for
/// fuzzing the parser and resolver).
pub fn load_graph_bytes(
    bytes: &[u8],
    path: &Path,
    registry: &mut PluginRegistry,
    overrides: &[ParamOverride],
) -> Result<Graph, GraphErrors> {
    match std::str::from_utf8(bytes) {
        Ok(text) => load_graph_str(text, path, registry, overrides),
        Err(e) => {
            let offset = e.valid_up_to();
            // The prefix is valid UTF-8 (valid_up_to); pointed at in it: the
            // bad byte's line, the column just after the last good character.
            let valid = std::str::from_utf8(&bytes[..offset]).unwrap_or("");
            let map = SourceMap::new(path, valid);
            let d = map.at(
                offset..offset,
                "",
                format!(
                    "graph file {} is not valid UTF-8: byte 0x{:02x} at byte offset {offset}",
                    path.display(),
                    bytes[offset]
                ),
            );
            Err(GraphErrors {
                file: path.to_path_buf(),
                diagnostics: vec![d.with_help(Some("graph files are UTF-8 text".into()))],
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
