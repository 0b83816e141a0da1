//! The functional API: `conv3d` and `conv_transpose3d` on candle tensors.

use candle_core::{DType, Device, Tensor};

use crate::config::{Conv3dConfig, ConvTranspose3dConfig};
use crate::error::ConvShapeError;
use crate::geometry::ConvGeometry;
use crate::ops::{ConvBackwardInput, ConvForward};

pub(crate) fn check_operands(input: &Tensor, weight: &Tensor) -> Result<(), ConvShapeError> {
    for t in [input, weight] {
        if t.dtype() != DType::F32 {
            return Err(ConvShapeError::UnsupportedDType {
                dtype: t.dtype().as_str(),
            });
        }
        if !matches!(t.device(), Device::Cpu) {
            return Err(ConvShapeError::UnsupportedDevice);
        }
    }
    Ok(())
}

/// 3D convolution (cross-correlation, like PyTorch): input `[N, C_in, D, H, W]`, weight
/// `[C_out, C_in, kD, kH, kW]` -> `[N, C_out, D', H', W']` with
/// `D' = (D + 2 * padding - dilation * (kD - 1) - 1) / stride + 1` per axis.
///
/// Differentiable in both operands (candle autograd). `f32` on the CPU.
pub fn conv3d(input: &Tensor, weight: &Tensor, cfg: &Conv3dConfig) -> candle_core::Result<Tensor> {
    check_operands(input, weight)?;
    let g = ConvGeometry::for_conv(input.dims(), weight.dims(), cfg)?;
    input
        .contiguous()?
        .apply_op2(&weight.contiguous()?, ConvForward(g))
}

/// Transposed 3D convolution (the adjoint of [`conv3d`], like PyTorch's `conv_transpose3d`):
/// input `[N, C_in, D, H, W]`, weight `[C_in, C_out, kD, kH, kW]` -> `[N, C_out, D', H', W']` with
/// `D' = (D - 1) * stride - 2 * padding + dilation * (kD - 1) + output_padding + 1` per axis.
///
/// Differentiable in both operands (candle autograd). `f32` on the CPU.
pub fn conv_transpose3d(
    input: &Tensor,
    weight: &Tensor,
    cfg: &ConvTranspose3dConfig,
) -> candle_core::Result<Tensor> {
    check_operands(input, weight)?;
    let g = ConvGeometry::for_conv_transpose(input.dims(), weight.dims(), cfg)?;
    input
        .contiguous()?
        .apply_op2(&weight.contiguous()?, ConvBackwardInput(g))
}
