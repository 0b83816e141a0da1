//! The three convolution kernels as candle custom ops, each with a backward pass made of the other
//! two, so candle's autograd differentiates through convolutions and their transposes (to any order).

use candle_core::backend::BackendStorage;
use candle_core::{CpuStorage, CustomOp2, Layout, Shape, Tensor};

use crate::error::ConvShapeError;
use crate::geometry::ConvGeometry;
use crate::kernels;

/// Borrows the contiguous `f32` data of a custom-op operand after checking its shape.
pub(crate) fn operand<'a>(
    storage: &'a CpuStorage,
    layout: &Layout,
    expected: [usize; 5],
    name: &'static str,
) -> Result<&'a [f32], ConvShapeError> {
    let data = match storage {
        CpuStorage::F32(v) => v.as_slice(),
        other => {
            return Err(ConvShapeError::UnsupportedDType {
                dtype: other.dtype().as_str(),
            });
        }
    };
    if layout.dims() != expected {
        return Err(ConvShapeError::OperandShape {
            operand: name,
            expected: expected.to_vec(),
            actual: layout.dims().to_vec(),
        });
    }
    let (start, end) = layout
        .contiguous_offsets()
        .ok_or(ConvShapeError::NotContiguous { operand: name })?;
    Ok(&data[start..end])
}

/// The gradient for `arg`, computed only when autograd tracks `arg` (a variable or the result of
/// tracked ops): the network input, for one, needs none, which saves a whole convolution.
fn needed(
    arg: &Tensor,
    grad: impl FnOnce() -> candle_core::Result<Tensor>,
) -> candle_core::Result<Option<Tensor>> {
    if arg.track_op() {
        grad().map(Some)
    } else {
        Ok(None)
    }
}

pub(crate) fn storage_of(data: Vec<f32>, dims: [usize; 5]) -> (CpuStorage, Shape) {
    (CpuStorage::F32(data), Shape::from(dims.to_vec()))
}

/// `(x, w) -> y`: the forward 3D convolution.
#[derive(Debug, Clone, Copy)]
pub(crate) struct ConvForward(pub ConvGeometry);

/// `(dy, w) -> dx`: the gradient of the convolution with respect to its input; as a function of its
/// first operand it is the transposed convolution.
#[derive(Debug, Clone, Copy)]
pub(crate) struct ConvBackwardInput(pub ConvGeometry);

/// `(x, dy) -> dw`: the gradient of the convolution with respect to its weight.
#[derive(Debug, Clone, Copy)]
pub(crate) struct ConvBackwardWeight(pub ConvGeometry);

impl CustomOp2 for ConvForward {
    fn name(&self) -> &'static str {
        "nn3d-conv3d"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let g = &self.0;
        let x = operand(s1, l1, g.input_shape(), "conv3d input")?;
        let w = operand(s2, l2, g.weight_shape(), "conv3d weight")?;
        Ok(storage_of(
            kernels::forward(g, x, w, None),
            g.output_shape(),
        ))
    }

    fn bwd(
        &self,
        x: &Tensor,
        w: &Tensor,
        _y: &Tensor,
        dy: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>)> {
        let dy = dy.contiguous()?;
        let dx = needed(x, || dy.apply_op2(w, ConvBackwardInput(self.0)))?;
        let dw = needed(w, || x.apply_op2(&dy, ConvBackwardWeight(self.0)))?;
        Ok((dx, dw))
    }
}

impl CustomOp2 for ConvBackwardInput {
    fn name(&self) -> &'static str {
        "nn3d-conv3d-backward-input"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let g = &self.0;
        let dy = operand(s1, l1, g.output_shape(), "output gradient")?;
        let w = operand(s2, l2, g.weight_shape(), "conv3d weight")?;
        Ok(storage_of(
            kernels::backward_input(g, dy, w, None),
            g.input_shape(),
        ))
    }

    fn bwd(
        &self,
        dy: &Tensor,
        w: &Tensor,
        _dx: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>)> {
        let grad = grad.contiguous()?;
        // dx is linear in dy (adjoint: the forward conv) and in w (adjoint: the weight gradient
        // with grad in the input's role).
        let d_dy = needed(dy, || grad.apply_op2(w, ConvForward(self.0)))?;
        let d_w = needed(w, || grad.apply_op2(dy, ConvBackwardWeight(self.0)))?;
        Ok((d_dy, d_w))
    }
}

impl CustomOp2 for ConvBackwardWeight {
    fn name(&self) -> &'static str {
        "nn3d-conv3d-backward-weight"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let g = &self.0;
        let x = operand(s1, l1, g.input_shape(), "conv3d input")?;
        let dy = operand(s2, l2, g.output_shape(), "output gradient")?;
        Ok(storage_of(
            kernels::backward_weight(g, x, dy),
            g.weight_shape(),
        ))
    }

    fn bwd(
        &self,
        x: &Tensor,
        dy: &Tensor,
        _dw: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>)> {
        let grad = grad.contiguous()?;
        // <grad, dw(x, dy)> = <dy, conv(x, grad)> = <x, conv_backward_input(dy, grad)>.
        let d_x = needed(x, || dy.apply_op2(&grad, ConvBackwardInput(self.0)))?;
        let d_dy = needed(dy, || x.apply_op2(&grad, ConvForward(self.0)))?;
        Ok((d_x, d_dy))
    }
}
