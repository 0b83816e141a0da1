//! `BatchNorm3d`: batch normalisation of `[N, C, D, H, W]` volumes per channel, built of candle ops.

use candle_core::{Tensor, Var};
use candle_nn::{Init, VarBuilder};

use crate::error::BatchNorm3dError;

/// Per-channel batch normalisation of 3D volumes, with PyTorch's semantics and parameter names
/// (`weight`, `bias`, `running_mean`, `running_var`).
///
/// In training it normalises with the batch statistics (biased variance) and moves the running
/// statistics towards them by `momentum` (unbiased variance); in evaluation it uses the running
/// statistics. The running statistics live in the var builder's storage when it has one (a
/// `VarMap`), so they are saved with the weights; they get no gradient, so optimisers leave them alone.
#[derive(Debug, Clone)]
pub struct BatchNorm3d {
    weight: Tensor,
    bias: Tensor,
    running_mean: Var,
    running_var: Var,
    channels: usize,
    eps: f64,
    momentum: f64,
}

impl BatchNorm3d {
    /// A layer over `channels` channels, its parameters taken from (or created in) `vb`
    /// (weight 1, bias 0, running mean 0, running variance 1 when created).
    pub fn new(
        vb: VarBuilder,
        channels: usize,
        eps: f64,
        momentum: f64,
    ) -> candle_core::Result<Self> {
        if !eps.is_finite() || eps < 0.0 {
            return Err(BatchNorm3dError::InvalidEps { eps }.into());
        }
        if !(0.0..=1.0).contains(&momentum) {
            return Err(BatchNorm3dError::InvalidMomentum { momentum }.into());
        }
        let weight = vb.get_with_hints(channels, "weight", Init::Const(1.0))?;
        let bias = vb.get_with_hints(channels, "bias", Init::Const(0.0))?;
        let running_mean =
            Var::from_tensor(&vb.get_with_hints(channels, "running_mean", Init::Const(0.0))?)?;
        let running_var =
            Var::from_tensor(&vb.get_with_hints(channels, "running_var", Init::Const(1.0))?)?;
        Ok(Self {
            weight,
            bias,
            running_mean,
            running_var,
            channels,
            eps,
            momentum,
        })
    }

    /// The running mean, `[C]`.
    pub fn running_mean(&self) -> &Tensor {
        self.running_mean.as_tensor()
    }

    /// The running (unbiased) variance, `[C]`.
    pub fn running_var(&self) -> &Tensor {
        self.running_var.as_tensor()
    }

    /// Normalises `x` (`[N, C, D, H, W]`): with batch statistics and a running-statistics update
    /// when `train`, with the running statistics otherwise.
    pub fn forward_t(&self, x: &Tensor, train: bool) -> candle_core::Result<Tensor> {
        let dims = x.dims();
        if dims.len() != 5 || dims[1] != self.channels {
            return Err(BatchNorm3dError::InputShape {
                channels: self.channels,
                dims: dims.to_vec(),
            }
            .into());
        }
        let per_channel = dims[0] * dims[2] * dims[3] * dims[4];
        let per_channel_shape = (1, self.channels, 1, 1, 1);
        let (mean, var) = if train {
            if per_channel < 2 {
                return Err(BatchNorm3dError::TooFewValues { per_channel }.into());
            }
            let flat = x.reshape((dims[0], self.channels, per_channel / dims[0]))?;
            let mean = flat.mean_keepdim(2)?.mean_keepdim(0)?;
            let centred = flat.broadcast_sub(&mean)?;
            let var = centred.sqr()?.mean_keepdim(2)?.mean_keepdim(0)?;
            let m = self.momentum;
            let unbiased =
                (var.detach().flatten_all()? * (per_channel as f64 / (per_channel as f64 - 1.0)))?;
            let new_mean = ((self.running_mean.as_tensor() * (1.0 - m))?
                + (mean.detach().flatten_all()? * m)?)?;
            let new_var = ((self.running_var.as_tensor() * (1.0 - m))? + (unbiased * m)?)?;
            self.running_mean.set(&new_mean)?;
            self.running_var.set(&new_var)?;
            (
                mean.reshape(per_channel_shape)?,
                var.reshape(per_channel_shape)?,
            )
        } else {
            (
                self.running_mean.as_tensor().reshape(per_channel_shape)?,
                self.running_var.as_tensor().reshape(per_channel_shape)?,
            )
        };
        let inv_std = (var + self.eps)?.sqrt()?.recip()?;
        let scale = inv_std.broadcast_mul(&self.weight.reshape(per_channel_shape)?)?;
        x.broadcast_sub(&mean)?
            .broadcast_mul(&scale)?
            .broadcast_add(&self.bias.reshape(per_channel_shape)?)
    }
}

impl candle_nn::ModuleT for BatchNorm3d {
    fn forward_t(&self, x: &Tensor, train: bool) -> candle_core::Result<Tensor> {
        BatchNorm3d::forward_t(self, x, train)
    }
}
