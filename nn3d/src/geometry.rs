//! The shapes of one 3D convolution: what every kernel (forward, input gradient, weight gradient)
//! needs to index its operands.

use crate::config::{Conv3dConfig, ConvTranspose3dConfig};
use crate::error::ConvShapeError;

/// Sizes and hyper-parameters of a forward 3D convolution `x [N, C_in, D, H, W] * w [C_out, C_in, kD, kH, kW]
/// -> y [N, C_out, D', H', W']`.
///
/// A transposed convolution is described by the geometry of the forward convolution it is the
/// adjoint of (its output plays `x`, its input plays `y`), so one set of kernels serves both.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ConvGeometry {
    /// Batch size.
    pub batch: usize,
    /// Channels of `x`.
    pub in_channels: usize,
    /// Channels of `y`.
    pub out_channels: usize,
    /// Spatial dims of `x` (D, H, W).
    pub in_dims: [usize; 3],
    /// Spatial dims of `y` (D', H', W').
    pub out_dims: [usize; 3],
    /// Kernel size per axis.
    pub kernel: [usize; 3],
    /// Stride per axis.
    pub stride: [usize; 3],
    /// Zero padding per axis.
    pub padding: [usize; 3],
    /// Dilation per axis.
    pub dilation: [usize; 3],
}

fn rank5(dims: &[usize]) -> Option<[usize; 5]> {
    <[usize; 5]>::try_from(dims).ok()
}

fn check_positive(values: [usize; 3], what: &'static str) -> Result<(), ConvShapeError> {
    match values.iter().position(|&v| v == 0) {
        Some(axis) => Err(ConvShapeError::ZeroParameter { what, axis }),
        None => Ok(()),
    }
}

impl ConvGeometry {
    /// Geometry of `conv3d(input, weight, cfg)` from the dims of input `[N, C_in, D, H, W]` and
    /// weight `[C_out, C_in, kD, kH, kW]`.
    pub fn for_conv(
        input_dims: &[usize],
        weight_dims: &[usize],
        cfg: &Conv3dConfig,
    ) -> Result<Self, ConvShapeError> {
        let [batch, in_channels, d, h, w] = rank5(input_dims).ok_or(ConvShapeError::InputRank {
            dims: input_dims.to_vec(),
        })?;
        let [out_channels, weight_in, kd, kh, kw] =
            rank5(weight_dims).ok_or(ConvShapeError::WeightRank {
                dims: weight_dims.to_vec(),
            })?;
        if weight_in != in_channels {
            return Err(ConvShapeError::ChannelMismatch {
                input_channels: in_channels,
                weight_channels: weight_in,
            });
        }
        let kernel = [kd, kh, kw];
        check_positive(kernel, "kernel")?;
        check_positive(cfg.stride, "stride")?;
        check_positive(cfg.dilation, "dilation")?;
        let in_dims = [d, h, w];
        let mut out_dims = [0; 3];
        for axis in 0..3 {
            let padded = in_dims[axis] + 2 * cfg.padding[axis];
            let extent = cfg.dilation[axis] * (kernel[axis] - 1) + 1;
            if extent > padded {
                return Err(ConvShapeError::KernelTooLarge {
                    axis,
                    padded_input: padded,
                    kernel_extent: extent,
                });
            }
            out_dims[axis] = (padded - extent) / cfg.stride[axis] + 1;
        }
        Ok(Self {
            batch,
            in_channels,
            out_channels,
            in_dims,
            out_dims,
            kernel,
            stride: cfg.stride,
            padding: cfg.padding,
            dilation: cfg.dilation,
        })
    }

    /// Geometry of the forward convolution whose adjoint is `conv_transpose3d(input, weight, cfg)`,
    /// from the dims of input `[N, C_in, D, H, W]` and weight `[C_in, C_out, kD, kH, kW]`.
    ///
    /// In the returned geometry `in_*` describe the transposed convolution's output and `out_*` its input.
    pub fn for_conv_transpose(
        input_dims: &[usize],
        weight_dims: &[usize],
        cfg: &ConvTranspose3dConfig,
    ) -> Result<Self, ConvShapeError> {
        let [batch, t_in_channels, d, h, w] =
            rank5(input_dims).ok_or(ConvShapeError::InputRank {
                dims: input_dims.to_vec(),
            })?;
        let [weight_in, t_out_channels, kd, kh, kw] =
            rank5(weight_dims).ok_or(ConvShapeError::WeightRank {
                dims: weight_dims.to_vec(),
            })?;
        if weight_in != t_in_channels {
            return Err(ConvShapeError::ChannelMismatch {
                input_channels: t_in_channels,
                weight_channels: weight_in,
            });
        }
        let kernel = [kd, kh, kw];
        check_positive(kernel, "kernel")?;
        check_positive(cfg.stride, "stride")?;
        check_positive(cfg.dilation, "dilation")?;
        let t_in_dims = [d, h, w];
        let mut t_out_dims = [0; 3];
        for axis in 0..3 {
            if t_in_dims[axis] == 0 {
                return Err(ConvShapeError::EmptyTransposeOutput { axis });
            }
            let op = cfg.output_padding[axis];
            if op >= cfg.stride[axis] && op >= cfg.dilation[axis] {
                return Err(ConvShapeError::OutputPaddingTooLarge {
                    axis,
                    output_padding: op,
                });
            }
            let full = (t_in_dims[axis] - 1) * cfg.stride[axis]
                + cfg.dilation[axis] * (kernel[axis] - 1)
                + op
                + 1;
            if full <= 2 * cfg.padding[axis] {
                return Err(ConvShapeError::EmptyTransposeOutput { axis });
            }
            t_out_dims[axis] = full - 2 * cfg.padding[axis];
        }
        Ok(Self {
            batch,
            in_channels: t_out_channels,
            out_channels: t_in_channels,
            in_dims: t_out_dims,
            out_dims: t_in_dims,
            kernel,
            stride: cfg.stride,
            padding: cfg.padding,
            dilation: cfg.dilation,
        })
    }

    /// Shape of `x`: `[N, C_in, D, H, W]`.
    pub fn input_shape(&self) -> [usize; 5] {
        let [d, h, w] = self.in_dims;
        [self.batch, self.in_channels, d, h, w]
    }

    /// Shape of `y`: `[N, C_out, D', H', W']`.
    pub fn output_shape(&self) -> [usize; 5] {
        let [d, h, w] = self.out_dims;
        [self.batch, self.out_channels, d, h, w]
    }

    /// Shape of `w`: `[C_out, C_in, kD, kH, kW]` (also the PyTorch layout of the transposed
    /// convolution's weight, `[C_in_t, C_out_t, ...]`).
    pub fn weight_shape(&self) -> [usize; 5] {
        let [kd, kh, kw] = self.kernel;
        [self.out_channels, self.in_channels, kd, kh, kw]
    }

    /// Spatial positions of one channel of `x`.
    pub fn in_volume(&self) -> usize {
        self.in_dims.iter().product()
    }

    /// Spatial positions of one channel of `y`.
    pub fn out_volume(&self) -> usize {
        self.out_dims.iter().product()
    }

    /// Taps of the kernel for one channel pair.
    pub fn kernel_volume(&self) -> usize {
        self.kernel.iter().product()
    }

    /// Multiply-adds of the forward convolution, times two: the FLOP count used for GFLOP/s figures.
    pub fn flops(&self) -> u64 {
        2 * (self.batch * self.out_channels * self.in_channels) as u64
            * (self.kernel_volume() * self.out_volume()) as u64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn conv_output_dims_follow_pytorch_formula() {
        let cfg = Conv3dConfig {
            stride: [2, 1, 3],
            padding: [1, 0, 2],
            dilation: [1, 2, 1],
        };
        let g = ConvGeometry::for_conv(&[2, 3, 9, 8, 10], &[4, 3, 3, 3, 2], &cfg).unwrap();
        // floor((9 + 2 - 3) / 2) + 1 = 5; (8 - 5) / 1 + 1 = 4; floor((10 + 4 - 2) / 3) + 1 = 5
        assert_eq!(g.out_dims, [5, 4, 5]);
        assert_eq!(g.output_shape(), [2, 4, 5, 4, 5]);
    }

    #[test]
    fn transpose_output_dims_follow_pytorch_formula() {
        let cfg = ConvTranspose3dConfig {
            stride: [2, 2, 1],
            padding: [1, 0, 0],
            output_padding: [1, 0, 0],
            dilation: [1, 1, 2],
        };
        let g = ConvGeometry::for_conv_transpose(&[1, 4, 5, 3, 6], &[4, 2, 3, 2, 3], &cfg).unwrap();
        // (5-1)*2 - 2 + 2 + 1 + 1 = 10; (3-1)*2 + 1 + 1 = 6; 5 + 2*2 + 1 = 10
        assert_eq!(g.in_dims, [10, 6, 10]);
        assert_eq!(g.in_channels, 2);
        assert_eq!(g.out_channels, 4);
        // The forward convolution of that geometry maps the transpose's output back to its input dims.
        let back = ConvGeometry::for_conv(
            &g.input_shape(),
            &g.weight_shape(),
            &Conv3dConfig {
                stride: cfg.stride,
                padding: cfg.padding,
                dilation: cfg.dilation,
            },
        )
        .unwrap();
        assert_eq!(back.out_dims, [5, 3, 6]);
    }

    #[test]
    fn bad_shapes_are_reported() {
        let cfg = Conv3dConfig::default();
        assert!(matches!(
            ConvGeometry::for_conv(&[1, 2, 3, 3], &[1, 2, 1, 1, 1], &cfg),
            Err(ConvShapeError::InputRank { .. })
        ));
        assert!(matches!(
            ConvGeometry::for_conv(&[1, 2, 3, 3, 3], &[1, 3, 1, 1, 1], &cfg),
            Err(ConvShapeError::ChannelMismatch { .. })
        ));
        assert!(matches!(
            ConvGeometry::for_conv(&[1, 2, 3, 3, 3], &[1, 2, 4, 1, 1], &cfg),
            Err(ConvShapeError::KernelTooLarge { axis: 0, .. })
        ));
        let zero_stride = Conv3dConfig {
            stride: [1, 0, 1],
            ..cfg
        };
        assert!(matches!(
            ConvGeometry::for_conv(&[1, 2, 3, 3, 3], &[1, 2, 1, 1, 1], &zero_stride),
            Err(ConvShapeError::ZeroParameter {
                what: "stride",
                axis: 1
            })
        ));
        let tcfg = ConvTranspose3dConfig {
            stride: [2, 1, 1],
            output_padding: [2, 0, 0],
            ..Default::default()
        };
        assert!(matches!(
            ConvGeometry::for_conv_transpose(&[1, 2, 3, 3, 3], &[2, 1, 1, 1, 1], &tcfg),
            Err(ConvShapeError::OutputPaddingTooLarge { axis: 0, .. })
        ));
    }
}
