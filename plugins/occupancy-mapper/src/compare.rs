//! Comparing two maps built from the same poses (e.g. radar depth against
//! LiDAR depth): voxel precision, recall and F-score of the occupied voxels,
//! and their Chamfer distance.

use crate::export::occupied_centres;
use crate::key::VoxelKey;
use crate::map::OccupancyMap;
use std::collections::{HashMap, HashSet};
use std::fmt;

/// Why two maps cannot be compared.
#[derive(Clone, Debug, PartialEq)]
pub enum CompareError {
    /// Their resolutions differ.
    ResolutionMismatch(f64, f64),
}

impl fmt::Display for CompareError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CompareError::ResolutionMismatch(a, b) => {
                write!(f, "maps have different resolutions ({a} m vs {b} m)")
            }
        }
    }
}

impl std::error::Error for CompareError {}

/// How a candidate map's occupied voxels agree with a reference map's.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MapComparison {
    /// Occupied voxels in the reference.
    pub reference_occupied: usize,
    /// Occupied voxels in the candidate.
    pub candidate_occupied: usize,
    /// Occupied in both.
    pub true_positives: usize,
    /// `true_positives / candidate_occupied` (NaN if none).
    pub precision: f64,
    /// `true_positives / reference_occupied` (NaN if none).
    pub recall: f64,
    /// Harmonic mean of precision and recall.
    pub f_score: f64,
    /// Mean distance from each candidate voxel centre to the nearest
    /// reference one, metres.
    pub candidate_to_reference_m: f64,
    /// Mean distance from each reference voxel centre to the nearest
    /// candidate one, metres.
    pub reference_to_candidate_m: f64,
    /// Chamfer distance: the mean of the two directions, metres.
    pub chamfer_m: f64,
}

/// Occupied voxels of a map, bucketed by 8x8x8 cell for nearest search.
struct VoxelIndex {
    buckets: HashMap<[i32; 3], Vec<[i32; 3]>>,
}

/// Cell edge of the search buckets, voxels.
const BUCKET: i32 = 8;
/// Nearest neighbours are searched up to this many buckets away; farther
/// counts as this far.
const MAX_RING: i32 = 32;

impl VoxelIndex {
    fn new(keys: &HashSet<VoxelKey>) -> VoxelIndex {
        let mut buckets: HashMap<[i32; 3], Vec<[i32; 3]>> = HashMap::new();
        for k in keys {
            let v = k.0.map(i32::from);
            buckets
                .entry(v.map(|a| a.div_euclid(BUCKET)))
                .or_default()
                .push(v);
        }
        VoxelIndex { buckets }
    }

    /// Distance in voxels from `q` to the nearest voxel of the index.
    fn nearest(&self, q: [i32; 3]) -> f64 {
        let b = q.map(|a| a.div_euclid(BUCKET));
        let mut best = i64::MAX;
        for r in 0..=MAX_RING {
            for dz in -r..=r {
                for dy in -r..=r {
                    for dx in -r..=r {
                        if dx.abs().max(dy.abs()).max(dz.abs()) != r {
                            continue;
                        }
                        let Some(vs) = self.buckets.get(&[b[0] + dx, b[1] + dy, b[2] + dz]) else {
                            continue;
                        };
                        for v in vs {
                            let d: i64 = (0..3).map(|i| i64::from(v[i] - q[i]).pow(2)).sum();
                            best = best.min(d);
                        }
                    }
                }
            }
            // Buckets beyond ring r are at least r * BUCKET + 1 voxels away.
            let bound = i64::from(r * BUCKET + 1);
            if best <= bound * bound {
                return (best as f64).sqrt();
            }
        }
        if best == i64::MAX {
            f64::from(MAX_RING * BUCKET)
        } else {
            (best as f64).sqrt()
        }
    }
}

fn occupied_keys(map: &OccupancyMap) -> HashSet<VoxelKey> {
    let conv = map.converter();
    occupied_centres(map)
        .iter()
        .filter_map(|c| conv.key(c.map(|x| x as f32)))
        .collect()
}

fn mean_nearest(from: &HashSet<VoxelKey>, to: &VoxelIndex, res: f64) -> f64 {
    if from.is_empty() || to.buckets.is_empty() {
        return f64::NAN;
    }
    let sum: f64 = from.iter().map(|k| to.nearest(k.0.map(i32::from))).sum();
    sum / from.len() as f64 * res
}

/// Compares `candidate` against `reference`.
pub fn compare_maps(
    reference: &OccupancyMap,
    candidate: &OccupancyMap,
) -> Result<MapComparison, CompareError> {
    if reference.resolution() != candidate.resolution() {
        return Err(CompareError::ResolutionMismatch(
            reference.resolution(),
            candidate.resolution(),
        ));
    }
    let r = occupied_keys(reference);
    let c = occupied_keys(candidate);
    let tp = c.intersection(&r).count();
    let ratio = |a: usize, b: usize| {
        if b == 0 {
            f64::NAN
        } else {
            a as f64 / b as f64
        }
    };
    let precision = ratio(tp, c.len());
    let recall = ratio(tp, r.len());
    let f_score = if precision + recall > 0.0 {
        2.0 * precision * recall / (precision + recall)
    } else {
        0.0
    };
    let res = reference.resolution();
    let c2r = mean_nearest(&c, &VoxelIndex::new(&r), res);
    let r2c = mean_nearest(&r, &VoxelIndex::new(&c), res);
    Ok(MapComparison {
        reference_occupied: r.len(),
        candidate_occupied: c.len(),
        true_positives: tp,
        precision,
        recall,
        f_score,
        candidate_to_reference_m: c2r,
        reference_to_candidate_m: r2c,
        chamfer_m: 0.5 * (c2r + r2c),
    })
}

/// A Markdown table with one row per named comparison.
pub fn markdown_table(rows: &[(String, MapComparison)]) -> String {
    let mut s = String::from(
        "| map | occupied voxels (map / reference) | precision | recall | F-score | Chamfer (m) | map->ref (m) | ref->map (m) |\n\
         |---|---|---|---|---|---|---|---|\n",
    );
    for (name, m) in rows {
        s.push_str(&format!(
            "| {name} | {} / {} | {:.4} | {:.4} | {:.4} | {:.3} | {:.3} | {:.3} |\n",
            m.candidate_occupied,
            m.reference_occupied,
            m.precision,
            m.recall,
            m.f_score,
            m.chamfer_m,
            m.candidate_to_reference_m,
            m.reference_to_candidate_m
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::SensorModel;

    fn with(keys: &[[u16; 3]]) -> OccupancyMap {
        let mut m = OccupancyMap::new(0.1, SensorModel::default()).unwrap();
        for &k in keys {
            m.update_voxel(VoxelKey(k), true);
        }
        m
    }

    #[test]
    fn scores_count_shared_voxels_and_distances() {
        let reference = with(&[
            [100, 100, 100],
            [101, 100, 100],
            [102, 100, 100],
            [103, 100, 100],
        ]);
        // Two right, one off by 3 voxels in y, one 20 voxels away.
        let candidate = with(&[
            [100, 100, 100],
            [101, 100, 100],
            [102, 103, 100],
            [123, 100, 100],
        ]);
        let m = compare_maps(&reference, &candidate).unwrap();
        assert_eq!(
            (m.true_positives, m.reference_occupied, m.candidate_occupied),
            (2, 4, 4)
        );
        assert!((m.precision - 0.5).abs() < 1e-12 && (m.recall - 0.5).abs() < 1e-12);
        assert!((m.f_score - 0.5).abs() < 1e-12);
        // cand -> ref: 0, 0, 3, 20 voxels; ref -> cand: 0, 0, 1, 2.
        assert!((m.candidate_to_reference_m - 0.1 * 23.0 / 4.0).abs() < 1e-9);
        let r2c = 0.1 * 3.0 / 4.0;
        assert!((m.reference_to_candidate_m - r2c).abs() < 1e-9);
        let same = compare_maps(&reference, &reference).unwrap();
        assert_eq!((same.f_score, same.chamfer_m), (1.0, 0.0));
        assert!(markdown_table(&[("x".into(), m)]).contains("| x | 4 / 4 | 0.5000 |"));
        let other = OccupancyMap::new(0.2, SensorModel::default()).unwrap();
        assert!(compare_maps(&reference, &other).is_err());
    }
}
