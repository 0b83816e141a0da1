//! Timestamps: a stamp in seconds parsed to (and printed from) integer
//! nanoseconds, exactly for plain decimals; a timestamps file read or
//! parsed; and looking up by stamp ([`nearest`], [`interpolate_pose`]).
//!
//! ```text
//! <root>/<seq>/cascade/heatmaps/timestamps.txt       one stamp (seconds) per line
//! <root>/<seq>/cascade/adc_samples/timestamps.txt
//! <root>/<seq>/lidar/timestamps.txt
//! <root>/<seq>/groundtruth/timestamps.txt
//! <root>/<seq>/imu/timestamps.txt
//! ```

use super::error::FormatError;
use super::text::read_text;
use crate::pose::Pose;
use std::path::Path;

/// Parses a stamp in seconds ("1608581024.123456789") to nanoseconds,
/// exactly for plain decimals.
pub fn parse_stamp_ns(s: &str) -> Option<u64> {
    let s = s.trim();
    if let Some((int, frac)) = s.split_once('.')
        && !int.is_empty()
        && int.bytes().all(|b| b.is_ascii_digit())
        && frac.bytes().all(|b| b.is_ascii_digit())
    {
        let secs: u64 = int.parse().ok()?;
        let mut digits: String = frac.chars().take(9).collect();
        while digits.len() < 9 {
            digits.push('0');
        }
        let ns: u64 = digits.parse().ok()?;
        return secs.checked_mul(1_000_000_000)?.checked_add(ns);
    }
    let x: f64 = s.parse().ok()?;
    (x.is_finite() && x >= 0.0).then(|| (x * 1e9).round() as u64)
}

/// Formats nanoseconds as seconds with 9 decimals.
pub fn format_stamp(ns: u64) -> String {
    format!("{}.{:09}", ns / 1_000_000_000, ns % 1_000_000_000)
}

/// Reads a timestamps file: one stamp (seconds) per non-empty line, in ns.
pub fn read_stamps(path: &Path) -> Result<Vec<u64>, FormatError> {
    parse_stamps(path, &read_text(path, "one timestamp (seconds) per line")?)
}

/// Parses the text of a timestamps file (`path` names it in errors).
pub fn parse_stamps(path: &Path, text: &str) -> Result<Vec<u64>, FormatError> {
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let ns = parse_stamp_ns(line).ok_or_else(|| FormatError::Parse {
            path: path.to_path_buf(),
            line: i + 1,
            message: format!("`{}` is not a timestamp in seconds", line.trim()),
        })?;
        out.push(ns);
    }
    Ok(out)
}

/// Index of the stamp nearest to `t` in an ascending list.
pub fn nearest(stamps: &[u64], t: u64) -> Option<usize> {
    if stamps.is_empty() {
        return None;
    }
    let i = stamps.partition_point(|&s| s < t);
    if i == 0 {
        return Some(0);
    }
    if i == stamps.len() {
        return Some(i - 1);
    }
    Some(if t - stamps[i - 1] <= stamps[i] - t {
        i - 1
    } else {
        i
    })
}

/// Interpolates poses at `t` (linear position, slerp rotation); clamps to the
/// first/last pose outside the recorded span.
pub fn interpolate_pose(stamps: &[u64], poses: &[Pose], t: u64) -> Option<Pose> {
    if stamps.is_empty() || stamps.len() != poses.len() {
        return None;
    }
    let i = stamps.partition_point(|&s| s <= t);
    if i == 0 {
        return Some(poses[0]);
    }
    if i == stamps.len() {
        return Some(poses[i - 1]);
    }
    let (t0, t1) = (stamps[i - 1], stamps[i]);
    let f = if t1 == t0 {
        0.0
    } else {
        (t - t0) as f64 / (t1 - t0) as f64
    };
    Some(poses[i - 1].interpolate(&poses[i], f))
}
