//! The local submap the planes are extracted from, behind a small trait:
//! the voxel point set here (the default) or the mapper library's
//! occupancy octree ([`crate::frontend::octree_local_map::OctreeLocalMap`]).

use nalgebra::{Isometry3, Point3};
use std::collections::HashMap;

/// A map that accumulates range scans and yields surface points.
pub trait LocalMap {
    /// Inserts the points of one scan, given in the sensor frame, with the
    /// sensor pose `map_from_sensor` (T_map<-sensor).
    fn insert_scan(&mut self, map_from_sensor: &Isometry3<f64>, points: &[Point3<f64>]);
    /// The surface points accumulated so far, in the map frame.
    fn surface_points(&self) -> Vec<Point3<f64>>;
    /// Forgets everything (the next submap starts empty).
    fn clear(&mut self);
}

/// A voxel-downsampled point set: one point per occupied voxel (the mean of
/// the points that fell in it), so dense close-range returns do not outvote
/// distant walls in RANSAC.
#[derive(Clone, Debug)]
pub struct VoxelPointMap {
    voxel: f64,
    min_hits: u32,
    cells: HashMap<(i64, i64, i64), ([f64; 3], u32)>,
}

impl VoxelPointMap {
    /// A map with voxels of `voxel` metres keeping voxels hit at least
    /// `min_hits` times.
    pub fn new(voxel: f64, min_hits: u32) -> VoxelPointMap {
        VoxelPointMap {
            voxel,
            min_hits: min_hits.max(1),
            cells: HashMap::new(),
        }
    }

    /// Occupied voxels.
    pub fn len(&self) -> usize {
        self.cells.len()
    }

    /// Whether nothing was inserted.
    pub fn is_empty(&self) -> bool {
        self.cells.is_empty()
    }
}

impl LocalMap for VoxelPointMap {
    fn insert_scan(&mut self, map_from_sensor: &Isometry3<f64>, points: &[Point3<f64>]) {
        for p in points {
            let q = map_from_sensor * p;
            if !(q.x.is_finite() && q.y.is_finite() && q.z.is_finite()) {
                continue;
            }
            let key = (
                (q.x / self.voxel).floor() as i64,
                (q.y / self.voxel).floor() as i64,
                (q.z / self.voxel).floor() as i64,
            );
            let cell = self.cells.entry(key).or_insert(([0.0; 3], 0));
            cell.0[0] += q.x;
            cell.0[1] += q.y;
            cell.0[2] += q.z;
            cell.1 += 1;
        }
    }

    fn surface_points(&self) -> Vec<Point3<f64>> {
        let mut keys: Vec<_> = self
            .cells
            .iter()
            .filter(|(_, (_, n))| *n >= self.min_hits)
            .collect();
        // Deterministic order, so seeded RANSAC gives the same planes.
        keys.sort_by_key(|(k, _)| **k);
        keys.into_iter()
            .map(|(_, (s, n))| {
                let n = f64::from(*n);
                Point3::new(s[0] / n, s[1] / n, s[2] / n)
            })
            .collect()
    }

    fn clear(&mut self) {
        self.cells.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Translation3;

    #[test]
    fn scans_are_transformed_and_downsampled_per_voxel() {
        let mut map = VoxelPointMap::new(0.1, 1);
        let pts: Vec<Point3<f64>> = (0..100)
            .map(|i| Point3::new(1.0 + 0.001 * i as f64, 0.05, 0.05))
            .collect();
        map.insert_scan(&Isometry3::identity(), &pts);
        assert_eq!(map.len(), 1, "100 points in one voxel");
        map.insert_scan(&Translation3::new(0.0, 2.0, 0.0).into(), &pts[..1]);
        let out = map.surface_points();
        assert_eq!(out.len(), 2);
        assert!(out.iter().any(|p| (p.y - 2.05).abs() < 1e-12));
        assert!(out.iter().any(|p| (p.x - 1.0495).abs() < 1e-9));
        let mut strict = VoxelPointMap::new(0.1, 2);
        strict.insert_scan(&Isometry3::identity(), &pts[..1]);
        assert!(
            strict.surface_points().is_empty(),
            "single hits are dropped"
        );
        map.clear();
        assert!(map.is_empty());
    }
}
