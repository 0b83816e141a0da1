//! Comparing two maps built from the same poses (e.g. radar depth against
//! LiDAR depth): voxel precision, recall and F-score of the occupied voxels,
//! and their Chamfer distance.
//!
//! Both maps are read as their occupied leaves: single voxels and coarse
//! (pruned) leaves, cubes of `2^(16 - depth)` voxels per edge. Nothing is
//! expanded to count:
//!
//! - **Counts, precision, recall, F-score** are exact voxel counts whatever
//!   the leaves' sizes: a coarse leaf weighs as many voxels as it covers, and
//!   the voxels in both maps are found leaf against leaf (two octree cubes
//!   are disjoint or one holds the other), at most 16 hash look-ups a leaf.
//! - **Chamfer distance** is the mean over every occupied voxel of the
//!   distance from its centre to the nearest occupied voxel centre of the
//!   other map, exact (no distance cap). The other map is a k-d tree of its
//!   leaves as boxes, so a query costs about `log n` box distances however
//!   far the nearest voxel is. A leaf that lies inside the other map's
//!   occupied region adds zero without being expanded; the voxels of other
//!   leaves are each queried, at most [`CHAMFER_VOXEL_CAP`] per direction,
//!   beyond which the comparison fails with [`CompareError::ChamferTooLarge`]
//!   rather than run for hours (a map read from a hostile or foreign `.bt`
//!   file can hold a depth-1 leaf of 2^45 voxels).

use crate::block::BuildKeyHasher;
use crate::key::{TREE_DEPTH, VoxelKey};
use crate::map::{OccupancyMap, prefix};
use std::collections::HashSet;
use std::fmt;

/// Most voxels whose nearest distance one direction of the Chamfer distance
/// computes one by one (voxels of occupied leaves not inside the other map's
/// occupied region); about 10 s of queries.
pub const CHAMFER_VOXEL_CAP: u64 = 1 << 24;

/// Why two maps cannot be compared.
#[derive(Clone, Debug, PartialEq)]
pub enum CompareError {
    /// Their resolutions differ.
    ResolutionMismatch(f64, f64),
    /// The Chamfer distance would need more voxel queries than
    /// [`CHAMFER_VOXEL_CAP`]: coarse occupied leaves of `map` lie outside the
    /// other map's occupied region.
    ChamferTooLarge {
        /// `reference` or `candidate`.
        map: &'static str,
        /// Voxels that would need a nearest-neighbour query.
        voxels: u64,
        /// The cap.
        cap: u64,
    },
}

impl fmt::Display for CompareError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CompareError::ResolutionMismatch(a, b) => {
                write!(f, "maps have different resolutions ({a} m vs {b} m)")
            }
            CompareError::ChamferTooLarge { map, voxels, cap } => write!(
                f,
                "the Chamfer distance needs the nearest neighbour of {voxels} occupied voxels of \
                 the {map} map (coarse leaves outside the other map), more than the cap of {cap}"
            ),
        }
    }
}

impl std::error::Error for CompareError {}

/// How a candidate map's occupied voxels agree with a reference map's.
/// Counts are voxels at the finest resolution (a coarse leaf counts as all
/// the voxels it covers).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MapComparison {
    /// Occupied voxels in the reference.
    pub reference_occupied: u64,
    /// Occupied voxels in the candidate.
    pub candidate_occupied: u64,
    /// Occupied in both.
    pub true_positives: u64,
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

/// The occupied leaves of a map, with a look-up of which octree cubes they
/// are.
struct Occupied {
    /// `(depth, lowest key)` of every occupied leaf.
    leaves: Vec<(u32, VoxelKey)>,
    /// Voxels they cover.
    voxels: u64,
    /// Prefixes of the occupied leaves, by depth (0..=16).
    by_depth: Vec<HashSet<u64, BuildKeyHasher>>,
    /// The depths that hold any leaf, ascending.
    depths: Vec<u32>,
}

/// Voxels in a leaf at `depth`.
fn volume(depth: u32) -> u64 {
    1 << (3 * (TREE_DEPTH - depth))
}

impl Occupied {
    fn of(map: &OccupancyMap) -> Occupied {
        let mut by_depth: Vec<HashSet<u64, BuildKeyHasher>> =
            (0..=TREE_DEPTH).map(|_| HashSet::default()).collect();
        let mut leaves = Vec::new();
        let mut voxels = 0;
        for leaf in map.leaves() {
            if map.is_occupied_value(leaf.value) {
                leaves.push((leaf.depth, leaf.key));
                voxels += volume(leaf.depth);
                by_depth[leaf.depth as usize].insert(prefix(leaf.key, leaf.depth));
            }
        }
        let depths = (0..=TREE_DEPTH)
            .filter(|&d| !by_depth[d as usize].is_empty())
            .collect();
        Occupied {
            leaves,
            voxels,
            by_depth,
            depths,
        }
    }

    /// Whether one of these leaves, at a depth of at most `max_depth`,
    /// contains the cube at `depth` with lowest voxel `key`.
    fn contains(&self, key: VoxelKey, max_depth: u32) -> bool {
        self.depths
            .iter()
            .take_while(|&&d| d <= max_depth)
            .any(|&d| self.by_depth[d as usize].contains(&prefix(key, d)))
    }

    /// Voxels of `self` that are also in `other`: every overlap of two
    /// octree cubes is the smaller one, counted once from its side.
    fn shared_voxels(&self, other: &Occupied) -> u64 {
        let inside = |a: &Occupied, b: &Occupied, strict: bool| -> u64 {
            a.leaves
                .iter()
                .filter(|&&(d, k)| {
                    let max = if strict { d.checked_sub(1) } else { Some(d) };
                    max.is_some_and(|m| b.contains(k, m))
                })
                .map(|&(d, _)| volume(d))
                .sum()
        };
        inside(self, other, false) + inside(other, self, true)
    }
}

/// An axis-aligned box of voxel indices, both ends included.
#[derive(Clone, Copy, Debug)]
struct VoxelBox {
    lo: [i32; 3],
    hi: [i32; 3],
}

impl VoxelBox {
    fn of_leaf(depth: u32, key: VoxelKey) -> VoxelBox {
        let lo = key.0.map(i32::from);
        let edge = 1i32 << (TREE_DEPTH - depth);
        VoxelBox {
            lo,
            hi: lo.map(|a| a + edge - 1),
        }
    }

    fn union(self, o: VoxelBox) -> VoxelBox {
        VoxelBox {
            lo: [0, 1, 2].map(|i| self.lo[i].min(o.lo[i])),
            hi: [0, 1, 2].map(|i| self.hi[i].max(o.hi[i])),
        }
    }

    /// Squared distance, in voxels, from voxel `q` to the nearest voxel of
    /// the box (voxel centres are one voxel apart: index differences).
    fn dist2(&self, q: [i32; 3]) -> i64 {
        (0..3)
            .map(|i| {
                let d = i64::from((self.lo[i] - q[i]).max(q[i] - self.hi[i]).max(0));
                d * d
            })
            .sum()
    }
}

/// Boxes per k-d tree leaf.
const TREE_LEAF: usize = 8;

/// A node of [`BoxTree`]: the bounding box of `boxes[start..end]`, and its
/// two halves unless it is a leaf.
struct TreeNode {
    bounds: VoxelBox,
    start: u32,
    end: u32,
    children: Option<(u32, u32)>,
}

/// A static k-d tree of boxes (the occupied leaves of a map) for exact
/// nearest-voxel distances: a query descends to the nearer half first and
/// skips every node whose bounding box is no nearer than the best found.
struct BoxTree {
    boxes: Vec<VoxelBox>,
    nodes: Vec<TreeNode>,
}

impl BoxTree {
    fn new(occupied: &Occupied) -> BoxTree {
        let mut t = BoxTree {
            boxes: occupied
                .leaves
                .iter()
                .map(|&(d, k)| VoxelBox::of_leaf(d, k))
                .collect(),
            nodes: Vec::new(),
        };
        if !t.boxes.is_empty() {
            t.build(0, t.boxes.len());
        }
        t
    }

    /// Builds the node over `boxes[start..end]` (non-empty); returns its index.
    fn build(&mut self, start: usize, end: usize) -> u32 {
        let bounds = self.boxes[start..end]
            .iter()
            .copied()
            .reduce(VoxelBox::union)
            .expect("a node holds at least one box");
        let at = self.nodes.len() as u32;
        self.nodes.push(TreeNode {
            bounds,
            start: start as u32,
            end: end as u32,
            children: None,
        });
        if end - start > TREE_LEAF {
            let axis = (0..3)
                .max_by_key(|&i| bounds.hi[i] - bounds.lo[i])
                .expect("three axes");
            let mid = start + (end - start) / 2;
            self.boxes[start..end]
                .select_nth_unstable_by_key(mid - start, |b| b.lo[axis] + b.hi[axis]);
            let left = self.build(start, mid);
            let right = self.build(mid, end);
            self.nodes[at as usize].children = Some((left, right));
        }
        at
    }

    /// Distance in voxels from voxel `q` to the nearest voxel of any box
    /// (the tree is not empty); `visits` counts the nodes looked at.
    fn nearest(&self, q: [i32; 3], visits: &mut u64) -> f64 {
        let mut best = i64::MAX;
        self.visit(0, q, &mut best, visits);
        (best as f64).sqrt()
    }

    fn visit(&self, node: u32, q: [i32; 3], best: &mut i64, visits: &mut u64) {
        *visits += 1;
        let n = &self.nodes[node as usize];
        match n.children {
            None => {
                for b in &self.boxes[n.start as usize..n.end as usize] {
                    *best = (*best).min(b.dist2(q));
                }
            }
            Some((l, r)) => {
                let dl = self.nodes[l as usize].bounds.dist2(q);
                let dr = self.nodes[r as usize].bounds.dist2(q);
                let order = if dl <= dr {
                    [(l, dl), (r, dr)]
                } else {
                    [(r, dr), (l, dl)]
                };
                for (c, d) in order {
                    if d < *best {
                        self.visit(c, q, best, visits);
                    }
                }
            }
        }
    }
}

/// Mean distance, metres, from each voxel of `from` to the nearest voxel
/// of `to` (NaN if either is empty); `which` names `from` in errors.
fn mean_nearest(
    from: &Occupied,
    to: &Occupied,
    res: f64,
    which: &'static str,
) -> Result<f64, CompareError> {
    if from.voxels == 0 || to.voxels == 0 {
        return Ok(f64::NAN);
    }
    // Leaves inside `to`'s occupied region are at distance 0, unexpanded.
    let outside: Vec<(u32, VoxelKey)> = from
        .leaves
        .iter()
        .copied()
        .filter(|&(d, k)| !to.contains(k, d))
        .collect();
    let queries: u64 = outside.iter().map(|&(d, _)| volume(d)).sum();
    if queries > CHAMFER_VOXEL_CAP {
        return Err(CompareError::ChamferTooLarge {
            map: which,
            voxels: queries,
            cap: CHAMFER_VOXEL_CAP,
        });
    }
    let tree = BoxTree::new(to);
    let mut visits = 0;
    let mut sum = 0.0;
    for (d, k) in outside {
        let b = VoxelBox::of_leaf(d, k);
        for z in b.lo[2]..=b.hi[2] {
            for y in b.lo[1]..=b.hi[1] {
                for x in b.lo[0]..=b.hi[0] {
                    sum += tree.nearest([x, y, z], &mut visits);
                }
            }
        }
    }
    Ok(sum / from.voxels as f64 * res)
}

/// Compares `candidate` against `reference` (see the module doc for what
/// coarse leaves count and when the Chamfer distance is refused).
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
    let r = Occupied::of(reference);
    let c = Occupied::of(candidate);
    let tp = c.shared_voxels(&r);
    let ratio = |a: u64, b: u64| {
        if b == 0 {
            f64::NAN
        } else {
            a as f64 / b as f64
        }
    };
    let precision = ratio(tp, c.voxels);
    let recall = ratio(tp, r.voxels);
    let f_score = if precision + recall > 0.0 {
        2.0 * precision * recall / (precision + recall)
    } else {
        0.0
    };
    let res = reference.resolution();
    let c2r = mean_nearest(&c, &r, res, "candidate")?;
    let r2c = mean_nearest(&r, &c, res, "reference")?;
    Ok(MapComparison {
        reference_occupied: r.voxels,
        candidate_occupied: c.voxels,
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

    use crate::bt::read_bt;
    use crate::synthetic::{RayPattern, hallway_sequence};

    /// A map of `frames` synthetic hallway scans, as the main job maps.
    fn hallway(pattern: &RayPattern, frames: usize, max_range: Option<f64>) -> OccupancyMap {
        let mut m = OccupancyMap::new(0.1, SensorModel::default()).unwrap();
        for s in hallway_sequence(pattern, frames) {
            m.insert_point_cloud(s.origin, &s.points, max_range);
        }
        m
    }

    /// Every occupied voxel key (coarse leaves expanded; small maps only).
    fn occupied_voxels(m: &OccupancyMap) -> Vec<[i32; 3]> {
        let mut v = Vec::new();
        for l in m.leaves().filter(|l| m.is_occupied_value(l.value)) {
            let b = VoxelBox::of_leaf(l.depth, l.key);
            for z in b.lo[2]..=b.hi[2] {
                for y in b.lo[1]..=b.hi[1] {
                    for x in b.lo[0]..=b.hi[0] {
                        v.push([x, y, z]);
                    }
                }
            }
        }
        v
    }

    fn brute_nearest(q: [i32; 3], to: &[[i32; 3]]) -> f64 {
        let d2 = to
            .iter()
            .map(|v| (0..3).map(|i| i64::from(v[i] - q[i]).pow(2)).sum::<i64>())
            .min()
            .unwrap();
        (d2 as f64).sqrt()
    }

    /// The comparison by definition, voxel by voxel and brute force.
    fn brute_compare(r: &OccupancyMap, c: &OccupancyMap) -> (u64, u64, u64, f64, f64) {
        let (rv, cv) = (occupied_voxels(r), occupied_voxels(c));
        let rs: HashSet<[i32; 3]> = rv.iter().copied().collect();
        let tp = cv.iter().filter(|v| rs.contains(*v)).count() as u64;
        let mean = |from: &[[i32; 3]], to: &[[i32; 3]]| {
            from.iter().map(|&q| brute_nearest(q, to)).sum::<f64>() / from.len() as f64 * 0.1
        };
        (
            rv.len() as u64,
            cv.len() as u64,
            tp,
            mean(&cv, &rv),
            mean(&rv, &cv),
        )
    }

    #[test]
    fn normal_maps_score_as_the_voxel_by_voxel_definition() {
        // Radar-like against LiDAR-like maps of the same poses, one pruned.
        let reference = hallway(&RayPattern::radar(), 3, None);
        let mut candidate = hallway(&RayPattern::radar(), 5, Some(4.0));
        candidate.prune();
        let m = compare_maps(&reference, &candidate).unwrap();
        let (r, c, tp, c2r, r2c) = brute_compare(&reference, &candidate);
        assert!(r > 1000 && c > 500 && tp > 0 && tp < c, "{m:?}");
        assert_eq!(
            (m.reference_occupied, m.candidate_occupied, m.true_positives),
            (r, c, tp)
        );
        assert!(
            (m.candidate_to_reference_m - c2r).abs() < 1e-9,
            "{m:?} {c2r}"
        );
        assert!(
            (m.reference_to_candidate_m - r2c).abs() < 1e-9,
            "{m:?} {r2c}"
        );
        assert!(m.reference_to_candidate_m > 0.0);
    }

    #[test]
    fn a_voxel_far_from_the_other_map_costs_a_bounded_search() {
        // The reproducer: one voxel at key [0, 0, 0], ~5.7 km from a
        // hallway map around the origin (key 32768), compared both ways.
        let reference = hallway(&RayPattern::radar(), 6, None);
        let far = with(&[[0, 0, 0]]);
        let start = std::time::Instant::now();
        let m = compare_maps(&reference, &far).unwrap();
        let took = start.elapsed();
        let rv = occupied_voxels(&reference);
        assert_eq!(m.true_positives, 0);
        // Exact, not capped at 25.6 m as the bucket search was.
        let want_c2r = brute_nearest([0, 0, 0], &rv) * 0.1;
        assert!(want_c2r > 5000.0, "{want_c2r}");
        assert!(
            (m.candidate_to_reference_m - want_c2r).abs() < 1e-9,
            "{m:?}"
        );
        let want_r2c = rv
            .iter()
            .map(|&q| brute_nearest(q, &[[0, 0, 0]]))
            .sum::<f64>()
            / rv.len() as f64
            * 0.1;
        assert!(
            (m.reference_to_candidate_m - want_r2c).abs() < 1e-6,
            "{m:?}"
        );
        // Before: ~275k bucket look-ups per reference voxel (past 900 s for
        // the main job's map); now well under a second even unoptimised.
        assert!(took.as_secs_f64() < 1.0, "{took:?}");
        // And a far query visits a handful of tree nodes, not the map.
        let tree = BoxTree::new(&Occupied::of(&reference));
        let mut visits = 0;
        let d = tree.nearest([0, 0, 0], &mut visits);
        assert!((d * 0.1 - want_c2r).abs() < 1e-9);
        assert!(visits < 200, "{visits} nodes of {}", tree.nodes.len());
    }

    #[test]
    fn coarse_leaves_are_counted_by_volume_and_never_expanded_to_count() {
        // The 61-byte file of the issue: one occupied leaf at depth 1.
        let mut bytes =
            b"# Octomap OcTree binary file\nid OcTree\nsize 2\nres 0.1\ndata\n".to_vec();
        bytes.extend_from_slice(&[0x02, 0x00]);
        let huge = read_bt(bytes.as_slice(), SensorModel::default()).unwrap();
        let start = std::time::Instant::now();
        let same = compare_maps(&huge, &huge).unwrap();
        assert_eq!(same.reference_occupied, 1 << 45);
        assert_eq!(same.true_positives, 1 << 45);
        assert_eq!((same.f_score, same.chamfer_m), (1.0, 0.0));
        // A voxel inside the leaf: counted, at distance 0 from it; the other
        // direction would need 2^45 queries and is refused, by name.
        let inside = with(&[[5, 6, 7]]);
        let e = compare_maps(&huge, &inside).unwrap_err();
        assert_eq!(
            e,
            CompareError::ChamferTooLarge {
                map: "reference",
                voxels: 1 << 45,
                cap: CHAMFER_VOXEL_CAP
            }
        );
        assert!(e.to_string().contains("reference map"), "{e}");
        // Against an empty map: counts, and NaN distances, without work.
        let empty = with(&[]);
        let m = compare_maps(&huge, &empty).unwrap();
        assert_eq!((m.reference_occupied, m.candidate_occupied), (1 << 45, 0));
        assert!(m.chamfer_m.is_nan() && m.recall == 0.0);
        assert!(start.elapsed().as_secs_f64() < 1.0);
        // A depth-13 leaf (8^3 voxels) against a voxel at its corner and one
        // outside: exact weighted scores, checked voxel by voxel.
        let mut block = OccupancyMap::new(0.1, SensorModel::default()).unwrap();
        for x in 0..8u16 {
            for y in 0..8u16 {
                for z in 0..8u16 {
                    block.update_voxel(VoxelKey([800 + x, 800 + y, 800 + z]), true);
                }
            }
        }
        block.prune();
        assert_eq!(block.stats().coarse_leaves, 1);
        let probe = with(&[[800, 800, 800], [790, 803, 801]]);
        for (r, c) in [(&block, &probe), (&probe, &block)] {
            let m = compare_maps(r, c).unwrap();
            let (rn, cn, tp, c2r, r2c) = brute_compare(r, c);
            assert_eq!(
                (m.reference_occupied, m.candidate_occupied, m.true_positives),
                (rn, cn, tp)
            );
            assert_eq!(tp, 1);
            assert!((m.candidate_to_reference_m - c2r).abs() < 1e-9, "{m:?}");
            assert!((m.reference_to_candidate_m - r2c).abs() < 1e-9, "{m:?}");
        }
    }
}
