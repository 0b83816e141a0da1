//! Ray-cast corridor geometry shared by the synthetic end-to-end tests: a
//! 4 m wide, 48 m long corridor (optionally with pillars: 1.2 m deep fins
//! from alternating side walls every 7 m), a 128 x 16 depth image of it,
//! and a 0.24 m-per-frame flight along it. Synthetic data.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

/// Axis-aligned rectangle: `axis` fixed at `at`, the other two in bounds.
pub struct Wall {
    axis: usize,
    at: f64,
    lo: [f64; 3],
    hi: [f64; 3],
}

/// A 4 m wide corridor (floor, ceiling, side and end walls); with `fins`
/// also pillars: 1.2 m deep fins across it from alternating side walls
/// every 7 m (what constrains motion along it).
pub fn corridor(fins: bool) -> Vec<Wall> {
    let (x0, x1, y0, y1, z0, z1) = (-3.0, 45.0, -2.0, 2.0, 0.0, 2.6);
    let lo = [x0, y0, z0];
    let hi = [x1, y1, z1];
    let fins_iter = (0..6).map(|i| {
        let x = 4.0 + 7.0 * i as f64;
        let (a, b) = if i % 2 == 0 { (0.8, y1) } else { (y0, -0.8) };
        Wall {
            axis: 0,
            at: x,
            lo: [x, a, z0],
            hi: [x, b, z1],
        }
    });
    let mut walls = vec![
        Wall {
            axis: 2,
            at: z0,
            lo,
            hi,
        },
        Wall {
            axis: 2,
            at: z1,
            lo,
            hi,
        },
        Wall {
            axis: 1,
            at: y0,
            lo,
            hi,
        },
        Wall {
            axis: 1,
            at: y1,
            lo,
            hi,
        },
        Wall {
            axis: 0,
            at: x0,
            lo,
            hi,
        },
        Wall {
            axis: 0,
            at: x1,
            lo,
            hi,
        },
    ];
    if fins {
        walls.extend(fins_iter);
    }
    walls
}

fn cast(walls: &[Wall], o: &Vector3<f64>, d: &Vector3<f64>, max: f64) -> Option<f64> {
    walls
        .iter()
        .filter_map(|w| {
            if d[w.axis].abs() < 1e-9 {
                return None;
            }
            let t = (w.at - o[w.axis]) / d[w.axis];
            let p = o + d * t;
            let inside = (0..3).all(|k| k == w.axis || (p[k] >= w.lo[k] && p[k] <= w.hi[k]));
            (t > 0.05 && t <= max && inside).then_some(t)
        })
        .min_by(|a, b| a.total_cmp(b))
}

pub fn depth_points(walls: &[Wall], pose: &Isometry3<f64>) -> Vec<Point3<f64>> {
    let mut pts = Vec::new();
    for e in 0..16 {
        let el = (-15.0 + 2.0 * e as f64).to_radians();
        for a in 0..128 {
            let az = (-64.0 + a as f64).to_radians();
            let dir = Vector3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
            let world = pose.rotation * dir;
            if let Some(t) = cast(walls, &pose.translation.vector, &world, 7.5) {
                // 2 cm of range noise, deterministic.
                let r = t + 0.02 * ((a * 31 + e * 17) % 7) as f64 / 6.0 - 0.01;
                pts.push(Point3::from(dir * r));
            }
        }
    }
    pts
}

pub fn flight(frames: usize) -> Vec<Isometry3<f64>> {
    (0..frames)
        .map(|k| {
            let s = 0.24 * k as f64;
            Isometry3::from_parts(
                Translation3::new(s, 0.3 * (s * 0.3).sin(), 1.2 + 0.1 * (s * 0.5).sin()),
                UnitQuaternion::from_euler_angles(0.0, 0.0, 0.15 * (s * 0.3).cos()),
            )
        })
        .collect()
}
