//! Queries on a map: ray casting to the first occupied voxel, and the
//! leaves within an axis-aligned box.

use crate::occupancy::block::{BLOCK_BITS, voxel_index};
use crate::occupancy::key::{TREE_DEPTH, VoxelKey};
use crate::occupancy::map::{Leaf, OccupancyMap};

/// Where a cast ray stopped.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RayHit {
    /// It reached an occupied voxel: its key and the distance to the
    /// voxel's entry face along the ray (0 if the origin's voxel is occupied).
    Occupied {
        /// The occupied voxel.
        key: VoxelKey,
        /// Metres from the origin.
        distance: f64,
    },
    /// It reached an unknown voxel (only without `ignore_unknown`).
    Unknown {
        /// The unknown voxel.
        key: VoxelKey,
    },
    /// Nothing occupied within the range.
    MaxRange,
    /// The origin is outside the map's span, or the direction is zero.
    Invalid,
}

impl OccupancyMap {
    /// Walks from `origin` along `direction` (any length, not zero) through
    /// the voxels, as OctoMap's `castRay`: stops at the first occupied
    /// voxel, at an unknown one unless `ignore_unknown`, or after
    /// `max_range` metres (`None`: until the span's edge).
    pub fn cast_ray(
        &self,
        origin: [f32; 3],
        direction: [f32; 3],
        max_range: Option<f64>,
        ignore_unknown: bool,
    ) -> RayHit {
        let conv = self.converter();
        let Some(start) = conv.key(origin) else {
            return RayHit::Invalid;
        };
        let n = direction
            .iter()
            .map(|d| f64::from(*d).powi(2))
            .sum::<f64>()
            .sqrt();
        if !(n > 0.0 && n.is_finite()) {
            return RayHit::Invalid;
        }
        let dir = direction.map(|d| f64::from(d) / n);
        let res = conv.resolution();
        let mut key = start.0;
        let mut step = [0i32; 3];
        let mut t_max = [f64::INFINITY; 3];
        let mut t_delta = [f64::INFINITY; 3];
        for i in 0..3 {
            if dir[i] != 0.0 {
                step[i] = if dir[i] > 0.0 { 1 } else { -1 };
                let border = conv.axis_coord(key[i]) + f64::from(step[i]) * res * 0.5;
                t_max[i] = (border - f64::from(origin[i])) / dir[i];
                t_delta[i] = res / dir[i].abs();
            }
        }
        let limit = max_range.unwrap_or(f64::INFINITY);
        let mut t = 0.0;
        loop {
            match self.value(VoxelKey(key)) {
                Some(v) if self.is_occupied_value(v) => {
                    return RayHit::Occupied {
                        key: VoxelKey(key),
                        distance: t,
                    };
                }
                None if !ignore_unknown => return RayHit::Unknown { key: VoxelKey(key) },
                _ => {}
            }
            let dim = (0..3)
                .min_by(|&a, &b| t_max[a].total_cmp(&t_max[b]))
                .unwrap_or(0);
            t = t_max[dim];
            if t > limit {
                return RayHit::MaxRange;
            }
            let next = i32::from(key[dim]) + step[dim];
            if !(0..1 << TREE_DEPTH).contains(&next) {
                return RayHit::MaxRange;
            }
            key[dim] = next as u16;
            t_max[dim] += t_delta[dim];
        }
    }

    /// Every leaf intersecting the box `[min, max]` (metres, inclusive of
    /// the voxels the corners fall in): dense voxels as depth-16 leaves,
    /// coarse leaves whole. Empty if a corner is outside the span.
    pub fn leaves_in_box(&self, min: [f32; 3], max: [f32; 3]) -> Vec<Leaf> {
        let conv = self.converter();
        let (Some(lo), Some(hi)) = (conv.key(min), conv.key(max)) else {
            return Vec::new();
        };
        let (lo, hi) = (lo.0, hi.0);
        let inside = |k: [u16; 3], edge: u32| {
            (0..3).all(|i| {
                let a = u32::from(k[i]);
                a <= u32::from(hi[i]) && a + edge > u32::from(lo[i])
            })
        };
        let mut out = Vec::new();
        for (bk, b) in self.blocks() {
            let base = crate::occupancy::map::prefix_key(bk, TREE_DEPTH - BLOCK_BITS).0;
            if !inside(base, 1 << BLOCK_BITS) {
                continue;
            }
            let range = |i: usize| {
                let a = lo[i].max(base[i]);
                let z = hi[i].min(base[i] + (1 << BLOCK_BITS) - 1);
                a..=z
            };
            for z in range(2) {
                for y in range(1) {
                    for x in range(0) {
                        let key = VoxelKey([x, y, z]);
                        let value = b.values[voxel_index(key)];
                        if !value.is_nan() {
                            out.push(Leaf {
                                key,
                                depth: TREE_DEPTH,
                                value,
                            });
                        }
                    }
                }
            }
        }
        for (depth, p, value) in self.coarse_leaves() {
            let key = crate::occupancy::map::prefix_key(p, depth);
            if inside(key.0, 1 << (TREE_DEPTH - depth)) {
                out.push(Leaf { key, depth, value });
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::occupancy::sensor_model::SensorModel;

    fn k(x: i32, y: i32, z: i32) -> VoxelKey {
        VoxelKey([(x + 32768) as u16, (y + 32768) as u16, (z + 32768) as u16])
    }

    #[test]
    fn rays_stop_at_the_first_occupied_voxel() {
        let mut m = OccupancyMap::new(0.1, SensorModel::default()).unwrap();
        m.insert_point_cloud([0.05; 3], &[[1.05, 0.05, 0.05]], None);
        match m.cast_ray([0.05; 3], [1.0, 0.0, 0.0], None, false) {
            RayHit::Occupied { key, distance } => {
                assert_eq!(key, k(10, 0, 0));
                assert!((distance - 0.95).abs() < 1e-6, "{distance}");
            }
            other => panic!("expected a hit, got {other:?}"),
        }
        assert_eq!(
            m.cast_ray([0.05; 3], [1.0, 0.0, 0.0], Some(0.5), false),
            RayHit::MaxRange
        );
        assert_eq!(
            m.cast_ray([0.05; 3], [0.0, 1.0, 0.0], None, false),
            RayHit::Unknown { key: k(0, 1, 0) }
        );
        assert_eq!(
            m.cast_ray([0.05; 3], [0.0, 1.0, 0.0], Some(3.0), true),
            RayHit::MaxRange
        );
        assert_eq!(m.cast_ray([0.05; 3], [0.0; 3], None, true), RayHit::Invalid);
    }

    #[test]
    fn box_query_returns_exactly_the_leaves_inside() {
        let mut m = OccupancyMap::new(0.1, SensorModel::default()).unwrap();
        m.insert_point_cloud([0.05; 3], &[[1.05, 0.05, 0.05]], None);
        let mut got: Vec<i32> = m
            .leaves_in_box([0.25, 0.0, 0.0], [0.65, 0.09, 0.09])
            .iter()
            .map(|l| i32::from(l.key.0[0]) - 32768)
            .collect();
        got.sort_unstable();
        assert_eq!(got, vec![2, 3, 4, 5, 6]);
        // Pruned leaves come back whole.
        let mut p = OccupancyMap::new(0.1, SensorModel::default()).unwrap();
        for i in 0..512u16 {
            p.update_voxel(
                VoxelKey([32768 + (i & 7), 32768 + ((i >> 3) & 7), 32768 + (i >> 6)]),
                true,
            );
        }
        p.prune();
        let leaves = p.leaves_in_box([0.35; 3], [0.36; 3]);
        assert_eq!(leaves.len(), 1);
        assert_eq!(leaves[0].depth, 13);
    }
}
