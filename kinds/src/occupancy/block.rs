//! Hashed leaf blocks: the map stores its finest voxels in dense 8x8x8
//! blocks (one octree node at depth 13 with all its descendants), found
//! through a hash table keyed by the block's coordinates. A ray step within
//! a block is an array index instead of a 16-level pointer walk.

use crate::occupancy::key::VoxelKey;
use std::hash::{BuildHasherDefault, Hasher};

/// log2 of the block edge in voxels.
pub const BLOCK_BITS: u32 = 3;
/// Block edge in voxels.
pub const BLOCK_EDGE: usize = 1 << BLOCK_BITS;
/// Voxels per block.
pub const BLOCK_VOXELS: usize = BLOCK_EDGE * BLOCK_EDGE * BLOCK_EDGE;
/// Octree depth of a block's root node.
pub const BLOCK_DEPTH: u32 = crate::occupancy::key::TREE_DEPTH - BLOCK_BITS;

/// A block's address: the voxel key shifted right by [`BLOCK_BITS`] per
/// axis, packed as `x | y << 16 | z << 32`.
pub type BlockKey = u64;

/// The block holding a voxel.
#[inline]
pub fn block_key(key: VoxelKey) -> BlockKey {
    let k = key.0;
    u64::from(k[0] >> BLOCK_BITS)
        | (u64::from(k[1] >> BLOCK_BITS) << 16)
        | (u64::from(k[2] >> BLOCK_BITS) << 32)
}

/// The index of a voxel within its block: `x | y << 3 | z << 6` of the low
/// key bits.
#[inline]
pub fn voxel_index(key: VoxelKey) -> usize {
    let m = (BLOCK_EDGE - 1) as u16;
    let k = key.0;
    usize::from(k[0] & m)
        | (usize::from(k[1] & m) << BLOCK_BITS)
        | (usize::from(k[2] & m) << (2 * BLOCK_BITS))
}

/// The voxel key of index `index` in block `block`.
#[inline]
pub fn voxel_key(block: BlockKey, index: usize) -> VoxelKey {
    let m = BLOCK_EDGE - 1;
    let b = |shift: u32| ((block >> shift) & 0xffff) as u16;
    VoxelKey([
        (b(0) << BLOCK_BITS) | (index & m) as u16,
        (b(16) << BLOCK_BITS) | ((index >> BLOCK_BITS) & m) as u16,
        (b(32) << BLOCK_BITS) | ((index >> (2 * BLOCK_BITS)) & m) as u16,
    ])
}

/// Dense log-odds of one block's voxels; NaN marks an unknown voxel.
#[derive(Clone, Debug)]
pub struct LeafBlock {
    /// Log-odds per voxel, indexed by [`voxel_index`].
    pub values: [f32; BLOCK_VOXELS],
    /// How many values are known (not NaN).
    pub known: u16,
    /// How many values are occupied (kept by the map, which knows the
    /// threshold).
    pub occupied: u16,
}

impl LeafBlock {
    /// A block with every voxel at `value` (NaN: all unknown), occupied or
    /// not as `occupied` says.
    pub fn filled(value: f32, occupied: bool) -> LeafBlock {
        let all = if value.is_nan() {
            0
        } else {
            BLOCK_VOXELS as u16
        };
        LeafBlock {
            values: [value; BLOCK_VOXELS],
            known: all,
            occupied: if occupied { all } else { 0 },
        }
    }

    /// Whether every voxel is known and bit-identical (prunable to one leaf).
    pub fn uniform_value(&self) -> Option<f32> {
        if usize::from(self.known) != BLOCK_VOXELS {
            return None;
        }
        let first = self.values[0].to_bits();
        self.values
            .iter()
            .all(|v| v.to_bits() == first)
            .then_some(self.values[0])
    }
}

/// A fast multiplicative hasher for the packed integer keys of blocks (the
/// keys are not attacker-controlled, so SipHash's protection is not needed).
#[derive(Clone, Copy, Debug, Default)]
pub struct KeyHasher(u64);

impl Hasher for KeyHasher {
    #[inline]
    fn finish(&self) -> u64 {
        self.0
    }

    #[inline]
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(u64::from(b));
        }
    }

    #[inline]
    fn write_u64(&mut self, x: u64) {
        // Mix the packed 16-bit fields, then fold the high bits down: the
        // table indexes with the low bits.
        let h = (self.0 ^ x).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        self.0 = h ^ (h >> 29);
    }
}

/// Hash-map builder for block keys.
pub type BuildKeyHasher = BuildHasherDefault<KeyHasher>;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn block_and_index_round_trip() {
        for key in [[0u16, 0, 0], [32768, 32767, 1], [65535, 12345, 40000]] {
            let k = VoxelKey(key);
            assert_eq!(voxel_key(block_key(k), voxel_index(k)), k);
        }
        assert_eq!(voxel_index(VoxelKey([1, 2, 3])), 1 | 2 << 3 | 3 << 6);
    }

    #[test]
    fn uniform_blocks_are_detected_bitwise() {
        let mut b = LeafBlock::filled(0.5, true);
        assert_eq!(b.uniform_value(), Some(0.5));
        b.values[7] = 0.25;
        assert_eq!(b.uniform_value(), None);
        assert_eq!(LeafBlock::filled(f32::NAN, false).uniform_value(), None);
    }
}
