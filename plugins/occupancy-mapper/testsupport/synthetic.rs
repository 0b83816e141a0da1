//! A synthetic scanner in a synthetic hallway (**synthetic data**, for
//! tests, the OctoMap comparison and benchmarks): an axis-aligned corridor
//! with box pillars, scanned by a radar-like 16 x 128 or a LiDAR-like
//! 64 x 1024 ray pattern from poses moving down the corridor.
//!
//! Test support, not part of the library: the crate's unit tests include it
//! as a private module (`src/lib.rs`), the OctoMap compatibility test and
//! the insertion benchmark through `testsupport/mod.rs`. It uses nothing of
//! the crate.

/// An axis-aligned box, metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    /// Lowest corner.
    pub min: [f64; 3],
    /// Highest corner.
    pub max: [f64; 3],
}

impl Aabb {
    /// Entry and exit distances of the ray `o + t d` (slab method), if it
    /// meets the box.
    fn slab(&self, o: [f64; 3], d: [f64; 3]) -> Option<(f64, f64)> {
        let (mut t0, mut t1) = (f64::NEG_INFINITY, f64::INFINITY);
        for i in 0..3 {
            if d[i] == 0.0 {
                if o[i] < self.min[i] || o[i] > self.max[i] {
                    return None;
                }
                continue;
            }
            let a = (self.min[i] - o[i]) / d[i];
            let b = (self.max[i] - o[i]) / d[i];
            t0 = t0.max(a.min(b));
            t1 = t1.min(a.max(b));
        }
        (t0 <= t1).then_some((t0, t1))
    }
}

/// The corridor: its inside is free, its walls, floor and ceiling and the
/// pillars reflect.
#[derive(Clone, Debug, PartialEq)]
pub struct Hallway {
    /// The free inside.
    pub inside: Aabb,
    /// Solid obstacles within it.
    pub pillars: Vec<Aabb>,
}

impl Hallway {
    /// A 24 m x 2.4 m x 2.6 m corridor (floor at z = -1.2) with a pillar
    /// every 3 m on alternating sides.
    pub fn standard() -> Hallway {
        let pillars = (0..7)
            .map(|i| {
                let x = 2.0 + 3.0 * f64::from(i);
                let y = if i % 2 == 0 { 0.75 } else { -1.2 };
                Aabb {
                    min: [x, y, -1.2],
                    max: [x + 0.45, y + 0.45, 1.4],
                }
            })
            .collect();
        Hallway {
            inside: Aabb {
                min: [-2.0, -1.2, -1.2],
                max: [22.0, 1.2, 1.4],
            },
            pillars,
        }
    }

    /// Distance from `o` along unit `d` to the first surface.
    pub fn distance(&self, o: [f64; 3], d: [f64; 3]) -> f64 {
        let mut t = self.inside.slab(o, d).map_or(0.0, |(_, exit)| exit);
        for p in &self.pillars {
            if let Some((t0, _)) = p.slab(o, d)
                && t0 > 1e-9
                && t0 < t
            {
                t = t0;
            }
        }
        t
    }
}

/// A ray pattern: one ray per (elevation, azimuth), sensor frame x forward,
/// y left, z up.
#[derive(Clone, Debug, PartialEq)]
pub struct RayPattern {
    /// Azimuth per column, radians.
    pub azimuth: Vec<f32>,
    /// Elevation per row, radians.
    pub elevation: Vec<f32>,
}

impl RayPattern {
    /// A 16 x 128 pattern like the cropped cascade radar's: angles evenly
    /// spaced in sine over +-78.3 deg azimuth and +-16.1 deg elevation
    /// (approximating the dataset's tables, not read from them).
    pub fn radar() -> RayPattern {
        let sine = |n: usize, max_deg: f64| -> Vec<f32> {
            let s = max_deg.to_radians().sin();
            (0..n)
                .map(|i| (-s + 2.0 * s * i as f64 / (n - 1) as f64).asin() as f32)
                .collect()
        };
        RayPattern {
            azimuth: sine(128, 78.32),
            elevation: sine(16, 16.12),
        }
    }

    /// A 64 x 1024 pattern like an Ouster OS1-64: 360 deg azimuth, +-16.6
    /// deg elevation evenly spaced.
    pub fn lidar() -> RayPattern {
        RayPattern {
            azimuth: (0..1024)
                .map(|i| (-std::f64::consts::PI + std::f64::consts::TAU * i as f64 / 1024.0) as f32)
                .collect(),
            elevation: (0..64)
                .map(|i| (-16.6 + 33.2 * i as f64 / 63.0).to_radians() as f32)
                .collect(),
        }
    }

    /// Rays in the pattern.
    pub fn len(&self) -> usize {
        self.azimuth.len() * self.elevation.len()
    }

    /// Whether the pattern has no rays.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// One synthetic scan: the sensor origin and world-frame endpoints.
#[derive(Clone, Debug, PartialEq)]
pub struct SyntheticScan {
    /// Sensor position, world frame.
    pub origin: [f32; 3],
    /// Ray endpoints on the first surface, world frame.
    pub points: Vec<[f32; 3]>,
    /// Depth per ray (row-major `[elevation][azimuth]`), metres.
    pub depth: Vec<f32>,
}

/// `frames` scans flying down the hallway at 0.25 m per frame with a gentle
/// yaw and height wobble, deterministic.
pub fn hallway_sequence(pattern: &RayPattern, frames: usize) -> Vec<SyntheticScan> {
    let hall = Hallway::standard();
    (0..frames)
        .map(|f| {
            let s = f as f64;
            let origin = [0.25 * s, 0.3 * (0.21 * s).sin(), 0.1 * (0.37 * s).cos()];
            let yaw = 0.2 * (0.13 * s).sin();
            let (cy, sy) = (yaw.cos(), yaw.sin());
            let mut points = Vec::with_capacity(pattern.len());
            let mut depth = Vec::with_capacity(pattern.len());
            for &el in &pattern.elevation {
                for &az in &pattern.azimuth {
                    let (el, az) = (f64::from(el), f64::from(az));
                    let d = [el.cos() * az.cos(), el.cos() * az.sin(), el.sin()];
                    let w = [cy * d[0] - sy * d[1], sy * d[0] + cy * d[1], d[2]];
                    let t = hall.distance(origin, w);
                    depth.push(t as f32);
                    points.push([
                        (origin[0] + t * w[0]) as f32,
                        (origin[1] + t * w[1]) as f32,
                        (origin[2] + t * w[2]) as f32,
                    ]);
                }
            }
            SyntheticScan {
                origin: origin.map(|x| x as f32),
                points,
                depth,
            }
        })
        .collect()
}
