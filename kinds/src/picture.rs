//! Pictures as 8-bit RGB PNG files: [`Image`], a raster every picture of
//! radarflow is drawn on and written from (render's radar and depth
//! pictures, the occupancy map's top-down view, the velocity plot, the
//! trajectory picture); [`Canvas`], a top-down raster in metres (polylines and
//! dots, equal scale on both axes); and the colour maps [`colormap`]
//! (inferno-like, for magnitudes) and [`palette`] (distinct colours for
//! indices).

use std::path::{Path, PathBuf};

/// Why a picture could not be written.
#[derive(Debug)]
pub enum CanvasError {
    /// The file or its folder could not be created or written.
    Io {
        /// The picture's path.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// PNG encoding failed.
    Png {
        /// The picture's path.
        path: PathBuf,
        /// The cause.
        source: png::EncodingError,
    },
}

impl std::fmt::Display for CanvasError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Io { path, source } => {
                write!(f, "cannot write picture {}: {source}", path.display())
            }
            Self::Png { path, source } => {
                write!(f, "cannot encode picture {}: {source}", path.display())
            }
        }
    }
}

impl std::error::Error for CanvasError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Io { source, .. } => Some(source),
            Self::Png { source, .. } => Some(source),
        }
    }
}

/// An RGB raster, row-major from the top left.
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
    /// RGB bytes, `3 * width * height`.
    pub rgb: Vec<u8>,
}

impl Image {
    /// An image of `width` x `height` pixels filled with `colour`.
    pub fn filled(width: usize, height: usize, colour: [u8; 3]) -> Image {
        let mut rgb = Vec::with_capacity(width * height * 3);
        for _ in 0..width * height {
            rgb.extend_from_slice(&colour);
        }
        Image { width, height, rgb }
    }

    /// Sets pixel (column `x`, row `y`); outside the image, nothing.
    pub fn put(&mut self, x: i64, y: i64, colour: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as usize) < self.width && (y as usize) < self.height {
            let o = (y as usize * self.width + x as usize) * 3;
            self.rgb[o..o + 3].copy_from_slice(&colour);
        }
    }

    /// Pixel (column `x`, row `y`); panics outside the image.
    pub fn get(&self, x: usize, y: usize) -> [u8; 3] {
        let o = (y * self.width + x) * 3;
        [self.rgb[o], self.rgb[o + 1], self.rgb[o + 2]]
    }

    /// A one-pixel line between two pixel positions (rounded, clipped).
    pub fn line(&mut self, (x0, y0): (f64, f64), (x1, y1): (f64, f64), colour: [u8; 3]) {
        let steps = ((x1 - x0).abs().max((y1 - y0).abs()).ceil() as usize).max(1);
        for i in 0..=steps {
            let t = i as f64 / steps as f64;
            let (x, y) = (x0 + t * (x1 - x0), y0 + t * (y1 - y0));
            self.put(x.round() as i64, y.round() as i64, colour);
        }
    }

    /// Writes the image as an 8-bit RGB PNG (the folder must exist).
    pub fn save_png(&self, path: &Path) -> Result<(), CanvasError> {
        write_rgb_png(path, self.width, self.height, &self.rgb)
    }
}

/// Writes `rgb` (`3 * width * height` bytes, row-major from the top) as an
/// 8-bit RGB PNG: the one PNG writer of radarflow.
pub fn write_rgb_png(
    path: &Path,
    width: usize,
    height: usize,
    rgb: &[u8],
) -> Result<(), CanvasError> {
    let io = |source| CanvasError::Io {
        path: path.to_path_buf(),
        source,
    };
    let png = |source| CanvasError::Png {
        path: path.to_path_buf(),
        source,
    };
    let file = std::fs::File::create(path).map_err(io)?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), width as u32, height as u32);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut w = enc.write_header().map_err(png)?;
    w.write_image_data(rgb).map_err(png)?;
    w.finish().map_err(png)
}

/// An inferno-like colour map, `t` in [0, 1] (clamped; not finite = 0).
pub fn colormap(t: f32) -> [u8; 3] {
    const STOPS: [[f32; 3]; 6] = [
        [0.0, 0.0, 4.0],
        [40.0, 11.0, 84.0],
        [101.0, 21.0, 110.0],
        [188.0, 55.0, 84.0],
        [249.0, 142.0, 9.0],
        [252.0, 255.0, 164.0],
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = t * (STOPS.len() - 1) as f32;
    let i = (x.floor() as usize).min(STOPS.len() - 2);
    let f = x - i as f32;
    std::array::from_fn(|c| (STOPS[i][c] + f * (STOPS[i + 1][c] - STOPS[i][c])).round() as u8)
}

/// An RGB image mapping a world rectangle (x right, y up) to pixels.
pub struct Canvas {
    width: usize,
    height: usize,
    image: Image,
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
            image: Image::filled(width, height, [255, 255, 255]),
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
                    self.image.put(px, py, colour);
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

    /// Writes the picture as PNG, creating its folder.
    pub fn save(&self, path: &Path) -> Result<(), CanvasError> {
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(|source| CanvasError::Io {
                path: path.to_path_buf(),
                source,
            })?;
        }
        self.image.save_png(path)
    }

    /// Pixel at (column, row), for tests.
    pub fn pixel(&self, x: usize, y: usize) -> [u8; 3] {
        self.image.get(x, y)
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
    fn colormap_runs_dark_to_bright() {
        assert_eq!(colormap(0.0), [0, 0, 4]);
        assert_eq!(colormap(1.0), [252, 255, 164]);
        assert_eq!(colormap(f32::NAN), [0, 0, 4]);
        let sum = |c: [u8; 3]| c.iter().map(|&x| x as u32).sum::<u32>();
        assert!(sum(colormap(0.3)) < sum(colormap(0.7)));
    }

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
