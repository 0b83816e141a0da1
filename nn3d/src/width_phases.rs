//! Stride along W for the direct kernels: the input rows are split into `stride` phases
//! (`x_r[j] = x[j * stride + r]`), after which every kernel tap along W reads consecutive elements
//! of one phase, so the vector kernels only ever see stride 1 along W.

use std::borrow::Cow;

use rayon::prelude::*;

use crate::geometry::ConvGeometry;

/// Where one kernel tap `kw` reads in a (phase-split) input row.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct WidthTap {
    /// Offset of the tap's phase within a row.
    pub plane: usize,
    /// Phase index read by output 0 (may be negative: left padding).
    pub shift: isize,
    /// Valid elements of the phase.
    pub len: usize,
}

/// Row layout of the phase-split input and the read position of every tap along W.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct WidthPhases {
    /// Elements per input row (`stride * ceil(W / stride)`; `W` for stride 1).
    pub row_len: usize,
    /// One entry per kernel tap along W.
    pub taps: Vec<WidthTap>,
}

impl WidthPhases {
    /// The layout for `g`.
    pub(crate) fn new(g: &ConvGeometry) -> Self {
        let (s, w) = (g.stride[2], g.in_dims[2]);
        let phase_len = w.div_ceil(s);
        let taps = (0..g.kernel[2])
            .map(|kw| {
                // Input column of output ow: ow * s + kw * dil - pad = (ow + q) * s + r.
                let off = (kw * g.dilation[2]) as isize - g.padding[2] as isize;
                let (q, r) = (
                    off.div_euclid(s as isize),
                    off.rem_euclid(s as isize) as usize,
                );
                WidthTap {
                    plane: r * phase_len,
                    shift: q,
                    len: if r < w { (w - r).div_ceil(s) } else { 0 },
                }
            })
            .collect();
        Self {
            row_len: s * phase_len,
            taps,
        }
    }

    /// `x` (`[N, C, D, H, W]`) with every row split into phases, or `x` itself for stride 1.
    pub(crate) fn split<'a>(&self, g: &ConvGeometry, x: &'a [f32]) -> Cow<'a, [f32]> {
        let (s, w) = (g.stride[2], g.in_dims[2]);
        if s == 1 {
            return Cow::Borrowed(x);
        }
        let phase_len = self.row_len / s;
        let mut out = vec![0.0f32; x.len() / w.max(1) * self.row_len];
        out.par_chunks_mut(self.row_len)
            .zip(x.par_chunks(w))
            .for_each(|(dst, src)| {
                for (i, v) in src.iter().enumerate() {
                    dst[(i % s) * phase_len + i / s] = *v;
                }
            });
        Cow::Owned(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Conv3dConfig;

    #[test]
    fn taps_read_the_right_columns() {
        let cfg = Conv3dConfig {
            stride: [1, 1, 3],
            padding: [0, 0, 2],
            dilation: [1, 1, 2],
        };
        let g = ConvGeometry::for_conv(&[1, 1, 1, 1, 11], &[1, 1, 1, 1, 3], &cfg).unwrap();
        let p = WidthPhases::new(&g);
        let x: Vec<f32> = (0..11).map(|v| v as f32).collect();
        let split = p.split(&g, &x);
        for ow in 0..g.out_dims[2] {
            for (kw, tap) in p.taps.iter().enumerate() {
                let col = (ow * 3 + kw * 2) as isize - 2;
                let j = ow as isize + tap.shift;
                if !(0..11).contains(&col) {
                    assert!(j < 0 || j as usize >= tap.len, "ow {ow} kw {kw}");
                } else {
                    assert_eq!(split[tap.plane + j as usize], col as f32, "ow {ow} kw {kw}");
                }
            }
        }
    }
}
