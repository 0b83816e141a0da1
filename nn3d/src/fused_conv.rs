//! Inference-time fused convolutions: `conv3d` / `conv_transpose3d` followed by a per-channel
//! affine map and an optional ReLU in the kernel's own stores. A batch norm with running
//! statistics is such a map, so at evaluation conv + batch norm + ReLU is one pass. No backward:
//! training keeps the separate, differentiable ops.

use candle_core::{CpuStorage, CustomOp2, Layout, Shape, Tensor};

use crate::channel_affine::check_per_channel;
use crate::config::{Conv3dConfig, ConvTranspose3dConfig};
use crate::epilogue::Epilogue;
use crate::functional::check_operands;
use crate::geometry::ConvGeometry;
use crate::kernels;
use crate::ops::{operand, storage_of};

/// Which pass the fused op runs.
#[derive(Debug, Clone, Copy)]
enum Pass {
    Conv,
    Transpose,
}

struct FusedConv {
    g: ConvGeometry,
    pass: Pass,
    scale: Vec<f32>,
    shift: Vec<f32>,
    relu: bool,
}

impl CustomOp2 for FusedConv {
    fn name(&self) -> &'static str {
        match self.pass {
            Pass::Conv => "nn3d-conv3d-affine",
            Pass::Transpose => "nn3d-conv-transpose3d-affine",
        }
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let g = &self.g;
        let ep = Some(Epilogue {
            scale: &self.scale,
            shift: &self.shift,
            relu: self.relu,
        });
        let w = operand(s2, l2, g.weight_shape(), "conv3d weight")?;
        Ok(match self.pass {
            Pass::Conv => {
                let x = operand(s1, l1, g.input_shape(), "conv3d input")?;
                storage_of(kernels::forward(g, x, w, ep), g.output_shape())
            }
            Pass::Transpose => {
                // A transposed convolution is the input gradient of the matching convolution.
                let x = operand(s1, l1, g.output_shape(), "conv_transpose3d input")?;
                storage_of(kernels::backward_input(g, x, w, ep), g.input_shape())
            }
        })
    }
}

/// `scale` and `shift` as `[channels]` vectors.
fn per_channel(
    scale: &Tensor,
    shift: &Tensor,
    channels: usize,
) -> candle_core::Result<(Vec<f32>, Vec<f32>)> {
    check_per_channel(scale, shift, channels)?;
    let f32s = |t: &Tensor| t.to_dtype(candle_core::DType::F32)?.to_vec1::<f32>();
    Ok((f32s(scale)?, f32s(shift)?))
}

/// `y = conv3d(input, weight) * scale[c] + shift[c]`, then `max(y, 0)` when `relu`: the
/// evaluation form of conv + batch norm (+ ReLU), in one pass. `scale` and `shift` are
/// `[C_out]`. Not differentiable (for inference); `f32` on the CPU.
pub fn conv3d_affine(
    input: &Tensor,
    weight: &Tensor,
    cfg: &Conv3dConfig,
    scale: &Tensor,
    shift: &Tensor,
    relu: bool,
) -> candle_core::Result<Tensor> {
    check_operands(input, weight)?;
    let g = ConvGeometry::for_conv(input.dims(), weight.dims(), cfg)?;
    fused(
        input,
        weight,
        g,
        Pass::Conv,
        g.out_channels,
        (scale, shift, relu),
    )
}

/// [`conv3d_affine`] for the transposed convolution: `conv_transpose3d(input, weight)` then the
/// per-channel map (`[C_out]`) and optional ReLU in the kernel's stores. For inference.
pub fn conv_transpose3d_affine(
    input: &Tensor,
    weight: &Tensor,
    cfg: &ConvTranspose3dConfig,
    scale: &Tensor,
    shift: &Tensor,
    relu: bool,
) -> candle_core::Result<Tensor> {
    check_operands(input, weight)?;
    let g = ConvGeometry::for_conv_transpose(input.dims(), weight.dims(), cfg)?;
    // The transposed convolution's output channels are the matching convolution's inputs.
    fused(
        input,
        weight,
        g,
        Pass::Transpose,
        g.in_channels,
        (scale, shift, relu),
    )
}

/// Runs `pass` of `g` with the epilogue `(scale, shift, relu)` over `channels` output channels.
fn fused(
    input: &Tensor,
    weight: &Tensor,
    g: ConvGeometry,
    pass: Pass,
    channels: usize,
    (scale, shift, relu): (&Tensor, &Tensor, bool),
) -> candle_core::Result<Tensor> {
    let (scale, shift) = per_channel(scale, shift, channels)?;
    let op = FusedConv {
        g,
        pass,
        scale,
        shift,
        relu,
    };
    input
        .detach()
        .contiguous()?
        .apply_op2_no_bwd(&weight.detach().contiguous()?, &op)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{channel_affine, channel_affine_relu, conv_transpose3d, conv3d};
    use candle_core::Device;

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

    #[test]
    fn fused_conv3d_equals_conv_then_affine_then_relu() {
        let dev = Device::Cpu;
        // Channel counts below, at and above one kernel block of 8; strides and padding per axis;
        // a width that ends inside a vector.
        for (c_in, c_out, dims, stride, padding, kernel) in [
            (3, 5, [6, 5, 37], [1, 1, 1], [1, 1, 1], [3, 3, 3]),
            (4, 11, [8, 6, 40], [2, 1, 2], [1, 0, 1], [3, 3, 3]),
            (2, 8, [16, 4, 33], [4, 1, 1], [0, 1, 1], [4, 3, 3]),
        ] {
            let x = Tensor::randn(0f32, 1.0, (2, c_in, dims[0], dims[1], dims[2]), &dev).unwrap();
            let w = Tensor::randn(
                0f32,
                0.5,
                (c_out, c_in, kernel[0], kernel[1], kernel[2]),
                &dev,
            )
            .unwrap();
            let scale = Tensor::randn(0f32, 1.0, c_out, &dev).unwrap();
            let shift = Tensor::randn(0f32, 1.0, c_out, &dev).unwrap();
            let cfg = Conv3dConfig {
                stride,
                padding,
                dilation: [1, 1, 1],
            };
            let y = conv3d(&x, &w, &cfg).unwrap();
            for relu in [false, true] {
                let fused = conv3d_affine(&x, &w, &cfg, &scale, &shift, relu).unwrap();
                let plain = if relu {
                    channel_affine_relu(&y, &scale, &shift).unwrap()
                } else {
                    channel_affine(&y, &scale, &shift).unwrap()
                };
                assert_eq!(fused.dims(), plain.dims());
                let d = max_diff(&fused, &plain);
                assert!(d < 1e-5, "{c_in}->{c_out} {stride:?} relu {relu}: {d}");
            }
        }
    }

    #[test]
    fn fused_conv_transpose3d_equals_conv_transpose_then_affine_then_relu() {
        let dev = Device::Cpu;
        for (c_in, c_out, stride, padding, output_padding) in [
            (16, 8, [2, 2, 2], [1, 1, 1], [1, 1, 1]),
            (6, 3, [1, 1, 1], [1, 1, 1], [0, 0, 0]),
            (5, 10, [2, 1, 2], [1, 1, 1], [1, 0, 1]),
        ] {
            let x = Tensor::randn(0f32, 1.0, (1, c_in, 4, 3, 19), &dev).unwrap();
            let w = Tensor::randn(0f32, 0.5, (c_in, c_out, 3, 3, 3), &dev).unwrap();
            let scale = Tensor::randn(0f32, 1.0, c_out, &dev).unwrap();
            let shift = Tensor::randn(0f32, 1.0, c_out, &dev).unwrap();
            let cfg = ConvTranspose3dConfig {
                stride,
                padding,
                output_padding,
                dilation: [1, 1, 1],
            };
            let y = conv_transpose3d(&x, &w, &cfg).unwrap();
            let fused = conv_transpose3d_affine(&x, &w, &cfg, &scale, &shift, true).unwrap();
            let plain = channel_affine_relu(&y, &scale, &shift).unwrap();
            assert_eq!(fused.dims(), plain.dims());
            let d = max_diff(&fused, &plain);
            assert!(d < 1e-5, "{c_in}->{c_out} {stride:?}: {d}");
        }
    }

    #[test]
    fn layers_with_bias_fold_it_into_the_fused_pass() {
        let dev = Device::Cpu;
        let x = Tensor::randn(0f32, 1.0, (1, 3, 4, 4, 20), &dev).unwrap();
        let w = Tensor::randn(0f32, 0.5, (5, 3, 3, 3, 3), &dev).unwrap();
        let b = Tensor::randn(0f32, 1.0, 5, &dev).unwrap();
        let scale = Tensor::randn(0f32, 1.0, 5, &dev).unwrap();
        let shift = Tensor::randn(0f32, 1.0, 5, &dev).unwrap();
        let cfg = Conv3dConfig {
            stride: [1; 3],
            padding: [1; 3],
            dilation: [1; 3],
        };
        let layer = crate::Conv3d::new(w, Some(b), cfg);
        use candle_core::Module;
        let y = layer.forward(&x).unwrap();
        assert!(max_diff(&layer.forward_eval(&x).unwrap(), &y) < 1e-5);
        let plain = channel_affine_relu(&y, &scale, &shift).unwrap();
        let fused = layer.forward_affine(&x, &scale, &shift, true).unwrap();
        assert!(max_diff(&fused, &plain) < 1e-5);
    }

    #[test]
    fn epilogue_applied_after_the_fact_matches_the_scalar_map() {
        let scale = [2.0f32, -1.0];
        let shift = [0.5f32, 0.25];
        let ep = Epilogue {
            scale: &scale,
            shift: &shift,
            relu: true,
        };
        // [N = 2, C = 2, inner = 3].
        let mut y = vec![
            1.0f32, -1.0, 0.0, 1.0, -1.0, 0.0, 3.0, 0.0, -0.5, -2.0, 0.1, 0.25,
        ];
        ep.apply(&mut y, 2, 3);
        assert_eq!(
            y,
            vec![
                2.5, 0.0, 0.5, 0.0, 1.25, 0.25, 6.5, 0.5, 0.0, 2.25, 0.15, 0.0
            ]
        );
    }

    #[test]
    fn fused_conv3d_rejects_a_scale_of_the_wrong_length() {
        let dev = Device::Cpu;
        let x = Tensor::zeros((1, 2, 4, 4, 4), candle_core::DType::F32, &dev).unwrap();
        let w = Tensor::zeros((3, 2, 3, 3, 3), candle_core::DType::F32, &dev).unwrap();
        let p = Tensor::zeros(2, candle_core::DType::F32, &dev).unwrap();
        let cfg = Conv3dConfig {
            stride: [1; 3],
            padding: [1; 3],
            dilation: [1; 3],
        };
        assert!(conv3d_affine(&x, &w, &cfg, &p, &p, true).is_err());
    }
}
