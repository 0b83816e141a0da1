//! ColoRadar: the `coloradar` replay source plugin
//! ([`source::ColoradarSource`]). The dataset layout it reads (and the
//! simulator writes) is `radarflow_kinds::coloradar`.

#![warn(missing_docs)]

pub mod source;

pub use source::ColoradarSource;

/// Registers this crate's plugins (`ColoradarSource`) in `registry`: what the
/// `radarflow` binary's `builtin_registry` calls for every plugin crate in its
/// `[dependencies]`.
pub fn register(registry: &mut radarflow_core::PluginRegistry) {
    registry.register::<ColoradarSource>();
}
