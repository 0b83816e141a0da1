//! Integrating one scan: OctoMap's `insertPointCloud` semantics with a
//! faster layout.
//!
//! Per point, the voxels on the ray from the origin to the point (endpoint
//! excluded) are free and the endpoint's voxel is occupied; a point farther
//! than the max range adds the free voxels of the ray truncated at the max
//! range and no occupied voxel. A voxel in both sets counts as occupied, and
//! each voxel is updated at most once per scan.
//!
//! The two key sets are bit masks per 8x8x8 block (one hash look-up per
//! block a ray enters, a bit-or per voxel), so de-duplication is free. Rays
//! are cast on several threads, each into its own masks; the masks are then
//! or-ed together (order-independent, so the result is deterministic) and
//! applied block by block.

use crate::occupancy::block::{BLOCK_EDGE, BlockKey, BuildKeyHasher, block_key, voxel_index};
use crate::occupancy::key::{KeyConverter, VoxelKey};
use crate::occupancy::map::OccupancyMap;
use crate::occupancy::ray::{RayError, RayWalk};
use std::collections::HashMap;

/// The free and occupied voxels of one scan within one block.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BlockMasks {
    /// The block.
    pub block: BlockKey,
    /// Voxels some ray passed through.
    pub free: [u64; 8],
    /// Voxels some ray ended in.
    pub occupied: [u64; 8],
}

/// One scan's key sets, as masks per block.
#[derive(Clone, Debug, Default)]
pub struct ScanKeySets {
    index: HashMap<BlockKey, u32, BuildKeyHasher>,
    entries: Vec<BlockMasks>,
    last: Option<(BlockKey, u32)>,
    /// Points skipped because an end of their ray left the key span.
    pub out_of_bounds: u64,
}

impl ScanKeySets {
    /// Empties the sets, keeping their allocations.
    pub fn clear(&mut self) {
        self.index.clear();
        self.entries.clear();
        self.last = None;
        self.out_of_bounds = 0;
    }

    /// The index of block `bk`'s masks, added empty if new.
    #[inline]
    fn entry_index(&mut self, bk: BlockKey) -> usize {
        let i = match self.last {
            Some((k, i)) if k == bk => i,
            _ => {
                let next = self.entries.len() as u32;
                let i = *self.index.entry(bk).or_insert(next);
                if i == next {
                    self.entries.push(BlockMasks {
                        block: bk,
                        free: [0; 8],
                        occupied: [0; 8],
                    });
                }
                self.last = Some((bk, i));
                i
            }
        };
        i as usize
    }

    #[inline]
    fn entry(&mut self, bk: BlockKey) -> &mut BlockMasks {
        let i = self.entry_index(bk);
        &mut self.entries[i]
    }

    /// Marks the voxels of the ray from `origin` to `end` (endpoint
    /// excluded) free: the same walk as [`for_each_ray_key`], with the
    /// block found again only when the walk crosses into another block and
    /// the bit index stepped in place otherwise.
    #[inline]
    pub fn mark_ray_free(
        &mut self,
        conv: &KeyConverter,
        origin: [f32; 3],
        end: [f32; 3],
    ) -> Result<(), RayError> {
        let (Some(key_origin), Some(key_end)) = (conv.key(origin), conv.key(end)) else {
            return Err(RayError::OutOfBounds);
        };
        if key_origin == key_end {
            return Ok(());
        }
        let walk = RayWalk::new(conv, origin, end, key_origin);
        let mut current = key_origin.0;
        let mut block = self.entry_index(block_key(key_origin));
        let mut bit = voxel_index(key_origin);
        self.entries[block].free[bit >> 6] |= 1 << (bit & 63);
        let RayWalk {
            step,
            mut t_max,
            t_delta,
            length,
        } = walk;
        // Index strides of one voxel step per axis within a block.
        const STRIDE: [isize; 3] = [1, BLOCK_EDGE as isize, (BLOCK_EDGE * BLOCK_EDGE) as isize];
        let edge_mask = (BLOCK_EDGE - 1) as u16;
        loop {
            // OctoMap's choice (x if tx < ty, else y; that one if below tz,
            // else z) as selects, not branches: the axis order of a ray is
            // unpredictable, and mispredictions dominated the walk.
            let first = usize::from(t_max[0] >= t_max[1]);
            let dim = if t_max[first] < t_max[2] { first } else { 2 };
            current[dim] = (i32::from(current[dim]) + step[dim]) as u16;
            t_max[dim] += t_delta[dim];
            if current == key_end.0 {
                return Ok(());
            }
            if t_max[0].min(t_max[1]).min(t_max[2]) > length {
                return Ok(());
            }
            let low = current[dim] & edge_mask;
            let crossed = if step[dim] > 0 {
                low == 0
            } else {
                low == edge_mask
            };
            if crossed {
                let key = VoxelKey(current);
                block = self.entry_index(block_key(key));
                bit = voxel_index(key);
            } else {
                bit = (bit as isize + step[dim] as isize * STRIDE[dim]) as usize;
            }
            self.entries[block].free[bit >> 6] |= 1 << (bit & 63);
        }
    }

    /// Adds a voxel to the free set.
    #[inline]
    pub fn mark_free(&mut self, key: VoxelKey) {
        let i = voxel_index(key);
        self.entry(block_key(key)).free[i >> 6] |= 1 << (i & 63);
    }

    /// Adds a voxel to the occupied set.
    #[inline]
    pub fn mark_occupied(&mut self, key: VoxelKey) {
        let i = voxel_index(key);
        self.entry(block_key(key)).occupied[i >> 6] |= 1 << (i & 63);
    }

    /// Adds one measurement, as OctoMap's `computeUpdate` does for a point
    /// (no bounding box): `max_range` `None` or negative means unlimited.
    #[inline]
    pub fn add_point(
        &mut self,
        conv: &KeyConverter,
        origin: [f32; 3],
        point: [f32; 3],
        max_range: Option<f64>,
    ) {
        let d = [
            point[0] - origin[0],
            point[1] - origin[1],
            point[2] - origin[2],
        ];
        let norm = f64::from(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        match max_range {
            Some(r) if r >= 0.0 && norm > r => {
                // Truncated: free voxels only, up to origin + dir * range
                // (OctoMap's f32 normalisation).
                let len = norm as f32;
                let r = r as f32;
                let end = [
                    origin[0] + d[0] / len * r,
                    origin[1] + d[1] / len * r,
                    origin[2] + d[2] / len * r,
                ];
                if self.mark_ray_free(conv, origin, end).is_err() {
                    self.out_of_bounds += 1;
                }
            }
            _ => {
                let ray_ok = self.mark_ray_free(conv, origin, point).is_ok();
                let end = conv.key(point);
                if let Some(k) = end {
                    self.mark_occupied(k);
                }
                if !ray_ok || end.is_none() {
                    self.out_of_bounds += 1;
                }
            }
        }
    }

    /// Or-s `other` into these sets.
    pub fn merge(&mut self, other: &ScanKeySets) {
        for e in &other.entries {
            let m = self.entry(e.block);
            for w in 0..8 {
                m.free[w] |= e.free[w];
                m.occupied[w] |= e.occupied[w];
            }
        }
        self.out_of_bounds += other.out_of_bounds;
    }

    /// The masks, per block, in first-touched order.
    pub fn blocks(&self) -> &[BlockMasks] {
        &self.entries
    }

    /// (free, occupied) voxel counts after "occupied wins".
    pub fn counts(&self) -> (u64, u64) {
        let mut free = 0u64;
        let mut occ = 0u64;
        for e in &self.entries {
            for w in 0..8 {
                free += u64::from((e.free[w] & !e.occupied[w]).count_ones());
                occ += u64::from(e.occupied[w].count_ones());
            }
        }
        (free, occ)
    }
}

/// What one scan did to the map.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct ScanStats {
    /// Points given.
    pub points: u64,
    /// Voxels updated as free.
    pub free_updates: u64,
    /// Voxels updated as occupied.
    pub occupied_updates: u64,
    /// Points (fully or partly) skipped for leaving the key span.
    pub out_of_bounds: u64,
}

/// Inserts scans into a map, casting rays on `threads` threads.
#[derive(Debug)]
pub struct ScanIntegrator {
    parts: Vec<ScanKeySets>,
}

/// Below this many points per thread a scan is cast on one thread (thread
/// start-up would cost more than it saves).
const MIN_POINTS_PER_THREAD: usize = 256;

impl ScanIntegrator {
    /// An integrator using `threads` threads (at least 1).
    pub fn new(threads: usize) -> ScanIntegrator {
        ScanIntegrator {
            parts: (0..threads.max(1))
                .map(|_| ScanKeySets::default())
                .collect(),
        }
    }

    /// Threads used for ray casting.
    pub fn threads(&self) -> usize {
        self.parts.len()
    }

    /// Inserts one scan of world-frame `points` seen from `origin`, as
    /// OctoMap's `insertPointCloud(scan, origin, max_range)` (`None`: no
    /// limit). Gives the same map whatever the thread count.
    pub fn insert(
        &mut self,
        map: &mut OccupancyMap,
        origin: [f32; 3],
        points: &[[f32; 3]],
        max_range: Option<f64>,
    ) -> ScanStats {
        let conv = *map.converter();
        let threads = self
            .parts
            .len()
            .min(points.len() / MIN_POINTS_PER_THREAD)
            .max(1);
        let chunk = points.len().div_ceil(threads).max(1);
        let cast = |sets: &mut ScanKeySets, pts: &[[f32; 3]]| {
            sets.clear();
            for &p in pts {
                sets.add_point(&conv, origin, p, max_range);
            }
        };
        if threads == 1 {
            cast(&mut self.parts[0], points);
        } else {
            let (first, rest) = self.parts.split_at_mut(1);
            let rest = &mut rest[..threads - 1];
            // Parts that get no chunk must not merge a previous scan's sets.
            rest.iter_mut().for_each(ScanKeySets::clear);
            let mut chunks = points.chunks(chunk);
            let head = chunks.next().unwrap_or(&[]);
            std::thread::scope(|s| {
                for (sets, pts) in rest.iter_mut().zip(chunks) {
                    s.spawn(move || cast(sets, pts));
                }
                cast(&mut first[0], head);
            });
            for other in rest.iter() {
                first[0].merge(other);
            }
        }
        let sets = &self.parts[0];
        let (free, occ) = sets.counts();
        for e in sets.blocks() {
            map.apply_masks(e.block, &e.free, &e.occupied);
        }
        ScanStats {
            points: points.len() as u64,
            free_updates: free,
            occupied_updates: occ,
            out_of_bounds: sets.out_of_bounds,
        }
    }
}

impl OccupancyMap {
    /// Inserts one scan on the calling thread (see [`ScanIntegrator::insert`]).
    pub fn insert_point_cloud(
        &mut self,
        origin: [f32; 3],
        points: &[[f32; 3]],
        max_range: Option<f64>,
    ) -> ScanStats {
        ScanIntegrator::new(1).insert(self, origin, points, max_range)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::occupancy::sensor_model::SensorModel;

    fn map() -> OccupancyMap {
        OccupancyMap::new(0.1, SensorModel::default()).unwrap()
    }

    #[test]
    fn each_voxel_is_updated_once_per_scan_and_occupied_wins() {
        let mut m = map();
        let o = [0.05, 0.05, 0.05];
        // Three rays along +x through the same voxels; one ends at x=0.25
        // (voxel 2), which the other two pass through.
        let pts = [[0.45, 0.05, 0.05], [0.46, 0.06, 0.05], [0.25, 0.05, 0.05]];
        let s = m.insert_point_cloud(o, &pts, None);
        let model = *m.model();
        let k = |x: u16| VoxelKey([32768 + x, 32768, 32768]);
        assert_eq!(m.value(k(0)), Some(model.miss), "one miss, not three");
        assert_eq!(m.value(k(1)), Some(model.miss));
        assert_eq!(m.value(k(2)), Some(model.hit), "occupied wins over free");
        assert_eq!(m.value(k(3)), Some(model.miss));
        assert_eq!(m.value(k(4)), Some(model.hit), "two endpoints, one hit");
        assert_eq!((s.free_updates, s.occupied_updates), (3, 2));
        // A second scan adds one more update each.
        m.insert_point_cloud(o, &pts, None);
        assert_eq!(m.value(k(0)), Some(model.miss + model.miss));
        assert_eq!(m.value(k(4)), Some(model.hit + model.hit));
    }

    #[test]
    fn max_range_truncates_to_free_cells_only() {
        let mut m = map();
        let o = [0.05, 0.05, 0.05];
        let s = m.insert_point_cloud(o, &[[2.05, 0.05, 0.05]], Some(0.5));
        assert_eq!(s.occupied_updates, 0);
        // Truncated end at x = 0.55 (voxel 5): voxels 0..=4 free, 5 unknown.
        for x in 0..5 {
            assert_eq!(m.occupied(VoxelKey([32768 + x, 32768, 32768])), Some(false));
        }
        assert_eq!(m.value(VoxelKey([32773, 32768, 32768])), None);
        assert_eq!(m.value(VoxelKey([32788, 32768, 32768])), None);
    }

    #[test]
    fn the_block_stepping_walk_marks_exactly_the_reference_walk() {
        let conv = KeyConverter::new(0.1);
        // Deterministic pseudo-random rays, many crossing block borders in
        // both directions, some starting on voxel boundaries.
        let mut x = 0x2545_f491_4f6c_dd1du64;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 40) as f32 / (1u64 << 24) as f32 * 8.0 - 4.0
        };
        for i in 0..2000 {
            let o = if i % 5 == 0 {
                [0.8, -0.4, 0.0]
            } else {
                [next(), next(), next()]
            };
            let e = [next(), next(), next()];
            let mut fast = ScanKeySets::default();
            let mut slow = ScanKeySets::default();
            fast.mark_ray_free(&conv, o, e).unwrap();
            crate::occupancy::ray::for_each_ray_key(&conv, o, e, |k| slow.mark_free(k)).unwrap();
            let mut a = fast.blocks().to_vec();
            let mut b = slow.blocks().to_vec();
            a.sort_unstable_by_key(|m| m.block);
            b.sort_unstable_by_key(|m| m.block);
            assert_eq!(a, b, "ray {o:?} -> {e:?}");
        }
    }

    #[test]
    fn thread_count_does_not_change_the_map() {
        let pts: Vec<[f32; 3]> = (0..2000)
            .map(|i| {
                let a = i as f32 * 0.0031;
                [3.0 * a.cos(), 3.0 * a.sin(), 0.3 * (i % 7) as f32 - 1.0]
            })
            .collect();
        let o = [0.01, -0.02, 0.3];
        let leaves = |m: &OccupancyMap| {
            let mut v: Vec<_> = m.leaves().map(|l| (l.key, l.value.to_bits())).collect();
            v.sort_unstable();
            v
        };
        let mut one = map();
        let mut single = ScanIntegrator::new(1);
        let s1 = single.insert(&mut one, o, &pts, Some(2.5));
        single.insert(&mut one, o, &pts[..700], Some(2.5));
        let a = leaves(&one);
        assert!(a.len() > 1000);
        for threads in [2, 3, 7] {
            // Two scans: the second, smaller one uses fewer threads, and the
            // idle parts must not replay the first scan's sets.
            let mut m = map();
            let mut integrator = ScanIntegrator::new(threads);
            assert_eq!(integrator.insert(&mut m, o, &pts, Some(2.5)), s1);
            integrator.insert(&mut m, o, &pts[..700], Some(2.5));
            assert_eq!(leaves(&m), a, "{threads} threads");
        }
    }
}
