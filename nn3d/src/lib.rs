//! 3D convolutions for [candle](https://github.com/huggingface/candle), which has none: `conv3d` and
//! `conv_transpose3d` with per-axis kernel, stride, padding and dilation, as candle custom ops with a
//! CPU kernel (tiled vol2col + `gemm`, parallel with rayon) and backward passes, so candle's autograd
//! trains through them; plus the layers a 3D-convolutional depth network needs around them
//! (`Conv3d`, `ConvTranspose3d`, `BatchNorm3d`) and softmax / soft-argmax over the range axis.
//!
//! Tensors are `f32` on the CPU, laid out like PyTorch: activations `[N, C, D, H, W]`, convolution
//! weights `[C_out, C_in, kD, kH, kW]`, transposed-convolution weights `[C_in, C_out, kD, kH, kW]`.

mod batch_norm3d;
mod config;
mod conv3d_layer;
mod conv_transpose3d_layer;
mod error;
mod functional;
mod geometry;
mod im2col_gemm;
mod ops;
mod soft_argmax;
mod vol2col;

pub use batch_norm3d::BatchNorm3d;
pub use config::{Conv3dConfig, ConvTranspose3dConfig};
pub use conv_transpose3d_layer::ConvTranspose3d;
pub use conv3d_layer::Conv3d;
pub use error::{BatchNorm3dError, ConvShapeError, SoftArgmaxError};
pub use functional::{conv_transpose3d, conv3d};
pub use geometry::ConvGeometry;
pub use soft_argmax::{soft_argmax, softmax_along};
