//! Robust kernels (M-estimators) on a factor's whitened residual norm, as
//! GTSAM's `noiseModel::Robust` applies them: the loss `rho(s)` replaces
//! `s^2 / 2`, and iteratively reweighted least squares scales the factor's
//! rows by `sqrt(w(s))`, `w(s) = rho'(s) / s`.

use serde::{Deserialize, Serialize};

/// A robust kernel with its threshold `k` (whitened units).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", content = "k", rename_all = "lowercase")]
pub enum RobustKernel {
    /// Plain least squares.
    None,
    /// Quadratic below `k`, linear above.
    Huber(f64),
    /// `k^2/2 log(1 + s^2/k^2)`: large residuals have vanishing weight.
    Cauchy(f64),
}

/// Why a kernel name is not understood.
#[derive(Clone, Debug, PartialEq)]
pub enum RobustKernelError {
    /// Not one of none, huber, cauchy.
    UnknownKind(String),
    /// The threshold is not positive and finite.
    BadThreshold(f64),
}

impl std::fmt::Display for RobustKernelError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::UnknownKind(k) => write!(f, "unknown robust kernel `{k}` (none, huber, cauchy)"),
            Self::BadThreshold(k) => write!(f, "robust kernel threshold must be > 0, found {k}"),
        }
    }
}

impl std::error::Error for RobustKernelError {}

impl RobustKernel {
    /// A kernel from its name and threshold.
    pub fn parse(kind: &str, k: f64) -> Result<RobustKernel, RobustKernelError> {
        if kind != "none" && !(k > 0.0 && k.is_finite()) {
            return Err(RobustKernelError::BadThreshold(k));
        }
        match kind {
            "none" => Ok(Self::None),
            "huber" => Ok(Self::Huber(k)),
            "cauchy" => Ok(Self::Cauchy(k)),
            other => Err(RobustKernelError::UnknownKind(other.to_string())),
        }
    }

    /// The loss of whitened residual norm `s`.
    pub fn loss(&self, s: f64) -> f64 {
        match *self {
            Self::None => 0.5 * s * s,
            Self::Huber(k) if s <= k => 0.5 * s * s,
            Self::Huber(k) => k * s - 0.5 * k * k,
            Self::Cauchy(k) => 0.5 * k * k * (1.0 + (s * s) / (k * k)).ln(),
        }
    }

    /// The IRLS weight `rho'(s) / s`.
    pub fn weight(&self, s: f64) -> f64 {
        match *self {
            Self::None => 1.0,
            Self::Huber(k) if s <= k => 1.0,
            Self::Huber(k) => k / s,
            Self::Cauchy(k) => 1.0 / (1.0 + (s * s) / (k * k)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weights_are_the_loss_derivative_over_s() {
        for kernel in [
            RobustKernel::None,
            RobustKernel::Huber(1.345),
            RobustKernel::Cauchy(0.5),
        ] {
            for s in [0.1, 0.9, 1.3, 2.0, 7.5] {
                let h = 1e-6;
                let d = (kernel.loss(s + h) - kernel.loss(s - h)) / (2.0 * h);
                assert!((d / s - kernel.weight(s)).abs() < 1e-6, "{kernel:?} at {s}");
            }
        }
        assert!(RobustKernel::Cauchy(1.0).weight(10.0) < RobustKernel::Huber(1.0).weight(10.0));
        assert!(RobustKernel::parse("tukey", 1.0).is_err());
        assert!(RobustKernel::parse("huber", 0.0).is_err());
        assert_eq!(
            RobustKernel::parse("cauchy", 2.0),
            Ok(RobustKernel::Cauchy(2.0))
        );
    }
}
