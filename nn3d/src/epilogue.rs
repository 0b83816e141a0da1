//! What a convolution kernel applies to its results as it stores them: a per-channel affine map
//! (an inference-time batch norm folded in: `y * scale[c] + shift[c]`) and an optional ReLU. At
//! evaluation, conv + batch norm + ReLU is then one pass over the output instead of three (the
//! fusion ONNX Runtime and TensorRT do), and the output is written exactly once.

use rayon::prelude::*;

/// A per-output-channel affine map and optional ReLU, applied to a convolution's results.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Epilogue<'a> {
    /// Multiplier per output channel.
    pub scale: &'a [f32],
    /// Offset per output channel.
    pub shift: &'a [f32],
    /// Clamp negative results to zero afterwards.
    pub relu: bool,
}

impl<'a> Epilogue<'a> {
    /// The epilogue of the `len` channels from `first` (a kernel's block of output channels).
    pub fn block(&self, first: usize, len: usize) -> Epilogue<'a> {
        Epilogue {
            scale: &self.scale[first..first + len],
            shift: &self.shift[first..first + len],
            relu: self.relu,
        }
    }

    /// One value of channel `c`.
    #[inline]
    pub fn scalar(&self, c: usize, v: f32) -> f32 {
        let y = v * self.scale[c] + self.shift[c];
        if self.relu { y.max(0.0) } else { y }
    }

    /// Applies the epilogue in place to a finished `[N, C, inner]` buffer with `channels`
    /// channels of `inner` values each, for the kernels that cannot fuse it into their stores.
    pub fn apply(&self, y: &mut [f32], channels: usize, inner: usize) {
        if inner == 0 {
            return;
        }
        y.par_chunks_mut(inner).enumerate().for_each(|(i, yc)| {
            let c = i % channels;
            for v in yc.iter_mut() {
                *v = self.scalar(c, *v);
            }
        });
    }

    /// Sixteen values of channel `c`.
    ///
    /// # Safety
    /// AVX-512F must be available.
    #[cfg(target_arch = "x86_64")]
    #[inline]
    #[target_feature(enable = "avx512f")]
    pub unsafe fn avx512(
        &self,
        c: usize,
        v: std::arch::x86_64::__m512,
    ) -> std::arch::x86_64::__m512 {
        use std::arch::x86_64::*;
        let y = _mm512_fmadd_ps(
            v,
            _mm512_set1_ps(self.scale[c]),
            _mm512_set1_ps(self.shift[c]),
        );
        if self.relu {
            _mm512_max_ps(y, _mm512_setzero_ps())
        } else {
            y
        }
    }
}
