//! The whole model: normalised input -> U-Net logits -> softmax over range
//! (P) -> soft-argmax over the range bin centres (the depth image, thesis
//! eq. 4.1) and the classifier head on P (in-range / out-of-range logits).

use crate::classifier::RangeClassifier;
use crate::error::WeightsError;
use crate::unet::DepthUNet;
use crate::weights::{Metadata, WeightsSource};
use candle_core::{DType, Device, Result, Tensor};
use candle_nn::{VarBuilder, VarMap};
use std::collections::HashMap;

/// The depth U-Net and the range classifier with the metadata they were
/// trained with.
pub struct DepthNet {
    /// The depth regressor.
    pub unet: DepthUNet,
    /// The classifier head on P.
    pub classifier: RangeClassifier,
    /// Normalisation, std-baseline threshold, training range bins.
    pub meta: Metadata,
}

/// What one forward pass gives.
pub struct NetOutput {
    /// The probability volume P, `[N, 1, R, E, A]` (sums to 1 over R).
    pub prob: Tensor,
    /// The soft-argmax depth image, `[N, E, A]`, metres.
    pub depth: Tensor,
    /// Classifier logits, `[N, 2, E, A]` (class 1: in range).
    pub class_logits: Tensor,
}

impl DepthNet {
    /// Builds the networks from `vb` (a var map to train, or loaded tensors).
    pub fn build(vb: VarBuilder, meta: Metadata) -> Result<DepthNet> {
        Ok(DepthNet {
            unet: DepthUNet::new(vb.pp("unet"))?,
            classifier: RangeClassifier::new(vb.pp("classifier"))?,
            meta,
        })
    }

    /// A fresh model to train: parameters in a new [`VarMap`], initialised
    /// from `seed` (see [`crate::init`]).
    pub fn for_training(meta: Metadata, seed: u64) -> Result<(DepthNet, VarMap)> {
        let varmap = VarMap::new();
        let vb = VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu);
        let net = DepthNet::build(vb, meta)?;
        crate::init::initialise(&varmap, seed)?;
        Ok((net, varmap))
    }

    /// Loads a model for inference.
    pub fn load(source: &WeightsSource) -> std::result::Result<DepthNet, WeightsError> {
        let tensors = source.read()?;
        DepthNet::from_tensors(tensors, &source.describe())
    }

    /// Loads a model from the bytes of a weights file, checked as a file is
    /// (see [`WeightsSource::check`]): the entry point for loading (or
    /// fuzzing) weights from memory. `source` names the bytes in errors.
    pub fn from_bytes(bytes: &[u8], source: &str) -> std::result::Result<DepthNet, WeightsError> {
        DepthNet::from_tensors(crate::weights::weights_from_bytes(bytes, source)?, source)
    }

    /// Builds a model from the tensors of a weights file.
    pub fn from_tensors(
        tensors: HashMap<String, Tensor>,
        source: &str,
    ) -> std::result::Result<DepthNet, WeightsError> {
        let meta = Metadata::from_tensors(&tensors, source)?;
        let vb = VarBuilder::from_tensors(tensors, DType::F32, &Device::Cpu);
        DepthNet::build(vb, meta).map_err(|e| WeightsError::Tensor {
            source: source.to_string(),
            message: e.to_string(),
        })
    }

    /// P from a normalised `[N, 1, R, E, A]` input.
    pub fn probability(&self, x: &Tensor, train: bool) -> Result<Tensor> {
        radarflow_nn3d::softmax_along(&self.unet.forward_t(x, train)?, 2)
    }

    /// The soft-argmax depth `[N, E, A]` of P over `range` (`[R]`, metres).
    pub fn depth(prob: &Tensor, range: &Tensor) -> Result<Tensor> {
        let (n, _, _, e, a) = prob.dims5()?;
        radarflow_nn3d::soft_argmax(prob, range, 2)?.reshape((n, e, a))
    }

    /// The full forward pass.
    pub fn forward_t(&self, x: &Tensor, range: &Tensor, train: bool) -> Result<NetOutput> {
        let prob = self.probability(x, train)?;
        let depth = DepthNet::depth(&prob, range)?;
        let class_logits = self.classifier.forward_t(&prob, train)?;
        Ok(NetOutput {
            prob,
            depth,
            class_logits,
        })
    }

    /// P(in range) `[N, E, A]` from class logits.
    pub fn in_range_probability(class_logits: &Tensor) -> Result<Tensor> {
        candle_nn::ops::softmax(class_logits, 1)?
            .narrow(1, 1, 1)?
            .squeeze(1)
    }
}
