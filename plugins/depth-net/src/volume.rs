//! From the radar volume's on-disk order `[elev][azim][range][2]` to the
//! network's `[range][elev][azim]` input (range first: it is the axis the
//! softmax runs over), normalised, optionally a window of azimuth columns.

use crate::normalisation::InputNorm;
use std::ops::Range;

/// Writes the normalised intensity of `heat` (dims `(ne, na, nr)`, channel 0
/// of 2) for azimuth columns `azim` into `out` as `[nr][ne][azim.len()]`.
pub fn network_input(
    heat: &[f32],
    (ne, na, nr): (usize, usize, usize),
    azim: Range<usize>,
    norm: &InputNorm,
    out: &mut Vec<f32>,
) {
    assert!(heat.len() == ne * na * nr * 2 && azim.end <= na);
    let w = azim.len();
    out.clear();
    out.resize(nr * ne * w, 0.0);
    for e in 0..ne {
        for (j, a) in azim.clone().enumerate() {
            let beam = &heat[(e * na + a) * nr * 2..(e * na + a + 1) * nr * 2];
            for r in 0..nr {
                out[(r * ne + e) * w + j] = norm.apply(beam[r * 2]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_volume_is_transposed_to_range_elevation_azimuth() {
        let (ne, na, nr) = (2, 3, 4);
        // Intensity = e^(code) - 1 so the log gives the code back; Doppler -1.
        let code = |e: usize, a: usize, r: usize| (100 * e + 10 * a + r) as f32 / 100.0;
        let mut heat = vec![0f32; ne * na * nr * 2];
        for e in 0..ne {
            for a in 0..na {
                for r in 0..nr {
                    heat[((e * na + a) * nr + r) * 2] = code(e, a, r).exp() - 1.0;
                    heat[((e * na + a) * nr + r) * 2 + 1] = -1.0;
                }
            }
        }
        let id = InputNorm {
            mean: 0.0,
            std: 1.0,
        };
        let mut out = Vec::new();
        network_input(&heat, (ne, na, nr), 1..3, &id, &mut out);
        assert_eq!(out.len(), nr * ne * 2);
        for r in 0..nr {
            for e in 0..ne {
                for j in 0..2 {
                    let got = out[(r * ne + e) * 2 + j];
                    assert!((got - code(e, j + 1, r)).abs() < 1e-5, "{r} {e} {j}: {got}");
                }
            }
        }
    }
}
