//! An Ouster OS1-64-like spinning LiDAR.
//!
//! 64 rings evenly spaced over the vertical field of view (default +-16.6
//! deg), 1024 columns over 360 deg, 10 Hz. Each beam is cast against the
//! scene (glass is transparent to it); the range gets Gaussian noise (default
//! 2 cm); returns beyond `max_range` (default 30 m) or closer than
//! `min_range` are dropped, as the dataset's clouds hold returns only.
//! Points are in the LiDAR frame (x forward, y left, z up), column-major
//! (all rings of column 0, then column 1, ...), with an intensity of
//! `100 * reflectivity * |cos(incidence)|` (a calibrated-reflectivity-like
//! value, 0-100). A scan is taken from one pose (no motion skew within the
//! 0.1 s sweep).

use crate::math::{Rand, dot, scale};
use crate::scene::Scene;
use radarflow_kinds::Pose;

/// The LiDAR's parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct LidarModel {
    /// Rings (default 64).
    pub rings: usize,
    /// Columns per revolution (default 1024).
    pub columns: usize,
    /// Half the vertical field of view, degrees (default 16.6).
    pub half_fov_deg: f64,
    /// Farthest return, m (default 30).
    pub max_range: f64,
    /// Nearest return, m (default 0.3).
    pub min_range: f64,
    /// Range noise (1 sigma), m (default 0.02).
    pub range_noise: f64,
    /// Scans per second (default 10).
    pub rate_hz: f64,
}

impl Default for LidarModel {
    fn default() -> Self {
        LidarModel {
            rings: 64,
            columns: 1024,
            half_fov_deg: 16.6,
            max_range: 30.0,
            min_range: 0.3,
            range_noise: 0.02,
            rate_hz: 10.0,
        }
    }
}

impl LidarModel {
    /// Ring elevations, radians, bottom ring first.
    pub fn ring_elevations(&self) -> Vec<f64> {
        let h = self.half_fov_deg.to_radians();
        (0..self.rings)
            .map(|i| -h + 2.0 * h * i as f64 / (self.rings - 1).max(1) as f64)
            .collect()
    }

    /// Most points a scan can have.
    pub fn max_points(&self) -> usize {
        self.rings * self.columns
    }

    /// One scan from `pose` (T_world<-lidar), points in the LiDAR frame.
    pub fn scan(&self, scene: &Scene, pose: &Pose, rng: &mut Rand) -> Vec<[f32; 4]> {
        let els: Vec<(f64, f64)> = self.ring_elevations().iter().map(|e| e.sin_cos()).collect();
        let mut out = Vec::with_capacity(self.max_points());
        let o = pose.translation;
        for c in 0..self.columns {
            let az = std::f64::consts::TAU * c as f64 / self.columns as f64;
            let (sa, ca) = az.sin_cos();
            for &(se, ce) in &els {
                let d_local = [ce * ca, ce * sa, se];
                let d = pose.rotate(d_local);
                let noise = self.range_noise * rng.normal();
                let Some(hit) = scene.cast(o, d, self.max_range, |p| {
                    p.material.props().lidar_transparent
                }) else {
                    continue;
                };
                if hit.t < self.min_range {
                    continue;
                }
                let r = hit.t + noise;
                let refl = scene.patches[hit.patch].material.props().lidar_reflectivity;
                let intensity = 100.0 * refl * dot(hit.normal, d).abs();
                let p = scale(d_local, r);
                out.push([p[0] as f32, p[1] as f32, p[2] as f32, intensity as f32]);
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{Stream, rng_for};
    use crate::scene::{Material, Patch, SceneKind};

    fn wall_scene(distance: f64) -> Scene {
        // One big wall at x = distance facing the sensor.
        let wall = Patch::new(
            [distance, -50.0, -50.0],
            [0.0, 0.0, 100.0],
            [0.0, 100.0, 0.0],
            Material::Concrete,
            false,
        );
        Scene {
            kind: SceneKind::Lab,
            seed: 0,
            patches: vec![wall],
            route: vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]],
            turn_radius: 0.5,
            flight_height: 1.0,
            ceiling: 3.0,
        }
    }

    #[test]
    fn rings_span_and_wall_range() {
        let m = LidarModel::default();
        let els = m.ring_elevations();
        assert_eq!(els.len(), 64);
        assert!((els[0].to_degrees() + 16.6).abs() < 1e-9);
        assert!((els[63].to_degrees() - 16.6).abs() < 1e-9);
        let scene = wall_scene(5.0);
        let pts = m.scan(&scene, &Pose::IDENTITY, &mut rng_for(1, Stream::Lidar, 0));
        // The wall is within 30 m for |azimuth| < acos(5 / 30) = 80.4 deg: 457 columns.
        assert!(
            pts.len() > 64 * 450 && pts.len() < 64 * 465,
            "{}",
            pts.len()
        );
        let rings: std::collections::BTreeSet<i64> = pts
            .iter()
            .map(|p| {
                let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
                ((p[2] / r).asin().to_degrees() * 100.0).round() as i64
            })
            .collect();
        assert_eq!(rings.len(), 64);
        // Straight ahead (column 0): all rings see the wall at 5 m / cos(el).
        let mut sq = 0.0;
        let mut n = 0;
        for p in pts.iter().filter(|p| p[1].abs() < 1e-3 * p[0]) {
            let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() as f64;
            let el = (p[2] as f64 / r).asin();
            let err = r - 5.0 / el.cos();
            assert!(err.abs() < 0.1, "{err}");
            sq += err * err;
            n += 1;
        }
        assert_eq!(n, 64);
        let rms = (sq / n as f64).sqrt();
        assert!(rms > 0.005 && rms < 0.04, "range noise rms {rms}");
    }

    #[test]
    fn glass_is_transparent_and_far_walls_are_dropped() {
        let mut scene = wall_scene(40.0);
        let m = LidarModel::default();
        assert!(
            m.scan(&scene, &Pose::IDENTITY, &mut rng_for(1, Stream::Lidar, 0))
                .is_empty()
        );
        scene.patches[0] = Patch::new(
            [5.0, -50.0, -50.0],
            [0.0, 0.0, 100.0],
            [0.0, 100.0, 0.0],
            Material::Glass,
            false,
        );
        assert!(
            m.scan(&scene, &Pose::IDENTITY, &mut rng_for(1, Stream::Lidar, 0))
                .is_empty()
        );
    }
}
