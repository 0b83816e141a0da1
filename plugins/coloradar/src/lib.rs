//! ColoRadar: the dataset layout ([`format`]) and the `coloradar` replay
//! source plugin ([`source::ColoradarSource`]).

#![warn(missing_docs)]

pub mod format;
