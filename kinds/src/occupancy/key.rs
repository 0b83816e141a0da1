//! OctoMap voxel keys: `floor(coord / res) + 32768` per axis, tree depth 16.
//!
//! The conversions reproduce OctoMap's arithmetic operation for operation
//! (f32 inputs promoted to f64, `1 / res` as the scale), so that a point
//! falls into the same voxel in both libraries, boundaries included.

/// Depth of the tree: keys have 16 bits per axis.
pub const TREE_DEPTH: u32 = 16;
/// Key of the voxel whose lower corner is the origin (OctoMap's `tree_max_val`).
pub const KEY_CENTER: i32 = 32768;

/// A voxel address at the finest depth: one 16-bit key per axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Default)]
pub struct VoxelKey(pub [u16; 3]);

impl VoxelKey {
    /// OctoMap's child index of this key below a node at `depth` (0 = root):
    /// `x + 2y + 4z` of the key bits at `15 - depth`.
    #[inline]
    pub fn child_index(self, depth: u32) -> usize {
        let b = TREE_DEPTH - 1 - depth;
        let k = self.0;
        (((k[0] >> b) & 1) | (((k[1] >> b) & 1) << 1) | (((k[2] >> b) & 1) << 2)) as usize
    }
}

/// Converts between metric coordinates and keys at one resolution.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KeyConverter {
    resolution: f64,
    factor: f64,
}

impl KeyConverter {
    /// A converter for voxels of edge `resolution` metres (must be positive
    /// and finite; checked by [`crate::occupancy::OccupancyMap::new`]).
    pub fn new(resolution: f64) -> KeyConverter {
        KeyConverter {
            resolution,
            factor: 1.0 / resolution,
        }
    }

    /// Voxel edge, metres.
    #[inline]
    pub fn resolution(&self) -> f64 {
        self.resolution
    }

    /// The key of one coordinate, or `None` outside the 2^16-voxel span
    /// (OctoMap's `coordToKeyChecked`).
    #[inline]
    pub fn axis_key(&self, coord: f32) -> Option<u16> {
        let scaled = (self.factor * f64::from(coord)).floor();
        // Range check before the cast: NaN and huge values are rejected.
        if scaled >= -f64::from(KEY_CENTER) && scaled < f64::from(KEY_CENTER) {
            Some((scaled as i32 + KEY_CENTER) as u16)
        } else {
            None
        }
    }

    /// The key of a point, or `None` if any axis is out of the span.
    #[inline]
    pub fn key(&self, p: [f32; 3]) -> Option<VoxelKey> {
        Some(VoxelKey([
            self.axis_key(p[0])?,
            self.axis_key(p[1])?,
            self.axis_key(p[2])?,
        ]))
    }

    /// Centre coordinate of a key on one axis (OctoMap's `keyToCoord`).
    #[inline]
    pub fn axis_coord(&self, key: u16) -> f64 {
        (f64::from(i32::from(key) - KEY_CENTER) + 0.5) * self.resolution
    }

    /// Centre of a voxel, metres.
    #[inline]
    pub fn center(&self, key: VoxelKey) -> [f64; 3] {
        [
            self.axis_coord(key.0[0]),
            self.axis_coord(key.0[1]),
            self.axis_coord(key.0[2]),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_follow_floor_plus_offset() {
        let c = KeyConverter::new(0.1);
        assert_eq!(c.axis_key(0.0), Some(32768));
        assert_eq!(c.axis_key(0.05), Some(32768));
        assert_eq!(c.axis_key(-0.05), Some(32767));
        // -0.1f32 is just below -0.1: 10 * it floors to -2, as in OctoMap.
        assert_eq!(c.axis_key(-0.1), Some(32766));
        assert_eq!(c.axis_key(-0.25), Some(32765));
        assert_eq!(c.axis_key(1.0), Some(32778));
        assert_eq!(c.axis_key(f32::NAN), None);
        assert_eq!(c.axis_key(1e6), None);
        assert_eq!(c.axis_key(-3276.75), Some(0));
        assert!((c.axis_coord(32768) - 0.05).abs() < 1e-12);
        assert!((c.axis_coord(32767) + 0.05).abs() < 1e-12);
    }

    #[test]
    fn child_index_takes_x_y_z_bits() {
        let k = VoxelKey([0b1 << 15, 0, 0b1 << 15]);
        assert_eq!(k.child_index(0), 1 + 4);
        assert_eq!(VoxelKey([1, 1, 0]).child_index(15), 3);
    }
}
