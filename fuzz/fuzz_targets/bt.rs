//! The OctoMap `.bt` reader, `bt::read_bt`, from the input's bytes, then
//! what `map-compare` and the map evaluator do with a map they read: count
//! it, compare it (against itself: occupied voxel centres, nearest-voxel
//! distances), and write it back as `.bt`, which must read back to a map
//! with the same known and occupied voxel counts.

#![no_main]

use libfuzzer_sys::fuzz_target;
use radarflow_fuzz::report;
use radarflow_kinds::occupancy::SensorModel;
use radarflow_plugin_occupancy_mapper::bt;
use radarflow_plugin_occupancy_mapper::compare::compare_maps;

fuzz_target!(|data: &[u8]| {
    let model = SensorModel::default();
    let map = match bt::read_bt(data, model) {
        Ok(map) => map,
        Err(e) => {
            report("bt", format_args!("error: {e}"));
            return;
        }
    };
    let stats = map.stats();
    let comparison = compare_maps(&map, &map).map(|c| c.f_score);
    let mut written = Vec::new();
    if let Err(e) = bt::write_bt(&map, &mut written) {
        panic!("write_bt failed on a map read_bt accepted: {e}");
    }
    match bt::read_bt(written.as_slice(), model) {
        Ok(back) => {
            let b = back.stats();
            assert_eq!(
                (b.known_voxels, b.occupied_voxels),
                (stats.known_voxels, stats.occupied_voxels),
                "a map written by write_bt reads back with other voxel counts"
            );
        }
        Err(e) => panic!("a map written by write_bt does not read back: {e}"),
    }
    report(
        "bt",
        format_args!(
            "ok: {} known, {} occupied voxels, self-comparison F {comparison:?}",
            stats.known_voxels, stats.occupied_voxels
        ),
    );
});
