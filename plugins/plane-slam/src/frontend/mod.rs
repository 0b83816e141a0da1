//! The front end: from what the sensors give (odometry-placed depth points,
//! the radar's Doppler ego velocity) to measurements for the back end.
//!
//! - the submap the points are gathered in ([`local_map`]: a voxel point
//!   set, or the occupancy octree of [`octree_local_map`]);
//! - planes out of a submap by RANSAC ([`plane_extraction`]) and their
//!   [`association`] with the planes already in the map;
//! - the integration of per-frame velocities into a translation between
//!   keyframes ([`doppler_integration`]).
//!
//! [`crate::plane_slam_system`] turns these into factors of
//! [`crate::backend`].

pub mod association;
pub mod doppler_integration;
pub mod local_map;
pub mod octree_local_map;
pub mod plane_extraction;
