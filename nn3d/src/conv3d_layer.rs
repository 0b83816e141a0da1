//! `Conv3d`: a 3D convolution layer with weight and optional bias.

use candle_core::{Module, Tensor};
use candle_nn::VarBuilder;

use crate::config::Conv3dConfig;
use crate::functional::conv3d;

/// A 3D convolution layer, `y = conv3d(x, weight) + bias`, with PyTorch's layout and parameter
/// names (`weight` `[C_out, C_in, kD, kH, kW]`, `bias` `[C_out]`).
#[derive(Debug, Clone)]
pub struct Conv3d {
    weight: Tensor,
    bias: Option<Tensor>,
    cfg: Conv3dConfig,
}

impl Conv3d {
    /// A layer from existing tensors; shapes are checked when the layer is applied.
    pub fn new(weight: Tensor, bias: Option<Tensor>, cfg: Conv3dConfig) -> Self {
        Self { weight, bias, cfg }
    }

    /// A layer whose `weight` (and `bias`) come from `vb`, initialised like PyTorch / candle-nn's
    /// conv layers when absent (Kaiming-uniform weight, bias uniform in `±1/sqrt(fan_in)`).
    pub fn from_varbuilder(
        vb: VarBuilder,
        c_in: usize,
        c_out: usize,
        kernel: [usize; 3],
        cfg: Conv3dConfig,
        bias: bool,
    ) -> candle_core::Result<Self> {
        let [kd, kh, kw] = kernel;
        let weight = vb.get_with_hints(
            (c_out, c_in, kd, kh, kw),
            "weight",
            candle_nn::init::DEFAULT_KAIMING_UNIFORM,
        )?;
        let bias = if bias {
            let bound = 1.0 / ((c_in * kd * kh * kw).max(1) as f64).sqrt();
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

    /// The weight, `[C_out, C_in, kD, kH, kW]`.
    pub fn weight(&self) -> &Tensor {
        &self.weight
    }

    /// The bias, `[C_out]`, if the layer has one.
    pub fn bias(&self) -> Option<&Tensor> {
        self.bias.as_ref()
    }

    /// `self.forward(x)` with the bias added in the kernel's stores instead of a second pass.
    /// Not differentiable: for inference.
    pub fn forward_eval(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        match &self.bias {
            None => crate::conv3d_affine(
                x,
                &self.weight,
                &self.cfg,
                &Tensor::ones(self.weight.dim(0)?, candle_core::DType::F32, x.device())?,
                &Tensor::zeros(self.weight.dim(0)?, candle_core::DType::F32, x.device())?,
                false,
            ),
            Some(b) => crate::conv3d_affine(x, &self.weight, &self.cfg, &b.ones_like()?, b, false),
        }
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
        crate::conv3d_affine(x, &self.weight, &self.cfg, scale, &shift, relu)
    }

    /// Stride, padding and dilation.
    pub fn config(&self) -> &Conv3dConfig {
        &self.cfg
    }
}

impl Module for Conv3d {
    fn forward(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        let y = conv3d(x, &self.weight, &self.cfg)?;
        match &self.bias {
            None => Ok(y),
            // One fused per-channel pass instead of candle's broadcast addition.
            Some(b) => crate::channel_affine(&y, &b.ones_like()?, b),
        }
    }
}
