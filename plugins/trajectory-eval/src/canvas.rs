//! A small RGB raster for top-down pictures (polylines and dots in metres,
//! equal scale on both axes), written as PNG.

use std::path::Path;

/// Why a picture could not be written.
#[derive(Debug)]
pub enum CanvasError {
    /// The file could not be created.
    Io(std::io::Error),
    /// PNG encoding failed.
    Png(png::EncodingError),
}

impl std::fmt::Display for CanvasError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Io(e) => write!(f, "cannot write picture: {e}"),
            Self::Png(e) => write!(f, "cannot encode picture: {e}"),
        }
    }
}

impl std::error::Error for CanvasError {}

/// An RGB image mapping a world rectangle (x right, y up) to pixels.
pub struct Canvas {
    width: usize,
    height: usize,
    pixels: Vec<[u8; 3]>,
    origin: [f64; 2],
    scale: f64,
}

/// A distinct colour for index `i` (golden-angle hues).
pub fn palette(i: usize) -> [u8; 3] {
    let h = (i as f64 * 137.508).rem_euclid(360.0) / 60.0;
    let x = 1.0 - (h % 2.0 - 1.0).abs();
    let (r, g, b) = match h as u32 {
        0 => (1.0, x, 0.0),
        1 => (x, 1.0, 0.0),
        2 => (0.0, 1.0, x),
        3 => (0.0, x, 1.0),
        4 => (x, 0.0, 1.0),
        _ => (1.0, 0.0, x),
    };
    let c = |v: f64| (40.0 + 200.0 * v) as u8;
    [c(r), c(g), c(b)]
}

impl Canvas {
    /// A white canvas about `size` pixels on its long side covering the
    /// bounding box of `points` with a margin.
    pub fn fitting(points: impl Iterator<Item = [f64; 2]>, size: usize) -> Canvas {
        let (mut lo, mut hi) = ([f64::MAX; 2], [f64::MIN; 2]);
        for p in points {
            if p[0].is_finite() && p[1].is_finite() {
                for k in 0..2 {
                    lo[k] = lo[k].min(p[k]);
                    hi[k] = hi[k].max(p[k]);
                }
            }
        }
        if lo[0] > hi[0] {
            (lo, hi) = ([-1.0, -1.0], [1.0, 1.0]);
        }
        let margin = 0.05 * (hi[0] - lo[0]).max(hi[1] - lo[1]).max(1.0);
        let span = [hi[0] - lo[0] + 2.0 * margin, hi[1] - lo[1] + 2.0 * margin];
        let scale = size as f64 / span[0].max(span[1]);
        let width = ((span[0] * scale).ceil() as usize).max(16);
        let height = ((span[1] * scale).ceil() as usize).max(16);
        Canvas {
            width,
            height,
            pixels: vec![[255, 255, 255]; width * height],
            origin: [lo[0] - margin, lo[1] - margin],
            scale,
        }
    }

    fn to_pixel(&self, p: [f64; 2]) -> (f64, f64) {
        (
            (p[0] - self.origin[0]) * self.scale,
            self.height as f64 - (p[1] - self.origin[1]) * self.scale,
        )
    }

    fn dot_px(&mut self, x: f64, y: f64, radius: i64, colour: [u8; 3]) {
        let (cx, cy) = (x.round() as i64, y.round() as i64);
        for dy in -radius..=radius {
            for dx in -radius..=radius {
                let (px, py) = (cx + dx, cy + dy);
                if dx * dx + dy * dy <= radius * radius
                    && px >= 0
                    && py >= 0
                    && (px as usize) < self.width
                    && (py as usize) < self.height
                {
                    self.pixels[py as usize * self.width + px as usize] = colour;
                }
            }
        }
    }

    /// A dot at world point `p`.
    pub fn dot(&mut self, p: [f64; 2], radius: i64, colour: [u8; 3]) {
        let (x, y) = self.to_pixel(p);
        if x.is_finite() && y.is_finite() {
            self.dot_px(x, y, radius, colour);
        }
    }

    /// A polyline through world points.
    pub fn polyline(&mut self, points: &[[f64; 2]], radius: i64, colour: [u8; 3]) {
        for w in points.windows(2) {
            let (a, b) = (self.to_pixel(w[0]), self.to_pixel(w[1]));
            let steps =
                ((b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil() as usize).clamp(1, 100_000);
            for s in 0..=steps {
                let t = s as f64 / steps as f64;
                self.dot_px(a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1), radius, colour);
            }
        }
    }

    /// A 1 m scale bar in the lower left corner.
    pub fn scale_bar(&mut self) {
        let p0 = [
            self.origin[0] + 0.3 / self.scale * 30.0,
            self.origin[1] + 12.0 / self.scale,
        ];
        self.polyline(&[p0, [p0[0] + 1.0, p0[1]]], 1, [0, 0, 0]);
    }

    /// Writes the picture as PNG.
    pub fn save(&self, path: &Path) -> Result<(), CanvasError> {
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(CanvasError::Io)?;
        }
        let file = std::fs::File::create(path).map_err(CanvasError::Io)?;
        let mut enc = png::Encoder::new(
            std::io::BufWriter::new(file),
            self.width as u32,
            self.height as u32,
        );
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header().map_err(CanvasError::Png)?;
        let flat: Vec<u8> = self.pixels.iter().flatten().copied().collect();
        w.write_image_data(&flat).map_err(CanvasError::Png)?;
        Ok(())
    }

    /// Pixel at (column, row), for tests.
    pub fn pixel(&self, x: usize, y: usize) -> [u8; 3] {
        self.pixels[y * self.width + x]
    }

    /// (width, height) in pixels.
    pub fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_are_drawn_where_they_belong_and_saved() {
        let pts = [[0.0, 0.0], [10.0, 5.0]];
        let mut c = Canvas::fitting(pts.iter().copied(), 200);
        let (w, h) = c.size();
        assert!(w >= 200 && h < w, "{w} x {h}");
        c.polyline(&pts, 1, [255, 0, 0]);
        let (x, y) = c.to_pixel([5.0, 2.5]);
        assert_eq!(c.pixel(x.round() as usize, y.round() as usize), [255, 0, 0]);
        assert_eq!(c.pixel(1, 1), [255, 255, 255]);
        assert_ne!(palette(0), palette(1));
        let dir = std::env::temp_dir().join(format!("radarflow-canvas-{}", std::process::id()));
        c.save(&dir.join("t.png")).unwrap();
        let bytes = std::fs::read(dir.join("t.png")).unwrap();
        assert_eq!(&bytes[1..4], b"PNG");
        std::fs::remove_dir_all(dir).unwrap();
    }
}
