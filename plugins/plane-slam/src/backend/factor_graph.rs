//! A factor graph: the factors over [`Values`], and its total robust error.

use crate::backend::factor::{Factor, Values, VarKey};

/// The factors of a problem (values are kept apart, so one graph can be
/// solved from several starting points).
#[derive(Clone, Debug, Default)]
pub struct FactorGraph {
    /// All factors.
    pub factors: Vec<Factor>,
}

impl FactorGraph {
    /// Adds a factor.
    pub fn add(&mut self, factor: Factor) {
        self.factors.push(factor);
    }

    /// Sum of the factors' robust losses at `values`.
    pub fn error(&self, values: &Values) -> f64 {
        self.factors.iter().map(|f| f.error(values)).sum()
    }

    /// The first variable of `values` that no factor touches, if any (such a
    /// variable makes the normal equations singular).
    pub fn unconstrained(&self, values: &Values) -> Option<VarKey> {
        let mut seen_pose = vec![false; values.poses.len()];
        let mut seen_plane = vec![false; values.planes.len()];
        for f in &self.factors {
            for k in f.keys() {
                match k {
                    VarKey::Pose(i) if i < seen_pose.len() => seen_pose[i] = true,
                    VarKey::Plane(j) if j < seen_plane.len() => seen_plane[j] = true,
                    _ => {}
                }
            }
        }
        seen_pose
            .iter()
            .position(|s| !s)
            .map(VarKey::Pose)
            .or_else(|| seen_plane.iter().position(|s| !s).map(VarKey::Plane))
    }

    /// The first factor that refers to a variable missing from `values`.
    pub fn dangling(&self, values: &Values) -> Option<usize> {
        self.factors.iter().position(|f| {
            f.keys().iter().any(|k| match *k {
                VarKey::Pose(i) => i >= values.poses.len(),
                VarKey::Plane(j) => j >= values.planes.len(),
            })
        })
    }
}
