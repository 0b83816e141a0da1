//! A direct AVX-512 kernel for the weight gradient of a 3D convolution (a stride along W reads a
//! phase-split copy of the input, see `width_phases`):
//! `dw[co, ci, kd, kh, kw] = sum over n, d', h', w' of dy[n, co, d', h', w'] * x[n, ci, ...]`.
//!
//! Work is split into tiles of a few output rows, small enough that the tile's `dy` stays in the L1
//! cache; per tile and `(c_in, kd, kh)` the kernel keeps `8 output channels x 3 kw taps` vector
//! accumulators in registers while it walks the tile's rows 16 positions at a time (8 `dy` loads
//! and 3 shifted `x` loads feed 24 FMAs). Accumulators are added lane-wise into the worker's
//! 16-lane partial sums of `dw`; the lanes and the workers are summed once at the end.

use crate::fixed_order_sum::fixed_order_sum;
use crate::geometry::ConvGeometry;
use crate::width_phases::WidthPhases;

/// Bytes of `dy` (8 output channels) one tile aims at: a share of a 32-48 KiB L1 data cache.
const TILE_DY_BYTES: usize = 24 * 1024;
/// Lanes of an AVX-512 `f32` vector: the partial sums keep one value per lane.
const LANES: usize = 16;

/// Whether this kernel can compute the weight gradient of `g` on this CPU: every geometry
/// qualifies where the CPU has AVX-512F.
pub(crate) fn applies(g: &ConvGeometry) -> bool {
    let _ = g;
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx512f")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// `dw` from `x` and `dy` with the direct kernel; the caller checked [`applies`].
pub(crate) fn backward_weight(g: &ConvGeometry, x: &[f32], dy: &[f32]) -> Vec<f32> {
    let dw_len = g.out_channels * g.in_channels * g.kernel_volume();
    let rows = g.out_dims[0] * g.out_dims[1];
    let row_bytes = g.out_dims[2] * g.out_channels.min(8) * std::mem::size_of::<f32>();
    let tile_rows = (TILE_DY_BYTES / row_bytes.max(1)).clamp(1, rows.max(1));
    let tiles = rows.div_ceil(tile_rows);
    if dw_len == 0 || rows == 0 || g.batch == 0 {
        return vec![0.0; dw_len];
    }
    let phases = WidthPhases::new(g);
    let x = phases.split(g, x);
    let x_sample = g.in_channels * g.in_dims[0] * g.in_dims[1] * phases.row_len;
    let dy_sample = g.out_channels * g.out_volume();
    let jobs = g.batch * tiles;
    let lanes = fixed_order_sum(jobs, dw_len * LANES, |dw, job| {
        let (n, t) = (job / tiles, job % tiles);
        let tile = t * tile_rows..((t + 1) * tile_rows).min(rows);
        let x_n = &x[n * x_sample..(n + 1) * x_sample];
        let dy_n = &dy[n * dy_sample..(n + 1) * dy_sample];
        // SAFETY: `applies` checked AVX-512F; reads stay inside `x_n` and `dy_n`
        // (masked loads) and writes inside `dw`.
        #[cfg(target_arch = "x86_64")]
        unsafe {
            avx512::tile(g, &phases, x_n, dy_n, tile, dw)
        };
        #[cfg(not(target_arch = "x86_64"))]
        {
            let _ = (x_n, dy_n, tile, dw);
            unreachable!("direct_avx512_weight_grad called without AVX-512");
        }
    });
    lanes
        .chunks_exact(LANES)
        .map(|l| l.iter().sum::<f32>())
        .collect()
}

#[cfg(target_arch = "x86_64")]
mod avx512 {
    use std::arch::x86_64::*;
    use std::ops::Range;

    use crate::geometry::ConvGeometry;
    use crate::lane_mask::lane_mask;
    use crate::width_phases::WidthPhases;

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

    /// Adds the tile's contribution to every entry of `dw` (16 lane-wise partial sums per entry).
    ///
    /// # Safety
    /// AVX-512F must be available; `x_n`, `dy_n` are one sample's input and output gradient;
    /// `dw` holds 16 partial sums per weight entry.
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn tile(
        g: &ConvGeometry,
        phases: &WidthPhases,
        x_n: &[f32],
        dy_n: &[f32],
        rows: Range<usize>,
        dw: &mut [f32],
    ) {
        let [kd_n, kh_n, kw_n] = g.kernel;
        let out_w = g.out_dims[2];
        let chunks = out_w.div_ceil(LANES);
        // Load masks per (kw, chunk) for x (left / right padding, row end) and per chunk for dy.
        let mut masks = vec![0u16; (kw_n + 1) * chunks];
        for kw in 0..kw_n {
            for ch in 0..chunks {
                let ow0 = ch * LANES;
                let tap = phases.taps[kw];
                masks[kw * chunks + ch] = lane_mask(ow0 as isize + tap.shift, tap.len, ow0, out_w);
            }
        }
        for ch in 0..chunks {
            masks[kw_n * chunks + ch] = lane_mask(0, LANES, ch * LANES, out_w);
        }
        let masks = &masks[..];
        macro_rules! run {
            ($nk:literal, $b:expr) => {
                match (g.out_channels - $b.co0).min(CO_BLOCK) {
                    1 => unsafe {
                        block::<1, $nk>(g, phases, x_n, dy_n, rows.clone(), masks, $b, dw)
                    },
                    2 => unsafe {
                        block::<2, $nk>(g, phases, x_n, dy_n, rows.clone(), masks, $b, dw)
                    },
                    3 => unsafe {
                        block::<3, $nk>(g, phases, x_n, dy_n, rows.clone(), masks, $b, dw)
                    },
                    4 => unsafe {
                        block::<4, $nk>(g, phases, x_n, dy_n, rows.clone(), masks, $b, dw)
                    },
                    5 => unsafe {
                        block::<5, $nk>(g, phases, x_n, dy_n, rows.clone(), masks, $b, dw)
                    },
                    6 => unsafe {
                        block::<6, $nk>(g, phases, x_n, dy_n, rows.clone(), masks, $b, dw)
                    },
                    7 => unsafe {
                        block::<7, $nk>(g, phases, x_n, dy_n, rows.clone(), masks, $b, dw)
                    },
                    _ => unsafe {
                        block::<8, $nk>(g, phases, x_n, dy_n, rows.clone(), masks, $b, dw)
                    },
                }
            };
        }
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
    /// As [`tile`]; `masks` as built there.
    #[allow(clippy::too_many_arguments)]
    #[target_feature(enable = "avx512f")]
    unsafe fn block<const NCO: usize, const NK: usize>(
        g: &ConvGeometry,
        phases: &WidthPhases,
        x_n: &[f32],
        dy_n: &[f32],
        rows: Range<usize>,
        masks: &[u16],
        b: Block,
        dw: &mut [f32],
    ) {
        let chunks = g.out_dims[2].div_ceil(LANES);
        let dy_masks = &masks[g.kernel[2] * chunks..];
        let [in_d, in_h, _] = g.in_dims;
        let [_, out_h, out_w] = g.out_dims;
        let out_vol = g.out_volume();
        let (x_ptr, dy_ptr) = (x_n.as_ptr(), dy_n.as_ptr());
        let k = g.kernel_volume();
        let [_, kh_n, kw_n] = g.kernel;
        let entry = |c: usize, j: usize| {
            (((b.co0 + c) * g.in_channels + b.ci) * k + (b.kd * kh_n + b.kh) * kw_n + b.kw0 + j)
                * LANES
        };
        let mut acc = [[_mm512_setzero_ps(); NK]; NCO];
        for row in rows {
            let (od, oh) = (row / out_h, row % out_h);
            let id = (od * g.stride[0] + b.kd * g.dilation[0]) as isize - g.padding[0] as isize;
            let ih = (oh * g.stride[1] + b.kh * g.dilation[1]) as isize - g.padding[1] as isize;
            if id < 0 || ih < 0 || id as usize >= in_d || ih as usize >= in_h {
                continue;
            }
            let x_row = ((b.ci * in_d + id as usize) * in_h + ih as usize) * phases.row_len;
            let dy_row = b.co0 * out_vol + row * out_w;
            for (ch, &dm) in dy_masks.iter().enumerate() {
                let ow0 = ch * LANES;
                let mut xv = [_mm512_setzero_ps(); NK];
                for (t, v) in xv.iter_mut().enumerate() {
                    let tap = phases.taps[b.kw0 + t];
                    let iw0 = (x_row + tap.plane) as isize + ow0 as isize + tap.shift;
                    let m = masks[(b.kw0 + t) * chunks + ch];
                    // SAFETY: only lanes inside this input row are read; the pointer may lie
                    // before the row (left padding), hence wrapping_offset.
                    *v = unsafe { _mm512_maskz_loadu_ps(m, x_ptr.wrapping_offset(iw0)) };
                }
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
        for (c, acc_c) in acc.iter().enumerate() {
            for (j, a) in acc_c.iter().enumerate() {
                let at = &mut dw[entry(c, j)..entry(c, j) + LANES];
                // SAFETY: `at` is 16 f32s of this worker's partial sums.
                unsafe {
                    let sum = _mm512_add_ps(_mm512_loadu_ps(at.as_ptr()), *a);
                    _mm512_storeu_ps(at.as_mut_ptr(), sum);
                }
            }
        }
    }
}
