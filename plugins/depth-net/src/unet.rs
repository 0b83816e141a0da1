//! The depth U-Net (thesis Fig. 4.3, REFERENCE.md §4; MVSNet's cost
//! regularisation network): on a `[N, 1, range, elev, azim]` volume, a
//! 1 -> 8 conv, three stride-2 downsamplings 8 -> 16 -> 32 -> 64 (each
//! followed by a same-size conv), transposed-conv upsampling 64 -> 32 -> 16
//! -> 8 with the encoder's features added back (skip connections), batch norm
//! + ReLU after every conv, and a final 1-channel conv: the logits of P.

use crate::blocks::{ConvBnRelu, DeconvBnRelu, conv_config};
use candle_core::{Module, Result, Tensor};
use candle_nn::{Init, VarBuilder};
use radarflow_nn3d::{Conv3d, residual_add};

/// Every axis must be a multiple of this (three stride-2 levels).
pub const SIZE_MULTIPLE: usize = 8;

/// The depth U-Net.
pub struct DepthUNet {
    conv0: ConvBnRelu,
    conv1: ConvBnRelu,
    conv2: ConvBnRelu,
    conv3: ConvBnRelu,
    conv4: ConvBnRelu,
    conv5: ConvBnRelu,
    conv6: ConvBnRelu,
    up7: DeconvBnRelu,
    up9: DeconvBnRelu,
    up11: DeconvBnRelu,
    logits: Conv3d,
}

impl DepthUNet {
    /// Creates (or loads) the network's parameters under `vb`.
    pub fn new(vb: VarBuilder) -> Result<DepthUNet> {
        let same = |vb: VarBuilder, ci, co| ConvBnRelu::new(vb, ci, co, [3; 3], [1; 3], [1; 3]);
        let down = |vb: VarBuilder, ci, co| ConvBnRelu::new(vb, ci, co, [3; 3], [2; 3], [1; 3]);
        let w = vb
            .pp("logits")
            .get_with_hints((1, 8, 3, 3, 3), "weight", Init::Const(0.0))?;
        let b = vb
            .pp("logits")
            .get_with_hints(1, "bias", Init::Const(0.0))?;
        Ok(DepthUNet {
            conv0: same(vb.pp("conv0"), 1, 8)?,
            conv1: down(vb.pp("conv1"), 8, 16)?,
            conv2: same(vb.pp("conv2"), 16, 16)?,
            conv3: down(vb.pp("conv3"), 16, 32)?,
            conv4: same(vb.pp("conv4"), 32, 32)?,
            conv5: down(vb.pp("conv5"), 32, 64)?,
            conv6: same(vb.pp("conv6"), 64, 64)?,
            up7: DeconvBnRelu::doubling(vb.pp("up7"), 64, 32)?,
            up9: DeconvBnRelu::doubling(vb.pp("up9"), 32, 16)?,
            up11: DeconvBnRelu::doubling(vb.pp("up11"), 16, 8)?,
            logits: Conv3d::new(w, Some(b), conv_config([1; 3], [1; 3])),
        })
    }

    /// The logits of P, `[N, 1, R, E, A]`, for a normalised input of the same
    /// shape (every axis a multiple of [`SIZE_MULTIPLE`]).
    pub fn forward_t(&self, x: &Tensor, train: bool) -> Result<Tensor> {
        let c0 = self.conv0.forward_t(x, train)?;
        let c2 = self
            .conv2
            .forward_t(&self.conv1.forward_t(&c0, train)?, train)?;
        let c4 = self
            .conv4
            .forward_t(&self.conv3.forward_t(&c2, train)?, train)?;
        let c6 = self
            .conv6
            .forward_t(&self.conv5.forward_t(&c4, train)?, train)?;
        let u = residual_add(&c4, &self.up7.forward_t(&c6, train)?)?;
        let u = residual_add(&c2, &self.up9.forward_t(&u, train)?)?;
        let u = residual_add(&c0, &self.up11.forward_t(&u, train)?)?;
        if train {
            self.logits.forward(&u)
        } else {
            self.logits.forward_eval(&u)
        }
    }
}
