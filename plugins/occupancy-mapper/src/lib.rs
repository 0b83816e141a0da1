//! OctoMap-compatible occupancy mapping for radarflow (issue 8, thesis
//! section 6.1).
//!
//! The map itself (keys, sensor model, rays, the octree, scan insertion,
//! queries, `.bt` files) is the occupancy map kind,
//! `radarflow_kinds::occupancy`, re-exported here under its old paths. This
//! crate adds:
//! - [`compare`]: voxel precision / recall / F-score and Chamfer distance
//!   between two maps;
//! - [`export`]: PLY of occupied voxel centres and a top-down PNG;
//! - the plugins: [`OccupancyMapper`] (`occupancy-mapper`) integrates depth
//!   images with poses in a graph, [`MapEval`] (`map-eval`) builds and scores
//!   maps against a LiDAR reference.
//!
//! The synthetic hallway scanner and the driver of the real OctoMap that the
//! tests and benchmarks use are test support in `testsupport/`, not part of
//! the library.

#![warn(missing_docs)]

pub mod compare;
pub mod export;
pub mod insertion_params;
pub mod map_eval;
pub mod plugin;

pub use radarflow_kinds::occupancy::{block, bt, key, map, query, ray, scan, sensor_model};

// Test support (see `testsupport/mod.rs`): the unit tests' synthetic scans.
#[cfg(test)]
#[allow(dead_code)]
#[path = "../testsupport/synthetic.rs"]
mod synthetic;

pub use map_eval::MapEval;
pub use plugin::OccupancyMapper;
pub use radarflow_kinds::occupancy::{
    KeyConverter, Leaf, MapError, MapStats, OccupancyMap, ScanIntegrator, ScanStats, SensorModel,
    VoxelKey,
};

/// Registers this crate's plugins (`OccupancyMapper`, `MapEval`) in `registry`: what the
/// `radarflow` binary's `builtin_registry` calls for every plugin crate in its
/// `[dependencies]`.
pub fn register(registry: &mut radarflow_core::PluginRegistry) {
    registry.register::<OccupancyMapper>().register::<MapEval>();
}
