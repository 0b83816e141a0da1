//! `BatchNorm3d`: batch normalisation of `[N, C, D, H, W]` volumes per channel, built of candle ops.

use candle_core::{Tensor, Var};
use candle_nn::{Init, VarBuilder};

use crate::channel_affine::{channel_affine, channel_affine_relu};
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

    /// The per-channel map this layer is at evaluation, `y = x * scale[c] + shift[c]` with
    /// `scale = weight / sqrt(running_var + eps)` and `shift = bias - running_mean * scale`
    /// (`[C]` each): what a preceding convolution can fold into its output pass.
    pub fn eval_affine(&self) -> candle_core::Result<(Tensor, Tensor)> {
        let scale = (&self.weight / (self.running_var.as_tensor() + self.eps)?.sqrt()?)?;
        let shift = (&self.bias - (self.running_mean.as_tensor() * &scale)?)?;
        Ok((scale, shift))
    }

    /// Normalises `x` (`[N, C, D, H, W]`): with batch statistics and a running-statistics update
    /// when `train`, with the running statistics otherwise.
    pub fn forward_t(&self, x: &Tensor, train: bool) -> candle_core::Result<Tensor> {
        self.normalise(x, train, false)
    }

    /// `relu(forward_t(x, train))`, with the ReLU fused into the normalising pass.
    pub fn forward_relu_t(&self, x: &Tensor, train: bool) -> candle_core::Result<Tensor> {
        self.normalise(x, train, true)
    }

    fn normalise(&self, x: &Tensor, train: bool, relu: bool) -> candle_core::Result<Tensor> {
        let last = if relu {
            channel_affine_relu
        } else {
            channel_affine
        };
        let dims = x.dims();
        if dims.len() != 5 || dims[1] != self.channels {
            return Err(BatchNorm3dError::InputShape {
                channels: self.channels,
                dims: dims.to_vec(),
            }
            .into());
        }
        let per_channel = dims[0] * dims[2] * dims[3] * dims[4];
        // Every pass over the volume is one fused per-channel affine map; the statistics and the
        // folded scale / shift are [C]-sized candle ops, so autograd reaches weight, bias and,
        // in training, the batch statistics.
        if train {
            if per_channel < 2 {
                return Err(BatchNorm3dError::TooFewValues { per_channel }.into());
            }
            let channel_mean = |t: &Tensor| -> candle_core::Result<Tensor> {
                t.reshape((dims[0], self.channels, ()))?
                    .mean_keepdim(2)?
                    .mean(0)?
                    .flatten_all()
            };
            let mean = channel_mean(x)?;
            let centred = channel_affine(x, &mean.ones_like()?, &mean.neg()?)?;
            let var = channel_mean(&centred.sqr()?)?;
            let m = self.momentum;
            let unbiased = (var.detach() * (per_channel as f64 / (per_channel as f64 - 1.0)))?;
            let new_mean = ((self.running_mean.as_tensor() * (1.0 - m))? + (mean.detach() * m)?)?;
            let new_var = ((self.running_var.as_tensor() * (1.0 - m))? + (unbiased * m)?)?;
            self.running_mean.set(&new_mean)?;
            self.running_var.set(&new_var)?;
            let scale = (&self.weight / (var + self.eps)?.sqrt()?)?;
            last(&centred, &scale, &self.bias)
        } else {
            let (scale, shift) = self.eval_affine()?;
            last(x, &scale, &shift)
        }
    }
}

impl candle_nn::ModuleT for BatchNorm3d {
    fn forward_t(&self, x: &Tensor, train: bool) -> candle_core::Result<Tensor> {
        BatchNorm3d::forward_t(self, x, train)
    }
}
