//! The versioned C ABI between the runtime and plugins in shared libraries.
//!
//! A plugin author implements the safe [`crate::Plugin`] trait in a `cdylib`
//! crate and exports it with [`crate::export_plugin!`]; the runtime loads it
//! with [`load_library`]. Underneath:
//!
//! - [`types`]: the `#[repr(C)]` structs and function tables that cross the
//!   boundary, the [`ABI_VERSION`] and the [`LAYOUT_FINGERPRINT`].
//! - `marshal`: conversions between Rust values and those structs.
//! - [`export`]: the plugin side (the macro's generic shims).
//! - `loader`: the host side ([`LibraryFactory`] and its nodes).
//!
//! Messages cross without copying: the plugin reads host buffers in place
//! and writes its outputs straight into buffers the host lent it.

#[doc(hidden)]
pub mod export;
mod loader;
mod marshal;
pub mod types;

pub use loader::{LibraryFactory, LoadError, load_library};
pub use types::*;

#[cfg(test)]
mod tests;
