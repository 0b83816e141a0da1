//! The velocity estimator: configuration, the two modes, quality flags.
//!
//! - **`lsq`** (thesis eq. 6.2): least squares over every measurement. Its
//!   covariance is that of the Doppler quantisation: each value is the
//!   centre of a Doppler bin `v_resolution` wide, an error uniform over the
//!   bin, standard deviation `sigma_q = v_resolution / sqrt(12)`, so
//!   `Sigma = sigma_q^2 (H^T H)^-1 = (A'^T A')^-1` with `A' = H / sigma_q`.
//!   The thesis' eq. 6.3 also divides `A'^T A'` by the number of
//!   measurements, which makes the covariance n times larger than the
//!   spread of the estimate (and not shrink with n); it is available as
//!   [`LsqCovariance::Thesis`], the default is the statistically consistent
//!   [`LsqCovariance::Quantisation`] (tested against the empirical spread).
//! - **`robust`** (after "reve", Doer and Trommer): a zero-velocity test
//!   (75th percentile of `|range rate|` below `zero_velocity_threshold`:
//!   velocity 0, flag `ZeroVelocity`), then 3-point RANSAC with inliers
//!   `|residual| < inlier_threshold`, a least-squares refit on the inliers,
//!   and covariance `(e^T e) (H^T H)^-1 / (n - 3)` from the inliers'
//!   residuals `e`.
//!
//! Both modes refuse fewer than `min_points` measurements (flag
//! `TooFewPoints`) and geometry with `cond(H^T H) >= max_condition` (flag
//! `Degenerate`). A flagged estimate has velocity 0 and covariance
//! [`UNKNOWN_VARIANCE`] on the diagonal: never NaN.

use crate::least_squares::{self, residual};
use crate::linalg::{Mat3, ZERO3, scaled};
use crate::measurement::Measurement;
use crate::ransac;
use crate::sampling::SplitMix64;
use radarflow_kinds::{Velocity, VelocityQuality};
use std::fmt;
use std::str::FromStr;

/// Variance of each axis of a flagged (unknown) estimate, (m/s)^2: finite,
/// so it serialises, and large enough that any fusion ignores the estimate.
pub const UNKNOWN_VARIANCE: f64 = 1e6;

/// Doppler resolution of the MMWCAS waveform, m/s (REFERENCE.md section 3).
pub const MMWCAS_VELOCITY_RESOLUTION: f64 = 0.2247;

/// Which estimator.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// Least squares over every measurement (the thesis).
    LeastSquares,
    /// Zero-velocity test, 3-point RANSAC, refit on inliers.
    Robust,
}

impl FromStr for Mode {
    type Err = ConfigError;
    fn from_str(s: &str) -> Result<Mode, ConfigError> {
        match s {
            "lsq" => Ok(Mode::LeastSquares),
            "robust" => Ok(Mode::Robust),
            _ => Err(ConfigError::UnknownMode(s.to_string())),
        }
    }
}

/// The covariance of the `lsq` mode.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LsqCovariance {
    /// `sigma_q^2 (H^T H)^-1`, `sigma_q = v_resolution / sqrt(12)`.
    Quantisation,
    /// Eq. 6.3 as printed: `n sigma_q^2 (H^T H)^-1`.
    Thesis,
}

impl FromStr for LsqCovariance {
    type Err = ConfigError;
    fn from_str(s: &str) -> Result<LsqCovariance, ConfigError> {
        match s {
            "quantisation" => Ok(LsqCovariance::Quantisation),
            "thesis" => Ok(LsqCovariance::Thesis),
            _ => Err(ConfigError::UnknownCovariance(s.to_string())),
        }
    }
}

/// Why a configuration was refused.
#[derive(Clone, Debug, PartialEq)]
pub enum ConfigError {
    /// A quantity that must be finite and positive is not.
    NotPositive {
        /// Parameter name.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// `min_points` below 4 (three unknowns plus one degree of freedom).
    TooFewMinPoints(usize),
    /// `robust` mode with zero RANSAC iterations.
    NoIterations,
    /// Mode name not `lsq` or `robust`.
    UnknownMode(String),
    /// Covariance name not `quantisation` or `thesis`.
    UnknownCovariance(String),
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ConfigError::NotPositive { name, value } => {
                write!(f, "`{name}` must be finite and positive, found {value}")
            }
            ConfigError::TooFewMinPoints(n) => {
                write!(f, "`min_points` must be at least 4, found {n}")
            }
            ConfigError::NoIterations => write!(f, "`iterations` must be at least 1"),
            ConfigError::UnknownMode(m) => write!(f, "unknown mode `{m}` (lsq, robust)"),
            ConfigError::UnknownCovariance(c) => {
                write!(f, "unknown lsq covariance `{c}` (quantisation, thesis)")
            }
        }
    }
}

impl std::error::Error for ConfigError {}

/// Everything that can be tuned, with the documented defaults.
#[derive(Clone, Debug, PartialEq)]
pub struct EstimatorConfig {
    /// Which estimator (default robust).
    pub mode: Mode,
    /// Doppler bin width, m/s (default 0.2247, the MMWCAS waveform).
    pub v_resolution: f64,
    /// Covariance of the `lsq` mode (default quantisation).
    pub lsq_covariance: LsqCovariance,
    /// RANSAC inlier threshold on `|residual|`, m/s (default 0.15).
    pub inlier_threshold: f64,
    /// RANSAC hypotheses (default 37).
    pub iterations: usize,
    /// Zero-velocity test threshold on the 75th percentile of `|range
    /// rate|`, m/s (default 0.05).
    pub zero_velocity_threshold: f64,
    /// Largest accepted `cond(H^T H)` (default 1e3).
    pub max_condition: f64,
    /// Fewest measurements (and inliers) for an estimate (default 10).
    pub min_points: usize,
}

impl Default for EstimatorConfig {
    fn default() -> Self {
        EstimatorConfig {
            mode: Mode::Robust,
            v_resolution: MMWCAS_VELOCITY_RESOLUTION,
            lsq_covariance: LsqCovariance::Quantisation,
            inlier_threshold: 0.15,
            iterations: 37,
            zero_velocity_threshold: 0.05,
            max_condition: 1e3,
            min_points: 10,
        }
    }
}

impl EstimatorConfig {
    /// Checks the configuration.
    pub fn validate(&self) -> Result<(), ConfigError> {
        for (name, value) in [
            ("v_resolution", self.v_resolution),
            ("inlier_threshold", self.inlier_threshold),
            ("zero_velocity_threshold", self.zero_velocity_threshold),
            ("max_condition", self.max_condition),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(ConfigError::NotPositive { name, value });
            }
        }
        if self.min_points < 4 {
            return Err(ConfigError::TooFewMinPoints(self.min_points));
        }
        if self.mode == Mode::Robust && self.iterations == 0 {
            return Err(ConfigError::NoIterations);
        }
        Ok(())
    }
}

/// A reusable estimator (holds its working memory, so a frame allocates
/// nothing once warmed up).
#[derive(Clone, Debug)]
pub struct VelocityEstimator {
    config: EstimatorConfig,
    magnitudes: Vec<f64>,
    best: Vec<usize>,
    scratch: Vec<usize>,
}

/// A flagged estimate: velocity 0, unknown covariance.
pub fn flagged(quality: VelocityQuality, inliers: usize) -> Velocity {
    let mut covariance = ZERO3;
    for (i, row) in covariance.iter_mut().enumerate() {
        row[i] = UNKNOWN_VARIANCE;
    }
    Velocity {
        velocity: [0.0; 3],
        covariance,
        inliers: inliers as u32,
        quality,
    }
}

fn finite(v: &Velocity) -> bool {
    v.velocity
        .iter()
        .chain(v.covariance.iter().flatten())
        .all(|x| x.is_finite())
}

impl VelocityEstimator {
    /// An estimator with a checked configuration.
    pub fn new(config: EstimatorConfig) -> Result<VelocityEstimator, ConfigError> {
        config.validate()?;
        Ok(VelocityEstimator {
            config,
            magnitudes: Vec::new(),
            best: Vec::new(),
            scratch: Vec::new(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &EstimatorConfig {
        &self.config
    }

    /// The sensor-frame velocity from `measurements`; `seed` drives the
    /// RANSAC samples (same input and seed: same estimate).
    pub fn estimate(&mut self, measurements: &[Measurement], seed: u64) -> Velocity {
        let c = &self.config;
        let n = measurements.len();
        if n < c.min_points {
            return flagged(VelocityQuality::TooFewPoints, n);
        }
        let Some(all) = least_squares::fit(measurements, None) else {
            return flagged(VelocityQuality::Degenerate, n);
        };
        if all.condition.is_nan() || all.condition >= c.max_condition {
            return flagged(VelocityQuality::Degenerate, n);
        }
        let out = match c.mode {
            Mode::LeastSquares => {
                let sigma2 = c.v_resolution * c.v_resolution / 12.0;
                let k = match c.lsq_covariance {
                    LsqCovariance::Quantisation => sigma2,
                    LsqCovariance::Thesis => sigma2 * n as f64,
                };
                Velocity {
                    velocity: all.velocity,
                    covariance: scaled(&all.normal_inverse, k),
                    inliers: n as u32,
                    quality: VelocityQuality::Good,
                }
            }
            Mode::Robust => self.robust(measurements, all.normal_inverse, seed),
        };
        if finite(&out) {
            out
        } else {
            flagged(VelocityQuality::Degenerate, n)
        }
    }

    fn robust(&mut self, m: &[Measurement], all_inverse: Mat3, seed: u64) -> Velocity {
        let c = &self.config;
        let n = m.len();
        // Zero-velocity test.
        self.magnitudes.clear();
        self.magnitudes.extend(m.iter().map(|x| x.range_rate.abs()));
        let k75 = ((n - 1) * 3) / 4;
        let (_, p75, _) = self.magnitudes.select_nth_unstable_by(k75, f64::total_cmp);
        if *p75 < c.zero_velocity_threshold {
            let ee: f64 = m.iter().map(|x| x.range_rate * x.range_rate).sum();
            return Velocity {
                velocity: [0.0; 3],
                covariance: scaled(&all_inverse, ee / (n - 3) as f64),
                inliers: n as u32,
                quality: VelocityQuality::ZeroVelocity,
            };
        }
        let mut rng = SplitMix64::new(seed);
        ransac::consensus(
            m,
            c.inlier_threshold,
            c.iterations,
            &mut rng,
            &mut self.best,
            &mut self.scratch,
        );
        let k = self.best.len();
        if k < c.min_points {
            return flagged(VelocityQuality::TooFewPoints, k);
        }
        let Some(refit) = least_squares::fit(m, Some(&self.best)) else {
            return flagged(VelocityQuality::Degenerate, k);
        };
        if refit.condition.is_nan() || refit.condition >= c.max_condition {
            return flagged(VelocityQuality::Degenerate, k);
        }
        let ee: f64 = self
            .best
            .iter()
            .map(|&i| residual(&m[i], refit.velocity).powi(2))
            .sum();
        Velocity {
            velocity: refit.velocity,
            covariance: scaled(&refit.normal_inverse, ee / (k - 3) as f64),
            inliers: k as u32,
            quality: VelocityQuality::Good,
        }
    }
}

#[cfg(test)]
#[path = "estimator_tests.rs"]
mod tests;
