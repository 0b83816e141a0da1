//! TUM trajectory files: one line per pose, `stamp tx ty tz qx qy qz qw`,
//! stamp in seconds (the format of the TUM RGB-D benchmark and evo).

use nalgebra::Isometry3;
use std::fmt::Write as _;
use std::path::Path;

/// The TUM text of stamped poses.
pub fn tum_text(poses: &[(f64, Isometry3<f64>)]) -> String {
    let mut s = String::new();
    for (t, p) in poses {
        let v = p.translation.vector;
        let q = p.rotation.quaternion();
        let _ = writeln!(
            s,
            "{t:.6} {:.6} {:.6} {:.6} {:.9} {:.9} {:.9} {:.9}",
            v.x, v.y, v.z, q.i, q.j, q.k, q.w
        );
    }
    s
}

/// Writes stamped poses as a TUM file (creating its folder).
pub fn write_tum(path: &Path, poses: &[(f64, Isometry3<f64>)]) -> std::io::Result<()> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir)?;
    }
    std::fs::write(path, tum_text(poses))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_hold_stamp_position_and_quaternion() {
        let s = tum_text(&[(1.5, Isometry3::translation(1.0, 2.0, 3.0))]);
        let v: Vec<f64> = s.split_whitespace().map(|x| x.parse().unwrap()).collect();
        assert_eq!(v, [1.5, 1.0, 2.0, 3.0, 0.0, 0.0, 0.0, 1.0]);
    }
}
