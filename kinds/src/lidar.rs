//! The LiDAR-to-radar-grid projection: a scan (already in the radar frame)
//! into the radar's cylindrical depth image, the label for training and
//! evaluation (the `lidar-depth` stage, the depth net's data set and the
//! pictures of `render` share it).
//!
//! For each point: `az = atan2(y, x)`, `el = asin(z / r)`, the nearest bin of
//! the angle tables (sorted, binary search), keeping the nearest range per
//! pixel. Points outside the tables' span (more than half the end bins'
//! spacing beyond the first or last centre) are ignored, not clamped into the
//! border bins.

/// Nearest index of `x` in ascending `table`, or `None` when `x` lies more
/// than half a bin outside the table's ends.
pub fn nearest_bin(table: &[f32], x: f32) -> Option<usize> {
    let n = table.len();
    if n == 0 || !x.is_finite() {
        return None;
    }
    if n == 1 {
        return Some(0);
    }
    let lo_edge = table[0] - 0.5 * (table[1] - table[0]);
    let hi_edge = table[n - 1] + 0.5 * (table[n - 1] - table[n - 2]);
    if x < lo_edge || x > hi_edge {
        return None;
    }
    let i = table.partition_point(|&t| t < x);
    Some(if i == 0 {
        0
    } else if i == n {
        n - 1
    } else if x - table[i - 1] <= table[i] - x {
        i - 1
    } else {
        i
    })
}

/// Projects points into a depth image over the given tables; returns
/// `(depth, valid)`, row-major `[elev][azim]`.
pub fn project(
    points: impl Iterator<Item = [f32; 4]>,
    azimuth: &[f32],
    elevation: &[f32],
    r_max: f32,
    empty: f32,
    depth: &mut [f32],
    valid: &mut [u8],
) {
    let na = azimuth.len();
    depth.fill(f32::INFINITY);
    for p in points {
        let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
        if r.is_nan() || r <= 0.0 || !r.is_finite() {
            continue;
        }
        let az = p[1].atan2(p[0]);
        let el = (p[2] / r).clamp(-1.0, 1.0).asin();
        let (Some(a), Some(e)) = (nearest_bin(azimuth, az), nearest_bin(elevation, el)) else {
            continue;
        };
        let d = &mut depth[e * na + a];
        if r < *d {
            *d = r;
        }
    }
    for (d, v) in depth.iter_mut().zip(valid.iter_mut()) {
        if d.is_infinite() {
            *d = empty;
        }
        *v = u8::from(*d < r_max);
    }
}
