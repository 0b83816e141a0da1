//! The log-odds sensor model: how much a hit or a miss changes a voxel, the
//! clamping bounds and the occupancy threshold, as OctoMap stores them (f32
//! log-odds computed in f64 from probabilities).

use std::fmt;

/// `log(p / (1 - p))` rounded to f32, as OctoMap's `logodds`.
pub fn logodds(p: f64) -> f32 {
    (p / (1.0 - p)).ln() as f32
}

/// Probability of a log-odds value, as OctoMap's `probability`.
pub fn probability(l: f32) -> f64 {
    1.0 - 1.0 / (1.0 + f64::from(l).exp())
}

/// A probability parameter that is not strictly between 0 and 1, or bounds
/// in the wrong order.
#[derive(Clone, Debug, PartialEq)]
pub enum SensorModelError {
    /// `name` = `value` is not in (0, 1).
    NotAProbability {
        /// Parameter name.
        name: &'static str,
        /// The rejected value.
        value: f64,
    },
    /// The ordering `clamp_min <= miss < 0.5 < hit <= clamp_max` (with the
    /// threshold between the clamps) is violated.
    Inconsistent(String),
}

impl fmt::Display for SensorModelError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SensorModelError::NotAProbability { name, value } => {
                write!(f, "`{name}` = {value} is not a probability in (0, 1)")
            }
            SensorModelError::Inconsistent(s) => write!(f, "inconsistent sensor model: {s}"),
        }
    }
}

impl std::error::Error for SensorModelError {}

/// Log-odds update parameters (OctoMap's `prob_hit_log`, `prob_miss_log`,
/// `clamping_thres_min/max`, `occ_prob_thres_log`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SensorModel {
    /// Added to a voxel on an endpoint (hit), log-odds.
    pub hit: f32,
    /// Added to a voxel a ray passes through (miss), log-odds (negative).
    pub miss: f32,
    /// Lower clamping bound, log-odds.
    pub clamp_min: f32,
    /// Upper clamping bound, log-odds.
    pub clamp_max: f32,
    /// A voxel is occupied when its log-odds is at least this.
    pub occupied_at: f32,
}

impl Default for SensorModel {
    /// OctoMap's defaults: hit 0.7, miss 0.4, clamps 0.1192 / 0.971,
    /// threshold 0.5.
    fn default() -> Self {
        SensorModel {
            hit: logodds(0.7),
            miss: logodds(0.4),
            clamp_min: logodds(0.1192),
            clamp_max: logodds(0.971),
            occupied_at: logodds(0.5),
        }
    }
}

impl SensorModel {
    /// A model from probabilities (hit, miss, clamp min, clamp max,
    /// occupancy threshold), checked.
    pub fn from_probabilities(
        hit: f64,
        miss: f64,
        clamp_min: f64,
        clamp_max: f64,
        threshold: f64,
    ) -> Result<SensorModel, SensorModelError> {
        for (name, value) in [
            ("prob_hit", hit),
            ("prob_miss", miss),
            ("clamp_min", clamp_min),
            ("clamp_max", clamp_max),
            ("occupancy_threshold", threshold),
        ] {
            if !(value > 0.0 && value < 1.0) {
                return Err(SensorModelError::NotAProbability { name, value });
            }
        }
        if !(hit > 0.5 && miss < 0.5) {
            return Err(SensorModelError::Inconsistent(format!(
                "need prob_hit > 0.5 > prob_miss, got {hit} and {miss}"
            )));
        }
        if !(clamp_min <= threshold && threshold <= clamp_max) {
            return Err(SensorModelError::Inconsistent(format!(
                "need clamp_min <= threshold <= clamp_max, got {clamp_min}, {threshold}, {clamp_max}"
            )));
        }
        Ok(SensorModel {
            hit: logodds(hit),
            miss: logodds(miss),
            clamp_min: logodds(clamp_min),
            clamp_max: logodds(clamp_max),
            occupied_at: logodds(threshold),
        })
    }

    /// The value of a voxel at `value` (NaN: unknown, i.e. OctoMap's new
    /// node at 0) after one hit or miss, clamped.
    #[inline]
    pub fn update(&self, value: f32, hit: bool) -> f32 {
        let base = if value.is_nan() { 0.0 } else { value };
        let v = base + if hit { self.hit } else { self.miss };
        // OctoMap: below min -> min, then above max -> max.
        if v < self.clamp_min {
            self.clamp_min
        } else if v > self.clamp_max {
            self.clamp_max
        } else {
            v
        }
    }

    /// Whether a known value is occupied.
    #[inline]
    pub fn is_occupied(&self, value: f32) -> bool {
        value >= self.occupied_at
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_match_octomap_1_9_7() {
        // Printed by OctoMap 1.9.7 (getProbHitLog() etc., %.9g).
        // Nine significant digits identify an f32 uniquely.
        let m = SensorModel::default();
        let close = |a: f32, b: f64| (f64::from(a) - b).abs() < 1e-8 * b.abs();
        assert!(close(m.hit, 0.847297847));
        assert!(close(m.miss, -0.405465096));
        assert!(close(m.clamp_min, -2.00002789));
        assert!(close(m.clamp_max, 3.51103067));
        assert_eq!(m.occupied_at, 0.0);
    }

    #[test]
    fn updates_clamp_at_both_bounds() {
        let m = SensorModel::default();
        let mut v = f32::NAN;
        for _ in 0..10 {
            v = m.update(v, true);
        }
        assert_eq!(v, m.clamp_max);
        assert_eq!(m.update(v, true), m.clamp_max);
        // One miss leaves the clamp exactly one miss below it.
        assert_eq!(m.update(m.clamp_max, false), m.clamp_max + m.miss);
        let mut v = f32::NAN;
        for _ in 0..20 {
            v = m.update(v, false);
        }
        assert_eq!(v, m.clamp_min);
        assert_eq!(m.update(f32::NAN, false), m.miss);
        assert!(m.is_occupied(m.update(f32::NAN, true)));
        assert!(!m.is_occupied(m.miss));
    }

    #[test]
    fn bad_probabilities_are_rejected() {
        assert!(matches!(
            SensorModel::from_probabilities(1.0, 0.4, 0.12, 0.97, 0.5),
            Err(SensorModelError::NotAProbability {
                name: "prob_hit",
                ..
            })
        ));
        assert!(SensorModel::from_probabilities(0.4, 0.7, 0.12, 0.97, 0.5).is_err());
        assert_eq!(
            SensorModel::from_probabilities(0.7, 0.4, 0.1192, 0.971, 0.5),
            Ok(SensorModel::default())
        );
    }
}
