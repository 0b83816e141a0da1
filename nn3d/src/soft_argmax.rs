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
        for_each_column_block(x, &mut y, bins, inner, softmax_columns);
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

/// Columns per parallel task: a few cache lines per row, enough rows' worth of work per task.
const COLUMN_BLOCK: usize = 256;

/// One column block's rows: of the input, and of the output.
type ColumnBlock<'a, 'b> = (Vec<&'a [f32]>, Vec<&'b mut [f32]>);

/// Runs `f` on every block of at most [`COLUMN_BLOCK`] columns of every `[bins, inner]` slab of
/// `x` and `y` (laid out slab after slab, row after row), in parallel: a probability volume of
/// one frame is a single slab, so splitting by slab alone would leave one core working. `f` gets
/// the block's rows of `x` and of `y`, each `bins` slices of equal width.
fn for_each_column_block<F>(x: &[f32], y: &mut [f32], bins: usize, inner: usize, f: F)
where
    F: Fn(&[&[f32]], &mut [&mut [f32]]) + Sync,
{
    let slab = bins * inner;
    if slab == 0 {
        return;
    }
    // Borrow the blocks' row pieces up front (safe disjoint borrows), then hand them to tasks.
    let mut blocks: Vec<ColumnBlock> = Vec::new();
    for (xs, ys) in x.chunks(slab).zip(y.chunks_mut(slab)) {
        let first = blocks.len();
        let per_slab = inner.div_ceil(COLUMN_BLOCK);
        blocks.extend((0..per_slab).map(|_| (Vec::with_capacity(bins), Vec::with_capacity(bins))));
        for (xr, yr) in xs.chunks(inner).zip(ys.chunks_mut(inner)) {
            for (b, (xp, yp)) in xr
                .chunks(COLUMN_BLOCK)
                .zip(yr.chunks_mut(COLUMN_BLOCK))
                .enumerate()
            {
                blocks[first + b].0.push(xp);
                blocks[first + b].1.push(yp);
            }
        }
    }
    blocks
        .par_iter_mut()
        .for_each(|(xs, ys)| f(xs.as_slice(), ys.as_mut_slice()));
}

/// Softmax along the rows of one column block.
fn softmax_columns(x: &[&[f32]], y: &mut [&mut [f32]]) {
    let mut max = x[0].to_vec();
    for row in &x[1..] {
        for (m, v) in max.iter_mut().zip(row.iter()) {
            *m = m.max(*v);
        }
    }
    let mut sum = vec![0.0f32; max.len()];
    for (yr, xr) in y.iter_mut().zip(x) {
        for ((e, v), (m, s)) in yr
            .iter_mut()
            .zip(xr.iter())
            .zip(max.iter().zip(sum.iter_mut()))
        {
            *e = (v - m).exp();
            *s += *e;
        }
    }
    for s in sum.iter_mut() {
        *s = 1.0 / *s;
    }
    for yr in y.iter_mut() {
        for (e, s) in yr.iter_mut().zip(&sum) {
            *e *= s;
        }
    }
}

/// Soft-argmax of `f32` probabilities along `dim` over one value per bin, as a custom op: one
/// pass, no broadcast product volume. The values are constants (bin centres): no gradient
/// flows to them.
struct SoftArgmaxAlong {
    dim: usize,
}

impl candle_core::CustomOp2 for SoftArgmaxAlong {
    fn name(&self) -> &'static str {
        "nn3d-soft-argmax-along"
    }

    fn cpu_fwd(
        &self,
        s1: &candle_core::CpuStorage,
        l1: &candle_core::Layout,
        s2: &candle_core::CpuStorage,
        l2: &candle_core::Layout,
    ) -> candle_core::Result<(candle_core::CpuStorage, candle_core::Shape)> {
        let (candle_core::CpuStorage::F32(p), candle_core::CpuStorage::F32(v)) = (s1, s2) else {
            return Err(candle_core::Error::msg(
                "internal error: soft-argmax fast path on non-f32 storage",
            ));
        };
        let contiguous = |l: &candle_core::Layout| {
            l.contiguous_offsets().ok_or_else(|| {
                candle_core::Error::msg("internal error: soft-argmax input not contiguous")
            })
        };
        let ((pa, pb), (va, vb)) = (contiguous(l1)?, contiguous(l2)?);
        let (prob, values) = (&p[pa..pb], &v[va..vb]);
        let dims = l1.dims();
        let bins = dims[self.dim];
        let inner: usize = dims[self.dim + 1..].iter().product();
        let outer: usize = dims[..self.dim].iter().product();
        let mut out = vec![0.0f32; outer * inner];
        let slab = bins * inner;
        if slab > 0 {
            // (slab, first column, output piece): blocks of columns never straddle two slabs.
            let mut tasks: Vec<(usize, usize, &mut [f32])> = Vec::new();
            for (si, o) in out.chunks_mut(inner).enumerate() {
                for (bi, piece) in o.chunks_mut(COLUMN_BLOCK).enumerate() {
                    tasks.push((si, bi * COLUMN_BLOCK, piece));
                }
            }
            tasks.par_iter_mut().for_each(|(si, c0, piece)| {
                let base = *si * slab + *c0;
                for (r, value) in values.iter().enumerate() {
                    let row = &prob[base + r * inner..base + r * inner + piece.len()];
                    for (o, p) in piece.iter_mut().zip(row) {
                        *o += p * value;
                    }
                }
            });
        }
        let mut shape = dims.to_vec();
        shape.remove(self.dim);
        Ok((candle_core::CpuStorage::F32(out), shape.into()))
    }

    fn bwd(
        &self,
        prob: &Tensor,
        values: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>)> {
        // d prob[.., r, ..] = grad[.., ..] * values[r].
        let mut shape = vec![1usize; prob.rank()];
        shape[self.dim] = values.dim(0)?;
        let d = grad
            .unsqueeze(self.dim)?
            .broadcast_mul(&values.reshape(shape)?)?;
        Ok((Some(d), None))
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
        if prob.dtype() == candle_core::DType::F32 && prob.device().is_cpu() {
            let values = values.to_dtype(candle_core::DType::F32)?.contiguous()?;
            return prob
                .contiguous()?
                .apply_op2(&values, SoftArgmaxAlong { dim });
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

    #[test]
    fn fused_softmax_and_soft_argmax_match_candle_ops_across_column_blocks() {
        // Inner size 3 x 300 = 900 columns: several column blocks, the last one partial, and
        // two slabs (batch 2).
        let dev = Device::Cpu;
        let x = candle_core::Var::randn(0f32, 2.0, (2, 7, 3, 300), &dev).unwrap();
        let values = Tensor::new(&[0.5f32, 1.0, 1.5, 2.5, 3.0, 4.0, 8.0], &dev).unwrap();
        let r = Tensor::randn(0f32, 1.0, (2, 3, 300), &dev).unwrap();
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
        let p = softmax_along(x.as_tensor(), 1).unwrap();
        let d = soft_argmax(&p, &values, 1).unwrap();
        let max = x.as_tensor().max_keepdim(1).unwrap();
        let e = x.as_tensor().broadcast_sub(&max).unwrap().exp().unwrap();
        let p_plain = e.broadcast_div(&e.sum_keepdim(1).unwrap()).unwrap();
        let d_plain = p_plain
            .broadcast_mul(&values.reshape((1, 7, 1, 1)).unwrap())
            .unwrap()
            .sum(1)
            .unwrap();
        assert_eq!(d.dims(), &[2, 3, 300]);
        assert!(close(&p, &p_plain) < 1e-6);
        assert!(close(&d, &d_plain) < 1e-5);
        let g1 = (d * &r).unwrap().sum_all().unwrap().backward().unwrap();
        let g2 = (d_plain * &r)
            .unwrap()
            .sum_all()
            .unwrap()
            .backward()
            .unwrap();
        assert!(close(g1.get(&x).unwrap(), g2.get(&x).unwrap()) < 1e-5);
    }
}
