//! The two building blocks of the networks: 3D conv + batch norm + ReLU, and
//! 3D transposed conv + batch norm + ReLU.

use candle_core::{Module, Result, Tensor};
use candle_nn::{Init, VarBuilder};
use radarflow_nn3d::{BatchNorm3d, Conv3d, Conv3dConfig, ConvTranspose3d, ConvTranspose3dConfig};

/// Batch-norm epsilon of every block (PyTorch's default).
pub const BN_EPS: f64 = 1e-5;
/// Batch-norm running-statistics momentum of every block (PyTorch's default).
pub const BN_MOMENTUM: f64 = 0.1;

/// A 3D convolution without bias (the batch norm has one), batch norm, ReLU.
///
/// Weights live under `<vb>/conv.weight` ([c_out, c_in, kD, kH, kW]) and the
/// batch norm under `<vb>/bn`.
pub struct ConvBnRelu {
    conv: Conv3d,
    bn: BatchNorm3d,
}

/// A 3D convolution configuration from per-axis kernel-independent settings.
pub fn conv_config(stride: [usize; 3], padding: [usize; 3]) -> Conv3dConfig {
    Conv3dConfig {
        stride,
        padding,
        dilation: [1, 1, 1],
    }
}

impl ConvBnRelu {
    /// Creates (or loads, depending on `vb`'s backend) a block.
    pub fn new(
        vb: VarBuilder,
        c_in: usize,
        c_out: usize,
        kernel: [usize; 3],
        stride: [usize; 3],
        padding: [usize; 3],
    ) -> Result<ConvBnRelu> {
        let w = vb.pp("conv").get_with_hints(
            (c_out, c_in, kernel[0], kernel[1], kernel[2]),
            "weight",
            Init::Const(0.0),
        )?;
        Ok(ConvBnRelu {
            conv: Conv3d::new(w, None, conv_config(stride, padding)),
            bn: BatchNorm3d::new(vb.pp("bn"), c_out, BN_EPS, BN_MOMENTUM)?,
        })
    }

    /// Applies the block; `train` selects batch statistics (and updates the
    /// running ones) or the running statistics.
    pub fn forward_t(&self, x: &Tensor, train: bool) -> Result<Tensor> {
        self.bn.forward_t(&self.conv.forward(x)?, train)?.relu()
    }
}

/// A 3D transposed convolution without bias, batch norm, ReLU: the U-Net's
/// upsampling step.
///
/// Weights live under `<vb>/deconv.weight` ([c_in, c_out, kD, kH, kW]) and
/// the batch norm under `<vb>/bn`.
pub struct DeconvBnRelu {
    deconv: ConvTranspose3d,
    bn: BatchNorm3d,
}

impl DeconvBnRelu {
    /// A kernel-3, stride-2, padding-1, output-padding-1 block, which doubles
    /// every axis.
    pub fn doubling(vb: VarBuilder, c_in: usize, c_out: usize) -> Result<DeconvBnRelu> {
        let w =
            vb.pp("deconv")
                .get_with_hints((c_in, c_out, 3, 3, 3), "weight", Init::Const(0.0))?;
        let cfg = ConvTranspose3dConfig {
            stride: [2, 2, 2],
            padding: [1, 1, 1],
            output_padding: [1, 1, 1],
            dilation: [1, 1, 1],
        };
        Ok(DeconvBnRelu {
            deconv: ConvTranspose3d::new(w, None, cfg),
            bn: BatchNorm3d::new(vb.pp("bn"), c_out, BN_EPS, BN_MOMENTUM)?,
        })
    }

    /// Applies the block, as [`ConvBnRelu::forward_t`].
    pub fn forward_t(&self, x: &Tensor, train: bool) -> Result<Tensor> {
        self.bn.forward_t(&self.deconv.forward(x)?, train)?.relu()
    }
}
