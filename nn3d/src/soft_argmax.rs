//! Softmax over an axis (the range axis of a probability volume) and soft-argmax, the expected bin
//! value under that distribution (MVSNet-style depth regression).

use candle_core::{D, Tensor};

use crate::error::SoftArgmaxError;

/// Numerically stable softmax of `logits` along `dim` (the range axis of a cost volume), giving a
/// probability volume `P` that sums to 1 along `dim`.
pub fn softmax_along(logits: &Tensor, dim: usize) -> candle_core::Result<Tensor> {
    if dim >= logits.rank() {
        return Err(SoftArgmaxError::DimOutOfRange {
            dim,
            rank: logits.rank(),
        }
        .into());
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
}
