//! Data association of detected planes with known ones (thesis section
//! 6.3.2): a detection matches a known plane when the angle between their
//! normals is small and the average distance of each plane's centre (the
//! centroid of its inliers) from the other plane is small. Every detection
//! is tested against all known planes; pairs are assigned greedily by that
//! distance, each known plane at most once per submap; the rest are new.

use crate::backend::plane::Plane;
use nalgebra::Vector3;

/// Thresholds of the association.
#[derive(Clone, Debug, PartialEq)]
pub struct AssociationParams {
    /// Largest angle between normals, radians (sign-agnostic).
    pub max_angle: f64,
    /// Largest average centre-to-plane distance, m.
    pub max_distance: f64,
}

impl Default for AssociationParams {
    fn default() -> Self {
        AssociationParams {
            max_angle: 10f64.to_radians(),
            max_distance: 0.3,
        }
    }
}

/// A plane with its centre, both in the same (world) frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlaneWithCentre {
    /// The plane.
    pub plane: Plane,
    /// Centroid of its inliers.
    pub centre: Vector3<f64>,
}

/// Angle between the normals of two planes, ignoring their signs, radians.
pub fn normal_angle(a: &Plane, b: &Plane) -> f64 {
    a.normal().dot(&b.normal()).abs().min(1.0).acos()
}

/// Average distance of each plane's centre from the other plane, m.
pub fn centre_distance(a: &PlaneWithCentre, b: &PlaneWithCentre) -> f64 {
    0.5 * (a.plane.signed_distance(&b.centre).abs() + b.plane.signed_distance(&a.centre).abs())
}

/// For each detection, the index of the known plane it is, or `None`
/// (a new plane).
pub fn associate(
    detections: &[PlaneWithCentre],
    known: &[PlaneWithCentre],
    p: &AssociationParams,
) -> Vec<Option<usize>> {
    let mut pairs = Vec::new();
    for (i, d) in detections.iter().enumerate() {
        for (j, k) in known.iter().enumerate() {
            if normal_angle(&d.plane, &k.plane) > p.max_angle {
                continue;
            }
            let dist = centre_distance(d, k);
            if dist <= p.max_distance {
                pairs.push((dist, i, j));
            }
        }
    }
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut out = vec![None; detections.len()];
    let mut used = vec![false; known.len()];
    for (_, i, j) in pairs {
        if out[i].is_none() && !used[j] {
            out[i] = Some(j);
            used[j] = true;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wall(n: Vector3<f64>, d: f64, centre: Vector3<f64>) -> PlaneWithCentre {
        PlaneWithCentre {
            plane: Plane::from_normal_distance(&n, d).unwrap(),
            centre,
        }
    }

    #[test]
    fn parallel_walls_two_metres_apart_are_not_merged() {
        // Hallway walls at y = +1 and y = -1, both as known planes (facing
        // each other) and a same-facing pair (a wall and a parallel one 2 m
        // behind it).
        let left = wall(Vector3::y(), -1.0, Vector3::new(2.0, 1.0, 1.0));
        let right = wall(-Vector3::y(), -1.0, Vector3::new(2.0, -1.0, 1.0));
        let behind = wall(Vector3::y(), -3.0, Vector3::new(2.0, 3.0, 1.0));
        let p = AssociationParams::default();
        // A new sighting of the left wall, a little off and tilted by 3 deg,
        // its centre further down the hallway.
        let tilt = 3f64.to_radians();
        let seen = wall(
            Vector3::new(tilt.sin(), tilt.cos(), 0.0),
            -1.05,
            Vector3::new(5.0, 1.05 - 5.0 * tilt.tan(), 0.8),
        );
        assert_eq!(associate(&[seen], &[right, left], &p), vec![Some(1)]);
        assert_eq!(
            associate(&[seen], &[right], &p),
            vec![None],
            "opposite wall"
        );
        assert_eq!(
            associate(&[seen], &[behind], &p),
            vec![None],
            "parallel, 2 m"
        );
        assert_eq!(
            associate(&[left, right], &[right, left], &p),
            vec![Some(1), Some(0)]
        );
    }

    #[test]
    fn perpendicular_planes_and_double_matches_are_refused() {
        let floor = wall(Vector3::z(), 0.0, Vector3::new(1.0, 0.0, 0.0));
        let left = wall(Vector3::y(), -1.0, Vector3::new(1.0, 1.0, 0.0));
        let p = AssociationParams::default();
        assert_eq!(associate(&[floor], &[left], &p), vec![None]);
        let near = wall(Vector3::z(), -0.05, Vector3::new(3.0, 0.0, 0.05));
        assert_eq!(
            associate(&[near, floor], &[floor], &p),
            vec![None, Some(0)],
            "the closer detection wins, the other is new"
        );
        assert!(
            (normal_angle(
                &left.plane,
                &Plane::from_normal_distance(&-Vector3::y(), 1.0).unwrap()
            ))
            .abs()
                < 1e-9
        );
    }
}
