//! The portable CPU kernels of a 3D convolution (the fallback where no direct SIMD kernel applies):
//! tiled vol2col + matrix products (the `gemm` crate that
//! candle itself uses), parallel over tiles with rayon.
//!
//! Three kernels cover forward and backward of both the convolution and its transpose:
//! `forward` (`x, w -> y`), `backward_input` (`dy, w -> dx`, also the transposed convolution's
//! forward) and `backward_weight` (`x, dy -> dw`).

use rayon::prelude::*;

use crate::fixed_order_sum::fixed_order_sum_with;
use crate::geometry::ConvGeometry;
use crate::vol2col::{col2vol_channel, vol2col};

/// Bytes of column matrix one tile aims at: small enough to stay in the L2 cache with the
/// weights while the matrix product streams over it.
const TILE_BYTES: usize = 192 * 1024;

/// A partition of one sample's output rows (`(d', h')` pairs) into tiles.
#[derive(Debug, Clone, Copy)]
struct Tiling {
    rows: usize,
    rows_per_tile: usize,
}

impl Tiling {
    fn new(g: &ConvGeometry, col_rows: usize) -> Self {
        let rows = g.out_dims[0] * g.out_dims[1];
        let cols_budget = TILE_BYTES / std::mem::size_of::<f32>() / col_rows.max(1);
        let rows_per_tile = (cols_budget / g.out_dims[2].max(1)).clamp(1, rows.max(1));
        Self {
            rows,
            rows_per_tile,
        }
    }

    fn count(&self) -> usize {
        self.rows.div_ceil(self.rows_per_tile)
    }

    fn tile(&self, t: usize) -> std::ops::Range<usize> {
        let start = t * self.rows_per_tile;
        start..(start + self.rows_per_tile).min(self.rows)
    }
}

/// A raw output pointer shared by the threads of [`forward`]; each writes a disjoint set of columns.
#[derive(Clone, Copy)]
struct SharedOut(*mut f32);
// SAFETY: the pointer is only used to write disjoint regions (one tile's columns) from each task,
// and the buffer outlives the parallel loop that uses it.
unsafe impl Send for SharedOut {}
// SAFETY: as above; no two tasks touch the same element.
unsafe impl Sync for SharedOut {}

impl SharedOut {
    /// The pointer (a method, so closures capture the whole `Send` wrapper, not the raw field).
    fn get(self) -> *mut f32 {
        self.0
    }
}

/// `dst[m x n] (+)= lhs[m x k] * rhs[k x n]` with explicit element strides (row, column).
///
/// # Safety
/// Every pointer must be valid for the elements its strides and sizes address, and `dst` must not
/// alias `lhs` or `rhs`.
#[allow(clippy::too_many_arguments)]
unsafe fn matmul(
    m: usize,
    n: usize,
    k: usize,
    dst: *mut f32,
    dst_rs: usize,
    dst_cs: usize,
    accumulate: bool,
    lhs: *const f32,
    lhs_rs: usize,
    lhs_cs: usize,
    rhs: *const f32,
    rhs_rs: usize,
    rhs_cs: usize,
) {
    // SAFETY: forwarded from the caller's contract.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst,
            dst_cs as isize,
            dst_rs as isize,
            accumulate,
            lhs,
            lhs_cs as isize,
            lhs_rs as isize,
            rhs,
            rhs_cs as isize,
            rhs_rs as isize,
            1.0,
            1.0,
            false,
            false,
            false,
            gemm::Parallelism::None,
        )
    }
}

/// `y = conv3d(x, w)`: `x` is `[N, C_in, D, H, W]`, `w` `[C_out, C_in, kD, kH, kW]`, both contiguous.
pub(crate) fn forward(g: &ConvGeometry, x: &[f32], w: &[f32]) -> Vec<f32> {
    let ck = g.in_channels * g.kernel_volume();
    let (in_sample, out_vol) = (g.in_channels * g.in_volume(), g.out_volume());
    let out_sample = g.out_channels * out_vol;
    let mut y = vec![0.0f32; g.batch * out_sample];
    if y.is_empty() {
        return y;
    }
    let tiling = Tiling::new(g, ck);
    let tiles = tiling.count();
    let max_cols = tiling.rows_per_tile * g.out_dims[2];
    let out = SharedOut(y.as_mut_ptr());
    (0..g.batch * tiles).into_par_iter().for_each_init(
        || vec![0.0f32; ck * max_cols],
        |col, job| {
            let (n, t) = (job / tiles, job % tiles);
            let rows = tiling.tile(t);
            let cols = rows.len() * g.out_dims[2];
            let p0 = rows.start * g.out_dims[2];
            vol2col(g, &x[n * in_sample..(n + 1) * in_sample], rows, col);
            // SAFETY: the destination is columns p0..p0+cols of every C_out row of sample n, inside
            // `y` and written by this job only; `w` is C_out x ck and `col` ck x cols, both in bounds.
            unsafe {
                matmul(
                    g.out_channels,
                    cols,
                    ck,
                    out.get().add(n * out_sample + p0),
                    out_vol,
                    1,
                    false,
                    w.as_ptr(),
                    ck,
                    1,
                    col.as_ptr(),
                    cols,
                    1,
                );
            }
        },
    );
    y
}

/// `dx`, the gradient of `conv3d(x, w)` with respect to `x` given the output gradient `dy`
/// (`[N, C_out, D', H', W']`); also the forward of the transposed convolution.
///
/// Parallel over (sample, input channel): each task owns one channel of `dx`.
pub(crate) fn backward_input(g: &ConvGeometry, dy: &[f32], w: &[f32]) -> Vec<f32> {
    let k = g.kernel_volume();
    let ck = g.in_channels * k;
    let (in_vol, out_vol) = (g.in_volume(), g.out_volume());
    let out_sample = g.out_channels * out_vol;
    let mut dx = vec![0.0f32; g.batch * g.in_channels * in_vol];
    if dx.is_empty() {
        return dx;
    }
    let tiling = Tiling::new(g, k);
    let max_cols = tiling.rows_per_tile * g.out_dims[2];
    dx.par_chunks_mut(in_vol).enumerate().for_each_init(
        || vec![0.0f32; k * max_cols],
        |col, (unit, dx_c)| {
            let (n, ci) = (unit / g.in_channels, unit % g.in_channels);
            for t in 0..tiling.count() {
                let rows = tiling.tile(t);
                let cols = rows.len() * g.out_dims[2];
                let p0 = rows.start * g.out_dims[2];
                // SAFETY: lhs is the K x C_out block of w^T for channel ci (element (r, co) at
                // w[co * ck + ci * k + r]); rhs is columns p0..p0+cols of sample n of dy; the
                // destination is the task's own column buffer of k * max_cols >= k * cols elements.
                unsafe {
                    matmul(
                        k,
                        cols,
                        g.out_channels,
                        col.as_mut_ptr(),
                        cols,
                        1,
                        false,
                        w.as_ptr().add(ci * k),
                        1,
                        ck,
                        dy.as_ptr().add(n * out_sample + p0),
                        out_vol,
                        1,
                    );
                }
                col2vol_channel(g, col, rows, dx_c);
            }
        },
    );
    dx
}

/// `dw`, the gradient of `conv3d(x, w)` with respect to `w` given the output gradient `dy`.
///
/// Parallel over tiles in fixed groups; every group sums into its own `dw`, the groups' sums are
/// added in group order, so the result does not depend on the thread count or scheduling.
pub(crate) fn backward_weight(g: &ConvGeometry, x: &[f32], dy: &[f32]) -> Vec<f32> {
    let ck = g.in_channels * g.kernel_volume();
    let (in_sample, out_vol) = (g.in_channels * g.in_volume(), g.out_volume());
    let out_sample = g.out_channels * out_vol;
    let dw_len = g.out_channels * ck;
    let tiling = Tiling::new(g, ck);
    let tiles = tiling.count();
    let max_cols = tiling.rows_per_tile * g.out_dims[2];
    if dw_len == 0 || g.batch * out_sample == 0 {
        return vec![0.0; dw_len];
    }
    fixed_order_sum_with(
        g.batch * tiles,
        dw_len,
        || vec![0.0f32; ck * max_cols],
        |dw, col, job| {
            let (n, t) = (job / tiles, job % tiles);
            let rows = tiling.tile(t);
            let cols = rows.len() * g.out_dims[2];
            let p0 = rows.start * g.out_dims[2];
            vol2col(g, &x[n * in_sample..(n + 1) * in_sample], rows, col);
            // SAFETY: lhs is columns p0..p0+cols of sample n of dy (C_out x cols); rhs is col^T
            // (cols x ck, element (j, r) at col[r * cols + j]); dst is this group's dw.
            unsafe {
                matmul(
                    g.out_channels,
                    ck,
                    cols,
                    dw.as_mut_ptr(),
                    ck,
                    1,
                    true,
                    dy.as_ptr().add(n * out_sample + p0),
                    out_vol,
                    1,
                    col.as_ptr(),
                    1,
                    cols,
                );
            }
        },
    )
}
