//! Compatibility with the real OctoMap (Debian liboctomap-dev 1.9.7): a C++
//! program built against it (a) reads our `.bt` and must see exactly the
//! leaves of our tree, and (b) inserts the same synthetic scans with
//! `insertPointCloud`, whose occupancy must agree with ours voxel by voxel
//! (at least 99.9 %), and (c) the `.bt` OctoMap writes of that map reads
//! back in our reader with every voxel's state, and is byte for byte the
//! file we write of our map of the same scans. Skipped, saying so, only
//! where liboctomap is absent.

#[path = "../testsupport/mod.rs"]
mod testsupport;

use testsupport::octomap_reference::{
    OctomapReference, ReferenceError, ReferenceLeaf, parse_leaves, write_scans,
};
use testsupport::synthetic::{Hallway, RayPattern, hallway_sequence};

use radarflow_plugin_occupancy_mapper::bt::{load_bt, save_bt, write_bt, written_leaves};
use radarflow_plugin_occupancy_mapper::{OccupancyMap, ScanIntegrator, SensorModel, VoxelKey};
use std::collections::HashMap;
use std::path::Path;

fn reference(dir: &Path) -> Option<OctomapReference> {
    match OctomapReference::build(dir) {
        Ok(r) => Some(r),
        Err(ReferenceError::Unavailable(why)) => {
            eprintln!("SKIPPED: OctoMap compatibility test needs liboctomap-dev and g++: {why}");
            None
        }
        Err(e) => panic!("{e}"),
    }
}

/// Voxel -> (occupied, log-odds) of a set of leaves, expanded.
fn expand(leaves: &[ReferenceLeaf]) -> HashMap<VoxelKey, (bool, f32)> {
    let mut out = HashMap::new();
    for l in leaves {
        let e = 1u16 << (16 - l.depth);
        for z in 0..e {
            for y in 0..e {
                for x in 0..e {
                    let k = VoxelKey([l.key.0[0] + x, l.key.0[1] + y, l.key.0[2] + z]);
                    out.insert(k, (l.occupied, l.log_odds));
                }
            }
        }
    }
    out
}

/// Inserts the scans into a fresh map of ours (2 threads) and into OctoMap;
/// returns (agreement, exact log-odds matches, voxels compared).
fn compare_insertion(
    octomap: &OctomapReference,
    dir: &Path,
    pattern: &RayPattern,
    frames: usize,
    max_range: Option<f64>,
) -> (f64, f64, usize) {
    let scans = hallway_sequence(pattern, frames);
    let file = dir.join("scans.bin");
    write_scans(&file, &scans).unwrap();
    let mut ours = OccupancyMap::new(0.1, SensorModel::default()).unwrap();
    let mut integrator = ScanIntegrator::new(2);
    for s in &scans {
        integrator.insert(&mut ours, s.origin, &s.points, max_range);
    }
    let theirs = expand(&octomap.insert_leaves(&file, max_range, dir).unwrap());
    // (c) OctoMap's own .bt of its map, read by us: the same states.
    let read = load_bt(&dir.join("insert_leaves.txt.bt"), SensorModel::default()).unwrap();
    assert_eq!(read.stats().known_voxels, theirs.len() as u64);
    for (k, (occ, _)) in &theirs {
        assert_eq!(
            read.occupied(*k),
            Some(*occ),
            "OctoMap's .bt read back at {k:?}"
        );
    }
    // Our writer, given what OctoMap wrote, writes the same bytes; and our
    // own map of the same scans too.
    let octomap_bytes = std::fs::read(dir.join("insert_leaves.txt.bt")).unwrap();
    let mut again = Vec::new();
    write_bt(&read, &mut again).unwrap();
    assert!(again == octomap_bytes, "re-written OctoMap file differs");
    let mut own = Vec::new();
    write_bt(&ours, &mut own).unwrap();
    assert!(
        own == octomap_bytes,
        "our .bt of the same scans differs from OctoMap's"
    );
    let mut agree = 0usize;
    let mut exact = 0usize;
    let mut union = theirs.len();
    for (k, (occ, l)) in &theirs {
        if let Some(v) = ours.value(*k) {
            agree += usize::from(ours.is_occupied_value(v) == *occ);
            exact += usize::from(v == *l);
        }
    }
    for leaf in ours.leaves() {
        union += usize::from(!theirs.contains_key(&leaf.key));
    }
    (
        agree as f64 / union as f64,
        exact as f64 / union as f64,
        union,
    )
}

#[test]
fn octomap_reads_our_bt_and_sees_exactly_our_leaves() {
    let dir = tempfile::tempdir().unwrap();
    // One build folder per test: they run in parallel.
    let Some(octomap) = reference(&Path::new(env!("CARGO_TARGET_TMPDIR")).join("compat_bt")) else {
        return;
    };
    let mut map = OccupancyMap::new(0.1, SensorModel::default()).unwrap();
    for s in hallway_sequence(&RayPattern::radar(), 12) {
        map.insert_point_cloud(s.origin, &s.points, Some(7.59));
    }
    map.prune();
    let bt = dir.path().join("ours.bt");
    save_bt(&map, &bt).unwrap();
    let mut theirs: Vec<(u32, VoxelKey, bool)> = octomap
        .read_bt_leaves(&bt, dir.path())
        .unwrap()
        .iter()
        .map(|l| (l.depth, l.key, l.occupied))
        .collect();
    let mut ours = written_leaves(&map);
    theirs.sort_unstable_by_key(|l| (l.1, l.0));
    ours.sort_unstable_by_key(|l| (l.1, l.0));
    assert!(ours.len() > 1000, "a real map: {} leaves", ours.len());
    assert_eq!(theirs.len(), ours.len());
    assert_eq!(theirs, ours, "OctoMap sees other leaves than we wrote");
    // And every voxel under those leaves has that occupancy in our map.
    let leaves: Vec<ReferenceLeaf> = ours
        .iter()
        .map(|&(depth, key, occupied)| ReferenceLeaf {
            depth,
            key,
            occupied,
            log_odds: 0.0,
        })
        .collect();
    let voxels = expand(&leaves);
    assert_eq!(voxels.len() as u64, map.stats().known_voxels);
    for (key, (occ, _)) in voxels {
        assert_eq!(map.occupied(key), Some(occ));
    }
}

#[test]
fn octomap_insert_point_cloud_agrees_voxel_by_voxel() {
    let dir = tempfile::tempdir().unwrap();
    let Some(octomap) = reference(&Path::new(env!("CARGO_TARGET_TMPDIR")).join("compat_insert"))
    else {
        return;
    };
    // Radar-like scans with the radar's max range (truncated rays), then
    // LiDAR-like scans without a limit.
    for (name, pattern, frames, range) in [
        ("radar 16x128", RayPattern::radar(), 12, Some(7.59)),
        ("lidar 64x1024", RayPattern::lidar(), 2, None),
    ] {
        let (agree, exact, n) = compare_insertion(&octomap, dir.path(), &pattern, frames, range);
        eprintln!(
            "{name}: {n} voxels, occupancy agreement {:.6}, identical log-odds {:.6}",
            agree, exact
        );
        assert!(n > 10_000, "{name}: a real map");
        assert!(agree >= 0.999, "{name}: agreement {agree} below 99.9 %");
    }
}

// ---- The test support itself ----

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

/// Pruning (merging uniform blocks into coarse leaves) changes no answer of a
/// point query, a ray cast or a box query; over synthetic hallway scans, so
/// here beside the synthetic scanner rather than in the map library.
#[test]
fn pruning_keeps_every_query_answer() {
    // The same few poses scanned again and again: free space clamps at
    // the lower bound, so whole blocks become uniform and prune away.
    let scans = hallway_sequence(&RayPattern::radar(), 3);
    let mut m = OccupancyMap::new(0.1, SensorModel::default()).unwrap();
    for _ in 0..8 {
        for s in &scans {
            m.insert_point_cloud(s.origin, &s.points, Some(4.0));
        }
    }
    let before = m.clone();
    m.prune();
    let (a, b) = (before.stats(), m.stats());
    assert!(b.blocks < a.blocks && b.coarse_leaves > 0, "{a:?} -> {b:?}");
    assert_eq!(
        (a.known_voxels, a.occupied_voxels),
        (b.known_voxels, b.occupied_voxels)
    );
    assert!(b.memory_bytes < a.memory_bytes);
    // Point queries over the whole box, rays in many directions, boxes.
    for x in -10..60 {
        for y in -25..25 {
            for z in -14..16 {
                let p = [
                    x as f32 * 0.1 + 0.05,
                    y as f32 * 0.1 + 0.05,
                    z as f32 * 0.1 + 0.05,
                ];
                assert_eq!(
                    before.value_at(p).map(f32::to_bits),
                    m.value_at(p).map(f32::to_bits),
                    "{p:?}"
                );
            }
        }
    }
    for i in 0..200 {
        let a = i as f32 * 0.0314;
        let d = [a.cos(), a.sin(), 0.3 * (i as f32 * 0.7).sin()];
        for unknown in [false, true] {
            assert_eq!(
                before.cast_ray(scans[1].origin, d, Some(6.0), unknown),
                m.cast_ray(scans[1].origin, d, Some(6.0), unknown)
            );
        }
    }
    let voxels = |map: &OccupancyMap| {
        let mut v: Vec<(VoxelKey, u32)> = map
            .leaves_in_box([0.0, -1.0, -1.0], [2.0, 1.0, 1.0])
            .iter()
            .flat_map(|l| {
                let e = l.edge_voxels() as u16;
                let k = l.key.0;
                (0..e * e * e).map(move |i| {
                    let off = [i % e, (i / e) % e, i / (e * e)];
                    (
                        VoxelKey([k[0] + off[0], k[1] + off[1], k[2] + off[2]]),
                        l.value.to_bits(),
                    )
                })
            })
            .filter(|(k, _)| {
                // Coarse leaves reach outside the box: clip to it.
                let lo = [32768u16, 32768 - 10, 32768 - 10];
                let hi = [32768u16 + 20, 32768 + 10, 32768 + 10];
                (0..3).all(|i| k.0[i] >= lo[i] && k.0[i] <= hi[i])
            })
            .collect();
        v.sort_unstable();
        v
    };
    assert_eq!(voxels(&before), voxels(&m));
}
