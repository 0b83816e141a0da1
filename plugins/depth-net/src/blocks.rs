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
    /// running ones) or the running statistics. The ReLU is fused into the
    /// normalising pass.
    pub fn forward_t(&self, x: &Tensor, train: bool) -> Result<Tensor> {
        if train {
            self.bn.forward_relu_t(&self.conv.forward(x)?, true)
        } else {
            // Evaluation: the batch norm folded into the convolution's output pass.
            let (scale, shift) = self.bn.eval_affine()?;
            self.conv.forward_affine(x, &scale, &shift, true)
        }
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
        if train {
            self.bn.forward_relu_t(&self.deconv.forward(x)?, true)
        } else {
            let (scale, shift) = self.bn.eval_affine()?;
            self.deconv.forward_affine(x, &scale, &shift, true)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device};
    use candle_nn::VarMap;

    fn max_diff(a: &Tensor, b: &Tensor) -> f32 {
        (a - b)
            .unwrap()
            .abs()
            .unwrap()
            .max_all()
            .unwrap()
            .to_scalar::<f32>()
            .unwrap()
    }

    fn random_varmap(varmap: &VarMap) {
        for (name, var) in varmap.data().lock().unwrap().iter() {
            let r = Tensor::randn(0f32, 0.3, var.shape(), &Device::Cpu).unwrap();
            // Variances stay positive.
            let r = if name.contains("var") {
                (r.abs().unwrap() + 0.5).unwrap()
            } else {
                r
            };
            var.set(&r).unwrap();
        }
    }

    #[test]
    fn evaluation_blocks_equal_conv_then_batch_norm_then_relu() {
        let varmap = VarMap::new();
        let vb = VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu);
        let down = ConvBnRelu::new(vb.pp("down"), 3, 10, [3; 3], [2, 1, 2], [1; 3]).unwrap();
        let up = DeconvBnRelu::doubling(vb.pp("up"), 10, 3).unwrap();
        random_varmap(&varmap);
        let x = Tensor::randn(0f32, 1.0, (1, 3, 8, 4, 24), &Device::Cpu).unwrap();
        // Training passes move the running statistics off their initial values.
        for _ in 0..3 {
            up.forward_t(&down.forward_t(&x, true).unwrap(), true)
                .unwrap();
        }
        let d_fused = down.forward_t(&x, false).unwrap();
        let d_plain = down
            .bn
            .forward_t(&down.conv.forward(&x).unwrap(), false)
            .unwrap()
            .relu()
            .unwrap();
        assert!(max_diff(&d_fused, &d_plain) < 1e-5);
        let u_fused = up.forward_t(&d_plain, false).unwrap();
        let u_plain = up
            .bn
            .forward_t(&up.deconv.forward(&d_plain).unwrap(), false)
            .unwrap()
            .relu()
            .unwrap();
        assert_eq!(u_fused.dims(), &[1, 3, 8, 8, 24]);
        assert!(max_diff(&u_fused, &u_plain) < 1e-5);
    }
}
