//! Exports for people: a PLY of occupied voxel centres (any point-cloud
//! viewer) and a top-down PNG with the ceiling removed above a height and
//! colour by height, like the thesis' Fig. 6.1.

use crate::key::TREE_DEPTH;
use crate::map::OccupancyMap;
use std::fmt;
use std::io::Write;
use std::path::Path;

/// Why an export failed.
#[derive(Debug)]
pub enum ExportError {
    /// Writing failed.
    Io(std::io::Error),
    /// PNG encoding failed.
    Png(String),
    /// Nothing to draw: no occupied voxel below the ceiling.
    NothingToDraw,
}

impl fmt::Display for ExportError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ExportError::Io(e) => write!(f, "export i/o: {e}"),
            ExportError::Png(e) => write!(f, "png encoding: {e}"),
            ExportError::NothingToDraw => f.write_str("no occupied voxel below the ceiling"),
        }
    }
}

impl std::error::Error for ExportError {}

impl From<std::io::Error> for ExportError {
    fn from(e: std::io::Error) -> Self {
        ExportError::Io(e)
    }
}

/// Centres of every occupied voxel at the finest resolution (coarse leaves
/// expanded), metres.
pub fn occupied_centres(map: &OccupancyMap) -> Vec<[f64; 3]> {
    let conv = map.converter();
    let mut out = Vec::new();
    for leaf in map.leaves() {
        if !map.is_occupied_value(leaf.value) {
            continue;
        }
        let e = 1u16 << (TREE_DEPTH - leaf.depth);
        let k = leaf.key.0;
        for z in 0..e {
            for y in 0..e {
                for x in 0..e {
                    out.push(conv.center(crate::VoxelKey([k[0] + x, k[1] + y, k[2] + z])));
                }
            }
        }
    }
    out
}

/// Writes occupied voxel centres as an ASCII PLY point cloud.
pub fn write_ply(map: &OccupancyMap, mut out: impl Write) -> Result<usize, ExportError> {
    let pts = occupied_centres(map);
    write!(
        out,
        "ply\nformat ascii 1.0\ncomment occupied voxel centres, resolution {} m\nelement vertex {}\n\
         property float x\nproperty float y\nproperty float z\nend_header\n",
        map.resolution(),
        pts.len()
    )?;
    for p in &pts {
        writeln!(out, "{:.4} {:.4} {:.4}", p[0], p[1], p[2])?;
    }
    out.flush()?;
    Ok(pts.len())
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
    let pts: Vec<[f64; 3]> = occupied_centres(map)
        .into_iter()
        .filter(|p| p[2] <= ceiling)
        .collect();
    if pts.is_empty() {
        return Err(ExportError::NothingToDraw);
    }
    let res = map.resolution();
    let fold =
        |f: fn(f64, f64) -> f64, i: usize, init: f64| pts.iter().fold(init, |a, p| f(a, p[i]));
    let (x0, x1) = (fold(f64::min, 0, f64::MAX), fold(f64::max, 0, f64::MIN));
    let (y0, y1) = (fold(f64::min, 1, f64::MAX), fold(f64::max, 1, f64::MIN));
    let (z0, z1) = (fold(f64::min, 2, f64::MAX), fold(f64::max, 2, f64::MIN));
    let width = ((x1 - x0) / res).round() as u32 + 1;
    let height = ((y1 - y0) / res).round() as u32 + 1;
    let mut top = vec![f64::NEG_INFINITY; (width * height) as usize];
    for p in &pts {
        let c = ((p[0] - x0) / res).round() as u32;
        let r = height - 1 - ((p[1] - y0) / res).round() as u32;
        let t = &mut top[(r * width + c) as usize];
        *t = t.max(p[2]);
    }
    let span = (z1 - z0).max(res);
    let colour = |z: f64| {
        if z.is_finite() {
            ramp((z - z0) / span)
        } else {
            [255, 255, 255]
        }
    };
    let (w, h) = (width * scale, height * scale);
    let mut rgb = Vec::with_capacity((w * h * 3) as usize);
    for r in 0..h {
        for c in 0..w {
            rgb.extend_from_slice(&colour(top[((r / scale) * width + c / scale) as usize]));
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
    let f = std::io::BufWriter::new(std::fs::File::create(path)?);
    let mut enc = png::Encoder::new(f, img.width, img.height);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut w = enc
        .write_header()
        .map_err(|e| ExportError::Png(e.to_string()))?;
    w.write_image_data(&img.rgb)
        .map_err(|e| ExportError::Png(e.to_string()))?;
    w.finish().map_err(|e| ExportError::Png(e.to_string()))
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
}
