//! The two-line file form of a [`Pose`] (a ColoRadar calibration transform),
//! and the check that a stored quaternion is of unit norm
//! ([`QUATERNION_NORM_TOLERANCE`]). The pose itself, its composition, inverse
//! and interpolation are [`crate::pose`]'s.
//!
//! ```text
//! <root>/calib/transforms/base_to_cascade.txt  "tx ty tz" then "qx qy qz qw" (T_base<-cascade)
//! <root>/calib/transforms/base_to_lidar.txt    same form (T_base<-lidar)
//! ```

use super::error::FormatError;
use super::text::{join, parse_floats};
use crate::pose::{Pose, qnormalise};
use std::path::Path;

/// How far from 1 the norm of a stored quaternion may be (rounding in the
/// file); anything further, a zero quaternion above all, is refused rather
/// than silently normalised (a zero quaternion would become the identity).
pub const QUATERNION_NORM_TOLERANCE: f64 = 1e-2;

/// Checks that `q` (qx qy qz qw, line `line` of `path`) is a unit quaternion
/// within [`QUATERNION_NORM_TOLERANCE`], and returns it normalised.
pub(super) fn unit_quaternion(
    path: &Path,
    line: usize,
    q: [f64; 4],
) -> Result<[f64; 4], FormatError> {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    if (n - 1.0).abs() > QUATERNION_NORM_TOLERANCE || !n.is_finite() {
        return Err(FormatError::Parse {
            path: path.to_path_buf(),
            line,
            message: format!(
                "quaternion `{}` has norm {n}, expected a unit quaternion qx qy qz qw (norm 1 within {QUATERNION_NORM_TOLERANCE})",
                join(&q)
            ),
        });
    }
    Ok(qnormalise(q))
}

impl Pose {
    /// Parses the two-line form: "tx ty tz", then "qx qy qz qw".
    pub fn parse(path: &Path, text: &str) -> Result<Pose, FormatError> {
        let lines: Vec<(usize, Vec<&str>)> = text
            .lines()
            .enumerate()
            .map(|(i, l)| (i + 1, l.split_whitespace().collect::<Vec<_>>()))
            .filter(|(_, w)| !w.is_empty())
            .collect();
        let get = |k: usize, n: usize, what: &str| -> Result<Vec<f64>, FormatError> {
            let Some((line, words)) = lines.get(k) else {
                return Err(FormatError::Parse {
                    path: path.to_path_buf(),
                    line: 0,
                    message: format!("expected line {} \"{what}\"", k + 1),
                });
            };
            if words.len() != n {
                return Err(FormatError::Parse {
                    path: path.to_path_buf(),
                    line: *line,
                    message: format!("expected {n} numbers \"{what}\", found {}", words.len()),
                });
            }
            parse_floats(path, *line, words)
        };
        let t = get(0, 3, "tx ty tz")?;
        let q = get(1, 4, "qx qy qz qw")?;
        let q_line = lines.get(1).map_or(0, |(line, _)| *line);
        Ok(Pose {
            translation: [t[0], t[1], t[2]],
            rotation: unit_quaternion(path, q_line, [q[0], q[1], q[2], q[3]])?,
        })
    }

    /// The file's text.
    pub fn to_text(&self) -> String {
        format!("{}\n{}\n", join(&self.translation), join(&self.rotation))
    }
}
