//! The graph file: parsing, validation, diagnostics and the resolved model.

mod model;

pub use model::*;
