//! The TUM trajectory reader (`trajectory-eval`'s reference and estimate
//! files), `tum::read_tum`, on a file holding the input; a trajectory it
//! accepts is written back with `tum_text` and must read back to as many
//! poses.

#![no_main]

use libfuzzer_sys::fuzz_target;
use radarflow_fuzz::{report, scratch_file};
use radarflow_kinds::tum;

fuzz_target!(|data: &[u8]| {
    let path = scratch_file("trajectory.tum", data);
    match tum::read_tum(&path) {
        Ok((stamps, poses)) => {
            assert_eq!(
                stamps.len(),
                poses.len(),
                "read_tum: stamps and poses differ in count"
            );
            let pairs: Vec<_> = stamps.iter().copied().zip(poses.iter().copied()).collect();
            let again = scratch_file("trajectory_again.tum", tum::tum_text(&pairs).as_bytes());
            match tum::read_tum(&again) {
                Ok((s2, _)) => assert_eq!(
                    s2.len(),
                    stamps.len(),
                    "a trajectory written by tum_text reads back to another length"
                ),
                Err(e) => panic!("a trajectory written by tum_text does not read back: {e}"),
            }
            report("tum", format_args!("ok: {} poses", stamps.len()));
        }
        Err(e) => report("tum", format_args!("error: {e}")),
    }
});
