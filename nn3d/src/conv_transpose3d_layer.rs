//! `ConvTranspose3d`: a transposed 3D convolution layer with weight and optional bias.

use candle_core::{Module, Tensor};
use candle_nn::VarBuilder;

use crate::config::ConvTranspose3dConfig;
use crate::functional::conv_transpose3d;

/// A transposed 3D convolution layer (learned upsampling), `y = conv_transpose3d(x, weight) + bias`,
/// with PyTorch's layout and parameter names (`weight` `[C_in, C_out, kD, kH, kW]`, `bias` `[C_out]`).
#[derive(Debug, Clone)]
pub struct ConvTranspose3d {
    weight: Tensor,
    bias: Option<Tensor>,
    cfg: ConvTranspose3dConfig,
}

impl ConvTranspose3d {
    /// A layer from existing tensors; shapes are checked when the layer is applied.
    pub fn new(weight: Tensor, bias: Option<Tensor>, cfg: ConvTranspose3dConfig) -> Self {
        Self { weight, bias, cfg }
    }

    /// A layer whose `weight` (and `bias`) come from `vb`, initialised like PyTorch's
    /// `ConvTranspose3d` when absent (Kaiming-uniform with fan-in `C_out * kD * kH * kW`, bias uniform
    /// in `±1/sqrt(that fan-in)`).
    pub fn from_varbuilder(
        vb: VarBuilder,
        c_in: usize,
        c_out: usize,
        kernel: [usize; 3],
        cfg: ConvTranspose3dConfig,
        bias: bool,
    ) -> candle_core::Result<Self> {
        let [kd, kh, kw] = kernel;
        let weight = vb.get_with_hints(
            (c_in, c_out, kd, kh, kw),
            "weight",
            candle_nn::init::DEFAULT_KAIMING_UNIFORM,
        )?;
        let bias = if bias {
            let bound = 1.0 / ((c_out * kd * kh * kw).max(1) as f64).sqrt();
            Some(vb.get_with_hints(
                c_out,
                "bias",
                candle_nn::Init::Uniform {
                    lo: -bound,
                    up: bound,
                },
            )?)
        } else {
            None
        };
        Ok(Self::new(weight, bias, cfg))
    }

    /// The weight, `[C_in, C_out, kD, kH, kW]`.
    pub fn weight(&self) -> &Tensor {
        &self.weight
    }

    /// The bias, `[C_out]`, if the layer has one.
    pub fn bias(&self) -> Option<&Tensor> {
        self.bias.as_ref()
    }

    /// `relu?(self.forward(x) * scale[c] + shift[c])` in one fused pass: the evaluation form of
    /// this layer followed by a batch norm with running statistics (see
    /// [`BatchNorm3d::eval_affine`](crate::BatchNorm3d::eval_affine)) and a ReLU. Not
    /// differentiable: for inference.
    pub fn forward_affine(
        &self,
        x: &Tensor,
        scale: &Tensor,
        shift: &Tensor,
        relu: bool,
    ) -> candle_core::Result<Tensor> {
        // (conv + b) * s + t = conv * s + (b * s + t).
        let shift = match &self.bias {
            None => shift.clone(),
            Some(b) => ((b * scale)? + shift)?,
        };
        crate::conv_transpose3d_affine(x, &self.weight, &self.cfg, scale, &shift, relu)
    }

    /// Stride, padding, output padding and dilation.
    pub fn config(&self) -> &ConvTranspose3dConfig {
        &self.cfg
    }
}

impl Module for ConvTranspose3d {
    fn forward(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        let y = conv_transpose3d(x, &self.weight, &self.cfg)?;
        match &self.bias {
            None => Ok(y),
            // One fused per-channel pass instead of candle's broadcast addition.
            Some(b) => crate::channel_affine(&y, &b.ones_like()?, b),
        }
    }
}
