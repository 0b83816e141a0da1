//! The occupancy map kind: an OctoMap-compatible occupancy octree (thesis
//! section 6.1), shared by the `occupancy-mapper` and `map-eval` plugins and
//! by plane-SLAM's octree submap.
//!
//! - [`key`]: OctoMap keys (depth 16, `floor(coord / res) + 32768`);
//! - [`sensor_model`]: log-odds hit / miss / clamping (OctoMap defaults);
//! - [`ray`]: 3D DDA ray traversal exactly as OctoMap's `computeRayKeys`;
//! - [`map`]: the map, hashed dense 8x8x8 leaf blocks plus coarse (pruned)
//!   leaves, with pruning;
//! - [`scan`]: scan insertion with OctoMap's `insertPointCloud` semantics,
//!   rays cast on several threads with a deterministic merge;
//! - [`query`]: occupancy at a point, ray casting, leaves in a box;
//! - [`bt`]: `.bt` files as OctoMap writes and reads them.
//!
//! Comparing maps, PLY / PNG export and the plugins stay in the
//! `occupancy-mapper` plugin crate.

pub mod block;
pub mod bt;
pub mod key;
pub mod map;
pub mod query;
pub mod ray;
pub mod scan;
pub mod sensor_model;

pub use key::{KeyConverter, VoxelKey};
pub use map::{Leaf, MapError, MapStats, OccupancyMap};
pub use scan::{ScanIntegrator, ScanStats};
pub use sensor_model::SensorModel;
