//! The C ABI between the runtime and plugins in shared libraries.
//! (Being written: see `loader.rs` and `export.rs`.)

use crate::node::PluginFactory;
use std::path::Path;
use std::sync::Arc;

/// Why a shared-library plugin could not be loaded.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LoadError {
    /// The library could not be opened.
    Open {
        /// Library path.
        path: String,
        /// The loader's reason.
        reason: String,
    },
}

impl std::fmt::Display for LoadError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LoadError::Open { path, reason } => {
                write!(f, "cannot load plugin library {path}: {reason}")
            }
        }
    }
}

impl std::error::Error for LoadError {}

/// Loads the plugin in the shared library at `path`.
pub fn load_library(path: &Path) -> Result<Arc<dyn PluginFactory>, LoadError> {
    Err(LoadError::Open {
        path: path.display().to_string(),
        reason: "shared-library plugins are not wired yet".into(),
    })
}
