//! A direct AVX-512 kernel for the weight gradient of a 3D convolution with stride 1 along W:
//! `dw[co, ci, kd, kh, kw] = sum over n, d', h', w' of dy[n, co, d', h', w'] * x[n, ci, ...]`.
//!
//! Work is split into tiles of output rows; per tile and `(c_in, kd, kh)` the kernel keeps
//! `8 output channels x 3 kw taps` vector accumulators in registers while it walks the tile's rows
//! 16 positions at a time (8 `dy` loads and 3 shifted `x` loads feed 24 FMAs), then reduces them
//! horizontally into the worker's partial `dw`. Partial sums of the workers are added at the end.

use rayon::prelude::*;

use crate::geometry::ConvGeometry;

/// Output rows per tile: enough work to amortise the horizontal reductions, while the tile's
/// `dy` rows stay in the L2 cache.
const TILE_ROWS: usize = 32;

/// Whether this kernel can compute the weight gradient of `g` on this CPU.
pub(crate) fn applies(g: &ConvGeometry) -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        g.stride[2] == 1 && std::arch::is_x86_feature_detected!("avx512f")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = g;
        false
    }
}

/// `dw` from `x` and `dy` with the direct kernel; the caller checked [`applies`].
pub(crate) fn backward_weight(g: &ConvGeometry, x: &[f32], dy: &[f32]) -> Vec<f32> {
    let dw_len = g.out_channels * g.in_channels * g.kernel_volume();
    let rows = g.out_dims[0] * g.out_dims[1];
    let tiles = rows.div_ceil(TILE_ROWS);
    if dw_len == 0 || rows == 0 || g.batch == 0 {
        return vec![0.0; dw_len];
    }
    let x_sample = g.in_channels * g.in_volume();
    let dy_sample = g.out_channels * g.out_volume();
    (0..g.batch * tiles)
        .into_par_iter()
        .fold(
            || vec![0.0f32; dw_len],
            |mut dw, job| {
                let (n, t) = (job / tiles, job % tiles);
                let tile = t * TILE_ROWS..((t + 1) * TILE_ROWS).min(rows);
                let x_n = &x[n * x_sample..(n + 1) * x_sample];
                let dy_n = &dy[n * dy_sample..(n + 1) * dy_sample];
                // SAFETY: `applies` checked AVX-512F; reads stay inside `x_n` and `dy_n`
                // (masked loads) and writes inside `dw`.
                #[cfg(target_arch = "x86_64")]
                unsafe {
                    avx512::tile(g, x_n, dy_n, tile, &mut dw)
                };
                #[cfg(not(target_arch = "x86_64"))]
                {
                    let _ = (x_n, dy_n, tile);
                    unreachable!("direct_avx512_weight_grad called without AVX-512");
                }
                dw
            },
        )
        .reduce(
            || vec![0.0f32; dw_len],
            |mut a, b| {
                for (x, y) in a.iter_mut().zip(&b) {
                    *x += *y;
                }
                a
            },
        )
}

#[cfg(target_arch = "x86_64")]
mod avx512 {
    use std::arch::x86_64::*;
    use std::ops::Range;

    use crate::geometry::ConvGeometry;
    use crate::lane_mask::lane_mask;

    const LANES: usize = 16;
    const CO_BLOCK: usize = 8;
    const KW_BLOCK: usize = 3;

    /// Which block of `dw` one accumulation covers.
    #[derive(Clone, Copy)]
    struct Block {
        co0: usize,
        ci: usize,
        kd: usize,
        kh: usize,
        kw0: usize,
    }

    /// Adds the tile's contribution to every entry of `dw`.
    ///
    /// # Safety
    /// AVX-512F must be available; `x_n`, `dy_n` are one sample's input and output gradient.
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn tile(
        g: &ConvGeometry,
        x_n: &[f32],
        dy_n: &[f32],
        rows: Range<usize>,
        dw: &mut [f32],
    ) {
        macro_rules! run {
            ($nk:literal, $b:expr) => {
                match (g.out_channels - $b.co0).min(CO_BLOCK) {
                    1 => unsafe { block::<1, $nk>(g, x_n, dy_n, rows.clone(), $b, dw) },
                    2 => unsafe { block::<2, $nk>(g, x_n, dy_n, rows.clone(), $b, dw) },
                    3 => unsafe { block::<3, $nk>(g, x_n, dy_n, rows.clone(), $b, dw) },
                    4 => unsafe { block::<4, $nk>(g, x_n, dy_n, rows.clone(), $b, dw) },
                    5 => unsafe { block::<5, $nk>(g, x_n, dy_n, rows.clone(), $b, dw) },
                    6 => unsafe { block::<6, $nk>(g, x_n, dy_n, rows.clone(), $b, dw) },
                    7 => unsafe { block::<7, $nk>(g, x_n, dy_n, rows.clone(), $b, dw) },
                    _ => unsafe { block::<8, $nk>(g, x_n, dy_n, rows.clone(), $b, dw) },
                }
            };
        }
        let [kd_n, kh_n, kw_n] = g.kernel;
        for co0 in (0..g.out_channels).step_by(CO_BLOCK) {
            for ci in 0..g.in_channels {
                for kd in 0..kd_n {
                    for kh in 0..kh_n {
                        for kw0 in (0..kw_n).step_by(KW_BLOCK) {
                            let b = Block {
                                co0,
                                ci,
                                kd,
                                kh,
                                kw0,
                            };
                            match kw_n - kw0 {
                                1 => run!(1, b),
                                2 => run!(2, b),
                                _ => run!(3, b),
                            }
                        }
                    }
                }
            }
        }
    }

    /// `NCO` output channels x `NK` kw taps of one `(ci, kd, kh)`, summed over the tile's rows.
    ///
    /// # Safety
    /// As [`tile`].
    #[target_feature(enable = "avx512f")]
    unsafe fn block<const NCO: usize, const NK: usize>(
        g: &ConvGeometry,
        x_n: &[f32],
        dy_n: &[f32],
        rows: Range<usize>,
        b: Block,
        dw: &mut [f32],
    ) {
        let [in_d, in_h, in_w] = g.in_dims;
        let [_, out_h, out_w] = g.out_dims;
        let out_vol = g.out_volume();
        let (x_ptr, dy_ptr) = (x_n.as_ptr(), dy_n.as_ptr());
        let mut acc = [[_mm512_setzero_ps(); NK]; NCO];
        for row in rows {
            let (od, oh) = (row / out_h, row % out_h);
            let id = (od * g.stride[0] + b.kd * g.dilation[0]) as isize - g.padding[0] as isize;
            let ih = (oh * g.stride[1] + b.kh * g.dilation[1]) as isize - g.padding[1] as isize;
            if id < 0 || ih < 0 || id as usize >= in_d || ih as usize >= in_h {
                continue;
            }
            let x_row = ((b.ci * in_d + id as usize) * in_h + ih as usize) * in_w;
            let dy_row = b.co0 * out_vol + row * out_w;
            for ow0 in (0..out_w).step_by(LANES) {
                let mut xv = [_mm512_setzero_ps(); NK];
                for (k, v) in xv.iter_mut().enumerate() {
                    let iw0 = (ow0 + (b.kw0 + k) * g.dilation[2]) as isize - g.padding[2] as isize;
                    let m = lane_mask(iw0, in_w, ow0, out_w);
                    // SAFETY: only lanes inside this input row are read; the pointer may lie
                    // before the row (left padding), hence wrapping_offset.
                    *v = unsafe {
                        _mm512_maskz_loadu_ps(m, x_ptr.wrapping_offset(x_row as isize + iw0))
                    };
                }
                let dm = lane_mask(0, LANES, ow0, out_w);
                for (c, acc_c) in acc.iter_mut().enumerate() {
                    // SAFETY: lanes past the row end are masked off; the rest lie in dy's row.
                    let d = unsafe {
                        _mm512_maskz_loadu_ps(dm, dy_ptr.add(dy_row + c * out_vol + ow0))
                    };
                    for (a, &v) in acc_c.iter_mut().zip(&xv) {
                        *a = _mm512_fmadd_ps(d, v, *a);
                    }
                }
            }
        }
        let k = g.kernel_volume();
        let [_, kh_n, kw_n] = g.kernel;
        for (c, acc_c) in acc.iter().enumerate() {
            let base =
                ((b.co0 + c) * g.in_channels + b.ci) * k + (b.kd * kh_n + b.kh) * kw_n + b.kw0;
            for (j, a) in acc_c.iter().enumerate() {
                dw[base + j] += _mm512_reduce_add_ps(*a);
            }
        }
    }
}
