//! `a + b` for two tensors of one shape as a custom op: the U-Net's skip connections add whole
//! feature volumes, and candle's parallel elementwise path (its own spinning thread pool beside
//! rayon's) costs more there than the addition itself on a small, shared CPU.

use candle_core::backend::BackendStorage;
use candle_core::{CpuStorage, CustomOp2, DType, Layout, Shape, Tensor};
use rayon::prelude::*;

/// Elements per parallel task.
const CHUNK: usize = 32 * 1024;

struct ResidualAdd;

impl CustomOp2 for ResidualAdd {
    fn name(&self) -> &'static str {
        "nn3d-residual-add"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let (CpuStorage::F32(a), CpuStorage::F32(b)) = (s1, s2) else {
            return Err(candle_core::Error::UnsupportedDTypeForOp(
                s1.dtype(),
                "nn3d-residual-add",
            ));
        };
        let range = |l: &Layout| {
            l.contiguous_offsets()
                .ok_or_else(|| candle_core::Error::msg("internal error: residual add on a view"))
        };
        let ((a0, a1), (b0, b1)) = (range(l1)?, range(l2)?);
        let (a, b) = (&a[a0..a1], &b[b0..b1]);
        let mut y = vec![0.0f32; a.len()];
        y.par_chunks_mut(CHUNK)
            .zip(a.par_chunks(CHUNK).zip(b.par_chunks(CHUNK)))
            .for_each(|(y, (a, b))| {
                for (y, (a, b)) in y.iter_mut().zip(a.iter().zip(b)) {
                    *y = a + b;
                }
            });
        Ok((CpuStorage::F32(y), l1.shape().clone()))
    }

    fn bwd(
        &self,
        _a: &Tensor,
        _b: &Tensor,
        _y: &Tensor,
        dy: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>)> {
        Ok((Some(dy.clone()), Some(dy.clone())))
    }
}

/// `a + b` for `a` and `b` of the same shape (a skip connection), differentiable in both; one
/// rayon pass for `f32` on the CPU, candle's own addition otherwise.
pub fn residual_add(a: &Tensor, b: &Tensor) -> candle_core::Result<Tensor> {
    if a.dims() != b.dims() {
        return Err(candle_core::Error::ShapeMismatchBinaryOp {
            lhs: a.shape().clone(),
            rhs: b.shape().clone(),
            op: "residual_add",
        });
    }
    if a.dtype() == DType::F32 && b.dtype() == DType::F32 && a.device().is_cpu() {
        return a.contiguous()?.apply_op2(&b.contiguous()?, ResidualAdd);
    }
    a + b
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{Device, Var};

    #[test]
    fn residual_add_equals_candle_addition_with_gradients() {
        let dev = Device::Cpu;
        // More elements than one task, so several chunks run.
        let a = Var::randn(0f32, 1.0, (2, 3, 50, 300), &dev).unwrap();
        let b = Var::randn(0f32, 1.0, (2, 3, 50, 300), &dev).unwrap();
        let r = Tensor::randn(0f32, 1.0, (2, 3, 50, 300), &dev).unwrap();
        let fused = residual_add(a.as_tensor(), b.as_tensor()).unwrap();
        let plain = (a.as_tensor() + b.as_tensor()).unwrap();
        let max_abs = |t: &Tensor| {
            t.abs()
                .unwrap()
                .max_all()
                .unwrap()
                .to_scalar::<f32>()
                .unwrap()
        };
        assert_eq!(max_abs(&(&fused - &plain).unwrap()), 0.0);
        let g = (fused * &r).unwrap().sum_all().unwrap().backward().unwrap();
        for v in [&a, &b] {
            assert_eq!(max_abs(&(g.get(v).unwrap() - &r).unwrap()), 0.0);
        }
    }

    #[test]
    fn residual_add_rejects_different_shapes() {
        let dev = Device::Cpu;
        let a = Tensor::zeros((2, 3), DType::F32, &dev).unwrap();
        let b = Tensor::zeros((3, 2), DType::F32, &dev).unwrap();
        assert!(residual_add(&a, &b).is_err());
    }
}
