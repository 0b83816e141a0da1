//! A direct AVX-512 kernel for the input gradient of a 3D convolution, i.e. the forward pass of a
//! transposed convolution, for strides 1 or 2 along W and any stride along D and H (the U-Net's
//! learned upsampling).
//!
//! For each input-gradient row `(n, d, h)` and block of up to 8 channels, only kernel taps whose
//! offset matches the row's phase modulo the stride contribute (no multiply by the zeros a
//! "dilate the input then convolve" formulation would add). Along W with stride 2, a chunk of 32
//! consecutive outputs is two 16-lane accumulators per channel (even and odd outputs), each fed by
//! its taps, interleaved with one permute per pair before the store.

use rayon::prelude::*;

use crate::epilogue::Epilogue;
use crate::geometry::ConvGeometry;

/// Channels of the result per block (accumulator rows).
const CI_BLOCK: usize = 8;
/// Lanes of an AVX-512 `f32` vector.
const LANES: usize = 16;

/// Whether this kernel can compute the input gradient of `g` on this CPU.
pub(crate) fn applies(g: &ConvGeometry) -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        (g.stride[2] == 1 || g.stride[2] == 2) && std::arch::is_x86_feature_detected!("avx512f")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = g;
        false
    }
}

/// Weights `[C_out, C_in, kD, kH, kW]` reordered to `[ci_block][kw][c_out][kd][kh][8]`, result
/// channels innermost (zero beyond `C_in`).
fn pack_weights(g: &ConvGeometry, w: &[f32]) -> Vec<f32> {
    let [kd_n, kh_n, kw_n] = g.kernel;
    let k = g.kernel_volume();
    let blocks = g.in_channels.div_ceil(CI_BLOCK);
    let per_block = kw_n * g.out_channels * kd_n * kh_n * CI_BLOCK;
    let mut packed = vec![0.0f32; blocks * per_block];
    for co in 0..g.out_channels {
        for ci in 0..g.in_channels {
            let (b, lane) = (ci / CI_BLOCK, ci % CI_BLOCK);
            for kd in 0..kd_n {
                for kh in 0..kh_n {
                    for kw in 0..kw_n {
                        let src = (co * g.in_channels + ci) * k + (kd * kh_n + kh) * kw_n + kw;
                        let dst = b * per_block
                            + (((kw * g.out_channels + co) * kd_n + kd) * kh_n + kh) * CI_BLOCK
                            + lane;
                        packed[dst] = w[src];
                    }
                }
            }
        }
    }
    packed
}

/// Taps `k` along one axis that reach input-gradient index `i`: `(i + pad - k * dil)` is a
/// multiple of `stride` and the quotient a valid output index. Returns `(k, output index)` pairs.
fn taps(i: usize, axis: usize, g: &ConvGeometry) -> Vec<(usize, usize)> {
    (0..g.kernel[axis])
        .filter_map(|k| {
            let t = (i + g.padding[axis]) as isize - (k * g.dilation[axis]) as isize;
            let s = g.stride[axis] as isize;
            if t < 0 || t % s != 0 || (t / s) as usize >= g.out_dims[axis] {
                None
            } else {
                Some((k, (t / s) as usize))
            }
        })
        .collect()
}

/// A raw output pointer shared by the row tasks; each writes its own rows.
#[derive(Clone, Copy)]
struct SharedOut(*mut f32);
// SAFETY: tasks write disjoint rows (one `(n, channel block, d, h)` each) of a buffer that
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

/// `dx` from `dy` and `w` with the direct kernel, `ep` applied as the results are stored (a
/// transposed convolution's output channels are `dx`'s); the caller checked [`applies`].
pub(crate) fn backward_input(
    g: &ConvGeometry,
    dy: &[f32],
    w: &[f32],
    ep: Option<Epilogue>,
) -> Vec<f32> {
    let in_vol = g.in_volume();
    let len = g.batch * g.in_channels * in_vol;
    // Not zeroed: the row tasks store every element (every channel block, every row, every
    // column through masked stores).
    let mut dx: Vec<f32> = Vec::with_capacity(len);
    if len == 0 {
        return dx;
    }
    let packed = pack_weights(g, w);
    let blocks = g.in_channels.div_ceil(CI_BLOCK);
    let per_block = packed.len() / blocks;
    let rows = g.in_dims[0] * g.in_dims[1];
    let dy_sample = g.out_channels * g.out_volume();
    let out = SharedOut(dx.as_mut_ptr());
    (0..g.batch * blocks * rows)
        .into_par_iter()
        .with_min_len(4)
        .for_each(|job| {
            let row = job % rows;
            let b = (job / rows) % blocks;
            let n = job / (rows * blocks);
            let ci0 = b * CI_BLOCK;
            let nci = (g.in_channels - ci0).min(CI_BLOCK);
            let (id, ih) = (row / g.in_dims[1], row % g.in_dims[1]);
            let (d_taps, h_taps) = (taps(id, 0, g), taps(ih, 1, g));
            let dy_n = &dy[n * dy_sample..(n + 1) * dy_sample];
            let w_b = &packed[b * per_block..(b + 1) * per_block];
            let dx_offset = (n * g.in_channels + ci0) * in_vol + row * g.in_dims[2];
            let ep = ep.map(|e| e.block(ci0, nci));
            let row_taps = RowTaps {
                d: &d_taps,
                h: &h_taps,
            };
            // SAFETY: `applies` checked AVX-512F; the task writes dx[n, ci0..ci0+nci, id, ih, :]
            // only, and reads stay inside `dy_n` and `w_b` (masked loads).
            #[cfg(target_arch = "x86_64")]
            unsafe {
                avx512::row(
                    g,
                    dy_n,
                    w_b,
                    nci,
                    &row_taps,
                    out.get().add(dx_offset),
                    in_vol,
                    ep,
                )
            };
            #[cfg(not(target_arch = "x86_64"))]
            {
                let _ = (dy_n, w_b, nci, row_taps, dx_offset, out, ep);
                unreachable!("direct_avx512_transpose called without AVX-512");
            }
        });
    // SAFETY: the loop above wrote all `len` elements (see the allocation), and `f32` has no
    // invalid bit patterns or drop glue.
    unsafe { dx.set_len(len) };
    dx
}

/// The `(tap, output index)` pairs along D and H that reach one input-gradient row.
struct RowTaps<'a> {
    d: &'a [(usize, usize)],
    h: &'a [(usize, usize)],
}

#[cfg(target_arch = "x86_64")]
mod avx512 {
    use std::arch::x86_64::*;

    use super::{CI_BLOCK, Epilogue, LANES, RowTaps};
    use crate::geometry::ConvGeometry;
    use crate::lane_mask::lane_mask;

    /// One input-gradient row for `nci` channels; `dx` points at `dx[n, ci0, d, h, 0]`.
    ///
    /// # Safety
    /// AVX-512F must be available; `dx` must be valid for `nci` rows of `W` elements at stride
    /// `dx_ci_stride`.
    #[allow(clippy::too_many_arguments)]
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn row(
        g: &ConvGeometry,
        dy_n: &[f32],
        w_b: &[f32],
        nci: usize,
        taps: &RowTaps,
        dx: *mut f32,
        dx_ci_stride: usize,
        ep: Option<Epilogue>,
    ) {
        macro_rules! dispatch {
            ($sw:literal, $ow0:expr) => {
                match nci {
                    1 => unsafe { chunk::<1, $sw>(g, dy_n, w_b, taps, $ow0, dx, dx_ci_stride, ep) },
                    2 => unsafe { chunk::<2, $sw>(g, dy_n, w_b, taps, $ow0, dx, dx_ci_stride, ep) },
                    3 => unsafe { chunk::<3, $sw>(g, dy_n, w_b, taps, $ow0, dx, dx_ci_stride, ep) },
                    4 => unsafe { chunk::<4, $sw>(g, dy_n, w_b, taps, $ow0, dx, dx_ci_stride, ep) },
                    5 => unsafe { chunk::<5, $sw>(g, dy_n, w_b, taps, $ow0, dx, dx_ci_stride, ep) },
                    6 => unsafe { chunk::<6, $sw>(g, dy_n, w_b, taps, $ow0, dx, dx_ci_stride, ep) },
                    7 => unsafe { chunk::<7, $sw>(g, dy_n, w_b, taps, $ow0, dx, dx_ci_stride, ep) },
                    _ => unsafe { chunk::<8, $sw>(g, dy_n, w_b, taps, $ow0, dx, dx_ci_stride, ep) },
                }
            };
        }
        let width = g.in_dims[2];
        let step = g.stride[2] * LANES;
        let mut ow0 = 0;
        while ow0 < width {
            if g.stride[2] == 2 {
                dispatch!(2, ow0);
            } else {
                dispatch!(1, ow0);
            }
            ow0 += step;
        }
    }

    /// `NCI` channels x `SW * 16` consecutive outputs from `ow0`, every contributing tap
    /// accumulated in registers (one accumulator per channel and output phase), then stored.
    ///
    /// # Safety
    /// As [`row`]; `SW` is the stride along W (1 or 2), `NCI <= 8`.
    #[allow(clippy::too_many_arguments)]
    #[target_feature(enable = "avx512f")]
    unsafe fn chunk<const NCI: usize, const SW: usize>(
        g: &ConvGeometry,
        dy_n: &[f32],
        w_b: &[f32],
        taps: &RowTaps,
        ow0: usize,
        dx: *mut f32,
        dx_ci_stride: usize,
        ep: Option<Epilogue>,
    ) {
        let [_, kh_n, kw_n] = g.kernel;
        let kd_n = g.kernel[0];
        let [out_d, out_h, out_w] = g.out_dims;
        let width = g.in_dims[2];
        let co_stride = out_d * out_h * out_w;
        let dy_ptr = dy_n.as_ptr();
        let mut acc = [[_mm512_setzero_ps(); NCI]; SW];
        for kw in 0..kw_n {
            for (p, acc_p) in acc.iter_mut().enumerate() {
                // Outputs ow0 + p + SW * j get this tap from dy column base + j when
                // (ow0 + p + pad - kw * dil) is a multiple of SW.
                let t = (ow0 + p + g.padding[2]) as isize - (kw * g.dilation[2]) as isize;
                if t.rem_euclid(SW as isize) != 0 {
                    continue;
                }
                let base = t.div_euclid(SW as isize);
                // Lanes whose dy column is in range and whose output column ow0 + p + SW * j is too.
                let valid_out = width.saturating_sub(ow0 + p).div_ceil(SW);
                let mask = lane_mask(base, out_w, 0, valid_out);
                if mask == 0 {
                    continue;
                }
                for co in 0..g.out_channels {
                    for &(kd, od) in taps.d {
                        for &(kh, oh) in taps.h {
                            let start =
                                (co * co_stride + (od * out_h + oh) * out_w) as isize + base;
                            // SAFETY: only lanes with dy columns in 0..out_w of this dy row are
                            // read; the pointer may lie before the row, hence wrapping_offset.
                            let xv = unsafe {
                                _mm512_maskz_loadu_ps(mask, dy_ptr.wrapping_offset(start))
                            };
                            let tap =
                                (((kw * g.out_channels + co) * kd_n + kd) * kh_n + kh) * CI_BLOCK;
                            let wt = &w_b[tap..tap + CI_BLOCK];
                            for c in 0..NCI {
                                acc_p[c] = _mm512_fmadd_ps(xv, _mm512_set1_ps(wt[c]), acc_p[c]);
                            }
                        }
                    }
                }
            }
        }
        if let Some(e) = &ep {
            for acc_p in acc.iter_mut() {
                for (c, a) in acc_p.iter_mut().enumerate() {
                    // SAFETY: AVX-512F is enabled for this function.
                    *a = unsafe { e.avx512(c, *a) };
                }
            }
        }
        if SW == 1 {
            let m = lane_mask(0, LANES, ow0, width);
            for (c, a) in acc[0].iter().enumerate() {
                // SAFETY: lanes past the row end are masked off.
                unsafe { _mm512_mask_storeu_ps(dx.add(c * dx_ci_stride + ow0), m, *a) };
            }
        } else {
            let lo_idx = _mm512_setr_epi32(0, 16, 1, 17, 2, 18, 3, 19, 4, 20, 5, 21, 6, 22, 7, 23);
            let hi_idx =
                _mm512_setr_epi32(8, 24, 9, 25, 10, 26, 11, 27, 12, 28, 13, 29, 14, 30, 15, 31);
            let m_lo = lane_mask(0, LANES, ow0, width);
            let m_hi = lane_mask(0, LANES, ow0 + LANES, width);
            for (c, (&even, &odd)) in acc[0].iter().zip(&acc[SW - 1]).enumerate() {
                let lo = _mm512_permutex2var_ps(even, lo_idx, odd);
                let hi = _mm512_permutex2var_ps(even, hi_idx, odd);
                // SAFETY: lanes past the row end are masked off (m_hi is 0 when the row ends
                // within the first 16 outputs, and then the address is not accessed).
                unsafe {
                    _mm512_mask_storeu_ps(dx.add(c * dx_ci_stride + ow0), m_lo, lo);
                    _mm512_mask_storeu_ps(
                        dx.wrapping_add(c * dx_ci_stride + ow0 + LANES),
                        m_hi,
                        hi,
                    );
                }
            }
        }
    }
}
