//! ColoRadar: the `coloradar` replay source plugin
//! ([`source::ColoradarSource`]). The dataset layout it reads (and the
//! simulator writes) is `radarflow_kinds::coloradar`.

#![warn(missing_docs)]

pub mod source;

pub use source::ColoradarSource;
