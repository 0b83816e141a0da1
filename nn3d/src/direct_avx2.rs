//! The direct 3D convolution forward kernel of `direct_avx512` for x86-64 CPUs with AVX2 and FMA
//! but no AVX-512 (8-lane vectors, 16 registers): blocks of 4 output channels x up to 24 positions
//! in registers, masked loads (`vmaskmovps`) for the padding along W and the row ends.

use rayon::prelude::*;

use crate::direct_avx512::pack_weights;
use crate::geometry::ConvGeometry;
use crate::width_phases::WidthPhases;

/// Output channels per block (accumulator rows).
const CO_BLOCK: usize = 4;
/// Lanes of an AVX `f32` vector.
const LANES: usize = 8;

/// Whether this kernel can compute the forward convolution of `g` on this CPU: every geometry
/// qualifies where the CPU has AVX2 and FMA.
pub(crate) fn applies(g: &ConvGeometry) -> bool {
    let _ = g;
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// A raw output pointer shared by the row tasks; each writes its own rows.
#[derive(Clone, Copy)]
struct SharedOut(*mut f32);
// SAFETY: tasks write disjoint output rows (one `(n, co block, d', h')` each) and the buffer
// outlives the parallel loop.
unsafe impl Send for SharedOut {}
// SAFETY: as above.
unsafe impl Sync for SharedOut {}

impl SharedOut {
    /// The pointer (a method, so closures capture the whole `Send` wrapper).
    fn get(self) -> *mut f32 {
        self.0
    }
}

/// `y = conv3d(x, w)` with the AVX2 kernel; the caller checked [`applies`].
pub(crate) fn forward(g: &ConvGeometry, x: &[f32], w: &[f32]) -> Vec<f32> {
    let out_vol = g.out_volume();
    let mut y = vec![0.0f32; g.batch * g.out_channels * out_vol];
    if y.is_empty() {
        return y;
    }
    let packed = pack_weights(g, w, CO_BLOCK);
    let phases = WidthPhases::new(g);
    let x = phases.split(g, x);
    let x_sample = g.in_channels * g.in_dims[0] * g.in_dims[1] * phases.row_len;
    let blocks = g.out_channels.div_ceil(CO_BLOCK);
    let per_block = packed.len() / blocks;
    let rows = g.out_dims[0] * g.out_dims[1];
    let out = SharedOut(y.as_mut_ptr());
    (0..g.batch * blocks * rows)
        .into_par_iter()
        .with_min_len(4)
        .for_each(|job| {
            let row = job % rows;
            let b = (job / rows) % blocks;
            let n = job / (rows * blocks);
            let co0 = b * CO_BLOCK;
            let nco = (g.out_channels - co0).min(CO_BLOCK);
            let x_n = &x[n * x_sample..(n + 1) * x_sample];
            let w_b = &packed[b * per_block..(b + 1) * per_block];
            let (od, oh) = (row / g.out_dims[1], row % g.out_dims[1]);
            let y_offset = (n * g.out_channels + co0) * out_vol + row * g.out_dims[2];
            let task = avx2::RowTask {
                g,
                phases: &phases,
                x_n,
                w_b,
                od,
                oh,
                y_co_stride: out_vol,
            };
            // SAFETY: `applies` checked AVX2 + FMA; the task writes y[n, co0..co0+nco, od, oh, :],
            // which no other task writes, and reads stay inside `x_n` and `w_b` (masked loads).
            #[cfg(target_arch = "x86_64")]
            unsafe {
                avx2::row(&task, nco, out.get().add(y_offset))
            };
            #[cfg(not(target_arch = "x86_64"))]
            {
                let _ = (task, nco, y_offset, out);
                unreachable!("direct_avx2::forward called without AVX2");
            }
        });
    y
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use std::arch::x86_64::*;

    use super::{CO_BLOCK, LANES, WidthPhases};
    use crate::geometry::ConvGeometry;
    use crate::vol2col::valid_range;

    /// What one row task reads: geometry, phase layout, the sample's input, the weight block and
    /// the output position.
    pub(super) struct RowTask<'a> {
        pub g: &'a ConvGeometry,
        pub phases: &'a WidthPhases,
        pub x_n: &'a [f32],
        pub w_b: &'a [f32],
        pub od: usize,
        pub oh: usize,
        pub y_co_stride: usize,
    }

    /// `-1` in the first 8 entries, `0` in the last 8: loading 8 entries from `8 - n` gives the
    /// mask of the first `n` lanes.
    static PREFIX: [i32; 16] = [-1, -1, -1, -1, -1, -1, -1, -1, 0, 0, 0, 0, 0, 0, 0, 0];

    /// Lanes `0..8` whose column `start + l` lies in `0..len` and whose output column
    /// `out_start + l` lies below `out_len`, as a `vmaskmovps` mask.
    #[inline(always)]
    fn lane_mask(start: isize, len: usize, out_start: usize, out_len: usize) -> __m256i {
        let lanes = LANES as isize;
        let lo = (-start).clamp(0, lanes);
        let hi = (len as isize - start)
            .clamp(0, lanes)
            .min((out_len as isize - out_start as isize).clamp(0, lanes));
        let hi = hi.max(lo);
        // SAFETY: 8 - lo and 8 - hi lie in 0..=8, so 8 entries from there stay inside PREFIX.
        unsafe {
            let upto =
                |n: isize| _mm256_loadu_si256(PREFIX.as_ptr().offset(8 - n) as *const __m256i);
            _mm256_andnot_si256(upto(lo), upto(hi))
        }
    }

    /// One output row for `nco` output channels; `y` points at `y[n, co0, od, oh, 0]`.
    ///
    /// # Safety
    /// AVX2 and FMA must be available; `y` must be valid for `nco` rows of `W'` elements at
    /// stride `t.y_co_stride`.
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn row(t: &RowTask, nco: usize, y: *mut f32) {
        macro_rules! call {
            ($nco:literal, $nv:literal, $ow0:expr) => {
                unsafe { chunk::<$nco, $nv>(t, $ow0, y) }
            };
        }
        macro_rules! by_nco {
            ($nv:literal, $ow0:expr) => {
                match nco {
                    1 => call!(1, $nv, $ow0),
                    2 => call!(2, $nv, $ow0),
                    3 => call!(3, $nv, $ow0),
                    _ => call!(4, $nv, $ow0),
                }
            };
        }
        let out_w = t.g.out_dims[2];
        let mut ow0 = 0;
        while ow0 < out_w {
            let left = out_w - ow0;
            if nco == 1 && left > 5 * LANES {
                call!(1, 6, ow0);
                ow0 += 6 * LANES;
            } else if nco == 2 && left > 3 * LANES {
                call!(2, 4, ow0);
                ow0 += 4 * LANES;
            } else if left > 2 * LANES {
                by_nco!(3, ow0);
                ow0 += 3 * LANES;
            } else if left > LANES {
                by_nco!(2, ow0);
                ow0 += 2 * LANES;
            } else {
                by_nco!(1, ow0);
                ow0 += LANES;
            }
        }
    }

    /// `NCO` output channels x `NV` vectors of the row from column `ow0`.
    ///
    /// # Safety
    /// As [`row`]; `NCO <= 4`.
    #[target_feature(enable = "avx2,fma")]
    unsafe fn chunk<const NCO: usize, const NV: usize>(t: &RowTask, ow0: usize, y: *mut f32) {
        let g = t.g;
        let [in_d, in_h, _] = g.in_dims;
        let row_len = t.phases.row_len;
        let [kd_n, kh_n, _] = g.kernel;
        let out_w = g.out_dims[2];
        let id0 = (t.od * g.stride[0]) as isize - g.padding[0] as isize;
        let ih0 = (t.oh * g.stride[1]) as isize - g.padding[1] as isize;
        let (kd_lo, kd_hi) = valid_range(kd_n, in_d, g.dilation[0], id0);
        let (kh_lo, kh_hi) = valid_range(kh_n, in_h, g.dilation[1], ih0);
        let ch_stride = in_d * in_h * row_len;
        let x_ptr = t.x_n.as_ptr();
        let mut acc = [[_mm256_setzero_ps(); NV]; NCO];
        for (kw, tap) in t.phases.taps.iter().enumerate() {
            let iw0 = ow0 as isize + tap.shift;
            let mut masks = [_mm256_setzero_si256(); NV];
            for (v, m) in masks.iter_mut().enumerate() {
                *m = lane_mask(iw0 + (v * LANES) as isize, tap.len, ow0 + v * LANES, out_w);
            }
            for ci in 0..g.in_channels {
                for kd in kd_lo..kd_hi {
                    let id = (id0 + (kd * g.dilation[0]) as isize) as usize;
                    for kh in kh_lo..kh_hi {
                        let ih = (ih0 + (kh * g.dilation[1]) as isize) as usize;
                        let row_start = ci * ch_stride + (id * in_h + ih) * row_len + tap.plane;
                        let mut xv = [_mm256_setzero_ps(); NV];
                        for v in 0..NV {
                            // SAFETY: only lanes whose column lies in 0..tap.len of this row's
                            // phase are read; the pointer may lie before the row, hence
                            // wrapping_offset.
                            xv[v] = unsafe {
                                _mm256_maskload_ps(
                                    x_ptr.wrapping_offset(
                                        row_start as isize + iw0 + (v * LANES) as isize,
                                    ),
                                    masks[v],
                                )
                            };
                        }
                        let w_tap =
                            (((kw * g.in_channels + ci) * kd_n + kd) * kh_n + kh) * CO_BLOCK;
                        let wt = &t.w_b[w_tap..w_tap + CO_BLOCK];
                        for c in 0..NCO {
                            let b = _mm256_set1_ps(wt[c]);
                            for v in 0..NV {
                                acc[c][v] = _mm256_fmadd_ps(xv[v], b, acc[c][v]);
                            }
                        }
                    }
                }
            }
        }
        for (c, acc_c) in acc.iter().enumerate() {
            for (v, a) in acc_c.iter().enumerate() {
                let col = ow0 + v * LANES;
                let m = lane_mask(0, LANES, col, out_w);
                // SAFETY: lanes past the row end are masked off; the rest lie in the row.
                unsafe { _mm256_maskstore_ps(y.add(c * t.y_co_stride + col), m, *a) };
            }
        }
    }
}
