//! radarflow: the command-line runner and the plugins it links in.
//!
//! The binary `radarflow` runs, checks, draws and documents TOML graphs. This
//! library part exposes [`builtin_registry`], the registry of every plugin
//! built in this workspace, so tests, benchmarks and embedding programs see
//! the same plugins as the CLI.

#![warn(missing_docs)]

pub mod cli;
pub mod describe;

use radarflow_core::PluginRegistry;

/// A registry with every plugin of this workspace linked in (every
/// `radarflow-plugin-*` crate in this package's `[dependencies]`, each through
/// its `register` function), and the search path from `RADARFLOW_PLUGIN_PATH`
/// for shared-library plugins.
pub fn builtin_registry() -> PluginRegistry {
    let mut r = PluginRegistry::new();
    register_builtin_plugins(&mut r);
    r
}

include!(concat!(env!("OUT_DIR"), "/builtin_plugins.rs"));
