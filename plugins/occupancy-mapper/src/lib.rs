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
//! - [`synthetic`]: a synthetic hallway scanner for tests and benchmarks;
//! - [`octomap_reference`]: the real OctoMap, built and run for comparisons;
//! - [`transform`]: rigid transforms (pose, extrinsics).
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
pub mod octomap_reference;
pub mod plugin;
pub mod query;
pub mod ray;
pub mod scan;
pub mod sensor_model;
pub mod synthetic;
pub mod transform;

pub use key::{KeyConverter, VoxelKey};
pub use map::{Leaf, MapError, MapStats, OccupancyMap};
pub use map_eval::MapEval;
pub use plugin::OccupancyMapper;
pub use scan::{ScanIntegrator, ScanStats};
pub use sensor_model::SensorModel;
