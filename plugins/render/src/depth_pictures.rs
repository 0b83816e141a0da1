//! Pictures of a depth estimate against its LiDAR label, as the thesis'
//! Fig. 5.1 shows them, and the estimate as a 3D point cloud.
//!
//! - `strip_N.png`: three panels stacked, each the depth image at 4 pixels
//!   per bin (elevation up, azimuth across, left on the left): the LiDAR
//!   label depth, the estimated depth (both near = bright, invalid dark
//!   grey), and the absolute error where both are valid (black = 0, bright =
//!   `max_error` or more; dark grey where either is invalid).
//! - `cloud_N.ply`: ASCII PLY in the sensor frame (x forward, y left, z up):
//!   the estimate's valid pixels unprojected, orange, over the LiDAR scan,
//!   grey (under `latest` synchronisation, before the first scan arrives, the
//!   label's pixels stand for it).
//!   Opens in MeshLab, CloudCompare or Open3D.
//!
//! The `depth-pictures` sink draws them every `every` frames.

use crate::{DEPTH_SCALE, Image, colormap, render_depth};
use radarflow_core::prelude::*;
use radarflow_kinds::{DepthImage, PointCloud};
use std::io::Write;
use std::path::{Path, PathBuf};

/// Depth (m) drawn darkest: the cascade's maximum range.
const COLOUR_RANGE_MAX: f32 = 7.59;

/// Grey rows between the panels of a strip.
const GAP: usize = 4;

/// The three-panel strip: label depth, estimated depth, absolute error.
/// `label` and `estimate` are `(depth, valid)` of the same `ne x na` image.
pub fn render_depth_strip(
    label: (&[f32], &[u8]),
    estimate: (&[f32], &[u8]),
    (ne, na): (usize, usize),
    r_max: f32,
    max_error: f32,
) -> Image {
    let top = render_depth(label.0, label.1, ne, na, r_max);
    let mid = render_depth(estimate.0, estimate.1, ne, na, r_max);
    let panel = top.height;
    let mut img = Image::filled(top.width, 3 * panel + 2 * GAP, [0, 0, 0]);
    img.rgb.fill(90);
    let row_bytes = top.width * 3;
    for (k, p) in [&top, &mid].into_iter().enumerate() {
        let o = k * (panel + GAP) * row_bytes;
        img.rgb[o..o + p.rgb.len()].copy_from_slice(&p.rgb);
    }
    let y0 = 2 * (panel + GAP);
    for y in 0..panel {
        let e = ne - 1 - y / DEPTH_SCALE;
        for x in 0..img.width {
            let a = na - 1 - x / DEPTH_SCALE;
            let i = e * na + a;
            let c = if label.1[i] != 0 && estimate.1[i] != 0 {
                colormap((estimate.0[i] - label.0[i]).abs() / max_error)
            } else {
                [40, 40, 40]
            };
            img.put(x as i64, (y0 + y) as i64, c);
        }
    }
    img
}

/// Writes an ASCII PLY of coloured points (x, y, z, red, green, blue).
pub fn write_ply(path: &Path, layers: &[(&[[f32; 3]], [u8; 3])]) -> Result<(), String> {
    let err = |e: std::io::Error| format!("{}: {e}", path.display());
    let n: usize = layers.iter().map(|(p, _)| p.len()).sum();
    let mut w = std::io::BufWriter::new(std::fs::File::create(path).map_err(err)?);
    write!(
        w,
        "ply\nformat ascii 1.0\ncomment radarflow depth-pictures\nelement vertex {n}\n\
         property float x\nproperty float y\nproperty float z\n\
         property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n"
    )
    .map_err(err)?;
    for (points, [r, g, b]) in layers {
        for [x, y, z] in points.iter() {
            writeln!(w, "{x:.4} {y:.4} {z:.4} {r} {g} {b}").map_err(err)?;
        }
    }
    w.flush().map_err(err)
}

/// The `depth-pictures` plugin.
pub struct DepthPictures {
    out_dir: PathBuf,
    every: u64,
    max_error: f32,
    seen: u64,
}

/// Colour of the estimate's points.
const ESTIMATE_COLOUR: [u8; 3] = [255, 140, 0];
/// Colour of the LiDAR points.
const LIDAR_COLOUR: [u8; 3] = [170, 170, 170];

/// Params of `depth-pictures`.
#[derive(Params)]
pub struct DepthPicturesParams {
    /// output folder
    #[param(default = "depth_pictures")]
    out_dir: String,
    /// frame stride
    #[param(default = 10, range = 1..=1e9)]
    every: u64,
    /// error (m) drawn brightest
    #[param(default = 2.0, range = 1e-3..=1e3)]
    max_error: f32,
}

/// Ports of `depth-pictures`.
#[derive(Ports)]
pub struct DepthPicturesPorts {
    /// estimated depth
    #[input(schema = DepthImage::schema(None, None))]
    estimate: Port,
    /// LiDAR label depth, valid = in range
    #[input(schema = DepthImage::schema(None, None))]
    label: Port,
    /// LiDAR scan in the radar frame
    #[input(schema = PointCloud::schema(None))]
    lidar: Port,
}
const IO: DepthPicturesPorts = DepthPicturesPorts::PORTS;

impl Stage for DepthPictures {
    const NAME: &'static str = "depth-pictures";
    const SUMMARY: &'static str =
        "PNG strips (LiDAR depth, estimate, absolute error) and PLY clouds of a depth estimate.";
    const DOC: &'static str = "Every `every` frames writes `strip_N.png` (label depth, estimated depth, absolute error \
             up to `max_error` m, as the thesis' Fig. 5.1) and `cloud_N.ply` (the estimate unprojected, \
             orange, over the LiDAR points, grey) into `out_dir` (relative to the graph file; created). \
             N is the message sequence.";
    const VERSION: &'static str = env!("CARGO_PKG_VERSION");
    type Params = DepthPicturesParams;
    type Ports = DepthPicturesPorts;

    fn new(params: DepthPicturesParams, ctx: &NodeContext) -> Result<Self, PluginError> {
        let out_dir = ctx.resolve_path(&params.out_dir);
        // Creates the folder and proves it writable now, not at the first picture.
        radarflow_core::output_path::ensure_writable_dir(&out_dir)
            .map_err(|e| PluginError::new(format!("param `out_dir`: {e}")))?;
        Ok(DepthPictures {
            out_dir,
            every: params.every.max(1),
            max_error: params.max_error,
            seen: 0,
        })
    }

    fn process(&mut self, inputs: &Inputs, _outputs: &mut Outputs) -> Result<Flow, PluginError> {
        let k = self.seen;
        self.seen += 1;
        if !k.is_multiple_of(self.every) {
            return Ok(Flow::Continue);
        }
        let (Some(est), Some(lab)) = (inputs.get(IO.estimate), inputs.get(IO.label)) else {
            return Err(format!(
                "{} needs both `{}` and `{}` connected",
                Self::NAME,
                IO.estimate.name(),
                IO.label.name()
            )
            .into());
        };
        let (est, lab) = (DepthImage::view(est)?, DepthImage::view(lab)?);
        if est.dims() != lab.dims() {
            return Err(format!(
                "estimate is {:?} (elevation x azimuth) but the label is {:?}",
                est.dims(),
                lab.dims()
            )
            .into());
        }
        let seq = inputs.first().map_or(k, |m| m.header().sequence);
        let r_max = COLOUR_RANGE_MAX;
        render_depth_strip(
            (lab.depth(), lab.valid()),
            (est.depth(), est.valid()),
            est.dims(),
            r_max,
            self.max_error,
        )
        .save_png(&self.out_dir.join(format!("strip_{seq:06}.png")))
        .map_err(|e| e.to_string())?;
        let estimate: Vec<[f32; 3]> = est.points().collect();
        let lidar: Vec<[f32; 3]> = match inputs.get(IO.lidar) {
            Some(m) => PointCloud::view(m)?
                .iter()
                .map(|p| [p[0], p[1], p[2]])
                .collect(),
            None => lab.points().collect(),
        };
        write_ply(
            &self.out_dir.join(format!("cloud_{seq:06}.ply")),
            &[(&lidar, LIDAR_COLOUR), (&estimate, ESTIMATE_COLOUR)],
        )?;
        Ok(Flow::Continue)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_strip_stacks_label_estimate_and_error_with_the_error_where_both_are_valid() {
        let (ne, na) = (2, 3);
        // Pixel (e, a) at index e * na + a; only pixel 0 valid in both.
        let label = (vec![2.0, 3.0, 4.0, 5.0, 6.0, 7.0], vec![1, 1, 0, 0, 0, 0]);
        let est = (vec![3.0, 3.0, 4.0, 5.0, 6.0, 7.0], vec![1, 0, 1, 0, 0, 0]);
        let img = render_depth_strip((&label.0, &label.1), (&est.0, &est.1), (ne, na), 7.59, 2.0);
        let panel = ne * DEPTH_SCALE;
        assert_eq!(img.width, na * DEPTH_SCALE);
        assert_eq!(img.height, 3 * panel + 2 * GAP);
        let px = |x: usize, y: usize| {
            let o = (y * img.width + x) * 3;
            [img.rgb[o], img.rgb[o + 1], img.rgb[o + 2]]
        };
        // Pixel (e 0, a 0): bottom row of a panel, rightmost column.
        let (x, y) = (img.width - 1, panel - 1);
        let err_y = 2 * (panel + GAP) + y;
        assert_eq!(px(x, err_y), colormap(0.5), "|3 - 2| / 2");
        // Pixel (e 0, a 1): label only, so no error drawn.
        assert_eq!(px(x - DEPTH_SCALE, err_y), [40, 40, 40]);
        // The middle panel is the estimate's depth picture.
        assert_eq!(px(x, panel + GAP + y), colormap(1.0 - 3.0 / 7.59));
        assert_eq!(px(x, y), colormap(1.0 - 2.0 / 7.59));
        // The gaps are grey.
        assert_eq!(px(0, panel), [90, 90, 90]);
    }

    #[test]
    fn the_ply_declares_as_many_vertices_as_it_lists() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("c.ply");
        let a = [[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]];
        let b = [[0.5, 0.0, -1.0]];
        write_ply(&path, &[(&a, [1, 2, 3]), (&b, [7, 8, 9])]).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        let (head, body) = text.split_once("end_header\n").unwrap();
        assert!(head.starts_with("ply\nformat ascii 1.0\n"));
        assert!(head.contains("element vertex 3\n"));
        let rows: Vec<&str> = body.lines().collect();
        assert_eq!(
            rows,
            [
                "1.0000 2.0000 3.0000 1 2 3",
                "4.0000 5.0000 6.0000 1 2 3",
                "0.5000 0.0000 -1.0000 7 8 9"
            ]
        );
    }

    #[test]
    fn an_unwritable_out_dir_is_refused_when_the_node_is_created() {
        let new_error = |out_dir: &str| {
            // A typed stage fills in the defaults of the params not given.
            let params = Params::new().with("out_dir", ParamValue::String(out_dir.into()));
            <DepthPictures as Plugin>::new(&params, &NodeContext::default())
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
