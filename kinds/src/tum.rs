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

/// Largest TUM file [`read_tum`] reads, bytes (a day of poses at 100 Hz is
/// about 700 MB).
pub const MAX_TUM_BYTES: u64 = 1 << 30;

/// Reads a TUM file written by [`write_tum`] (or evo, or the TUM tools):
/// stamps and poses; `#` lines and blank lines are skipped. An error names
/// the file and the line. A path that is not a regular file (`/dev/zero`, a
/// FIFO) or a file over [`MAX_TUM_BYTES`] is refused before it is read.
pub fn read_tum(path: &Path) -> Result<(Vec<f64>, Vec<Isometry3<f64>>), String> {
    use std::io::Read;
    let at = |e: std::io::Error| format!("{}: {e}", path.display());
    let meta = std::fs::metadata(path).map_err(at)?;
    if !meta.is_file() {
        return Err(format!(
            "{}: not a regular file, expected a TUM trajectory file",
            path.display()
        ));
    }
    if meta.len() > MAX_TUM_BYTES {
        return Err(format!(
            "{}: {} bytes, expected at most {MAX_TUM_BYTES} bytes of TUM text",
            path.display(),
            meta.len()
        ));
    }
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    std::fs::File::open(path)
        .map_err(at)?
        .take(MAX_TUM_BYTES)
        .read_to_end(&mut bytes)
        .map_err(at)?;
    let text = std::str::from_utf8(&bytes).map_err(|e| {
        let line = bytes[..e.valid_up_to()]
            .iter()
            .filter(|&&b| b == b'\n')
            .count()
            + 1;
        format!("{}:{line}: not UTF-8 text", path.display())
    })?;
    parse_tum(&path.display().to_string(), text)
}

/// Parses the text of a TUM file (`name` names it in errors, as
/// `name:line`): the entry point for reading (or fuzzing) TUM text from
/// memory. Every value must be finite and every quaternion non-zero (it is
/// normalised).
pub fn parse_tum(name: &str, text: &str) -> Result<(Vec<f64>, Vec<Isometry3<f64>>), String> {
    let mut stamps = Vec::new();
    let mut poses = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() || line.trim_start().starts_with('#') {
            continue;
        }
        let at = || format!("{name}:{}", i + 1);
        let v: Vec<f64> = line
            .split_whitespace()
            .map(str::parse)
            .collect::<Result<_, _>>()
            .map_err(|e| format!("{}: {e}", at()))?;
        let [t, x, y, z, qx, qy, qz, qw] = v[..] else {
            return Err(format!("{}: expected 8 numbers, found {}", at(), v.len()));
        };
        let q = Quaternion::new(qw, qx, qy, qz);
        // A norm that overflows (a component near f64::MAX) would normalise
        // to NaN: such a quaternion is refused with the degenerate ones.
        let norm = q.norm();
        if !v.iter().all(|x| x.is_finite()) || !norm.is_finite() || norm < 1e-6 {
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
    fn a_quaternion_whose_norm_overflows_is_refused_not_read_as_nan() {
        // The fuzz target's crash: finite values, a norm of infinity.
        let e = parse_tum("t.tum", "2 0 0 0 0 0 2 8e304\n").unwrap_err();
        assert_eq!(e, "t.tum:1: not a finite pose");
        let (_, poses) = parse_tum("t.tum", "2 0 0 0 0 0 2 8e150\n").unwrap();
        assert!(
            poses[0]
                .rotation
                .quaternion()
                .coords
                .iter()
                .all(|c| c.is_finite())
        );
    }

    #[test]
    fn devices_are_refused_and_text_parses_from_memory() {
        let e = read_tum(Path::new("/dev/zero")).unwrap_err();
        assert_eq!(
            e,
            "/dev/zero: not a regular file, expected a TUM trajectory file"
        );
        let (t, p) = parse_tum("mem", "# c\n1.5 1 2 3 0 0 0 2\n").unwrap();
        assert_eq!(t, [1.5]);
        assert!((p[0].rotation.angle()).abs() < 1e-12);
        let e = parse_tum("mem", "1 0 0 0 0 0 0 0\n").unwrap_err();
        assert_eq!(e, "mem:1: not a finite pose");
        let e = parse_tum("mem", "\n1 0 0 NaN 0 0 0 1\n").unwrap_err();
        assert_eq!(e, "mem:2: not a finite pose");
    }

    #[test]
    fn lines_hold_stamp_position_and_quaternion() {
        let s = tum_text(&[(1.5, Isometry3::translation(1.0, 2.0, 3.0))]);
        let v: Vec<f64> = s.split_whitespace().map(|x| x.parse().unwrap()).collect();
        assert_eq!(v, [1.5, 1.0, 2.0, 3.0, 0.0, 0.0, 0.0, 1.0]);
    }
}
