//! The input normalisation: `(ln(1 + max(x, 0)) - mean) / std` of the radar
//! intensity, with `mean` and `std` measured on the training set and stored in
//! the weights file, so a model always sees inputs scaled as in training.

/// Log-intensity mean and standard deviation of a training set.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InputNorm {
    /// Mean of `ln(1 + x)` over the training voxels.
    pub mean: f32,
    /// Standard deviation of `ln(1 + x)` over the training voxels (> 0).
    pub std: f32,
}

impl InputNorm {
    /// The log compression before centring.
    #[inline]
    pub fn log(x: f32) -> f32 {
        x.max(0.0).ln_1p()
    }

    /// Normalises one intensity.
    #[inline]
    pub fn apply(&self, x: f32) -> f32 {
        (Self::log(x) - self.mean) / self.std
    }

    /// Mean and standard deviation of the log intensities of `volumes`
    /// (intensity channel of `[..][2]` interleaved heat data), in f64.
    /// A constant input gives `std` = 1, so normalising never divides by 0.
    pub fn measure<'a>(volumes: impl Iterator<Item = &'a [f32]>) -> InputNorm {
        let (mut n, mut s, mut s2) = (0u64, 0f64, 0f64);
        for v in volumes {
            for x in v.iter().step_by(2) {
                let l = f64::from(Self::log(*x));
                n += 1;
                s += l;
                s2 += l * l;
            }
        }
        if n == 0 {
            return InputNorm {
                mean: 0.0,
                std: 1.0,
            };
        }
        let mean = s / n as f64;
        let var = (s2 / n as f64 - mean * mean).max(0.0);
        let std = if var > 1e-12 { var.sqrt() } else { 1.0 };
        InputNorm {
            mean: mean as f32,
            std: std as f32,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn measured_statistics_centre_and_scale_the_log_intensity() {
        // Intensities e^1 - 1 and e^3 - 1 (Doppler channel ignored): log 1 and 3.
        let v = [1f32.exp() - 1.0, 99.0, 3f32.exp() - 1.0, -99.0];
        let n = InputNorm::measure([&v[..]].into_iter());
        assert!(
            (n.mean - 2.0).abs() < 1e-5 && (n.std - 1.0).abs() < 1e-5,
            "{n:?}"
        );
        assert!((n.apply(v[0]) + 1.0).abs() < 1e-5);
        assert!((n.apply(v[2]) - 1.0).abs() < 1e-5);
        let flat = InputNorm::measure([&[5.0f32, 0.0, 5.0, 0.0][..]].into_iter());
        assert_eq!(flat.std, 1.0);
        assert_eq!(InputNorm::log(-3.0), 0.0);
    }
}
