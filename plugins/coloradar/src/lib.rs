//! ColoRadar: the dataset layout ([`format`]) and the `coloradar` replay
//! source plugin ([`source::ColoradarSource`]).

#![warn(missing_docs)]

pub mod format;
pub mod source;

pub use source::ColoradarSource;
