//! 3D DDA ray traversal (Amanatides and Woo), exactly as OctoMap's
//! `computeRayKeys`: the voxels from the origin's up to, **excluding**, the
//! endpoint's, with the same f32/f64 arithmetic so both libraries visit the
//! same voxels, including on voxel boundaries.

use crate::occupancy::key::{KeyConverter, VoxelKey};

/// Why a ray could not be traversed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RayError {
    /// The origin or the endpoint lies outside the key span (or is NaN).
    OutOfBounds,
}

impl std::fmt::Display for RayError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("ray origin or endpoint outside the map's key span")
    }
}

impl std::error::Error for RayError {}

/// Calls `visit` with every voxel key on the ray from `origin` to `end`, the
/// origin's voxel first and the endpoint's voxel excluded. Nothing is visited
/// when both lie in one voxel.
#[inline]
pub fn for_each_ray_key(
    conv: &KeyConverter,
    origin: [f32; 3],
    end: [f32; 3],
    mut visit: impl FnMut(VoxelKey),
) -> Result<(), RayError> {
    let (Some(key_origin), Some(key_end)) = (conv.key(origin), conv.key(end)) else {
        return Err(RayError::OutOfBounds);
    };
    if key_origin == key_end {
        return Ok(());
    }
    visit(key_origin);
    let RayWalk {
        step,
        mut t_max,
        t_delta,
        length,
    } = RayWalk::new(conv, origin, end, key_origin);
    let mut current = key_origin.0;
    loop {
        let dim = if t_max[0] < t_max[1] {
            if t_max[0] < t_max[2] { 0 } else { 2 }
        } else if t_max[1] < t_max[2] {
            1
        } else {
            2
        };
        // In the span: both ends are, and the walk stays between them (or
        // stops at the length test below before leaving the box).
        current[dim] = (i32::from(current[dim]) + step[dim]) as u16;
        t_max[dim] += t_delta[dim];
        if current == key_end.0 {
            return Ok(());
        }
        // Rounding can step past the endpoint's voxel: stop at the length.
        let dist = t_max[0].min(t_max[1]).min(t_max[2]);
        if dist > length {
            return Ok(());
        }
        visit(VoxelKey(current));
    }
}

/// The set-up of one DDA walk: step direction, parameter of the next
/// border and border spacing per axis, and the ray length (all as OctoMap
/// computes them: f32 direction, f64 parameters).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct RayWalk {
    pub(crate) step: [i32; 3],
    pub(crate) t_max: [f64; 3],
    pub(crate) t_delta: [f64; 3],
    pub(crate) length: f64,
}

impl RayWalk {
    /// The walk from `origin` (in voxel `start`) towards `end`.
    #[inline]
    pub(crate) fn new(
        conv: &KeyConverter,
        origin: [f32; 3],
        end: [f32; 3],
        start: VoxelKey,
    ) -> RayWalk {
        let d = [end[0] - origin[0], end[1] - origin[1], end[2] - origin[2]];
        // OctoMap: the squared norm in f32, its square root in f64, cast to f32.
        let length = f64::from(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt() as f32;
        let dir = [d[0] / length, d[1] / length, d[2] / length];
        let res = conv.resolution();
        let mut w = RayWalk {
            step: [0; 3],
            t_max: [f64::MAX; 3],
            t_delta: [f64::MAX; 3],
            length: f64::from(length),
        };
        for i in 0..3 {
            w.step[i] = if dir[i] > 0.0 {
                1
            } else if dir[i] < 0.0 {
                -1
            } else {
                0
            };
            if w.step[i] != 0 {
                let half = (f64::from(w.step[i]) * res * 0.5) as f32;
                let border = conv.axis_coord(start.0[i]) + f64::from(half);
                w.t_max[i] = (border - f64::from(origin[i])) / f64::from(dir[i]);
                w.t_delta[i] = res / f64::from(dir[i].abs());
            }
        }
        w
    }
}

/// The keys of [`for_each_ray_key`] as a vector.
pub fn ray_keys(
    conv: &KeyConverter,
    origin: [f32; 3],
    end: [f32; 3],
) -> Result<Vec<VoxelKey>, RayError> {
    let mut keys = Vec::new();
    for_each_ray_key(conv, origin, end, |k| keys.push(k))?;
    Ok(keys)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn k(x: i32, y: i32, z: i32) -> VoxelKey {
        VoxelKey([(x + 32768) as u16, (y + 32768) as u16, (z + 32768) as u16])
    }

    #[test]
    fn axis_aligned_ray_visits_each_voxel_once_and_excludes_the_end() {
        let c = KeyConverter::new(0.1);
        // From the centre of voxel (0,0,0) to inside voxel (4,0,0).
        let keys = ray_keys(&c, [0.05, 0.05, 0.05], [0.45, 0.05, 0.05]).unwrap();
        assert_eq!(keys, vec![k(0, 0, 0), k(1, 0, 0), k(2, 0, 0), k(3, 0, 0)]);
        // Negative direction along z.
        let keys = ray_keys(&c, [0.05, 0.05, 0.05], [0.05, 0.05, -0.25]).unwrap();
        assert_eq!(keys, vec![k(0, 0, 0), k(0, 0, -1), k(0, 0, -2)]);
    }

    #[test]
    fn diagonal_ray_steps_one_axis_at_a_time() {
        let c = KeyConverter::new(0.1);
        // 45 degrees in x-y from (0.02, 0.01): x reaches its border first
        // (at t = 0.08 vs 0.09 in y), alternately.
        let keys = ray_keys(&c, [0.02, 0.01, 0.05], [0.32, 0.31, 0.05]).unwrap();
        assert_eq!(
            keys,
            vec![
                k(0, 0, 0),
                k(1, 0, 0),
                k(1, 1, 0),
                k(2, 1, 0),
                k(2, 2, 0),
                k(3, 2, 0),
            ]
        );
        // The endpoint's voxel (3,3,0) is not on the list.
        assert_eq!(c.key([0.32, 0.31, 0.05]), Some(k(3, 3, 0)));
    }

    #[test]
    fn endpoint_on_a_voxel_boundary_belongs_to_the_upper_voxel() {
        let c = KeyConverter::new(0.5);
        // 1.0 / 0.5 = 2 exactly: floor puts the endpoint in voxel 2, so the
        // ray covers voxels 0 and 1 only.
        let keys = ray_keys(&c, [0.25, 0.25, 0.25], [1.0, 0.25, 0.25]).unwrap();
        assert_eq!(keys, vec![k(0, 0, 0), k(1, 0, 0)]);
        // Going down onto the boundary 0.0 ends in voxel 0: -1 is not reached.
        let keys = ray_keys(&c, [0.25, 1.25, 0.25], [0.25, 0.0, 0.25]).unwrap();
        assert_eq!(keys, vec![k(0, 2, 0), k(0, 1, 0)]);
    }

    #[test]
    fn same_voxel_and_out_of_span_rays() {
        let c = KeyConverter::new(0.1);
        assert_eq!(ray_keys(&c, [0.01; 3], [0.09; 3]), Ok(vec![]));
        assert_eq!(
            ray_keys(&c, [0.0; 3], [1e5, 0.0, 0.0]),
            Err(RayError::OutOfBounds)
        );
        assert_eq!(
            ray_keys(&c, [f32::NAN, 0.0, 0.0], [1.0, 0.0, 0.0]),
            Err(RayError::OutOfBounds)
        );
    }
}
