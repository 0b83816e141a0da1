//! A direct (no im2col) 3D convolution forward kernel for x86-64 CPUs with AVX-512, for any kernel,
//! stride, padding and dilation (a stride along W reads a phase-split copy of the input, see
//! `width_phases`).
//!
//! Each task computes one output row `(n, d', h')` for a block of up to 8 output channels. The row is
//! cut into chunks of up to 48 positions (three 16-lane vectors); a chunk's `8 x 3` accumulators stay
//! in registers while the kernel walks every `(kw, c_in, kd, kh)` tap: per tap it loads the three
//! input vectors once and multiply-adds them with 8 broadcast weights (24 FMAs per 11 loads).
//! Padding along D and H skips the taps that fall outside the input; padding along W and the ragged
//! end of a row use masked loads and stores, so the input is never copied.

use rayon::prelude::*;

use crate::epilogue::Epilogue;
use crate::geometry::ConvGeometry;
use crate::vol2col::valid_range;
use crate::width_phases::WidthPhases;

/// Output channels per block (accumulator rows).
const CO_BLOCK: usize = 8;
/// Lanes of an AVX-512 `f32` vector.
const LANES: usize = 16;

/// Whether this kernel can compute the forward convolution of `g` on this CPU: every geometry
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

/// Weights reordered for the direct kernels: `[co_block][kw][c_in][kd][kh][block]`, output
/// channels innermost (zero beyond `C_out`), so the broadcasts of a tap read one cache line.
pub(crate) fn pack_weights(g: &ConvGeometry, w: &[f32], block: usize) -> Vec<f32> {
    let [kd_n, kh_n, kw_n] = g.kernel;
    let k = g.kernel_volume();
    let blocks = g.out_channels.div_ceil(block);
    let per_block = kw_n * g.in_channels * kd_n * kh_n * block;
    let mut packed = vec![0.0f32; blocks * per_block];
    for co in 0..g.out_channels {
        let (b, lane) = (co / block, co % block);
        for ci in 0..g.in_channels {
            for kd in 0..kd_n {
                for kh in 0..kh_n {
                    for kw in 0..kw_n {
                        let src = (co * g.in_channels + ci) * k + (kd * kh_n + kh) * kw_n + kw;
                        let dst = b * per_block
                            + (((kw * g.in_channels + ci) * kd_n + kd) * kh_n + kh) * block
                            + lane;
                        packed[dst] = w[src];
                    }
                }
            }
        }
    }
    packed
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

/// `y = conv3d(x, w)` with the direct kernel, `ep` applied as the results are stored; the caller
/// checked [`applies`].
pub(crate) fn forward(g: &ConvGeometry, x: &[f32], w: &[f32], ep: Option<Epilogue>) -> Vec<f32> {
    let out_vol = g.out_volume();
    let len = g.batch * g.out_channels * out_vol;
    // Not zeroed: the row tasks store every element (every output channel block, every row, every
    // column through masked stores), so a zeroing pass would only cost a serial memset.
    let mut y: Vec<f32> = Vec::with_capacity(len);
    if len == 0 {
        return y;
    }
    let packed = pack_weights(g, w, CO_BLOCK);
    let phases = WidthPhases::new(g);
    let x = phases.split(g, x);
    let x_sample = g.in_channels * g.in_dims[0] * g.in_dims[1] * phases.row_len;
    let blocks = g.out_channels.div_ceil(CO_BLOCK);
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
            let per_block = packed.len() / blocks;
            let x_n = &x[n * x_sample..(n + 1) * x_sample];
            let w_b = &packed[b * per_block..(b + 1) * per_block];
            let (od, oh) = (row / g.out_dims[1], row % g.out_dims[1]);
            let y_offset = (n * g.out_channels + co0) * out_vol + row * g.out_dims[2];
            let ep = ep.map(|e| e.block(co0, nco));
            // SAFETY: `applies` checked AVX-512F; the row task writes y[n, co0..co0+nco, od, oh, :],
            // which no other task writes, and all reads stay inside `x_n` and `w_b` (see `row_kernel`).
            #[cfg(target_arch = "x86_64")]
            unsafe {
                avx512::row(
                    g,
                    &phases,
                    x_n,
                    w_b,
                    nco,
                    od,
                    oh,
                    out.get().add(y_offset),
                    out_vol,
                    ep,
                )
            };
            #[cfg(not(target_arch = "x86_64"))]
            {
                let _ = (x_n, w_b, nco, od, oh, y_offset, out, ep);
                unreachable!("direct_avx512::forward called without AVX-512");
            }
        });
    // SAFETY: the loop above wrote all `len` elements (see the allocation), and `f32` has no
    // invalid bit patterns or drop glue.
    unsafe { y.set_len(len) };
    y
}

#[cfg(target_arch = "x86_64")]
mod avx512 {
    use std::arch::x86_64::*;

    use super::{CO_BLOCK, Epilogue, LANES, WidthPhases, valid_range};
    use crate::geometry::ConvGeometry;
    use crate::lane_mask::lane_mask;

    /// One output row for `nco` output channels; `y` points at `y[n, co0, od, oh, 0]` and
    /// `y_co_stride` is the distance between output channels.
    ///
    /// # Safety
    /// AVX-512F must be available; `y` must be valid for writes of `nco` rows of `W'` elements at
    /// stride `y_co_stride`; `x_n` is one sample's input and `w_b` one packed weight block; `ep`
    /// (if any) covers the `nco` channels of the block.
    #[allow(clippy::too_many_arguments)]
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn row(
        g: &ConvGeometry,
        phases: &WidthPhases,
        x_n: &[f32],
        w_b: &[f32],
        nco: usize,
        od: usize,
        oh: usize,
        y: *mut f32,
        y_co_stride: usize,
        ep: Option<Epilogue>,
    ) {
        macro_rules! dispatch {
            ($nv:literal, $ow0:expr) => {
                match nco {
                    1 => unsafe {
                        chunk::<1, $nv>(g, phases, x_n, w_b, od, oh, $ow0, y, y_co_stride, ep)
                    },
                    2 => unsafe {
                        chunk::<2, $nv>(g, phases, x_n, w_b, od, oh, $ow0, y, y_co_stride, ep)
                    },
                    3 => unsafe {
                        chunk::<3, $nv>(g, phases, x_n, w_b, od, oh, $ow0, y, y_co_stride, ep)
                    },
                    4 => unsafe {
                        chunk::<4, $nv>(g, phases, x_n, w_b, od, oh, $ow0, y, y_co_stride, ep)
                    },
                    5 => unsafe {
                        chunk::<5, $nv>(g, phases, x_n, w_b, od, oh, $ow0, y, y_co_stride, ep)
                    },
                    6 => unsafe {
                        chunk::<6, $nv>(g, phases, x_n, w_b, od, oh, $ow0, y, y_co_stride, ep)
                    },
                    7 => unsafe {
                        chunk::<7, $nv>(g, phases, x_n, w_b, od, oh, $ow0, y, y_co_stride, ep)
                    },
                    _ => unsafe {
                        chunk::<8, $nv>(g, phases, x_n, w_b, od, oh, $ow0, y, y_co_stride, ep)
                    },
                }
            };
        }
        macro_rules! call {
            ($nco:literal, $nv:literal, $ow0:expr) => {
                unsafe { chunk::<$nco, $nv>(g, phases, x_n, w_b, od, oh, $ow0, y, y_co_stride, ep) }
            };
        }
        let out_w = g.out_dims[2];
        let mut ow0 = 0;
        while ow0 < out_w {
            let left = out_w - ow0;
            // Few output channels leave registers free for more positions per chunk, which
            // amortises the per-tap loop overhead over more FMAs.
            if nco <= 2 && left > 7 * LANES {
                if nco == 1 {
                    call!(1, 8, ow0);
                } else {
                    call!(2, 8, ow0);
                }
                ow0 += 8 * LANES;
            } else if nco <= 4 && left > 3 * LANES {
                match nco {
                    1 => call!(1, 4, ow0),
                    2 => call!(2, 4, ow0),
                    3 => call!(3, 4, ow0),
                    _ => call!(4, 4, ow0),
                }
                ow0 += 4 * LANES;
            } else if left > 2 * LANES {
                dispatch!(3, ow0);
                ow0 += 3 * LANES;
            } else if left > LANES {
                dispatch!(2, ow0);
                ow0 += 2 * LANES;
            } else {
                dispatch!(1, ow0);
                ow0 += LANES;
            }
        }
    }

    /// `NCO` output channels x `NV` vectors of the row from column `ow0`, all taps accumulated in
    /// registers, then stored (masked past the row's end).
    ///
    /// # Safety
    /// As [`row`]; `NCO <= 8`.
    #[allow(clippy::too_many_arguments)]
    #[target_feature(enable = "avx512f")]
    unsafe fn chunk<const NCO: usize, const NV: usize>(
        g: &ConvGeometry,
        phases: &WidthPhases,
        x_n: &[f32],
        w_b: &[f32],
        od: usize,
        oh: usize,
        ow0: usize,
        y: *mut f32,
        y_co_stride: usize,
        ep: Option<Epilogue>,
    ) {
        let [in_d, in_h, _] = g.in_dims;
        let row_len = phases.row_len;
        let [kd_n, kh_n, _] = g.kernel;
        let out_w = g.out_dims[2];
        let id0 = (od * g.stride[0]) as isize - g.padding[0] as isize;
        let ih0 = (oh * g.stride[1]) as isize - g.padding[1] as isize;
        // Taps whose input depth / height lies inside the volume (the others read zero padding).
        let (kd_lo, kd_hi) = valid_range(kd_n, in_d, g.dilation[0], id0);
        let (kh_lo, kh_hi) = valid_range(kh_n, in_h, g.dilation[1], ih0);
        let ch_stride = in_d * in_h * row_len;
        let x_ptr = x_n.as_ptr();
        let mut acc = [[_mm512_setzero_ps(); NV]; NCO];
        for (kw, tap) in phases.taps.iter().enumerate() {
            let iw0 = ow0 as isize + tap.shift;
            let mut masks = [0u16; NV];
            for (v, m) in masks.iter_mut().enumerate() {
                *m = lane_mask(iw0 + (v * LANES) as isize, tap.len, ow0 + v * LANES, out_w);
            }
            for ci in 0..g.in_channels {
                for kd in kd_lo..kd_hi {
                    let id = (id0 + (kd * g.dilation[0]) as isize) as usize;
                    for kh in kh_lo..kh_hi {
                        let ih = (ih0 + (kh * g.dilation[1]) as isize) as usize;
                        let row_start = ci * ch_stride + (id * in_h + ih) * row_len + tap.plane;
                        let mut xv = [_mm512_setzero_ps(); NV];
                        for v in 0..NV {
                            // SAFETY: only lanes whose column lies in 0..tap.len of this row's phase
                            // are read (the mask); the pointer itself may point before the row
                            // (left padding), hence wrapping_offset.
                            xv[v] = unsafe {
                                _mm512_maskz_loadu_ps(
                                    masks[v],
                                    x_ptr.wrapping_offset(
                                        row_start as isize + iw0 + (v * LANES) as isize,
                                    ),
                                )
                            };
                        }
                        let w_tap =
                            (((kw * g.in_channels + ci) * kd_n + kd) * kh_n + kh) * CO_BLOCK;
                        let wt = &w_b[w_tap..w_tap + CO_BLOCK];
                        for c in 0..NCO {
                            let b = _mm512_set1_ps(wt[c]);
                            for v in 0..NV {
                                acc[c][v] = _mm512_fmadd_ps(xv[v], b, acc[c][v]);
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
                let a = match &ep {
                    // SAFETY: AVX-512F is enabled for this function.
                    Some(e) => unsafe { e.avx512(c, *a) },
                    None => *a,
                };
                // SAFETY: lanes past the row end are masked off; the rest lie in the caller's row.
                unsafe { _mm512_mask_storeu_ps(y.add(c * y_co_stride + col), m, a) };
            }
        }
    }
}
