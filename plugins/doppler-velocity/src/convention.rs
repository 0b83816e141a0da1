//! The sign and scale of the Doppler channel.
//!
//! The estimator works with the **range rate** of each target: the rate of
//! change of its distance, negative when approaching. For a static target in
//! unit direction `u` seen from a sensor moving at `v` (sensor frame) it is
//! `-u . v` (REFERENCE.md section 6, thesis eq. 6.1). The built-in simulator
//! writes exactly this into the heat volume's Doppler channel, in m/s, so the
//! default convention is `sign = +1, scale = 1`. A recording that stores the
//! opposite sign (positive approaching) needs `doppler_sign = -1`; one that
//! stores mm/s (some ColoRadar runs store Doppler scaled by 1e-3) needs
//! `doppler_scale = 1e-3`. The convention is a parameter, never guessed.

use std::fmt;

/// How stored Doppler values map to range rate: `range_rate = sign * scale * stored`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DopplerConvention {
    sign: f64,
    scale: f64,
}

/// Why a convention was refused.
#[derive(Clone, Debug, PartialEq)]
pub enum ConventionError {
    /// The sign is neither +1 nor -1.
    BadSign(f64),
    /// The scale is not a finite positive number.
    BadScale(f64),
}

impl fmt::Display for ConventionError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ConventionError::BadSign(s) => write!(f, "doppler_sign must be +1 or -1, found {s}"),
            ConventionError::BadScale(s) => {
                write!(f, "doppler_scale must be finite and positive, found {s}")
            }
        }
    }
}

impl std::error::Error for ConventionError {}

impl Default for DopplerConvention {
    /// The simulator's convention: the stored value is the range rate, m/s.
    fn default() -> Self {
        DopplerConvention {
            sign: 1.0,
            scale: 1.0,
        }
    }
}

impl DopplerConvention {
    /// A convention from its sign (+1 or -1) and scale (stored units to m/s).
    pub fn new(sign: f64, scale: f64) -> Result<DopplerConvention, ConventionError> {
        if sign != 1.0 && sign != -1.0 {
            return Err(ConventionError::BadSign(sign));
        }
        if !(scale.is_finite() && scale > 0.0) {
            return Err(ConventionError::BadScale(scale));
        }
        Ok(DopplerConvention { sign, scale })
    }

    /// The range rate (m/s, negative approaching) of a stored Doppler value.
    #[inline]
    pub fn range_rate(&self, stored: f32) -> f64 {
        self.sign * self.scale * f64::from(stored)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn conventions_map_stored_values_and_refuse_bad_parameters() {
        assert_eq!(DopplerConvention::default().range_rate(-0.5), -0.5);
        let mm = DopplerConvention::new(-1.0, 1e-3).unwrap();
        assert!((mm.range_rate(250.0) + 0.25).abs() < 1e-12);
        assert_eq!(
            DopplerConvention::new(0.5, 1.0),
            Err(ConventionError::BadSign(0.5))
        );
        assert!(matches!(
            DopplerConvention::new(1.0, 0.0),
            Err(ConventionError::BadScale(_))
        ));
        assert!(DopplerConvention::new(1.0, f64::NAN).is_err());
    }
}
