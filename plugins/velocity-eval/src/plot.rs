//! The PNG plot of estimated and true velocity over time, one panel per axis.
//!
//! Layout (no text: the crate has no font): three panels stacked, vx on top,
//! then vy, vz; time runs left to right over the sequence. In each panel the
//! vertical scale is shared by all three axes, symmetric about zero, the
//! largest |value| rounded up to 0.5 m/s; light grey lines every 0.5 m/s,
//! a darker line at zero, light grey ticks every second. Ground truth is
//! black, the estimate red, and frames whose estimate is flagged
//! (`TooFewPoints`, `Degenerate`) are marked by a blue square at the
//! panel's bottom edge instead of a red point. The scale is written into
//! the evaluation JSON (`plot_scale_mps`).

use crate::rmse::FrameRecord;
use radarflow_kinds::picture::Image;
use std::path::Path;

/// Plot width, px.
pub const WIDTH: usize = 900;
/// Height of one panel, px.
pub const PANEL_HEIGHT: usize = 200;
const MARGIN: usize = 10;

const GRID: [u8; 3] = [225, 225, 225];
const AXIS: [u8; 3] = [150, 150, 150];
const TRUTH: [u8; 3] = [0, 0, 0];
const ESTIMATE: [u8; 3] = [220, 30, 30];
const FLAGGED: [u8; 3] = [40, 80, 220];

/// A 5 x 5 square centred at pixel (`x`, `y`).
fn square(c: &mut Image, x: f64, y: f64, colour: [u8; 3]) {
    for dy in -2..=2 {
        for dx in -2..=2 {
            c.put(x.round() as i64 + dx, y.round() as i64 + dy, colour);
        }
    }
}

/// The vertical half-range shared by the panels, m/s: the largest |value|
/// of the usable estimates and the truth, rounded up to 0.5.
pub fn scale_of(frames: &[FrameRecord]) -> f64 {
    let m = frames
        .iter()
        .flat_map(|f| {
            let est = if f.usable() { f.estimate } else { [0.0; 3] };
            f.truth.into_iter().chain(est)
        })
        .filter(|x| x.is_finite())
        .fold(0.0f64, |a, x| a.max(x.abs()));
    ((m / 0.5).ceil() * 0.5).max(0.5)
}

/// Draws `frames` and writes the PNG to `path`.
pub fn write_plot(frames: &[FrameRecord], path: &Path) -> Result<(), String> {
    let height = 3 * PANEL_HEIGHT;
    let mut c = Image::filled(WIDTH, height, [255, 255, 255]);
    let scale = scale_of(frames);
    let t_end = frames
        .iter()
        .map(|f| f.time)
        .fold(0.0f64, f64::max)
        .max(1e-9);
    let plot_w = (WIDTH - 2 * MARGIN) as f64;
    let half = (PANEL_HEIGHT / 2 - MARGIN) as f64;
    let px = |t: f64| MARGIN as f64 + t / t_end * plot_w;
    for axis in 0..3 {
        let mid = (axis * PANEL_HEIGHT + PANEL_HEIGHT / 2) as f64;
        let py = |v: f64| mid - (v / scale).clamp(-1.0, 1.0) * half;
        let mut g = 0.5;
        while g <= scale + 1e-9 {
            for v in [g, -g] {
                c.line((px(0.0), py(v)), (px(t_end), py(v)), GRID);
            }
            g += 0.5;
        }
        let mut s = 0.0;
        while s <= t_end + 1e-9 {
            c.line((px(s), py(scale)), (px(s), py(-scale)), GRID);
            s += 1.0;
        }
        c.line((px(0.0), mid), (px(t_end), mid), AXIS);
        for w in frames.windows(2) {
            let (a, b) = (&w[0], &w[1]);
            c.line(
                (px(a.time), py(a.truth[axis])),
                (px(b.time), py(b.truth[axis])),
                TRUTH,
            );
            if a.usable() && b.usable() {
                c.line(
                    (px(a.time), py(a.estimate[axis])),
                    (px(b.time), py(b.estimate[axis])),
                    ESTIMATE,
                );
            }
        }
        for f in frames {
            if f.usable() {
                square(&mut c, px(f.time), py(f.estimate[axis]), ESTIMATE);
            } else {
                square(&mut c, px(f.time), py(-scale), FLAGGED);
            }
        }
    }
    for axis in 1..3 {
        let y = (axis * PANEL_HEIGHT) as f64;
        c.line((0.0, y), (WIDTH as f64, y), AXIS);
    }
    c.save_png(path).map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;
    use radarflow_kinds::VelocityQuality;

    #[test]
    fn the_plot_is_a_png_of_three_panels_with_both_curves() {
        let frames: Vec<FrameRecord> = (0..20)
            .map(|k| FrameRecord {
                time: 0.2 * k as f64,
                estimate: [0.1, 1.1 + 0.01 * k as f64, -0.05],
                truth: [0.0, 1.2, 0.0],
                quality: if k == 7 {
                    VelocityQuality::Degenerate
                } else {
                    VelocityQuality::Good
                },
            })
            .collect();
        assert_eq!(scale_of(&frames), 1.5);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("v.png");
        write_plot(&frames, &path).unwrap();
        let file = std::fs::File::open(&path).unwrap();
        let dec = png::Decoder::new(std::io::BufReader::new(file));
        let mut r = dec.read_info().unwrap();
        let mut buf = vec![0; r.output_buffer_size().unwrap()];
        let info = r.next_frame(&mut buf).unwrap();
        assert_eq!(
            (info.width, info.height),
            (WIDTH as u32, 3 * PANEL_HEIGHT as u32)
        );
        let count = |c: [u8; 3]| buf.chunks_exact(3).filter(|p| *p == c).count();
        assert!(count(TRUTH) > 3 * 500, "three truth curves");
        assert!(count(ESTIMATE) > 3 * 500, "three estimate curves");
        assert_eq!(count(FLAGGED), 3 * 25, "one flagged frame per panel");
    }
}
