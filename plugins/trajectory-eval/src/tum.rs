//! TUM trajectory files: one line per pose, `stamp tx ty tz qx qy qz qw`,
//! stamp in seconds (the format of the TUM RGB-D benchmark and evo).

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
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

/// Reads a TUM file written by [`write_tum`] (or evo, or the TUM tools):
/// stamps and poses; `#` lines and blank lines are skipped. An error names
/// the file and the line.
pub fn read_tum(path: &Path) -> Result<(Vec<f64>, Vec<Isometry3<f64>>), String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut stamps = Vec::new();
    let mut poses = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() || line.trim_start().starts_with('#') {
            continue;
        }
        let at = || format!("{}:{}", path.display(), i + 1);
        let v: Vec<f64> = line
            .split_whitespace()
            .map(str::parse)
            .collect::<Result<_, _>>()
            .map_err(|e| format!("{}: {e}", at()))?;
        let [t, x, y, z, qx, qy, qz, qw] = v[..] else {
            return Err(format!("{}: expected 8 numbers, found {}", at(), v.len()));
        };
        let q = Quaternion::new(qw, qx, qy, qz);
        if !v.iter().all(|x| x.is_finite()) || q.norm() < 1e-6 {
            return Err(format!("{}: not a finite pose", at()));
        }
        stamps.push(t);
        poses.push(Isometry3::from_parts(
            Translation3::new(x, y, z),
            UnitQuaternion::from_quaternion(q),
        ));
    }
    Ok((stamps, poses))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_written_file_reads_back_and_bad_lines_are_named() {
        let dir = std::env::temp_dir().join(format!("rf_tum_{}", std::process::id()));
        let path = dir.join("t.tum");
        let pose = Isometry3::new(
            nalgebra::Vector3::new(1.0, -2.0, 0.5),
            nalgebra::Vector3::new(0.1, 0.2, -0.3),
        );
        write_tum(&path, &[(0.2, pose), (0.4, Isometry3::identity())]).unwrap();
        let (stamps, poses) = read_tum(&path).unwrap();
        assert_eq!(stamps, [0.2, 0.4]);
        assert!((poses[0].translation.vector - pose.translation.vector).norm() < 1e-6);
        assert!(poses[0].rotation.angle_to(&pose.rotation) < 1e-8);
        std::fs::write(&path, "# header\n0 0 0 0 0 0 0 1\n0.2 1 2 3\n").unwrap();
        let e = read_tum(&path).unwrap_err();
        assert!(e.ends_with("t.tum:3: expected 8 numbers, found 4"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn lines_hold_stamp_position_and_quaternion() {
        let s = tum_text(&[(1.5, Isometry3::translation(1.0, 2.0, 3.0))]);
        let v: Vec<f64> = s.split_whitespace().map(|x| x.parse().unwrap()).collect();
        assert_eq!(v, [1.5, 1.0, 2.0, 3.0, 0.0, 0.0, 0.0, 1.0]);
    }
}
