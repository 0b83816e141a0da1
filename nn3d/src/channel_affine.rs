//! A per-channel affine map `y[n, c, ...] = x[n, c, ...] * scale[c] + shift[c]` as one fused candle
//! custom op with a backward pass: the core of batch norm, which as a chain of candle broadcast ops
//! costs several passes over the volume (and candle's broadcasting binary ops are slow).

use candle_core::backend::BackendStorage;
use candle_core::{CpuStorage, CustomOp3, DType, Device, Layout, Shape, Tensor};
use rayon::prelude::*;

use crate::error::ChannelAffineError;

/// The fused op, optionally followed by a ReLU; the shapes were checked by [`channel_affine`].
struct ChannelAffine {
    relu: bool,
}

fn contiguous_f32<'a>(
    s: &'a CpuStorage,
    l: &Layout,
    operand: &'static str,
) -> Result<&'a [f32], ChannelAffineError> {
    let CpuStorage::F32(v) = s else {
        return Err(ChannelAffineError::UnsupportedDType {
            dtype: s.dtype().as_str(),
        });
    };
    let (a, b) = l
        .contiguous_offsets()
        .ok_or(ChannelAffineError::NotContiguous { operand })?;
    Ok(&v[a..b])
}

impl CustomOp3 for ChannelAffine {
    fn name(&self) -> &'static str {
        "nn3d-channel-affine"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let x = contiguous_f32(s1, l1, "input")?;
        let scale = contiguous_f32(s2, l2, "scale")?;
        let shift = contiguous_f32(s3, l3, "shift")?;
        let dims = l1.dims();
        let channels = dims[1];
        let inner: usize = dims[2..].iter().product();
        let mut y = vec![0.0f32; x.len()];
        if inner > 0 {
            y.par_chunks_mut(inner)
                .zip(x.par_chunks(inner))
                .enumerate()
                .for_each(|(i, (yc, xc))| {
                    let (a, b) = (scale[i % channels], shift[i % channels]);
                    if self.relu {
                        for (yv, xv) in yc.iter_mut().zip(xc) {
                            *yv = (xv * a + b).max(0.0);
                        }
                    } else {
                        for (yv, xv) in yc.iter_mut().zip(xc) {
                            *yv = xv * a + b;
                        }
                    }
                });
        }
        Ok((CpuStorage::F32(y), l1.shape().clone()))
    }

    fn bwd(
        &self,
        x: &Tensor,
        scale: &Tensor,
        shift: &Tensor,
        y: &Tensor,
        dy: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let dy = if self.relu {
            // The ReLU passes the gradient where its output is positive.
            (dy * y.gt(0.0)?.to_dtype(DType::F32)?)?
        } else {
            dy.contiguous()?
        };
        let dx = channel_affine(&dy, scale, &shift.zeros_like()?)?;
        let (n, c) = (x.dim(0)?, x.dim(1)?);
        let per_channel =
            |t: &Tensor| -> candle_core::Result<Tensor> { t.reshape((n, c, ()))?.sum(2)?.sum(0) };
        let d_scale = per_channel(&(&dy * x)?)?;
        let d_shift = per_channel(&dy)?;
        Ok((Some(dx), Some(d_scale), Some(d_shift)))
    }
}

/// `y[n, c, ...] = x[n, c, ...] * scale[c] + shift[c]` for `x` of rank >= 2 (`[N, C, ...]`) and
/// `scale`, `shift` of shape `[C]`, in one pass; differentiable in all three. `f32` on the CPU.
pub fn channel_affine(x: &Tensor, scale: &Tensor, shift: &Tensor) -> candle_core::Result<Tensor> {
    apply(x, scale, shift, false)
}

/// `relu(channel_affine(x, scale, shift))` in the same single pass (batch norm + ReLU, the block of
/// every layer of a cost-regularisation U-Net, without a second pass and buffer for the ReLU).
pub fn channel_affine_relu(
    x: &Tensor,
    scale: &Tensor,
    shift: &Tensor,
) -> candle_core::Result<Tensor> {
    apply(x, scale, shift, true)
}

/// Refuses a `scale` or `shift` that is not `[channels]` (shared by the fused convolutions, whose
/// epilogue takes the same per-channel map).
pub(crate) fn check_per_channel(
    scale: &Tensor,
    shift: &Tensor,
    channels: usize,
) -> candle_core::Result<()> {
    for (what, t) in [("scale", scale), ("shift", shift)] {
        if t.dims() != [channels] {
            return Err(ChannelAffineError::ParamShape {
                what,
                channels,
                dims: t.dims().to_vec(),
            }
            .into());
        }
    }
    Ok(())
}

fn apply(x: &Tensor, scale: &Tensor, shift: &Tensor, relu: bool) -> candle_core::Result<Tensor> {
    if x.rank() < 2 {
        return Err(ChannelAffineError::InputRank {
            dims: x.dims().to_vec(),
        }
        .into());
    }
    check_per_channel(scale, shift, x.dim(1)?)?;
    for t in [x, scale, shift] {
        if t.dtype() != DType::F32 {
            return Err(ChannelAffineError::UnsupportedDType {
                dtype: t.dtype().as_str(),
            }
            .into());
        }
        if !matches!(t.device(), Device::Cpu) {
            return Err(ChannelAffineError::UnsupportedDevice.into());
        }
    }
    x.contiguous()?.apply_op3(
        &scale.contiguous()?,
        &shift.contiguous()?,
        ChannelAffine { relu },
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Var;

    #[test]
    fn channel_affine_matches_broadcast_ops_with_gradients() {
        let dev = Device::Cpu;
        let x = Var::randn(0f32, 1.0, (2, 3, 4, 5), &dev).unwrap();
        let a = Var::randn(0f32, 1.0, 3, &dev).unwrap();
        let b = Var::randn(0f32, 1.0, 3, &dev).unwrap();
        let r = Tensor::randn(0f32, 1.0, (2, 3, 4, 5), &dev).unwrap();
        let fused = channel_affine(x.as_tensor(), a.as_tensor(), b.as_tensor()).unwrap();
        let plain = x
            .as_tensor()
            .broadcast_mul(&a.as_tensor().reshape((1, 3, 1, 1)).unwrap())
            .unwrap()
            .broadcast_add(&b.as_tensor().reshape((1, 3, 1, 1)).unwrap())
            .unwrap();
        let diff = (&fused - &plain).unwrap().abs().unwrap().max_all().unwrap();
        assert!(diff.to_scalar::<f32>().unwrap() < 1e-5);
        let g1 = (fused * &r).unwrap().sum_all().unwrap().backward().unwrap();
        let g2 = (plain * &r).unwrap().sum_all().unwrap().backward().unwrap();
        for v in [&x, &a, &b] {
            let d = (g1.get(v).unwrap() - g2.get(v).unwrap())
                .unwrap()
                .abs()
                .unwrap()
                .max_all()
                .unwrap()
                .to_scalar::<f32>()
                .unwrap();
            assert!(d < 1e-4, "gradient differs by {d}");
        }
    }

    #[test]
    fn channel_affine_relu_matches_affine_then_relu_with_gradients() {
        let dev = Device::Cpu;
        let x = Var::randn(0f32, 1.0, (2, 3, 4, 5), &dev).unwrap();
        let a = Var::randn(0f32, 1.0, 3, &dev).unwrap();
        let b = Var::randn(0f32, 1.0, 3, &dev).unwrap();
        let r = Tensor::randn(0f32, 1.0, (2, 3, 4, 5), &dev).unwrap();
        let fused = channel_affine_relu(x.as_tensor(), a.as_tensor(), b.as_tensor()).unwrap();
        let plain = channel_affine(x.as_tensor(), a.as_tensor(), b.as_tensor())
            .unwrap()
            .relu()
            .unwrap();
        let max_abs = |t: Tensor| {
            t.abs()
                .unwrap()
                .max_all()
                .unwrap()
                .to_scalar::<f32>()
                .unwrap()
        };
        assert!(max_abs((&fused - &plain).unwrap()) < 1e-6);
        let g1 = (fused * &r).unwrap().sum_all().unwrap().backward().unwrap();
        let g2 = (plain * &r).unwrap().sum_all().unwrap().backward().unwrap();
        for v in [&x, &a, &b] {
            let d = max_abs((g1.get(v).unwrap() - g2.get(v).unwrap()).unwrap());
            assert!(d < 1e-4, "gradient differs by {d}");
        }
    }

    #[test]
    fn channel_affine_rejects_wrong_parameter_shape() {
        let dev = Device::Cpu;
        let x = Tensor::zeros((1, 3, 2), DType::F32, &dev).unwrap();
        let p = Tensor::zeros(2, DType::F32, &dev).unwrap();
        assert!(channel_affine(&x, &p, &p).is_err());
    }
}
