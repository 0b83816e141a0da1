//! Test support of the occupancy mapper, not part of its library (so not
//! part of its public API): the synthetic hallway scanner and the driver of
//! the real OctoMap. Included with `#[path]` by the users that need them:
//! `tests/octomap_compat.rs` and `benches/insert.rs` take this module, the
//! crate's unit tests only `synthetic.rs` (it uses nothing of the crate).

// Each includer uses a different part.
#![allow(dead_code)]

pub mod octomap_reference;
pub mod synthetic;

#[cfg(test)]
mod tests {
    use super::octomap_reference::parse_leaves;
    use super::synthetic::{Hallway, RayPattern, hallway_sequence};
    use radarflow_plugin_occupancy_mapper::{SensorModel, VoxelKey};

    #[test]
    fn rays_end_on_walls_and_pillars() {
        let h = Hallway::standard();
        // Straight up from the centre: the ceiling at 1.4.
        assert!((h.distance([0.0, 0.0, 0.0], [0.0, 0.0, 1.0]) - 1.4).abs() < 1e-12);
        // Along +x at y = 0.9: the first pillar (y 0.75..1.2) at x = 2.
        assert!((h.distance([0.0, 0.9, 0.0], [1.0, 0.0, 0.0]) - 2.0).abs() < 1e-12);
        let scans = hallway_sequence(&RayPattern::radar(), 2);
        assert_eq!(scans[0].points.len(), 2048);
        assert!(scans[0].depth.iter().all(|&d| d > 0.0 && d < 25.0));
    }

    #[test]
    fn leaf_lines_parse_and_bad_ones_are_reported() {
        let l = parse_leaves("16 32768 32767 1 1 0.847297847\n14 0 4 8 0 -2.00002789\n").unwrap();
        assert_eq!(l.len(), 2);
        assert_eq!(l[0].key, VoxelKey([32768, 32767, 1]));
        assert!(l[0].occupied && !l[1].occupied);
        assert_eq!(l[0].log_odds, SensorModel::default().hit);
        assert!(parse_leaves("16 1 2\n").is_err());
    }
}
