//! Pictures of radar data, as PNG files:
//!
//! - `native_N.png`: intensity in native coordinates (range up, azimuth
//!   across with left on the left), max over elevation, log scale, colour map;
//! - `topdown_N.png`: the same back-projected onto the ground plane (x
//!   forward = up, y left = left, 1 m grid), with the LiDAR scan in white;
//! - `depth_N.png`: the LiDAR depth image (elevation up, azimuth across,
//!   near = bright; invalid pixels dark grey).
//!
//! The `render-sink` plugin draws them from a graph ([`depth_pictures`] draws
//! a depth estimate against its label); [`render_sequence`]
//! draws them straight from a ColoRadar sequence folder (`radarflow render`).

#![warn(missing_docs)]

pub mod depth_pictures;

pub use depth_pictures::DepthPictures;

use radarflow_core::prelude::*;
use radarflow_kinds::coloradar::{Sequence, nearest};
use radarflow_kinds::lidar::{nearest_bin, project};
pub use radarflow_kinds::picture::{Image, colormap};
use radarflow_kinds::{DepthImage, PointCloud, RadarVolume};
use std::path::{Path, PathBuf};

/// Max over elevation of `heat` ([elev][azim][range][2]) in log10, as
/// `[azim][range]`, with its (min, max).
fn log_slice(heat: &[f32], ne: usize, na: usize, nr: usize) -> (Vec<f32>, f32, f32) {
    let mut s = vec![f32::NEG_INFINITY; na * nr];
    for e in 0..ne {
        for a in 0..na {
            for r in 0..nr {
                let v = heat[((e * na + a) * nr + r) * 2];
                let o = &mut s[a * nr + r];
                *o = o.max(v);
            }
        }
    }
    let mut lo = f32::INFINITY;
    let mut hi = f32::NEG_INFINITY;
    for v in s.iter_mut() {
        *v = (v.max(0.0) + 1e-6).log10();
        lo = lo.min(*v);
        hi = hi.max(*v);
    }
    (s, lo, hi)
}

fn norm(v: f32, lo: f32, hi: f32) -> f32 {
    if hi > lo { (v - lo) / (hi - lo) } else { 0.0 }
}

/// Pixels per bin in the native picture.
const NATIVE_SCALE: usize = 4;

/// The native (range x azimuth) picture of a heat volume.
pub fn render_native(heat: &[f32], ne: usize, na: usize, nr: usize) -> Image {
    let (s, lo, hi) = log_slice(heat, ne, na, nr);
    let mut img = Image::filled(na * NATIVE_SCALE, nr * NATIVE_SCALE, [0, 0, 0]);
    for y in 0..img.height {
        let r = nr - 1 - y / NATIVE_SCALE; // far range at the top
        for x in 0..img.width {
            let a = na - 1 - x / NATIVE_SCALE; // positive azimuth (left) on the left
            img.put(x as i64, y as i64, colormap(norm(s[a * nr + r], lo, hi)));
        }
    }
    img
}

/// Metres per pixel of the top-down picture.
pub const TOPDOWN_RES: f32 = 0.02;

/// The top-down picture: heat back-projected (x forward up, y left left) out
/// to the last range bin, a 1 m grid, and `points` (cascade frame) in white.
pub fn render_topdown(
    heat: &[f32],
    azimuth: &[f32],
    range: &[f32],
    ne: usize,
    points: impl Iterator<Item = [f32; 4]>,
) -> Image {
    let (na, nr) = (azimuth.len(), range.len());
    let (s, lo, hi) = log_slice(heat, ne, na, nr);
    let r_max = range.last().copied().unwrap_or(1.0);
    let half = (r_max / TOPDOWN_RES).ceil() as usize;
    let (w, h) = (2 * half + 1, half + 1);
    let mut img = Image::filled(w, h, [0, 0, 0]);
    let to_xy = |px: usize, py: usize| {
        (
            (h - 1 - py) as f32 * TOPDOWN_RES,
            (half as f32 - px as f32) * TOPDOWN_RES,
        )
    };
    for py in 0..h {
        for px in 0..w {
            let (x, y) = to_xy(px, py);
            let r = x.hypot(y);
            let (Some(a), Some(ri)) = (nearest_bin(azimuth, y.atan2(x)), nearest_bin(range, r))
            else {
                continue;
            };
            img.put(px as i64, py as i64, colormap(norm(s[a * nr + ri], lo, hi)));
        }
    }
    // 1 m grid.
    let step = (1.0 / TOPDOWN_RES).round() as usize;
    for py in 0..h {
        for px in 0..w {
            let gx = (h - 1 - py).is_multiple_of(step);
            let gy = px.abs_diff(half).is_multiple_of(step);
            if gx || gy {
                let o = (py * w + px) * 3;
                for c in 0..3 {
                    img.rgb[o + c] = img.rgb[o + c].saturating_add(40).max(60);
                }
            }
        }
    }
    for p in points {
        let px = half as f32 - p[1] / TOPDOWN_RES;
        let py = (h - 1) as f32 - p[0] / TOPDOWN_RES;
        if px >= 0.0 && py >= 0.0 {
            img.put(px as i64, py as i64, [255, 255, 255]);
        }
    }
    img
}

/// Pixels per depth-image pixel.
const DEPTH_SCALE: usize = 4;

/// The depth image picture: near = bright, invalid dark grey.
pub fn render_depth(depth: &[f32], valid: &[u8], ne: usize, na: usize, r_max: f32) -> Image {
    let mut img = Image::filled(na * DEPTH_SCALE, ne * DEPTH_SCALE, [0, 0, 0]);
    for y in 0..img.height {
        let e = ne - 1 - y / DEPTH_SCALE; // up at the top
        for x in 0..img.width {
            let a = na - 1 - x / DEPTH_SCALE; // left on the left
            let i = e * na + a;
            let c = if valid[i] != 0 {
                colormap(1.0 - depth[i] / r_max)
            } else {
                [40, 40, 40]
            };
            img.put(x as i64, y as i64, c);
        }
    }
    img
}

/// The `render-sink` plugin.
pub struct RenderSink {
    out_dir: PathBuf,
    every: u64,
    seen: u64,
    written: u64,
}

/// Params of `render-sink`.
#[derive(Params)]
pub struct RenderParams {
    /// output folder
    #[param(default = "render")]
    out_dir: String,
    /// frame stride
    #[param(default = 1, range = 1..=1e9)]
    every: u64,
}

/// Ports of `render-sink`.
#[derive(Ports)]
pub struct RenderPorts {
    /// heat volume
    #[input(schema = RadarVolume::schema(None, None, None))]
    radar: Port,
    /// scan in the radar frame
    #[input(schema = PointCloud::schema(None))]
    lidar: Port,
    /// depth image
    #[input(schema = DepthImage::schema(None, None))]
    depth: Port,
}
const IO: RenderPorts = RenderPorts::PORTS;

impl Stage for RenderSink {
    const NAME: &'static str = "render-sink";
    const SUMMARY: &'static str = "PNG pictures: native and top-down heat with LiDAR, depth image.";
    const DOC: &'static str = "Writes `native_N.png` and `topdown_N.png` from `radar` (with the `lidar` scan drawn over the \
                  top-down view when connected) and `depth_N.png` from `depth`, N the message sequence, every \
                  `every` frames, into `out_dir` (relative to the graph file; created).";
    const VERSION: &'static str = env!("CARGO_PKG_VERSION");
    type Params = RenderParams;
    type Ports = RenderPorts;

    fn new(params: RenderParams, ctx: &NodeContext) -> Result<Self, PluginError> {
        let out_dir = ctx.resolve_path(&params.out_dir);
        // Creates the folder and proves it writable now, not at the first picture.
        radarflow_core::output_path::ensure_writable_dir(&out_dir)
            .map_err(|e| PluginError::new(format!("param `out_dir`: {e}")))?;
        Ok(RenderSink {
            out_dir,
            every: params.every.max(1),
            seen: 0,
            written: 0,
        })
    }

    fn process(&mut self, inputs: &Inputs, _outputs: &mut Outputs) -> Result<Flow, PluginError> {
        let k = self.seen;
        self.seen += 1;
        if !k.is_multiple_of(self.every) {
            return Ok(Flow::Continue);
        }
        let seq = inputs.first().map_or(k, |m| m.header().sequence);
        if let Some(radar) = inputs.get(IO.radar) {
            let v = RadarVolume::view(radar)?;
            let (ne, na, nr) = v.dims();
            render_native(v.heat(), ne, na, nr)
                .save_png(&self.out_dir.join(format!("native_{seq:06}.png")))
                .map_err(|e| e.to_string())?;
            let cloud = inputs.get(IO.lidar).map(PointCloud::view).transpose()?;
            let pts = cloud.iter().flat_map(|c| c.iter());
            render_topdown(v.heat(), v.azimuth(), v.range(), ne, pts)
                .save_png(&self.out_dir.join(format!("topdown_{seq:06}.png")))
                .map_err(|e| e.to_string())?;
        }
        if let Some(depth) = inputs.get(IO.depth) {
            let d = DepthImage::view(depth)?;
            let (ne, na) = d.dims();
            let r_max = inputs
                .get("radar")
                .and_then(|r| RadarVolume::view(r).ok())
                .and_then(|v| v.range().last().copied())
                .unwrap_or(7.59);
            render_depth(d.depth(), d.valid(), ne, na, r_max)
                .save_png(&self.out_dir.join(format!("depth_{seq:06}.png")))
                .map_err(|e| e.to_string())?;
        }
        self.written += 1;
        Ok(Flow::Continue)
    }
}

/// Renders the first `frames` frames (0: all) of a ColoRadar sequence (calib
/// at `<seq>/../calib`) into `out_dir`; the depth image uses elevation rows
/// 8..24 and empty depth 10 m. Returns the number of frames drawn.
pub fn render_sequence(seq_dir: &Path, out_dir: &Path, frames: usize) -> Result<usize, String> {
    let seq = Sequence::open(seq_dir, None).map_err(|e| e.to_string())?;
    std::fs::create_dir_all(out_dir).map_err(|e| format!("{}: {e}", out_dir.display()))?;
    let h = &seq.calib.heatmap;
    let (ne, na, nr) = (h.num_elevation_bins, h.num_azimuth_bins, h.num_range_bins);
    let azimuth: Vec<f32> = h.azimuth_bins.iter().map(|&x| x as f32).collect();
    let range: Vec<f32> = h.ranges().iter().map(|&x| x as f32).collect();
    let (lo, hi) = (8.min(ne), 24.min(ne));
    let elevation: Vec<f32> = h.elevation_bins[lo..hi].iter().map(|&x| x as f32).collect();
    let tf = seq.cascade_from_lidar();
    let n = if frames == 0 {
        seq.frames()
    } else {
        frames.min(seq.frames())
    };
    let mut depth = vec![0f32; elevation.len() * na];
    let mut valid = vec![0u8; depth.len()];
    for k in 0..n {
        let heat = seq.read_heatmap(k).map_err(|e| e.to_string())?;
        let pts: Vec<[f32; 4]> = match nearest(&seq.lidar_stamps, seq.radar_stamps[k]) {
            Some(i) => seq
                .read_lidar(i)
                .map_err(|e| e.to_string())?
                .into_iter()
                .map(|p| {
                    let q = tf.apply([p[0] as f64, p[1] as f64, p[2] as f64]);
                    [q[0] as f32, q[1] as f32, q[2] as f32, p[3]]
                })
                .collect(),
            None => Vec::new(),
        };
        render_native(&heat, ne, na, nr)
            .save_png(&out_dir.join(format!("native_{k:06}.png")))
            .map_err(|e| e.to_string())?;
        render_topdown(&heat, &azimuth, &range, ne, pts.iter().copied())
            .save_png(&out_dir.join(format!("topdown_{k:06}.png")))
            .map_err(|e| e.to_string())?;
        let r_max = range.last().copied().unwrap_or(7.59);
        project(
            pts.iter().copied(),
            &azimuth,
            &elevation,
            r_max,
            10.0,
            &mut depth,
            &mut valid,
        );
        render_depth(&depth, &valid, elevation.len(), na, r_max)
            .save_png(&out_dir.join(format!("depth_{k:06}.png")))
            .map_err(|e| e.to_string())?;
    }
    Ok(n)
}

/// Registers this crate's plugins (`RenderSink`, `DepthPictures`) in `registry`: what the
/// `radarflow` binary's `builtin_registry` calls for every plugin crate in its
/// `[dependencies]`.
pub fn register(registry: &mut radarflow_core::PluginRegistry) {
    registry
        .register::<RenderSink>()
        .register::<DepthPictures>();
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_hot_bin_shows_where_it_should() {
        let (ne, na, nr) = (2, 8, 16);
        let mut heat = vec![0f32; ne * na * nr * 2];
        let (a, r) = (2, 10);
        heat[((na + a) * nr + r) * 2] = 1000.0;
        let img = render_native(&heat, ne, na, nr);
        let (x, y) = (
            (na - 1 - a) * NATIVE_SCALE + 1,
            (nr - 1 - r) * NATIVE_SCALE + 1,
        );
        let o = (y * img.width + x) * 3;
        assert_eq!(&img.rgb[o..o + 3], &colormap(1.0));
        assert_eq!(&img.rgb[0..3], &colormap(0.0));
        // Top-down: a point 2 m ahead, 1 m left is drawn white there.
        let az: Vec<f32> = (0..na).map(|i| -1.0 + i as f32 * 2.0 / 7.0).collect();
        let range: Vec<f32> = (0..nr).map(|i| (i + 1) as f32 * 0.25).collect();
        let img = render_topdown(&heat, &az, &range, ne, [[2.0, 1.0, 0.0, 1.0]].into_iter());
        let half = (4.0 / TOPDOWN_RES).ceil() as usize;
        let (px, py) = (half - 50, half - 100);
        let o = (py * img.width + px) * 3;
        assert_eq!(&img.rgb[o..o + 3], &[255, 255, 255]);
        let dir = std::env::temp_dir().join(format!("rf-render-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("t.png");
        img.save_png(&f).unwrap();
        assert_eq!(&std::fs::read(&f).unwrap()[1..4], b"PNG");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn an_unwritable_out_dir_is_refused_when_the_node_is_created() {
        let new_error = |out_dir: &str| {
            // A typed stage fills in the defaults of the params not given.
            let params = Params::new().with("out_dir", ParamValue::String(out_dir.into()));
            <RenderSink as Plugin>::new(&params, &NodeContext::default())
                .err()
                .map(|e| e.to_string())
                .unwrap_or_default()
        };
        let dir = tempfile::tempdir().unwrap();
        let plain = dir.path().join("plain");
        std::fs::write(&plain, "x").unwrap();
        let e = new_error(&plain.join("out").display().to_string());
        assert!(
            e.starts_with("param `out_dir`: cannot create directory"),
            "{e}"
        );
        let e = new_error("/proc");
        assert!(
            e.starts_with("param `out_dir`: cannot write in /proc"),
            "{e}"
        );
        assert_eq!(new_error(&dir.path().join("out").display().to_string()), "");
    }
}
