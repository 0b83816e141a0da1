//! Several planes from a point set by RANSAC (as Open3D's segment_plane,
//! repeated after removing each plane's inliers), each refitted by least
//! squares on its inliers, with its centroid and extent.

use crate::backend::plane::Plane;
use nalgebra::{Matrix3, Point3, SymmetricEigen, Vector3};
use rand_chacha::ChaCha8Rng;
use rand_core::{Rng, SeedableRng};

/// Settings of the extraction.
#[derive(Clone, Debug, PartialEq)]
pub struct RansacParams {
    /// Inlier distance from the plane, m.
    pub distance_threshold: f64,
    /// Random 3-point hypotheses per plane.
    pub iterations: usize,
    /// Most planes per point set.
    pub max_planes: usize,
    /// Fewest inliers of a plane.
    pub min_inliers: usize,
    /// Smallest in-plane extent along both principal axes, m.
    pub min_extent: f64,
    /// Seed of the hypotheses.
    pub seed: u64,
}

impl Default for RansacParams {
    fn default() -> Self {
        RansacParams {
            distance_threshold: 0.08,
            iterations: 300,
            max_planes: 6,
            min_inliers: 120,
            min_extent: 1.0,
            seed: 0,
        }
    }
}

/// One extracted plane.
#[derive(Clone, Debug, PartialEq)]
pub struct DetectedPlane {
    /// The plane, canonical sign (`d >= 0`: normal towards the origin side).
    pub plane: Plane,
    /// Mean of the inliers.
    pub centroid: Vector3<f64>,
    /// Spread of the inliers along the two in-plane principal axes, m
    /// (largest first).
    pub extent: [f64; 2],
    /// Root-mean-square distance of the inliers from the plane, m: how
    /// flat the depth source sees the surface. The inliers are the points
    /// within the RANSAC threshold, so it never exceeds that threshold and
    /// reads low where the surface is seen much thicker.
    pub rms_distance: f64,
    /// The inliers.
    pub points: Vec<Point3<f64>>,
}

/// Least-squares plane of `points` (the smallest principal axis), its
/// centroid and in-plane axes.
fn fit(points: &[Point3<f64>]) -> Option<(Plane, Vector3<f64>, [Vector3<f64>; 2])> {
    let n = points.len() as f64;
    let c = points.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / n;
    let mut cov = Matrix3::zeros();
    for p in points {
        let d = p.coords - c;
        cov += d * d.transpose();
    }
    let eig = SymmetricEigen::new(cov / n);
    let mut order = [0, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    let normal = eig.eigenvectors.column(order[0]).into_owned();
    let plane = Plane::from_normal_distance(&normal, -normal.dot(&c)).ok()?;
    let axes = [
        eig.eigenvectors.column(order[2]).into_owned(),
        eig.eigenvectors.column(order[1]).into_owned(),
    ];
    Some((plane.canonical(), c, axes))
}

fn inliers(points: &[Point3<f64>], plane: &Plane, threshold: f64) -> Vec<usize> {
    let (n, d) = (plane.normal(), plane.offset());
    (0..points.len())
        .filter(|&i| (n.dot(&points[i].coords) + d).abs() < threshold)
        .collect()
}

fn best_hypothesis(
    points: &[Point3<f64>],
    p: &RansacParams,
    rng: &mut ChaCha8Rng,
) -> Option<Plane> {
    let len = points.len() as u64;
    let mut best: Option<(usize, Plane)> = None;
    for _ in 0..p.iterations {
        let i = (rng.next_u64() % len) as usize;
        let j = (rng.next_u64() % len) as usize;
        let k = (rng.next_u64() % len) as usize;
        let (a, b, c) = (points[i].coords, points[j].coords, points[k].coords);
        let n = (b - a).cross(&(c - a));
        let Ok(plane) = Plane::from_normal_distance(&n, -n.dot(&a)) else {
            continue;
        };
        let (u, d) = (plane.normal(), plane.offset());
        let count = points
            .iter()
            .filter(|q| (u.dot(&q.coords) + d).abs() < p.distance_threshold)
            .count();
        if best.as_ref().is_none_or(|(c, _)| count > *c) {
            best = Some((count, plane));
        }
    }
    best.map(|(_, plane)| plane)
}

/// Extracts up to `max_planes` planes from `points`, largest first.
pub fn extract_planes(points: &[Point3<f64>], p: &RansacParams) -> Vec<DetectedPlane> {
    let mut rng = ChaCha8Rng::seed_from_u64(p.seed);
    let mut remaining: Vec<Point3<f64>> = points.to_vec();
    let mut found = Vec::new();
    let mut attempts = 0;
    while found.len() < p.max_planes && attempts < 2 * p.max_planes {
        attempts += 1;
        if remaining.len() < p.min_inliers.max(3) {
            break;
        }
        let Some(hypothesis) = best_hypothesis(&remaining, p, &mut rng) else {
            break;
        };
        // Least-squares refit on the inliers, twice (the inlier set moves
        // with the first refit).
        let mut idx = inliers(&remaining, &hypothesis, p.distance_threshold);
        let mut fitted = None;
        for _ in 0..2 {
            if idx.len() < 3 {
                break;
            }
            let pts: Vec<Point3<f64>> = idx.iter().map(|&i| remaining[i]).collect();
            let Some(f) = fit(&pts) else { break };
            idx = inliers(&remaining, &f.0, p.distance_threshold);
            fitted = Some(f);
        }
        let Some((plane, _, axes)) = fitted else {
            break;
        };
        if idx.len() < p.min_inliers {
            break;
        }
        let pts: Vec<Point3<f64>> = idx.iter().map(|&i| remaining[i]).collect();
        let centroid = pts.iter().fold(Vector3::zeros(), |a, q| a + q.coords) / pts.len() as f64;
        let spread = |axis: &Vector3<f64>| {
            let (lo, hi) = pts.iter().fold((f64::MAX, f64::MIN), |(lo, hi), q| {
                let s = axis.dot(&(q.coords - centroid));
                (lo.min(s), hi.max(s))
            });
            hi - lo
        };
        let extent = [spread(&axes[0]), spread(&axes[1])];
        let mut keep = vec![true; remaining.len()];
        for &i in &idx {
            keep[i] = false;
        }
        let mut k = keep.iter();
        remaining.retain(|_| *k.next().unwrap_or(&true));
        if extent[1] >= p.min_extent {
            let (n, d) = (plane.normal(), plane.offset());
            let sq = pts
                .iter()
                .map(|q| (n.dot(&q.coords) + d).powi(2))
                .sum::<f64>();
            found.push(DetectedPlane {
                plane,
                centroid,
                extent,
                rms_distance: (sq / pts.len() as f64).sqrt(),
                points: pts,
            });
        }
    }
    found
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Points on the six faces of a 6 x 4 x 2.5 m room (origin inside),
    /// with 1 cm noise, on a grid of `step` metres.
    pub(crate) fn room(step: f64) -> (Vec<Point3<f64>>, Vec<Plane>) {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let mut noise = move || ((rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 0.02;
        let (x0, x1, y0, y1, z0, z1) = (-2.0, 4.0, -1.5, 2.5, -0.8, 1.7);
        let mut pts = Vec::new();
        let grid = |a0: f64, a1: f64| {
            let n = ((a1 - a0) / step) as usize;
            (0..=n).map(move |i| a0 + step * i as f64)
        };
        for a in grid(x0, x1) {
            for b in grid(y0, y1) {
                pts.push(Point3::new(a, b, z0 + noise()));
                pts.push(Point3::new(a, b, z1 + noise()));
            }
            for b in grid(z0, z1) {
                pts.push(Point3::new(a, y0 + noise(), b));
                pts.push(Point3::new(a, y1 + noise(), b));
            }
        }
        for a in grid(y0, y1) {
            for b in grid(z0, z1) {
                pts.push(Point3::new(x0 + noise(), a, b));
                pts.push(Point3::new(x1 + noise(), a, b));
            }
        }
        let planes = [
            (Vector3::z(), -z0),
            (Vector3::z(), -z1),
            (Vector3::y(), -y0),
            (Vector3::y(), -y1),
            (Vector3::x(), -x0),
            (Vector3::x(), -x1),
        ]
        .iter()
        .map(|(n, d)| Plane::from_normal_distance(n, *d).unwrap())
        .collect();
        (pts, planes)
    }

    #[test]
    fn ransac_finds_the_planes_of_a_generated_room() {
        let (pts, truth) = room(0.2);
        let found = extract_planes(
            &pts,
            &RansacParams {
                distance_threshold: 0.05,
                ..RansacParams::default()
            },
        );
        assert_eq!(found.len(), 6, "{found:?}");
        for t in &truth {
            let matches: Vec<&DetectedPlane> = found
                .iter()
                .filter(|f| {
                    f.plane.normal().dot(&t.normal()).abs() > 0.999
                        && f.plane.local(t).norm() < 0.01
                })
                .collect();
            assert_eq!(matches.len(), 1, "plane {t:?}");
            let m = matches[0];
            assert!(m.plane.coords()[3] >= 0.0, "canonical sign");
            assert!(t.signed_distance(&m.centroid).abs() < 0.01);
            assert!(m.extent[1] > 2.0 && m.extent[0] >= m.extent[1]);
        }
    }

    #[test]
    fn small_patches_and_sparse_sets_give_no_planes() {
        let (pts, _) = room(0.25);
        let strict = RansacParams {
            min_extent: 7.0,
            ..RansacParams::default()
        };
        assert!(
            extract_planes(&pts, &strict).is_empty(),
            "no face is 7 m wide"
        );
        assert!(extract_planes(&pts[..50], &RansacParams::default()).is_empty());
    }
}
