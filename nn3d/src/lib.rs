//! 3D convolutions for [candle](https://github.com/huggingface/candle), which has none: `conv3d` and
//! `conv_transpose3d` with per-axis kernel, stride, padding and dilation, as candle custom ops with
//! backward passes, so candle's autograd trains through them; plus the layers a 3D-convolutional
//! depth network needs around them (`Conv3d`, `ConvTranspose3d`, `BatchNorm3d`, a fused
//! per-channel affine map) and softmax / soft-argmax over the range axis.
//!
//! CPU kernels, parallel with rayon: direct AVX-512 convolution, transposed-convolution and
//! weight-gradient kernels; a direct AVX2 + FMA forward kernel on CPUs without AVX-512; tiled
//! vol2col + `gemm` (the matrix crate candle uses) everywhere else. [`forward_kernel`] and friends
//! say which one a geometry gets; [`KERNEL_CAP_ENV`] caps the choice.
//!
//! Tensors are `f32` on the CPU, laid out like PyTorch: activations `[N, C, D, H, W]`, convolution
//! weights `[C_out, C_in, kD, kH, kW]`, transposed-convolution weights `[C_in, C_out, kD, kH, kW]`.

#![warn(missing_docs)]

mod batch_norm3d;
mod channel_affine;
mod config;
mod conv3d_layer;
mod conv_transpose3d_layer;
mod direct_avx2;
mod direct_avx512;
mod direct_avx512_transpose;
mod direct_avx512_weight_grad;
mod epilogue;
mod error;
mod fixed_order_sum;
mod functional;
mod fused_conv;
mod geometry;
mod im2col_gemm;
mod kernels;
mod lane_mask;
mod ops;
mod residual_add;
mod soft_argmax;
mod vol2col;
mod width_phases;

pub use batch_norm3d::BatchNorm3d;
pub use channel_affine::{channel_affine, channel_affine_relu};
pub use config::{Conv3dConfig, ConvTranspose3dConfig};
pub use conv_transpose3d_layer::ConvTranspose3d;
pub use conv3d_layer::Conv3d;
pub use error::{BatchNorm3dError, ChannelAffineError, ConvShapeError, SoftArgmaxError};
pub use functional::{conv_transpose3d, conv3d};
pub use fused_conv::{conv_transpose3d_affine, conv3d_affine};
pub use geometry::ConvGeometry;
pub use kernels::{
    KERNEL_CAP_ENV, KernelChoice, backward_input_kernel, backward_weight_kernel, forward_kernel,
};
pub use residual_add::residual_add;
pub use soft_argmax::{soft_argmax, softmax_along};
