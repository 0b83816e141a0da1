//! Unfolding a tile of a sample's input volume into a column matrix (`vol2col`) and its adjoint,
//! folding a column matrix back into the volume with accumulation (`col2vol`).
//!
//! A tile is a range of output rows, a row being one `(d', h')` pair with all `W'` positions, so the
//! column matrix of a tile is `[C_in * kD * kH * kW, rows * W']`, row-major. With it the convolution
//! of the tile is one matrix product with the `[C_out, C_in * kD * kH * kW]` weight matrix.

use crate::geometry::ConvGeometry;

/// Output indices `o` in `0..out_len` whose input index `o * stride + offset` lies in `0..in_len`,
/// as a half-open range (empty ranges come back as `(0, 0)`).
pub(crate) fn valid_range(
    out_len: usize,
    in_len: usize,
    stride: usize,
    offset: isize,
) -> (usize, usize) {
    let stride_i = stride as isize;
    let lo = if offset >= 0 {
        0
    } else {
        ((-offset) + stride_i - 1) / stride_i
    };
    let room = in_len as isize - offset;
    let hi = if room <= 0 {
        0
    } else {
        ((room + stride_i - 1) / stride_i).min(out_len as isize)
    };
    if lo >= hi {
        (0, 0)
    } else {
        (lo as usize, hi as usize)
    }
}

/// Input index along one axis for output index `o` and kernel tap `k`, or `None` in the padding.
#[inline]
fn input_index(o: usize, k: usize, axis: usize, g: &ConvGeometry) -> Option<usize> {
    let i = (o * g.stride[axis] + k * g.dilation[axis]) as isize - g.padding[axis] as isize;
    if i >= 0 && (i as usize) < g.in_dims[axis] {
        Some(i as usize)
    } else {
        None
    }
}

/// Where one kernel tap `(kd, kh, kw)` of one input channel reads along W: the valid output range
/// and the input offset of output 0.
struct WidthWindow {
    lo: usize,
    hi: usize,
    offset: isize,
}

fn width_window(g: &ConvGeometry, kw: usize) -> WidthWindow {
    let offset = (kw * g.dilation[2]) as isize - g.padding[2] as isize;
    let (lo, hi) = valid_range(g.out_dims[2], g.in_dims[2], g.stride[2], offset);
    WidthWindow { lo, hi, offset }
}

/// Writes the column matrix of output rows `rows` of one sample into `col`
/// (`[C_in * K, rows.len() * W']`, row-major; `col` may be longer, the rest is untouched).
///
/// `x` is the sample's input, `[C_in, D, H, W]` contiguous.
pub(crate) fn vol2col(g: &ConvGeometry, x: &[f32], rows: std::ops::Range<usize>, col: &mut [f32]) {
    let [_, in_h, in_w] = g.in_dims;
    let [_, out_h, out_w] = g.out_dims;
    let [kd_n, kh_n, kw_n] = g.kernel;
    let cols = rows.len() * out_w;
    let in_vol = g.in_volume();
    let mut ck = 0;
    for ci in 0..g.in_channels {
        let x_c = &x[ci * in_vol..(ci + 1) * in_vol];
        for kd in 0..kd_n {
            for kh in 0..kh_n {
                for kw in 0..kw_n {
                    let win = width_window(g, kw);
                    let dst = &mut col[ck * cols..(ck + 1) * cols];
                    for (j, row) in rows.clone().enumerate() {
                        let seg = &mut dst[j * out_w..(j + 1) * out_w];
                        let (od, oh) = (row / out_h, row % out_h);
                        let (Some(id), Some(ih)) =
                            (input_index(od, kd, 0, g), input_index(oh, kh, 1, g))
                        else {
                            seg.fill(0.0);
                            continue;
                        };
                        let src = &x_c[(id * in_h + ih) * in_w..(id * in_h + ih + 1) * in_w];
                        seg[..win.lo].fill(0.0);
                        seg[win.hi..].fill(0.0);
                        if win.lo == win.hi {
                            continue;
                        }
                        if g.stride[2] == 1 {
                            let start = (win.lo as isize + win.offset) as usize;
                            seg[win.lo..win.hi]
                                .copy_from_slice(&src[start..start + (win.hi - win.lo)]);
                        } else {
                            for (o, v) in seg[win.lo..win.hi].iter_mut().enumerate() {
                                let i = ((win.lo + o) * g.stride[2]) as isize + win.offset;
                                *v = src[i as usize];
                            }
                        }
                    }
                    ck += 1;
                }
            }
        }
    }
}

/// Adds the column matrix `col` of output rows `rows` (`[K, rows.len() * W']` for the single input
/// channel whose gradient is `dx_c`, `[D, H, W]`) into `dx_c`: the adjoint of [`vol2col`] for one channel.
pub(crate) fn col2vol_channel(
    g: &ConvGeometry,
    col: &[f32],
    rows: std::ops::Range<usize>,
    dx_c: &mut [f32],
) {
    let [_, in_h, in_w] = g.in_dims;
    let [_, out_h, out_w] = g.out_dims;
    let [kd_n, kh_n, kw_n] = g.kernel;
    let cols = rows.len() * out_w;
    let mut k = 0;
    for kd in 0..kd_n {
        for kh in 0..kh_n {
            for kw in 0..kw_n {
                let win = width_window(g, kw);
                let src_k = &col[k * cols..(k + 1) * cols];
                k += 1;
                if win.lo == win.hi {
                    continue;
                }
                for (j, row) in rows.clone().enumerate() {
                    let (od, oh) = (row / out_h, row % out_h);
                    let (Some(id), Some(ih)) =
                        (input_index(od, kd, 0, g), input_index(oh, kh, 1, g))
                    else {
                        continue;
                    };
                    let seg = &src_k[j * out_w + win.lo..j * out_w + win.hi];
                    let dst = &mut dx_c[(id * in_h + ih) * in_w..(id * in_h + ih + 1) * in_w];
                    if g.stride[2] == 1 {
                        let start = (win.lo as isize + win.offset) as usize;
                        for (d, s) in dst[start..start + seg.len()].iter_mut().zip(seg) {
                            *d += *s;
                        }
                    } else {
                        for (o, s) in seg.iter().enumerate() {
                            let i = ((win.lo + o) * g.stride[2]) as isize + win.offset;
                            dst[i as usize] += *s;
                        }
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn valid_range_matches_brute_force() {
        for out_len in 0..7 {
            for in_len in 0..7 {
                for stride in 1..4 {
                    for offset in -5isize..5 {
                        let expected: Vec<usize> = (0..out_len)
                            .filter(|&o| {
                                let i = (o * stride) as isize + offset;
                                i >= 0 && (i as usize) < in_len
                            })
                            .collect();
                        let (lo, hi) = valid_range(out_len, in_len, stride, offset);
                        assert_eq!((lo..hi).collect::<Vec<_>>(), expected);
                    }
                }
            }
        }
    }
}
