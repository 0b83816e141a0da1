//! Error enums of the operations of this crate.

use std::fmt;

/// Why a 3D convolution (or its transpose) cannot be built from the given tensors and config.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ConvShapeError {
    /// The input is not a rank-5 `[N, C, D, H, W]` tensor.
    InputRank {
        /// The dims that were passed.
        dims: Vec<usize>,
    },
    /// The weight is not a rank-5 tensor.
    WeightRank {
        /// The dims that were passed.
        dims: Vec<usize>,
    },
    /// The input's channel count does not match the weight's input-channel axis.
    ChannelMismatch {
        /// Channels of the input tensor.
        input_channels: usize,
        /// Channels the weight expects.
        weight_channels: usize,
    },
    /// A stride or dilation is zero, or a kernel axis is empty.
    ZeroParameter {
        /// Which parameter (`"stride"`, `"dilation"` or `"kernel"`).
        what: &'static str,
        /// The axis (0 = D, 1 = H, 2 = W).
        axis: usize,
    },
    /// The dilated kernel is longer than the padded input along an axis: the output would be empty.
    KernelTooLarge {
        /// The axis (0 = D, 1 = H, 2 = W).
        axis: usize,
        /// Padded input length along that axis.
        padded_input: usize,
        /// Dilated kernel extent along that axis.
        kernel_extent: usize,
    },
    /// A transposed convolution's output padding is not smaller than both its stride and dilation.
    OutputPaddingTooLarge {
        /// The axis (0 = D, 1 = H, 2 = W).
        axis: usize,
        /// The output padding given.
        output_padding: usize,
    },
    /// A transposed convolution's padding trims the whole output along an axis.
    EmptyTransposeOutput {
        /// The axis (0 = D, 1 = H, 2 = W).
        axis: usize,
    },
    /// The tensors are not `f32`.
    UnsupportedDType {
        /// The dtype that was passed, as candle names it.
        dtype: &'static str,
    },
    /// The tensors do not live on the CPU (the only device with a kernel so far).
    UnsupportedDevice,
    /// A tensor handed to the kernel is not contiguous (internal error: the wrappers make it so).
    NotContiguous {
        /// Which operand.
        operand: &'static str,
    },
    /// A tensor handed to the kernel does not have the shape its geometry implies (internal error).
    OperandShape {
        /// Which operand.
        operand: &'static str,
        /// Shape the geometry implies.
        expected: Vec<usize>,
        /// Shape that was passed.
        actual: Vec<usize>,
    },
}

impl fmt::Display for ConvShapeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::InputRank { dims } => {
                write!(f, "conv3d input must be [N, C, D, H, W], got dims {dims:?}")
            }
            Self::WeightRank { dims } => write!(
                f,
                "conv3d weight must be rank 5 ([C_out, C_in, kD, kH, kW] or [C_in, C_out, kD, kH, kW] for the transpose), got dims {dims:?}"
            ),
            Self::ChannelMismatch {
                input_channels,
                weight_channels,
            } => write!(
                f,
                "input has {input_channels} channels but the weight expects {weight_channels}"
            ),
            Self::ZeroParameter { what, axis } => {
                write!(f, "{what} along axis {axis} must be at least 1")
            }
            Self::KernelTooLarge {
                axis,
                padded_input,
                kernel_extent,
            } => write!(
                f,
                "dilated kernel extent {kernel_extent} exceeds padded input length {padded_input} along axis {axis}"
            ),
            Self::OutputPaddingTooLarge {
                axis,
                output_padding,
            } => write!(
                f,
                "output_padding {output_padding} along axis {axis} must be smaller than the stride or the dilation"
            ),
            Self::EmptyTransposeOutput { axis } => write!(
                f,
                "transposed convolution output along axis {axis} would be empty (padding too large)"
            ),
            Self::UnsupportedDType { dtype } => {
                write!(f, "3D convolution supports f32 tensors only, got {dtype}")
            }
            Self::UnsupportedDevice => write!(f, "3D convolution has a CPU kernel only"),
            Self::NotContiguous { operand } => {
                write!(f, "internal error: {operand} is not contiguous")
            }
            Self::OperandShape {
                operand,
                expected,
                actual,
            } => write!(
                f,
                "internal error: {operand} has shape {actual:?}, geometry implies {expected:?}"
            ),
        }
    }
}

impl std::error::Error for ConvShapeError {}

impl From<ConvShapeError> for candle_core::Error {
    fn from(e: ConvShapeError) -> Self {
        candle_core::Error::wrap(e)
    }
}

/// Why a soft-argmax cannot be computed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SoftArgmaxError {
    /// `dim` is not an axis of the probability tensor.
    DimOutOfRange {
        /// The axis asked for.
        dim: usize,
        /// Rank of the probability tensor.
        rank: usize,
    },
    /// A 1-D `values` tensor does not have one value per bin along `dim`.
    ValueCount {
        /// Bins along `dim`.
        bins: usize,
        /// Length of `values`.
        values: usize,
    },
}

impl fmt::Display for SoftArgmaxError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::DimOutOfRange { dim, rank } => {
                write!(
                    f,
                    "soft-argmax dim {dim} out of range for a rank-{rank} tensor"
                )
            }
            Self::ValueCount { bins, values } => write!(
                f,
                "soft-argmax needs one value per bin: {bins} bins but {values} values"
            ),
        }
    }
}

impl std::error::Error for SoftArgmaxError {}

impl From<SoftArgmaxError> for candle_core::Error {
    fn from(e: SoftArgmaxError) -> Self {
        candle_core::Error::wrap(e)
    }
}

/// Why a 3D batch norm cannot be built or applied.
#[derive(Debug, Clone, PartialEq)]
pub enum BatchNorm3dError {
    /// The input is not a rank-5 `[N, C, D, H, W]` tensor with the layer's channel count.
    InputShape {
        /// The layer's channel count.
        channels: usize,
        /// The dims that were passed.
        dims: Vec<usize>,
    },
    /// Training statistics need at least two values per channel (the unbiased variance divides by n - 1).
    TooFewValues {
        /// Values per channel in the batch.
        per_channel: usize,
    },
    /// `eps` is negative or not finite.
    InvalidEps {
        /// The value given.
        eps: f64,
    },
    /// `momentum` is outside `[0, 1]`.
    InvalidMomentum {
        /// The value given.
        momentum: f64,
    },
}

impl fmt::Display for BatchNorm3dError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::InputShape { channels, dims } => write!(
                f,
                "batch-norm 3d expects [N, {channels}, D, H, W], got dims {dims:?}"
            ),
            Self::TooFewValues { per_channel } => write!(
                f,
                "batch-norm 3d training needs at least 2 values per channel, got {per_channel}"
            ),
            Self::InvalidEps { eps } => {
                write!(f, "batch-norm eps must be finite and >= 0, got {eps}")
            }
            Self::InvalidMomentum { momentum } => {
                write!(f, "batch-norm momentum must be in [0, 1], got {momentum}")
            }
        }
    }
}

impl std::error::Error for BatchNorm3dError {}

impl From<BatchNorm3dError> for candle_core::Error {
    fn from(e: BatchNorm3dError) -> Self {
        candle_core::Error::wrap(e)
    }
}

/// Why a per-channel affine map cannot be applied.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ChannelAffineError {
    /// The input has fewer than two dims (`[N, C, ...]` expected).
    InputRank {
        /// The dims that were passed.
        dims: Vec<usize>,
    },
    /// `scale` or `shift` is not `[C]`.
    ParamShape {
        /// Which parameter.
        what: &'static str,
        /// The input's channel count.
        channels: usize,
        /// The parameter's dims.
        dims: Vec<usize>,
    },
    /// A tensor is not `f32`.
    UnsupportedDType {
        /// The dtype that was passed.
        dtype: &'static str,
    },
    /// A tensor is not on the CPU.
    UnsupportedDevice,
    /// An operand reached the kernel non-contiguous (internal error: the wrapper makes it so).
    NotContiguous {
        /// Which operand.
        operand: &'static str,
    },
}

impl fmt::Display for ChannelAffineError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::InputRank { dims } => {
                write!(f, "channel affine needs [N, C, ...], got dims {dims:?}")
            }
            Self::ParamShape {
                what,
                channels,
                dims,
            } => write!(
                f,
                "channel affine {what} must be [{channels}], got {dims:?}"
            ),
            Self::UnsupportedDType { dtype } => {
                write!(f, "channel affine supports f32 only, got {dtype}")
            }
            Self::UnsupportedDevice => write!(f, "channel affine has a CPU kernel only"),
            Self::NotContiguous { operand } => {
                write!(f, "internal error: channel affine {operand} not contiguous")
            }
        }
    }
}

impl std::error::Error for ChannelAffineError {}

impl From<ChannelAffineError> for candle_core::Error {
    fn from(e: ChannelAffineError) -> Self {
        candle_core::Error::wrap(e)
    }
}
