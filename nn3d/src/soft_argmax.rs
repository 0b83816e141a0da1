//! Softmax over an axis (the range axis of a probability volume) and soft-argmax, the expected bin
//! value under that distribution (MVSNet-style depth regression).

use candle_core::{D, Tensor};
use rayon::prelude::*;

use crate::error::SoftArgmaxError;

/// Softmax along one axis as a candle custom op: one pass for the maxima, one for the
/// exponentials and their sums, one to normalise, all contiguous along the last axis.
struct SoftmaxAlong {
    dim: usize,
}

impl candle_core::CustomOp1 for SoftmaxAlong {
    fn name(&self) -> &'static str {
        "nn3d-softmax-along"
    }

    fn cpu_fwd(
        &self,
        storage: &candle_core::CpuStorage,
        layout: &candle_core::Layout,
    ) -> candle_core::Result<(candle_core::CpuStorage, candle_core::Shape)> {
        use candle_core::backend::BackendStorage;
        let candle_core::CpuStorage::F32(v) = storage else {
            return Err(candle_core::Error::UnsupportedDTypeForOp(
                storage.dtype(),
                "nn3d-softmax-along",
            ));
        };
        let (a, b) = layout.contiguous_offsets().ok_or_else(|| {
            candle_core::Error::msg("internal error: softmax input not contiguous")
        })?;
        let x = &v[a..b];
        let dims = layout.dims();
        let bins = dims[self.dim];
        let inner: usize = dims[self.dim + 1..].iter().product();
        let mut y = vec![0.0f32; x.len()];
        let slab = bins * inner;
        if slab > 0 {
            y.par_chunks_mut(slab)
                .zip(x.par_chunks(slab))
                .for_each(|(ys, xs)| softmax_slab(xs, ys, bins, inner));
        }
        Ok((candle_core::CpuStorage::F32(y), layout.shape().clone()))
    }

    fn bwd(
        &self,
        _arg: &Tensor,
        prob: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<Option<Tensor>> {
        // d logits = P * (g - sum_dim(g * P)).
        let dot = (grad * prob)?.sum_keepdim(self.dim)?;
        Ok(Some((grad.broadcast_sub(&dot)? * prob)?))
    }
}

/// Softmax of one `[bins, inner]` slab along `bins`.
fn softmax_slab(x: &[f32], y: &mut [f32], bins: usize, inner: usize) {
    let mut max = x[..inner].to_vec();
    for r in 1..bins {
        for (m, v) in max.iter_mut().zip(&x[r * inner..(r + 1) * inner]) {
            *m = m.max(*v);
        }
    }
    let mut sum = vec![0.0f32; inner];
    for r in 0..bins {
        let row = r * inner..(r + 1) * inner;
        for ((e, v), (m, s)) in y[row.clone()]
            .iter_mut()
            .zip(&x[row])
            .zip(max.iter().zip(sum.iter_mut()))
        {
            *e = (v - m).exp();
            *s += *e;
        }
    }
    for s in sum.iter_mut() {
        *s = 1.0 / *s;
    }
    for r in 0..bins {
        for (e, s) in y[r * inner..(r + 1) * inner].iter_mut().zip(&sum) {
            *e *= s;
        }
    }
}

/// Numerically stable softmax of `logits` along `dim` (the range axis of a cost volume), giving a
/// probability volume `P` that sums to 1 along `dim`. Differentiable; a fused kernel for `f32` on
/// the CPU, candle ops otherwise.
pub fn softmax_along(logits: &Tensor, dim: usize) -> candle_core::Result<Tensor> {
    if dim >= logits.rank() {
        return Err(SoftArgmaxError::DimOutOfRange {
            dim,
            rank: logits.rank(),
        }
        .into());
    }
    if logits.dtype() == candle_core::DType::F32 && logits.device().is_cpu() {
        return logits.contiguous()?.apply_op1(SoftmaxAlong { dim });
    }
    let max = logits.max_keepdim(dim)?;
    let e = logits.broadcast_sub(&max)?.exp()?;
    e.broadcast_div(&e.sum_keepdim(dim)?)
}

/// Soft-argmax: `sum over dim of values * prob`, the expectation of `values` under the
/// distribution `prob` along `dim`; `dim` is removed from the result.
///
/// `values` is either 1-D with one value per bin along `dim` (e.g. the range of each range bin),
/// or any tensor that broadcasts against `prob`.
pub fn soft_argmax(prob: &Tensor, values: &Tensor, dim: usize) -> candle_core::Result<Tensor> {
    let rank = prob.rank();
    if dim >= rank {
        return Err(SoftArgmaxError::DimOutOfRange { dim, rank }.into());
    }
    let weighted = if values.rank() == 1 {
        let bins = prob.dim(dim)?;
        if values.dim(D::Minus1)? != bins {
            return Err(SoftArgmaxError::ValueCount {
                bins,
                values: values.dim(D::Minus1)?,
            }
            .into());
        }
        let mut shape = vec![1usize; rank];
        shape[dim] = bins;
        prob.broadcast_mul(&values.reshape(shape)?.to_dtype(prob.dtype())?)?
    } else {
        prob.broadcast_mul(&values.to_dtype(prob.dtype())?)?
    };
    weighted.sum(dim)
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    #[test]
    fn soft_argmax_matches_hand_computed_expectation() {
        // Two rays, three range bins at 1, 2 and 4 m, bins along dim 1.
        let prob = Tensor::new(&[[0.2f32, 0.5, 0.3], [1.0, 0.0, 0.0]], &Device::Cpu).unwrap();
        let ranges = Tensor::new(&[1.0f32, 2.0, 4.0], &Device::Cpu).unwrap();
        let d = soft_argmax(&prob, &ranges, 1)
            .unwrap()
            .to_vec1::<f32>()
            .unwrap();
        // 0.2 * 1 + 0.5 * 2 + 0.3 * 4 = 2.4; a one-hot distribution picks its bin.
        assert!((d[0] - 2.4).abs() < 1e-6, "{d:?}");
        assert!((d[1] - 1.0).abs() < 1e-6, "{d:?}");
    }

    #[test]
    fn soft_argmax_along_a_middle_axis_of_a_volume() {
        // [N=1, R=2, H=1, W=2]: bins along dim 1 with values 3 and 5.
        let prob = Tensor::new(&[[[[0.25f32, 0.5]], [[0.75, 0.5]]]], &Device::Cpu).unwrap();
        let ranges = Tensor::new(&[3.0f32, 5.0], &Device::Cpu).unwrap();
        let d = soft_argmax(&prob, &ranges, 1).unwrap();
        assert_eq!(d.dims(), &[1, 1, 2]);
        let v = d.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        assert!(
            (v[0] - 4.5).abs() < 1e-6 && (v[1] - 4.0).abs() < 1e-6,
            "{v:?}"
        );
    }

    #[test]
    fn soft_argmax_rejects_wrong_value_count_and_dim() {
        let prob = Tensor::zeros((2, 3), candle_core::DType::F32, &Device::Cpu).unwrap();
        let ranges = Tensor::zeros(4, candle_core::DType::F32, &Device::Cpu).unwrap();
        assert!(soft_argmax(&prob, &ranges, 1).is_err());
        assert!(soft_argmax(&prob, &ranges, 2).is_err());
    }

    #[test]
    fn softmax_along_sums_to_one_and_orders_like_logits() {
        let logits = Tensor::new(
            &[[1.0f32, 2.0, 3.0], [1000.0, 1000.0, 1000.0]],
            &Device::Cpu,
        )
        .unwrap();
        let p = softmax_along(&logits, 1).unwrap().to_vec2::<f32>().unwrap();
        let e = [1f32.exp(), 2f32.exp(), 3f32.exp()];
        let s: f32 = e.iter().sum();
        for (pi, ei) in p[0].iter().zip(e) {
            assert!((pi - ei / s).abs() < 1e-6);
        }
        // Large equal logits do not overflow.
        for pi in &p[1] {
            assert!((pi - 1.0 / 3.0).abs() < 1e-6);
        }
    }

    #[test]
    fn softmax_along_a_middle_axis_matches_candle_ops_with_gradient() {
        let dev = Device::Cpu;
        let x = candle_core::Var::randn(0f32, 2.0, (2, 5, 3, 4), &dev).unwrap();
        let r = Tensor::randn(0f32, 1.0, (2, 5, 3, 4), &dev).unwrap();
        let fused = softmax_along(x.as_tensor(), 1).unwrap();
        let max = x.as_tensor().max_keepdim(1).unwrap();
        let e = x.as_tensor().broadcast_sub(&max).unwrap().exp().unwrap();
        let plain = e.broadcast_div(&e.sum_keepdim(1).unwrap()).unwrap();
        let close = |a: &Tensor, b: &Tensor| {
            (a - b)
                .unwrap()
                .abs()
                .unwrap()
                .max_all()
                .unwrap()
                .to_scalar::<f32>()
                .unwrap()
        };
        assert!(close(&fused, &plain) < 1e-6);
        let g1 = (fused * &r).unwrap().sum_all().unwrap().backward().unwrap();
        let g2 = (plain * &r).unwrap().sum_all().unwrap().backward().unwrap();
        assert!(close(g1.get(&x).unwrap(), g2.get(&x).unwrap()) < 1e-5);
    }
}
