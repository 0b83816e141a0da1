//! The plane-SLAM input log reader, `input_log::read_input_log`, on a file
//! holding the input; a log it accepts is written back with
//! `InputLogWriter` and must read back with the same stamps, poses and
//! points, bit for bit (a replay promises the node's trajectory bit for bit).

#![no_main]

use libfuzzer_sys::fuzz_target;
use radarflow_fuzz::{report, scratch_dir, scratch_file};
use radarflow_plugin_plane_slam::tools::input_log::{InputLogWriter, LoggedFrame, read_input_log};

/// A frame's stamp, pose and points as bits (NaN-proof equality).
fn bits(f: &LoggedFrame) -> (Vec<u64>, Vec<u32>) {
    let t = f.odometry.translation.vector;
    let q = f.odometry.rotation.coords;
    let head = [f.stamp, t.x, t.y, t.z, q.x, q.y, q.z, q.w]
        .iter()
        .map(|x| x.to_bits())
        .collect();
    let points = f.points.iter().flatten().map(|x| x.to_bits()).collect();
    (head, points)
}

fuzz_target!(|data: &[u8]| {
    let path = scratch_file("input.rfslamin", data);
    let log = match read_input_log(&path) {
        Ok(log) => log,
        Err(e) => {
            report("input_log", format_args!("error: {e}"));
            return;
        }
    };
    let again = scratch_dir().join("again.rfslamin");
    let mut w = match InputLogWriter::create(&again, log.with_velocity) {
        Ok(w) => w,
        Err(e) => panic!("harness: cannot create {}: {e}", again.display()),
    };
    for f in &log.frames {
        if let Err(e) = w.write(
            f.stamp,
            &f.odometry,
            f.points.iter().copied(),
            f.velocity.as_ref(),
        ) {
            panic!("InputLogWriter refused a frame read_input_log accepted: {e}");
        }
    }
    if let Err(e) = w.flush() {
        panic!("harness: cannot flush {}: {e}", again.display());
    }
    drop(w);
    match read_input_log(&again) {
        Ok(back) => {
            assert_eq!(
                back.frames.len(),
                log.frames.len(),
                "a log written back reads to another frame count"
            );
            for (k, (a, b)) in log.frames.iter().zip(&back.frames).enumerate() {
                assert_eq!(bits(a), bits(b), "frame {k} of a log written back differs");
            }
        }
        Err(e) => panic!("a log written by InputLogWriter does not read back: {e}"),
    }
    report(
        "input_log",
        format_args!(
            "ok: {} frames, velocity {}",
            log.frames.len(),
            log.with_velocity
        ),
    );
});
