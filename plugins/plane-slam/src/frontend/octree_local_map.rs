//! [`LocalMap`] on the mapper library's occupancy octree
//! (`radarflow-plugin-occupancy-mapper`, OctoMap-compatible log-odds): each
//! scan is ray-cast into it (free space along every ray, a hit at its end),
//! and the submap's point set is the centres of the voxels that end up
//! occupied. Unlike the voxel point set, a return that later rays pass
//! through (a transient: noise, a ghost, a moving object) loses its
//! occupancy, so it never reaches RANSAC.

use crate::frontend::local_map::LocalMap;
use nalgebra::{Isometry3, Point3};
use radarflow_kinds::occupancy::{MapError, OccupancyMap, SensorModel, VoxelKey};

/// The occupancy-octree submap.
#[derive(Clone, Debug)]
pub struct OctreeLocalMap {
    map: OccupancyMap,
    resolution: f64,
    model: SensorModel,
}

impl OctreeLocalMap {
    /// An empty octree of `resolution`-metre voxels with `model`'s log-odds
    /// updates (OctoMap's defaults: `SensorModel::default()`).
    pub fn new(resolution: f64, model: SensorModel) -> Result<OctreeLocalMap, MapError> {
        Ok(OctreeLocalMap {
            map: OccupancyMap::new(resolution, model)?,
            resolution,
            model,
        })
    }
}

impl LocalMap for OctreeLocalMap {
    fn insert_scan(&mut self, map_from_sensor: &Isometry3<f64>, points: &[Point3<f64>]) {
        let o = map_from_sensor.translation.vector;
        let world: Vec<[f32; 3]> = points
            .iter()
            .map(|p| map_from_sensor * p)
            .filter(|q| q.x.is_finite() && q.y.is_finite() && q.z.is_finite())
            .map(|q| [q.x as f32, q.y as f32, q.z as f32])
            .collect();
        // Points outside the octree's key range are counted and skipped by
        // the mapper.
        self.map
            .insert_point_cloud([o.x as f32, o.y as f32, o.z as f32], &world, None);
    }

    fn surface_points(&self) -> Vec<Point3<f64>> {
        let conv = self.map.converter();
        let mut keys: Vec<VoxelKey> = Vec::new();
        for leaf in self.map.leaves() {
            if !self.map.is_occupied_value(leaf.value) {
                continue;
            }
            // A pruned coarse leaf stands for all its voxels.
            let edge = leaf.edge_voxels();
            let [x0, y0, z0] = leaf.key.0;
            for dx in 0..edge {
                for dy in 0..edge {
                    for dz in 0..edge {
                        keys.push(VoxelKey([
                            x0.wrapping_add(dx as u16),
                            y0.wrapping_add(dy as u16),
                            z0.wrapping_add(dz as u16),
                        ]));
                    }
                }
            }
        }
        // Deterministic order, so seeded RANSAC gives the same planes.
        keys.sort_by_key(|k| k.0);
        keys.into_iter()
            .map(|k| {
                let c = conv.center(k);
                Point3::new(c[0], c[1], c[2])
            })
            .collect()
    }

    fn clear(&mut self) {
        // The parameters were accepted by `new`, so this cannot fail; keep
        // the old map if it somehow does.
        if let Ok(m) = OccupancyMap::new(self.resolution, self.model) {
            self.map = m;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Translation3;

    fn wall(x: f64) -> Vec<Point3<f64>> {
        (0..20)
            .flat_map(|i| {
                (0..20).map(move |j| Point3::new(x, -1.0 + 0.1 * i as f64, -1.0 + 0.1 * j as f64))
            })
            .collect()
    }

    #[test]
    fn occupied_voxel_centres_are_the_surface_and_later_rays_clear_transients() {
        let mut map = OctreeLocalMap::new(0.1, SensorModel::default()).unwrap();
        let at = Isometry3::from(Translation3::new(0.05, 0.05, 0.05));
        // A transient return at 1.5 m in front of a wall at 3 m: seen once,
        // then the sensor sees the wall through it three times.
        let transient = vec![Point3::new(1.5, 0.0, 0.0)];
        map.insert_scan(&at, &transient);
        assert_eq!(map.surface_points().len(), 1);
        for _ in 0..3 {
            map.insert_scan(&at, &wall(3.0));
        }
        let pts = map.surface_points();
        assert!(!pts.is_empty());
        // Every point is a voxel centre on the wall (x = 3.05 m in the map).
        assert!(
            pts.iter().all(|p| (p.x - 3.05).abs() < 0.051),
            "{:?}",
            &pts[..3]
        );
        assert!(
            pts.iter().all(|p| (p.x - 1.55).abs() > 0.06),
            "the transient was cleared"
        );
        map.clear();
        assert!(map.surface_points().is_empty());
        assert!(OctreeLocalMap::new(-1.0, SensorModel::default()).is_err());
    }
}
