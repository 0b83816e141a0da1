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

/// Why a graph file could not be read as text.
enum ReadError {
    /// Not readable, or too large: the message.
    Io(String),
    /// Not UTF-8 from byte `offset` (the byte there is `byte`); `valid` is
    /// the text before it.
    Utf8 {
        valid: String,
        offset: usize,
        byte: u8,
    },
}

fn read_text(path: &Path) -> Result<String, ReadError> {
    use std::io::Read;
    let io = |e: std::io::Error| {
        ReadError::Io(format!("cannot read graph file {}: {e}", path.display()))
    };
    let file = std::fs::File::open(path).map_err(io)?;
    let mut bytes = Vec::new();
    file.take(MAX_GRAPH_FILE_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(io)?;
    if bytes.len() as u64 > MAX_GRAPH_FILE_BYTES {
        return Err(ReadError::Io(format!(
            "graph file {} is larger than {} MiB: not a graph file",
            path.display(),
            MAX_GRAPH_FILE_BYTES >> 20
        )));
    }
    String::from_utf8(bytes).map_err(|e| {
        let offset = e.utf8_error().valid_up_to();
        let mut bytes = e.into_bytes();
        let byte = bytes[offset];
        bytes.truncate(offset);
        ReadError::Utf8 {
            // The prefix is valid UTF-8 (valid_up_to).
            valid: String::from_utf8(bytes).unwrap_or_default(),
            offset,
            byte,
        }
    })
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
    match read_text(path) {
        Ok(text) => load_graph_str(&text, path, registry, overrides),
        Err(ReadError::Utf8 {
            valid,
            offset,
            byte,
        }) => {
            // Pointed at in the text before the bad byte: its line, and the
            // column just after the last good character.
            let map = SourceMap::new(path, &valid);
            let d = map.at(
                offset..offset,
                "",
                format!(
                    "graph file {} is not valid UTF-8: byte 0x{byte:02x} at byte offset {offset}",
                    path.display()
                ),
            );
            Err(GraphErrors {
                file: path.to_path_buf(),
                diagnostics: vec![d.with_help(Some("graph files are UTF-8 text".into()))],
            })
        }
        Err(ReadError::Io(message)) => {
            let map = SourceMap::new(path, "");
            let d = map.command_line("", message);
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
