//! Hyper-parameters of 3D convolutions, one value per spatial axis (D, H, W).

/// Stride, zero padding and dilation of a 3D convolution, per axis in (D, H, W) order.
///
/// The kernel size comes from the weight tensor. The default is stride 1, no padding and
/// dilation 1 on every axis, like PyTorch's `Conv3d`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Conv3dConfig {
    /// Step between neighbouring output positions, per axis; at least 1.
    pub stride: [usize; 3],
    /// Zeros added at both ends of each input axis.
    pub padding: [usize; 3],
    /// Distance between neighbouring kernel taps, per axis; at least 1.
    pub dilation: [usize; 3],
}

impl Default for Conv3dConfig {
    fn default() -> Self {
        Self {
            stride: [1; 3],
            padding: [0; 3],
            dilation: [1; 3],
        }
    }
}

/// Hyper-parameters of a transposed 3D convolution (the adjoint of [`Conv3dConfig`]'s convolution),
/// per axis in (D, H, W) order, with PyTorch's `ConvTranspose3d` meaning.
///
/// Output length per axis: `(in - 1) * stride - 2 * padding + dilation * (k - 1) + output_padding + 1`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ConvTranspose3dConfig {
    /// Stride of the convolution this is the transpose of; at least 1.
    pub stride: [usize; 3],
    /// Padding of the convolution this is the transpose of (it trims the output).
    pub padding: [usize; 3],
    /// Extra length added at the far end of each output axis to pick one of the output sizes that
    /// the forward convolution maps to the same input size; must be smaller than stride or dilation.
    pub output_padding: [usize; 3],
    /// Distance between neighbouring kernel taps, per axis; at least 1.
    pub dilation: [usize; 3],
}

impl Default for ConvTranspose3dConfig {
    fn default() -> Self {
        Self {
            stride: [1; 3],
            padding: [0; 3],
            output_padding: [0; 3],
            dilation: [1; 3],
        }
    }
}
