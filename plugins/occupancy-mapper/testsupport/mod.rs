//! Test support of the occupancy mapper, not part of its library (so not
//! part of its public API): the synthetic hallway scanner and the driver of
//! the real OctoMap. Included with `#[path]` by the users that need them:
//! `tests/octomap_compat.rs` and `benches/insert.rs` take this module, the
//! crate's unit tests only `synthetic.rs` (it uses nothing of the crate).

// Each includer uses a different part.
#![allow(dead_code)]

pub mod octomap_reference;
pub mod synthetic;
