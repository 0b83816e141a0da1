//! The occupancy map: hashed dense leaf blocks for the finest voxels, plus
//! coarse leaves (pruned octree nodes at depths 1 to 13) for large uniform
//! regions, e.g. read from a pruned `.bt` file.
//!
//! Every voxel's log-odds equals the value of the OctoMap leaf covering it:
//! a coarse leaf stands for all its voxels at one value (OctoMap's pruned
//! node), and updating inside it expands it first, as OctoMap's
//! `expandNode` does, so updates give the same values in both libraries.

use crate::occupancy::block::{
    BLOCK_DEPTH, BLOCK_VOXELS, BlockKey, BuildKeyHasher, LeafBlock, block_key, voxel_index,
    voxel_key,
};
use crate::occupancy::key::{KeyConverter, TREE_DEPTH, VoxelKey};
use crate::occupancy::sensor_model::SensorModel;
use std::collections::HashMap;
use std::fmt;

/// Why a map could not be created.
#[derive(Clone, Debug, PartialEq)]
pub enum MapError {
    /// The resolution is not a positive finite number.
    BadResolution(f64),
}

impl fmt::Display for MapError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MapError::BadResolution(r) => write!(f, "resolution {r} m is not positive and finite"),
        }
    }
}

impl std::error::Error for MapError {}

/// One leaf of the map: a cube of `2^(16 - depth)` voxels per edge whose
/// lowest voxel is `key`, all at log-odds `value`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Leaf {
    /// Key of the cube's lowest voxel (low bits zero below `depth`).
    pub key: VoxelKey,
    /// Octree depth (16: a single voxel).
    pub depth: u32,
    /// Log-odds.
    pub value: f32,
}

impl Leaf {
    /// Edge of the cube in voxels.
    pub fn edge_voxels(&self) -> u32 {
        1 << (TREE_DEPTH - self.depth)
    }
}

/// Counts describing a map.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct MapStats {
    /// Known voxels at the finest resolution (coarse leaves counted in full).
    pub known_voxels: u64,
    /// Of those, occupied.
    pub occupied_voxels: u64,
    /// Dense leaf blocks allocated.
    pub blocks: usize,
    /// Coarse (pruned) leaves.
    pub coarse_leaves: usize,
    /// Heap bytes held by the map's tables.
    pub memory_bytes: usize,
}

/// Packs per-axis prefixes (each below 2^16) as `x | y << 16 | z << 32`.
#[inline]
pub(crate) fn pack(p: [u16; 3]) -> u64 {
    u64::from(p[0]) | (u64::from(p[1]) << 16) | (u64::from(p[2]) << 32)
}

/// The inverse of [`pack`].
#[inline]
pub(crate) fn unpack(p: u64) -> [u16; 3] {
    [p as u16, (p >> 16) as u16, (p >> 32) as u16]
}

/// Prefix of `key` at `depth` (the key's top `depth` bits per axis).
#[inline]
pub fn prefix(key: VoxelKey, depth: u32) -> u64 {
    let s = TREE_DEPTH - depth;
    let k = key.0;
    if s == TREE_DEPTH {
        return 0;
    }
    pack([k[0] >> s, k[1] >> s, k[2] >> s])
}

/// The lowest voxel of the node with prefix `p` at `depth`.
#[inline]
pub(crate) fn prefix_key(p: u64, depth: u32) -> VoxelKey {
    let s = TREE_DEPTH - depth;
    let a = unpack(p);
    if s == TREE_DEPTH {
        return VoxelKey([0; 3]);
    }
    VoxelKey([a[0] << s, a[1] << s, a[2] << s])
}

/// An OctoMap-compatible occupancy map.
#[derive(Clone, Debug)]
pub struct OccupancyMap {
    conv: KeyConverter,
    model: SensorModel,
    blocks: Vec<LeafBlock>,
    block_keys: Vec<BlockKey>,
    index: HashMap<BlockKey, u32, BuildKeyHasher>,
    /// Coarse leaves by depth (index 0 unused; 1..=13), keyed by prefix.
    coarse: Vec<HashMap<u64, f32, BuildKeyHasher>>,
    coarse_count: usize,
}

impl OccupancyMap {
    /// An empty map of voxels `resolution` metres wide.
    pub fn new(resolution: f64, model: SensorModel) -> Result<OccupancyMap, MapError> {
        if !(resolution.is_finite() && resolution > 0.0) {
            return Err(MapError::BadResolution(resolution));
        }
        Ok(OccupancyMap {
            conv: KeyConverter::new(resolution),
            model,
            blocks: Vec::new(),
            block_keys: Vec::new(),
            index: HashMap::default(),
            coarse: (0..=BLOCK_DEPTH).map(|_| HashMap::default()).collect(),
            coarse_count: 0,
        })
    }

    /// Voxel edge, metres.
    pub fn resolution(&self) -> f64 {
        self.conv.resolution()
    }

    /// The key converter of this map.
    pub fn converter(&self) -> &KeyConverter {
        &self.conv
    }

    /// The sensor model updates use.
    pub fn model(&self) -> &SensorModel {
        &self.model
    }

    /// Log-odds of a voxel, `None` if unknown.
    pub fn value(&self, key: VoxelKey) -> Option<f32> {
        if let Some(&i) = self.index.get(&block_key(key)) {
            let v = self.blocks[i as usize].values[voxel_index(key)];
            return (!v.is_nan()).then_some(v);
        }
        self.coarse_value(key)
    }

    fn coarse_value(&self, key: VoxelKey) -> Option<f32> {
        if self.coarse_count == 0 {
            return None;
        }
        (1..=BLOCK_DEPTH)
            .rev()
            .find_map(|d| self.coarse[d as usize].get(&prefix(key, d)).copied())
    }

    /// Whether a known voxel value is occupied under this map's threshold.
    pub fn is_occupied_value(&self, value: f32) -> bool {
        self.model.is_occupied(value)
    }

    /// Whether the voxel is occupied (`None`: unknown).
    pub fn occupied(&self, key: VoxelKey) -> Option<bool> {
        self.value(key).map(|v| self.model.is_occupied(v))
    }

    /// Log-odds at a point, `None` if unknown or outside the span.
    pub fn value_at(&self, p: [f32; 3]) -> Option<f32> {
        self.value(self.conv.key(p)?)
    }

    /// The index of the dense block `bk`, created (from a covering coarse
    /// leaf, or unknown) if missing.
    pub(crate) fn block_index(&mut self, bk: BlockKey) -> usize {
        if let Some(&i) = self.index.get(&bk) {
            return i as usize;
        }
        let fill = self.take_coarse_cover(bk).unwrap_or(f32::NAN);
        let i = self.blocks.len();
        let occupied = self.model.is_occupied(fill);
        self.blocks.push(LeafBlock::filled(fill, occupied));
        self.block_keys.push(bk);
        self.index.insert(bk, i as u32);
        i
    }

    /// Removes the coarse leaf covering block `bk`, if any, leaving its
    /// other parts as coarse leaves one level deeper at each level down to
    /// the block (OctoMap's expansion); returns its value.
    fn take_coarse_cover(&mut self, bk: BlockKey) -> Option<f32> {
        if self.coarse_count == 0 {
            return None;
        }
        let key = prefix_key(bk, BLOCK_DEPTH);
        let (depth, value) = (1..=BLOCK_DEPTH).rev().find_map(|d| {
            self.coarse[d as usize]
                .get(&prefix(key, d))
                .map(|&v| (d, v))
        })?;
        self.coarse[depth as usize].remove(&prefix(key, depth));
        self.coarse_count -= 1;
        for d in depth + 1..=BLOCK_DEPTH {
            let on_path = prefix(key, d);
            let parent = unpack(on_path).map(|a| a & !1);
            for child in 0..8u16 {
                let c = pack([
                    parent[0] | (child & 1),
                    parent[1] | ((child >> 1) & 1),
                    parent[2] | ((child >> 2) & 1),
                ]);
                if c != on_path {
                    self.coarse[d as usize].insert(c, value);
                    self.coarse_count += 1;
                }
            }
        }
        Some(value)
    }

    /// Applies one hit or miss to a voxel (outside any scan: no
    /// once-per-scan bookkeeping).
    pub fn update_voxel(&mut self, key: VoxelKey, hit: bool) -> f32 {
        let i = self.block_index(block_key(key));
        let model = self.model;
        let b = &mut self.blocks[i];
        let slot = &mut b.values[voxel_index(key)];
        let (was_known, was_occ) = (!slot.is_nan(), model.is_occupied(*slot));
        *slot = model.update(*slot, hit);
        let v = *slot;
        b.known += u16::from(!was_known);
        b.occupied = b.occupied + u16::from(model.is_occupied(v)) - u16::from(was_occ);
        v
    }

    /// Applies one scan's updates to block `bk`: a hit to every voxel in
    /// `occupied`, a miss to every voxel in `free` but not in `occupied`
    /// (bit `i` of word `i / 64` is voxel index `i`).
    pub(crate) fn apply_masks(&mut self, bk: BlockKey, free: &[u64; 8], occupied: &[u64; 8]) {
        let i = self.block_index(bk);
        let model = self.model;
        let b = &mut self.blocks[i];
        let mut newly_known = 0u16;
        // Occupancy changes: +1 / -1 per voxel, summed in i32.
        let mut occ_delta = 0i32;
        for w in 0..8 {
            let occ = occupied[w];
            let mut bits = occ | free[w];
            while bits != 0 {
                let bit = bits.trailing_zeros() as usize;
                bits &= bits - 1;
                let slot = &mut b.values[w * 64 + bit];
                let old = *slot;
                newly_known += u16::from(old.is_nan());
                let new = model.update(old, occ >> bit & 1 == 1);
                occ_delta += i32::from(model.is_occupied(new)) - i32::from(model.is_occupied(old));
                *slot = new;
            }
        }
        b.known += newly_known;
        b.occupied = (i32::from(b.occupied) + occ_delta) as u16;
    }

    /// Collapses every fully known block whose voxels are bit-identical into
    /// a coarse leaf, then every 8 sibling coarse leaves of one value into
    /// their parent, as OctoMap's `prune`, and returns spare capacity to the
    /// allocator. Values of all voxels are kept.
    pub fn prune(&mut self) {
        self.collapse();
        self.blocks.shrink_to_fit();
        self.block_keys.shrink_to_fit();
        self.index.shrink_to_fit();
        for m in &mut self.coarse {
            m.shrink_to_fit();
        }
    }

    fn collapse(&mut self) {
        let mut i = 0;
        while i < self.blocks.len() {
            if let Some(v) = self.blocks[i].uniform_value() {
                let bk = self.remove_block(i);
                self.coarse[BLOCK_DEPTH as usize].insert(bk, v);
                self.coarse_count += 1;
            } else {
                i += 1;
            }
        }
        for d in (2..=BLOCK_DEPTH).rev() {
            // parent -> (children seen, value bits of the first, all equal)
            let mut groups: HashMap<u64, (u8, u32, bool), BuildKeyHasher> = HashMap::default();
            for (&p, &v) in &self.coarse[d as usize] {
                let parent = pack(unpack(p).map(|a| a >> 1));
                let g = groups.entry(parent).or_insert((0, v.to_bits(), true));
                g.0 += 1;
                g.2 &= g.1 == v.to_bits();
            }
            for (parent, (n, bits, same)) in groups {
                if n == 8 && same {
                    let base = unpack(parent).map(|a| a << 1);
                    for child in 0..8u16 {
                        let c = pack([
                            base[0] | (child & 1),
                            base[1] | ((child >> 1) & 1),
                            base[2] | ((child >> 2) & 1),
                        ]);
                        self.coarse[d as usize].remove(&c);
                    }
                    self.coarse[d as usize - 1].insert(parent, f32::from_bits(bits));
                    self.coarse_count -= 7;
                }
            }
        }
    }

    fn remove_block(&mut self, i: usize) -> BlockKey {
        let bk = self.block_keys.swap_remove(i);
        self.blocks.swap_remove(i);
        self.index.remove(&bk);
        if i < self.blocks.len() {
            self.index.insert(self.block_keys[i], i as u32);
        }
        bk
    }

    /// Sets a whole leaf (used by the `.bt` reader): a coarse leaf at
    /// depth <= 13, or a cube of voxels inside one block below that.
    pub(crate) fn set_leaf(&mut self, leaf: Leaf) {
        if leaf.depth <= BLOCK_DEPTH {
            self.coarse[leaf.depth as usize].insert(prefix(leaf.key, leaf.depth), leaf.value);
            self.coarse_count += 1;
            return;
        }
        let edge = leaf.edge_voxels() as u16;
        let i = self.block_index(block_key(leaf.key));
        let model = self.model;
        let b = &mut self.blocks[i];
        let k = leaf.key.0;
        for z in 0..edge {
            for y in 0..edge {
                for x in 0..edge {
                    let vi = voxel_index(VoxelKey([k[0] + x, k[1] + y, k[2] + z]));
                    let old = b.values[vi];
                    b.known += u16::from(old.is_nan());
                    b.occupied = b.occupied + u16::from(model.is_occupied(leaf.value))
                        - u16::from(model.is_occupied(old));
                    b.values[vi] = leaf.value;
                }
            }
        }
    }

    /// Every leaf: each known voxel of the dense blocks (depth 16) and each
    /// coarse leaf, in no particular order.
    pub fn leaves(&self) -> impl Iterator<Item = Leaf> + '_ {
        let dense = self
            .block_keys
            .iter()
            .zip(&self.blocks)
            .flat_map(|(&bk, b)| {
                b.values
                    .iter()
                    .enumerate()
                    .filter(|(_, v)| !v.is_nan())
                    .map(move |(i, &value)| Leaf {
                        key: voxel_key(bk, i),
                        depth: TREE_DEPTH,
                        value,
                    })
            });
        let coarse = self.coarse.iter().enumerate().flat_map(|(d, m)| {
            m.iter().map(move |(&p, &value)| Leaf {
                key: prefix_key(p, d as u32),
                depth: d as u32,
                value,
            })
        });
        dense.chain(coarse)
    }

    /// The dense blocks with their keys (for the `.bt` writer and exports).
    pub(crate) fn blocks(&self) -> impl Iterator<Item = (BlockKey, &LeafBlock)> {
        self.block_keys.iter().copied().zip(&self.blocks)
    }

    /// Coarse leaves as `(depth, prefix, value)`.
    pub(crate) fn coarse_leaves(&self) -> impl Iterator<Item = (u32, u64, f32)> + '_ {
        self.coarse
            .iter()
            .enumerate()
            .flat_map(|(d, m)| m.iter().map(move |(&p, &v)| (d as u32, p, v)))
    }

    /// Counts and memory.
    pub fn stats(&self) -> MapStats {
        let mut s = MapStats {
            blocks: self.blocks.len(),
            coarse_leaves: self.coarse_count,
            ..MapStats::default()
        };
        for b in &self.blocks {
            s.known_voxels += u64::from(b.known);
            s.occupied_voxels += u64::from(b.occupied);
        }
        for (d, _, v) in self.coarse_leaves() {
            let n = 1u64 << (3 * (TREE_DEPTH - d));
            s.known_voxels += n;
            if self.model.is_occupied(v) {
                s.occupied_voxels += n;
            }
        }
        s.memory_bytes = self.memory_bytes();
        s
    }

    /// Heap bytes of the tables: block storage and keys at capacity, hash
    /// tables at capacity (entry plus one control byte per slot).
    pub fn memory_bytes(&self) -> usize {
        use std::mem::size_of;
        let table = |cap: usize, entry: usize| cap * (entry + 1);
        self.blocks.capacity() * size_of::<LeafBlock>()
            + self.block_keys.capacity() * size_of::<BlockKey>()
            + table(self.index.capacity(), size_of::<(BlockKey, u32)>())
            + self
                .coarse
                .iter()
                .map(|m| table(m.capacity(), size_of::<(u64, f32)>()))
                .sum::<usize>()
            + size_of::<OccupancyMap>()
    }

    /// Number of voxels a dense block holds (for memory accounting).
    pub const fn block_voxels() -> usize {
        BLOCK_VOXELS
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn map() -> OccupancyMap {
        OccupancyMap::new(0.1, SensorModel::default()).unwrap()
    }

    #[test]
    fn bad_resolutions_are_rejected() {
        assert!(OccupancyMap::new(0.0, SensorModel::default()).is_err());
        assert!(OccupancyMap::new(f64::NAN, SensorModel::default()).is_err());
    }

    #[test]
    fn pruning_keeps_every_value_and_saves_blocks() {
        let mut m = map();
        // Two full blocks of 8 identical misses each, side by side, and a
        // mixed block; then a full 2x2x2 group of uniform blocks merges.
        let base = 32768u16;
        for bx in 0..2u16 {
            for by in 0..2u16 {
                for bz in 0..2u16 {
                    for i in 0..512u16 {
                        let k = VoxelKey([
                            base + bx * 8 + (i & 7),
                            base + by * 8 + ((i >> 3) & 7),
                            base + bz * 8 + (i >> 6),
                        ]);
                        m.update_voxel(k, false);
                    }
                }
            }
        }
        let odd = VoxelKey([base + 20, base, base]);
        m.update_voxel(odd, true);
        m.update_voxel(VoxelKey([base + 21, base, base]), false);
        let before: Vec<Leaf> = m.leaves().collect();
        let stats_before = m.stats();
        m.prune();
        let after = m.stats();
        assert_eq!(after.blocks, 1, "only the mixed block stays dense");
        assert_eq!(
            after.coarse_leaves, 1,
            "8 uniform blocks -> one depth-12 leaf"
        );
        assert_eq!(after.known_voxels, stats_before.known_voxels);
        assert_eq!(after.occupied_voxels, stats_before.occupied_voxels);
        for l in &before {
            assert_eq!(m.value(l.key).map(f32::to_bits), Some(l.value.to_bits()));
        }
        assert_eq!(m.value(VoxelKey([base - 1, base, base])), None);
        // Updating inside the pruned region expands it, value for value.
        let inside = VoxelKey([base + 9, base + 3, base + 12]);
        let v = m.update_voxel(inside, true);
        assert_eq!(v, m.model().miss + m.model().hit);
        assert_eq!(m.stats().known_voxels, stats_before.known_voxels);
        for l in &before {
            if l.key != inside {
                assert_eq!(m.value(l.key).map(f32::to_bits), Some(l.value.to_bits()));
            }
        }
    }
}
