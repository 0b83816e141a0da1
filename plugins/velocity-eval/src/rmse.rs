//! Per-axis RMSE of velocity estimates against ground truth.

use radarflow_kinds::{Velocity, VelocityQuality};

/// One evaluated frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameRecord {
    /// Time since the first frame, s.
    pub time: f64,
    /// The estimate.
    pub estimate: [f64; 3],
    /// The ground truth.
    pub truth: [f64; 3],
    /// The estimate's quality flag.
    pub quality: VelocityQuality,
}

impl FrameRecord {
    /// Whether the estimate is a velocity (`Good` or `ZeroVelocity`), not a
    /// flagged placeholder (`TooFewPoints`, `Degenerate`).
    pub fn usable(&self) -> bool {
        matches!(
            self.quality,
            VelocityQuality::Good | VelocityQuality::ZeroVelocity
        )
    }

    /// From an estimate and its ground truth at `time`.
    pub fn new(time: f64, estimate: &Velocity, truth: &Velocity) -> FrameRecord {
        FrameRecord {
            time,
            estimate: estimate.velocity,
            truth: truth.velocity,
            quality: estimate.quality,
        }
    }
}

/// RMSE per axis and the mean error norm over a set of frames.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rmse {
    /// RMSE of vx, vy, vz, m/s.
    pub axes: [f64; 3],
    /// Mean Euclidean error, m/s.
    pub mean_error_norm: f64,
    /// Frames counted.
    pub frames: usize,
}

/// The RMSE over the `frames` that `keep` selects; `None` when it selects none.
pub fn rmse<'a>(
    frames: impl IntoIterator<Item = &'a FrameRecord>,
    keep: impl Fn(&FrameRecord) -> bool,
) -> Option<Rmse> {
    let (mut sq, mut norm, mut n) = ([0.0; 3], 0.0, 0usize);
    for f in frames.into_iter().filter(|f| keep(f)) {
        let mut e2 = 0.0;
        for (k, s) in sq.iter_mut().enumerate() {
            let d = f.estimate[k] - f.truth[k];
            *s += d * d;
            e2 += d * d;
        }
        norm += e2.sqrt();
        n += 1;
    }
    (n > 0).then(|| Rmse {
        axes: sq.map(|s| (s / n as f64).sqrt()),
        mean_error_norm: norm / n as f64,
        frames: n,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(est: [f64; 3], quality: VelocityQuality) -> FrameRecord {
        FrameRecord {
            time: 0.0,
            estimate: est,
            truth: [0.0, 1.0, 0.0],
            quality,
        }
    }

    #[test]
    fn rmse_is_per_axis_over_the_selected_frames() {
        let f = [
            rec([0.3, 1.0, 0.0], VelocityQuality::Good),
            rec([-0.3, 1.4, 0.0], VelocityQuality::Good),
            rec([0.0; 3], VelocityQuality::Degenerate),
        ];
        let r = rmse(&f, FrameRecord::usable).unwrap();
        assert_eq!(r.frames, 2);
        assert!((r.axes[0] - 0.3).abs() < 1e-12);
        assert!((r.axes[1] - (0.16f64 / 2.0).sqrt()).abs() < 1e-12);
        assert_eq!(r.axes[2], 0.0);
        assert!((r.mean_error_norm - 0.4).abs() < 1e-12);
        let all = rmse(&f, |_| true).unwrap();
        assert!((all.axes[1] - (1.16f64 / 3.0).sqrt()).abs() < 1e-12);
        assert!(rmse(&f[2..], FrameRecord::usable).is_none());
    }
}
