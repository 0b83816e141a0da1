//! Finding plugins by name or path.
//!
//! A graph names a plugin either by its registered name (`plugin = "cfar"`) or
//! by a path to a shared library (`plugin = "./libmy_stage.so"`). Names are
//! looked up among the plugins linked into the binary first, then in the
//! shared libraries of the plugin search path: `[runtime] plugin_path` of the
//! graph, then `RADARFLOW_PLUGIN_PATH` (colon-separated folders).

use crate::abi::{LoadError, load_library};
use crate::node::{PluginFactory, StaticFactory};
use crate::plugin::Plugin;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

/// Environment variable with extra plugin folders, colon-separated.
pub const PLUGIN_PATH_ENV: &str = "RADARFLOW_PLUGIN_PATH";

/// Why a plugin reference could not be resolved.
#[derive(Debug, Clone)]
pub enum ResolveError {
    /// No plugin of that name is linked in or on the search path.
    UnknownName {
        /// The name asked for.
        name: String,
        /// Every plugin name that is known.
        known: Vec<String>,
        /// The libraries of the search path that failed to load: one of
        /// them may be the plugin asked for (built for another ABI, say).
        failed: Vec<LoadError>,
    },
    /// The shared library at a path could not be loaded.
    Load(LoadError),
}

impl std::fmt::Display for ResolveError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ResolveError::UnknownName {
                name,
                known,
                failed,
            } => {
                write!(
                    f,
                    "unknown plugin `{name}` (known plugins: {})",
                    known.join(", ")
                )?;
                if !failed.is_empty() {
                    write!(f, "; {}", failed_text(failed))?;
                }
                Ok(())
            }
            ResolveError::Load(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for ResolveError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            ResolveError::UnknownName { .. } => None,
            ResolveError::Load(e) => Some(e),
        }
    }
}

/// `N plugin libraries on the plugin path failed to load: reason; reason`.
pub fn failed_text(failed: &[LoadError]) -> String {
    let reasons: Vec<String> = failed.iter().map(|e| e.to_string()).collect();
    format!(
        "{} plugin librar{} on the plugin path failed to load: {}",
        failed.len(),
        if failed.len() == 1 { "y" } else { "ies" },
        reasons.join("; ")
    )
}

/// Whether a `plugin =` value is a library path rather than a name.
pub fn is_library_path(reference: &str) -> bool {
    reference.contains('/')
        || reference.ends_with(".so")
        || reference.ends_with(".dylib")
        || reference.ends_with(".dll")
}

fn is_library_file(path: &Path) -> bool {
    matches!(
        path.extension().and_then(|e| e.to_str()),
        Some("so" | "dylib" | "dll")
    )
}

/// The outcome of loading one shared library.
pub type LoadResult = Result<Arc<dyn PluginFactory>, LoadError>;

/// The set of plugins a graph can use.
#[derive(Default)]
pub struct PluginRegistry {
    builtin: BTreeMap<String, Arc<dyn PluginFactory>>,
    search_path: Vec<PathBuf>,
    libraries: Mutex<BTreeMap<PathBuf, LoadResult>>,
}

impl PluginRegistry {
    /// An empty registry whose search path is `RADARFLOW_PLUGIN_PATH`.
    pub fn new() -> PluginRegistry {
        let search_path = std::env::var_os(PLUGIN_PATH_ENV)
            .map(|v| {
                std::env::split_paths(&v)
                    .filter(|p| !p.as_os_str().is_empty())
                    .collect()
            })
            .unwrap_or_default();
        PluginRegistry {
            search_path,
            ..PluginRegistry::default()
        }
    }

    /// Registers a plugin linked into this binary.
    pub fn register<P: Plugin>(&mut self) -> &mut Self {
        self.register_factory(Arc::new(StaticFactory::<P>::new()))
    }

    /// Registers any factory under its descriptor's name (replacing one of the
    /// same name).
    pub fn register_factory(&mut self, factory: Arc<dyn PluginFactory>) -> &mut Self {
        self.builtin
            .insert(factory.descriptor().name.clone(), factory);
        self
    }

    /// Adds folders to search for shared-library plugins, before the ones
    /// already there.
    pub fn prepend_search_path(&mut self, dirs: impl IntoIterator<Item = PathBuf>) {
        let mut dirs: Vec<PathBuf> = dirs.into_iter().collect();
        dirs.append(&mut self.search_path);
        self.search_path = dirs;
    }

    /// The folders searched for shared-library plugins.
    pub fn search_path(&self) -> &[PathBuf] {
        &self.search_path
    }

    /// Loads (once) the shared library at `path`.
    pub fn load_path(&self, path: &Path) -> Result<Arc<dyn PluginFactory>, LoadError> {
        let key = path.canonicalize().unwrap_or_else(|_| path.to_path_buf());
        let mut libs = self.libraries.lock().unwrap_or_else(|p| p.into_inner());
        libs.entry(key.clone())
            .or_insert_with(|| load_library(&key))
            .clone()
    }

    /// Every shared library in the search path, loaded; failures are returned
    /// beside the successes so `radarflow plugins` can show them.
    pub fn scan(&self) -> Vec<(PathBuf, LoadResult)> {
        let mut found = Vec::new();
        for dir in &self.search_path {
            let Ok(entries) = std::fs::read_dir(dir) else {
                continue;
            };
            let mut paths: Vec<PathBuf> = entries
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| is_library_file(p))
                .collect();
            paths.sort();
            for p in paths {
                let r = self.load_path(&p);
                found.push((p, r));
            }
        }
        found
    }

    /// Resolves a `plugin =` value: a library path (relative to `base_dir`) or
    /// a name.
    pub fn resolve(
        &self,
        reference: &str,
        base_dir: &Path,
    ) -> Result<Arc<dyn PluginFactory>, ResolveError> {
        if is_library_path(reference) {
            let p = Path::new(reference);
            let p = if p.is_absolute() {
                p.to_path_buf()
            } else {
                base_dir.join(p)
            };
            return self.load_path(&p).map_err(ResolveError::Load);
        }
        if let Some(f) = self.builtin.get(reference) {
            return Ok(f.clone());
        }
        for (_, r) in self.scan() {
            if let Ok(f) = r
                && f.descriptor().name == reference
            {
                return Ok(f);
            }
        }
        Err(ResolveError::UnknownName {
            name: reference.to_string(),
            known: self.known_names(),
            failed: self.load_failures(),
        })
    }

    /// Why each library of the search path that does not load failed, in
    /// search-path order.
    pub fn load_failures(&self) -> Vec<LoadError> {
        self.scan()
            .into_iter()
            .filter_map(|(_, r)| r.err())
            .collect()
    }

    /// Names of the linked-in plugins and of those on the search path.
    pub fn known_names(&self) -> Vec<String> {
        let mut names: Vec<String> = self.builtin.keys().cloned().collect();
        for (_, r) in self.scan() {
            if let Ok(f) = r {
                names.push(f.descriptor().name.clone());
            }
        }
        names.sort();
        names.dedup();
        names
    }

    /// Every plugin known: built in first, then from the search path.
    pub fn all(&self) -> Vec<Arc<dyn PluginFactory>> {
        let mut all: Vec<Arc<dyn PluginFactory>> = self.builtin.values().cloned().collect();
        for (_, r) in self.scan() {
            if let Ok(f) = r
                && !self.builtin.contains_key(&f.descriptor().name)
            {
                all.push(f);
            }
        }
        all
    }
}
