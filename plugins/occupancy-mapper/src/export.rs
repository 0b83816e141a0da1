//! Exports for people: a PLY of occupied voxel centres (any point-cloud
//! viewer) and a top-down PNG with the ceiling removed above a height and
//! colour by height, like the thesis' Fig. 6.1.

use crate::key::TREE_DEPTH;
use crate::map::OccupancyMap;
use std::fmt;
use std::io::Write;
use std::path::Path;

/// Most occupied voxels an export walks (coarse leaves count as all their
/// voxels): the PLY and the top-down picture visit each one, so a map read
/// from a foreign `.bt` file with a depth-1 leaf (2^45 voxels) is refused
/// rather than written for days. 2^26 voxels is a 6.7 km^2 surface at 0.1 m.
pub const EXPORT_VOXEL_CAP: u64 = 1 << 26;

/// Most pixels of a top-down picture (3 bytes each: 768 MiB).
pub const TOP_DOWN_PIXEL_CAP: u64 = 1 << 28;

/// Why an export failed.
#[derive(Debug)]
pub enum ExportError {
    /// Writing failed.
    Io(std::io::Error),
    /// PNG encoding failed.
    Png(String),
    /// Nothing to draw: no occupied voxel below the ceiling.
    NothingToDraw,
    /// The map has more occupied voxels than [`EXPORT_VOXEL_CAP`].
    TooManyVoxels {
        /// Occupied voxels of the map.
        voxels: u64,
        /// The cap.
        cap: u64,
    },
    /// The picture would have more pixels than [`TOP_DOWN_PIXEL_CAP`].
    ImageTooLarge {
        /// Pixels across.
        width: u64,
        /// Pixels down.
        height: u64,
    },
}

impl fmt::Display for ExportError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ExportError::Io(e) => write!(f, "export i/o: {e}"),
            ExportError::Png(e) => write!(f, "png encoding: {e}"),
            ExportError::NothingToDraw => f.write_str("no occupied voxel below the ceiling"),
            ExportError::TooManyVoxels { voxels, cap } => write!(
                f,
                "the map has {voxels} occupied voxels, more than an export walks ({cap})"
            ),
            ExportError::ImageTooLarge { width, height } => write!(
                f,
                "the top-down picture would be {width} x {height} pixels, more than \
                 {TOP_DOWN_PIXEL_CAP} (lower pixels_per_voxel, or the map spans too far)"
            ),
        }
    }
}

impl std::error::Error for ExportError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            ExportError::Io(e) => Some(e),
            _ => None,
        }
    }
}

impl From<std::io::Error> for ExportError {
    fn from(e: std::io::Error) -> Self {
        ExportError::Io(e)
    }
}

/// Occupied voxels at the finest resolution (coarse leaves counted in full),
/// without expanding anything.
pub fn occupied_voxel_count(map: &OccupancyMap) -> u64 {
    map.leaves()
        .filter(|l| map.is_occupied_value(l.value))
        .map(|l| 1u64 << (3 * (TREE_DEPTH - l.depth)))
        .sum()
}

/// Calls `f` with the centre of every occupied voxel at the finest
/// resolution (coarse leaves expanded), metres; refuses a map of more than
/// [`EXPORT_VOXEL_CAP`] of them before calling `f` at all.
pub fn for_each_occupied_centre(
    map: &OccupancyMap,
    mut f: impl FnMut([f64; 3]),
) -> Result<(), ExportError> {
    let voxels = occupied_voxel_count(map);
    if voxels > EXPORT_VOXEL_CAP {
        return Err(ExportError::TooManyVoxels {
            voxels,
            cap: EXPORT_VOXEL_CAP,
        });
    }
    let conv = map.converter();
    for leaf in map.leaves() {
        if !map.is_occupied_value(leaf.value) {
            continue;
        }
        let e = 1u16 << (TREE_DEPTH - leaf.depth);
        let k = leaf.key.0;
        for z in 0..e {
            for y in 0..e {
                for x in 0..e {
                    f(conv.center(crate::VoxelKey([k[0] + x, k[1] + y, k[2] + z])));
                }
            }
        }
    }
    Ok(())
}

/// Centres of every occupied voxel at the finest resolution (coarse leaves
/// expanded), metres; at most [`EXPORT_VOXEL_CAP`] of them.
pub fn occupied_centres(map: &OccupancyMap) -> Result<Vec<[f64; 3]>, ExportError> {
    let mut out = Vec::new();
    for_each_occupied_centre(map, |c| out.push(c))?;
    Ok(out)
}

/// Writes occupied voxel centres as an ASCII PLY point cloud (streamed: no
/// copy of the points is held).
pub fn write_ply(map: &OccupancyMap, mut out: impl Write) -> Result<usize, ExportError> {
    let n = occupied_voxel_count(map);
    if n > EXPORT_VOXEL_CAP {
        return Err(ExportError::TooManyVoxels {
            voxels: n,
            cap: EXPORT_VOXEL_CAP,
        });
    }
    write!(
        out,
        "ply\nformat ascii 1.0\ncomment occupied voxel centres, resolution {} m\nelement vertex {n}\n\
         property float x\nproperty float y\nproperty float z\nend_header\n",
        map.resolution(),
    )?;
    let mut result = Ok(());
    for_each_occupied_centre(map, |p| {
        if result.is_ok() {
            result = writeln!(out, "{:.4} {:.4} {:.4}", p[0], p[1], p[2]);
        }
    })?;
    result?;
    out.flush()?;
    Ok(n as usize)
}

/// Viridis-like colour ramp (dark purple low, yellow high), `t` in [0, 1].
fn ramp(t: f64) -> [u8; 3] {
    const STOPS: [[f64; 3]; 5] = [
        [68.0, 1.0, 84.0],
        [59.0, 82.0, 139.0],
        [33.0, 145.0, 140.0],
        [94.0, 201.0, 98.0],
        [253.0, 231.0, 37.0],
    ];
    let x = t.clamp(0.0, 1.0) * 4.0;
    let i = (x.floor() as usize).min(3);
    let f = x - i as f64;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    [0, 1, 2].map(|c| (a[c] + f * (b[c] - a[c])).round() as u8)
}

/// A top-down RGB picture: `scale` x `scale` pixels per voxel column (x
/// right, y up),
/// the highest occupied voxel at or below `ceiling` coloured by its height,
/// white where there is none.
#[derive(Clone, Debug, PartialEq)]
pub struct TopDown {
    /// Pixels across (x).
    pub width: u32,
    /// Pixels down (y).
    pub height: u32,
    /// RGB bytes, row-major from the highest y.
    pub rgb: Vec<u8>,
    /// World x, y of the lowest corner, metres.
    pub origin: [f64; 2],
    /// Height range of the colour ramp, metres.
    pub z_range: [f64; 2],
}

/// Renders the top-down view with the ceiling removed above `ceiling` m,
/// each voxel column drawn as `scale` x `scale` pixels (at least 1).
pub fn top_down(map: &OccupancyMap, ceiling: f64, scale: u32) -> Result<TopDown, ExportError> {
    let scale = scale.max(1);
    // Two streamed passes over the voxels: the extent, then the heights.
    let (mut lo, mut hi) = ([f64::MAX; 3], [f64::MIN; 3]);
    for_each_occupied_centre(map, |p| {
        if p[2] <= ceiling {
            for i in 0..3 {
                lo[i] = lo[i].min(p[i]);
                hi[i] = hi[i].max(p[i]);
            }
        }
    })?;
    if lo[0] > hi[0] {
        return Err(ExportError::NothingToDraw);
    }
    let res = map.resolution();
    let (x0, y0, z0, z1) = (lo[0], lo[1], lo[2], hi[2]);
    let width = ((hi[0] - x0) / res).round() as u64 + 1;
    let height = ((hi[1] - y0) / res).round() as u64 + 1;
    let s = u64::from(scale);
    if width * height * s * s > TOP_DOWN_PIXEL_CAP {
        return Err(ExportError::ImageTooLarge {
            width: width * s,
            height: height * s,
        });
    }
    let (width, height) = (width as u32, height as u32);
    let mut top = vec![f64::NEG_INFINITY; (width as usize) * (height as usize)];
    for_each_occupied_centre(map, |p| {
        if p[2] <= ceiling {
            let c = ((p[0] - x0) / res).round() as usize;
            let r = height as usize - 1 - ((p[1] - y0) / res).round() as usize;
            let t = &mut top[r * width as usize + c];
            *t = t.max(p[2]);
        }
    })?;
    let span = (z1 - z0).max(res);
    let colour = |z: f64| {
        if z.is_finite() {
            ramp((z - z0) / span)
        } else {
            [255, 255, 255]
        }
    };
    let (w, h) = (width * scale, height * scale);
    let mut rgb = Vec::with_capacity(w as usize * h as usize * 3);
    for r in 0..h {
        for c in 0..w {
            let i = (r / scale) as usize * width as usize + (c / scale) as usize;
            rgb.extend_from_slice(&colour(top[i]));
        }
    }
    Ok(TopDown {
        width: w,
        height: h,
        rgb,
        origin: [x0 - 0.5 * res, y0 - 0.5 * res],
        z_range: [z0, z1],
    })
}

/// Writes a [`TopDown`] as PNG.
pub fn write_png(img: &TopDown, path: &Path) -> Result<(), ExportError> {
    use radarflow_kinds::picture::{CanvasError, write_rgb_png};
    write_rgb_png(path, img.width as usize, img.height as usize, &img.rgb).map_err(|e| match e {
        CanvasError::Io { source, .. } => ExportError::Io(source),
        CanvasError::Png { source, .. } => ExportError::Png(source.to_string()),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::SensorModel;

    #[test]
    fn ply_and_top_down_show_occupied_voxels_below_the_ceiling() {
        let mut m = OccupancyMap::new(0.1, SensorModel::default()).unwrap();
        let c = *m.converter();
        // A floor voxel, a wall voxel above it and a ceiling voxel at 1.05.
        for p in [[0.05, 0.05, -0.75], [0.15, 0.05, 0.35], [0.15, 0.05, 1.05]] {
            m.update_voxel(c.key(p).unwrap(), true);
        }
        m.update_voxel(c.key([0.05, 0.15, 0.0]).unwrap(), false);
        let mut ply = Vec::new();
        assert_eq!(write_ply(&m, &mut ply).unwrap(), 3);
        let text = String::from_utf8(ply).unwrap();
        assert!(text.contains("element vertex 3\n"));
        assert!(text.contains("0.1500 0.0500 1.0500"));
        let img = top_down(&m, 0.8, 1).unwrap();
        assert_eq!((img.width, img.height), (2, 1));
        assert_eq!(top_down(&m, 0.8, 3).unwrap().width, 6);
        assert!(
            (img.z_range[1] - 0.35).abs() < 1e-9,
            "ceiling voxel removed"
        );
        // Low voxel dark, high voxel bright.
        let lum = |i: usize| {
            img.rgb[3 * i..3 * i + 3]
                .iter()
                .map(|&x| u32::from(x))
                .sum::<u32>()
        };
        assert!(lum(0) < lum(1));
        let dir = tempfile::tempdir().unwrap();
        write_png(&img, &dir.path().join("t.png")).unwrap();
        assert!(matches!(
            top_down(&m, -5.0, 1),
            Err(ExportError::NothingToDraw)
        ));
    }

    #[test]
    fn exports_of_a_depth_1_leaf_or_a_span_wide_map_are_refused_not_attempted() {
        let mut bytes =
            b"# Octomap OcTree binary file\nid OcTree\nsize 2\nres 0.1\ndata\n".to_vec();
        bytes.extend_from_slice(&[0x02, 0x00]);
        let huge = crate::bt::read_bt(bytes.as_slice(), SensorModel::default()).unwrap();
        assert_eq!(occupied_voxel_count(&huge), 1 << 45);
        let mut ply = Vec::new();
        let e = write_ply(&huge, &mut ply).unwrap_err();
        assert!(matches!(e, ExportError::TooManyVoxels { voxels, .. } if voxels == 1 << 45));
        assert!(ply.is_empty(), "nothing written before the refusal");
        assert!(matches!(
            top_down(&huge, 10.0, 1),
            Err(ExportError::TooManyVoxels { .. })
        ));
        assert!(occupied_centres(&huge).is_err());
        // Two voxels at opposite corners of the key span: a 65536^2 picture.
        let mut wide = OccupancyMap::new(0.1, SensorModel::default()).unwrap();
        wide.update_voxel(crate::VoxelKey([0, 0, 0]), true);
        wide.update_voxel(crate::VoxelKey([65535, 65535, 0]), true);
        let e = top_down(&wide, 1e9, 4).unwrap_err();
        assert!(
            matches!(
                e,
                ExportError::ImageTooLarge {
                    width: 262144,
                    height: 262144
                }
            ),
            "{e}"
        );
        assert_eq!(occupied_centres(&wide).unwrap().len(), 2);
    }
}
