//! The range classifier head (thesis §4.3.4): consecutive strided 3D convs on
//! the probability volume P that shrink the range axis to 1 while keeping
//! elevation and azimuth, 8 channels with batch norm + ReLU, and a last conv
//! to 2 classes (0: out of range, 1: in range) per direction.
//!
//! For 128 range bins: kernel (4, 3, 3) stride (4, 1, 1) three times
//! (128 -> 32 -> 8 -> 2), then kernel (2, 1, 1) to 1.

use crate::blocks::{ConvBnRelu, conv_config};
use candle_core::{Module, Result, Tensor};
use candle_nn::{Init, VarBuilder};
use radarflow_nn3d::Conv3d;

/// Range bins the head is built for (it collapses exactly this many to 1).
pub const RANGE_BINS: usize = 128;

/// The classifier head.
pub struct RangeClassifier {
    blocks: Vec<ConvBnRelu>,
    logits: Conv3d,
}

impl RangeClassifier {
    /// Creates (or loads) the head's parameters under `vb`.
    pub fn new(vb: VarBuilder) -> Result<RangeClassifier> {
        let mut blocks = Vec::new();
        for (i, c_in) in [1, 8, 8].into_iter().enumerate() {
            blocks.push(ConvBnRelu::new(
                vb.pp(format!("block{i}")),
                c_in,
                8,
                [4, 3, 3],
                [4, 1, 1],
                [0, 1, 1],
            )?);
        }
        let w = vb
            .pp("logits")
            .get_with_hints((2, 8, 2, 1, 1), "weight", Init::Const(0.0))?;
        let b = vb
            .pp("logits")
            .get_with_hints(2, "bias", Init::Const(0.0))?;
        Ok(RangeClassifier {
            blocks,
            logits: Conv3d::new(w, Some(b), conv_config([1; 3], [0; 3])),
        })
    }

    /// Class logits `[N, 2, E, A]` from P `[N, 1, 128, E, A]`.
    pub fn forward_t(&self, prob: &Tensor, train: bool) -> Result<Tensor> {
        let mut x = prob.clone();
        for b in &self.blocks {
            x = b.forward_t(&x, train)?;
        }
        if train {
            self.logits.forward(&x)?.squeeze(2)
        } else {
            self.logits.forward_eval(&x)?.squeeze(2)
        }
    }
}
