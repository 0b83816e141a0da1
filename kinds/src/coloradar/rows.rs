//! Rows of numbers, one row a line: the generic reader and parser, the
//! ground-truth poses and the IMU samples.
//!
//! ```text
//! <root>/<seq>/groundtruth/groundtruth_poses.txt     "x y z qx qy qz qw" (base in world)
//! <root>/<seq>/imu/imu_data.txt                      "ax ay az gx gy gz"
//! ```

use super::error::FormatError;
use super::text::{parse_floats, read_text};
use super::transform::unit_quaternion;
use crate::pose::Pose;
use std::path::Path;

/// Reads rows of `n` finite numbers, one per non-empty line.
pub fn read_rows(path: &Path, n: usize, what: &str) -> Result<Vec<Vec<f64>>, FormatError> {
    let text = read_text(path, what)?;
    Ok(parse_rows(path, &text, n, what)?
        .into_iter()
        .map(|(_, row)| row)
        .collect())
}

/// Parses rows of `n` finite numbers, one per non-empty line, each with its
/// 1-based line number.
pub fn parse_rows(
    path: &Path,
    text: &str,
    n: usize,
    what: &str,
) -> Result<Vec<(usize, Vec<f64>)>, FormatError> {
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let words: Vec<&str> = line.split_whitespace().collect();
        if words.is_empty() {
            continue;
        }
        if words.len() != n {
            return Err(FormatError::Parse {
                path: path.to_path_buf(),
                line: i + 1,
                message: format!("expected {n} numbers \"{what}\", found {}", words.len()),
            });
        }
        out.push((i + 1, parse_floats(path, i + 1, &words)?));
    }
    Ok(out)
}

/// Parses the text of a ground-truth poses file: "x y z qx qy qz qw" lines
/// (T_world<-base), every value finite and every quaternion of unit norm
/// (within [`QUATERNION_NORM_TOLERANCE`](super::QUATERNION_NORM_TOLERANCE)).
pub fn parse_poses(path: &Path, text: &str) -> Result<Vec<Pose>, FormatError> {
    parse_rows(path, text, 7, "x y z qx qy qz qw")?
        .into_iter()
        .map(|(line, r)| {
            Ok(Pose {
                translation: [r[0], r[1], r[2]],
                rotation: unit_quaternion(path, line, [r[3], r[4], r[5], r[6]])?,
            })
        })
        .collect()
}

/// Parses the text of an IMU data file: "ax ay az gx gy gz" lines, finite.
pub fn parse_imu(path: &Path, text: &str) -> Result<Vec<[f64; 6]>, FormatError> {
    Ok(parse_rows(path, text, 6, "ax ay az gx gy gz")?
        .into_iter()
        .map(|(_, r)| std::array::from_fn(|i| r[i]))
        .collect())
}
