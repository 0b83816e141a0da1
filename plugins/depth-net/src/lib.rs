//! Learned radar depth (thesis chapter 4): a 3D-convolutional U-Net turns the
//! radar's intensity volume into a probability volume P over range per
//! direction, a soft-argmax over the range bin centres gives the depth image,
//! and a strided 3D-conv head on P classifies each direction as in range or
//! out of range.
//!
//! - [`network`]: the U-Net ([`unet`]), the classifier head ([`classifier`])
//!   and their weights file ([`weights`]), with the input normalisation
//!   ([`normalisation`]) stored beside the weights.
//! - [`depth_net_plugin`] / [`range_classifier_plugin`]: the `depth-net` and
//!   `range-classifier` stages; their `depth` port has the schema of `cfar`
//!   and `lidar-depth`, so a graph swaps CFAR for the learned net by changing
//!   `plugin =`.
//! - [`train`]: LiDAR-supervised training on ColoRadar-layout sequences
//!   ([`dataset`], [`loss`], [`adam`]), behind `radarflow train`.
//! - [`std_baseline`]: the per-ray standard-deviation classifier the thesis
//!   compares the head against (Table 5.3).

#![warn(missing_docs)]

pub mod adam;
pub mod blocks;
pub mod classifier;
pub mod dataset;
pub mod depth_net_plugin;
pub mod error;
pub mod inference;
pub mod init;
pub mod loss;
pub mod network;
pub mod normalisation;
pub mod range_classifier_plugin;
pub mod std_baseline;
pub mod train;
pub mod unet;
pub mod volume;
pub mod weights;

pub use depth_net_plugin::DepthNetNode;
pub use error::{DatasetError, TrainError, WeightsError};
pub use network::DepthNet;
pub use range_classifier_plugin::RangeClassifierNode;
pub use train::{TrainOptions, train};

/// Registers this crate's plugins (`DepthNetNode`, `RangeClassifierNode`) in `registry`: what the
/// `radarflow` binary's `builtin_registry` calls for every plugin crate in its
/// `[dependencies]`.
pub fn register(registry: &mut radarflow_core::PluginRegistry) {
    registry
        .register::<DepthNetNode>()
        .register::<RangeClassifierNode>();
}
