//! OctoMap-compatible occupancy mapping for radarflow (issue 8, thesis
//! section 6.1).
//!
//! The library part (usable without the runtime):
//! - [`key`]: OctoMap keys (depth 16, `floor(coord / res) + 32768`);
//! - [`sensor_model`]: log-odds hit / miss / clamping (OctoMap defaults);
//! - [`ray`]: 3D DDA ray traversal exactly as OctoMap's `computeRayKeys`;
//! - [`map`]: the map, hashed dense 8x8x8 leaf blocks plus coarse (pruned)
//!   leaves, with pruning;
//! - [`scan`]: scan insertion with OctoMap's `insertPointCloud` semantics,
//!   rays cast on several threads with a deterministic merge;
//! - [`query`]: occupancy at a point, ray casting, leaves in a box;
//! - [`bt`]: `.bt` files as OctoMap writes and reads them;
//! - [`export`]: PLY of occupied voxel centres and a top-down PNG;
//! - [`compare`]: voxel precision / recall / F-score and Chamfer distance
//!   between two maps;
//! - [`transform`]: rigid transforms (pose, extrinsics).
//!
//! The synthetic hallway scanner and the driver of the real OctoMap that the
//! tests and benchmarks use are test support in `testsupport/`, not part of
//! the library.
//!
//! The [`OccupancyMapper`] plugin (`occupancy-mapper`) integrates depth
//! images with poses in a graph.

#![warn(missing_docs)]

pub mod block;
pub mod bt;
pub mod compare;
pub mod export;
pub mod insertion_params;
pub mod key;
pub mod map;
pub mod map_eval;
pub mod plugin;
pub mod query;
pub mod ray;
pub mod scan;
pub mod sensor_model;
pub mod transform;

// Test support (see `testsupport/mod.rs`): the unit tests' synthetic scans.
#[cfg(test)]
#[allow(dead_code)]
#[path = "../testsupport/synthetic.rs"]
mod synthetic;

pub use key::{KeyConverter, VoxelKey};
pub use map::{Leaf, MapError, MapStats, OccupancyMap};
pub use map_eval::MapEval;
pub use plugin::OccupancyMapper;
pub use scan::{ScanIntegrator, ScanStats};
pub use sensor_model::SensorModel;
