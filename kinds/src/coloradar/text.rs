//! Reading the layout's text files: the size cap ([`MAX_TEXT_BYTES`]),
//! UTF-8 ([`text_of`]), and the helpers of the `key value` calibration
//! files and of the number rows (finite numbers, looked-up keys, counts),
//! shared by the readers beside this module.
//!
//! ```text
//! key v1 v2 ...      calib/cascade/{heatmap,waveform}_cfg.txt ('#' starts a comment line)
//! x1 x2 ... xn       groundtruth_poses.txt, imu_data.txt, transforms (n numbers a line)
//! ```

use super::error::{FormatError, io_err};
use std::fs::File;
use std::path::Path;

/// Largest text file of the layout the reader takes (an hour of 1 kHz IMU
/// samples is about 300 MB): a bigger one is refused before it is read, so a
/// wrong path cannot fill the memory.
pub const MAX_TEXT_BYTES: u64 = 1 << 30;

pub(super) fn read_text(path: &Path, what: &str) -> Result<String, FormatError> {
    use std::io::Read;
    if !path.is_file() {
        return Err(FormatError::Missing {
            path: path.to_path_buf(),
            what: what.to_string(),
        });
    }
    let file = File::open(path).map_err(io_err(path))?;
    let len = file.metadata().map_err(io_err(path))?.len();
    if len > MAX_TEXT_BYTES {
        return Err(FormatError::WrongSize {
            path: path.to_path_buf(),
            actual: len,
            expected: format!("at most {MAX_TEXT_BYTES} bytes of {what}"),
        });
    }
    let mut bytes = Vec::with_capacity(len as usize);
    file.take(MAX_TEXT_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(io_err(path))?;
    text_of(path, &bytes).map(str::to_string)
}

/// The bytes of a text file of the layout as text; an error names the line
/// of the first byte that is not UTF-8. The entry point for reading (or
/// fuzzing) the text parsers from bytes.
pub fn text_of<'a>(path: &Path, bytes: &'a [u8]) -> Result<&'a str, FormatError> {
    std::str::from_utf8(bytes).map_err(|e| {
        let at = e.valid_up_to();
        FormatError::Parse {
            path: path.to_path_buf(),
            line: bytes[..at].iter().filter(|&&b| b == b'\n').count() + 1,
            message: format!("byte {at} is not UTF-8, expected text"),
        }
    })
}

pub(super) fn parse_floats(
    path: &Path,
    line_no: usize,
    words: &[&str],
) -> Result<Vec<f64>, FormatError> {
    words
        .iter()
        .map(|w| match w.parse::<f64>() {
            Ok(x) if x.is_finite() => Ok(x),
            Ok(_) => Err(FormatError::Parse {
                path: path.to_path_buf(),
                line: line_no,
                message: format!("`{w}` is not a finite number, expected a finite value"),
            }),
            Err(_) => Err(FormatError::Parse {
                path: path.to_path_buf(),
                line: line_no,
                message: format!("`{w}` is not a number"),
            }),
        })
        .collect()
}

/// Parses "key v1 v2 ..." lines into (key, values, line number).
pub(super) fn key_values(
    path: &Path,
    text: &str,
) -> Result<Vec<(String, Vec<f64>, usize)>, FormatError> {
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let words: Vec<&str> = line.split_whitespace().collect();
        let Some((key, rest)) = words.split_first() else {
            continue;
        };
        if key.starts_with('#') {
            continue;
        }
        out.push((key.to_string(), parse_floats(path, i + 1, rest)?, i + 1));
    }
    Ok(out)
}

pub(super) fn lookup<'a>(
    path: &Path,
    kv: &'a [(String, Vec<f64>, usize)],
    key: &str,
) -> Result<&'a [f64], FormatError> {
    kv.iter()
        .find(|(k, _, _)| k == key)
        .map(|(_, v, _)| v.as_slice())
        .ok_or_else(|| FormatError::MissingKey {
            path: path.to_path_buf(),
            key: key.to_string(),
        })
}

pub(super) fn scalar(
    path: &Path,
    kv: &[(String, Vec<f64>, usize)],
    key: &str,
) -> Result<f64, FormatError> {
    let v = lookup(path, kv, key)?;
    let line = kv.iter().find(|(k, _, _)| k == key).map_or(0, |x| x.2);
    match v {
        [x] => Ok(*x),
        _ => Err(FormatError::Parse {
            path: path.to_path_buf(),
            line,
            message: format!("`{key}` takes one value, found {}", v.len()),
        }),
    }
}

pub(super) fn count(
    path: &Path,
    kv: &[(String, Vec<f64>, usize)],
    key: &str,
) -> Result<usize, FormatError> {
    let x = scalar(path, kv, key)?;
    if x < 0.0 || x.fract() != 0.0 || x > 1e9 {
        let line = kv.iter().find(|(k, _, _)| k == key).map_or(0, |x| x.2);
        return Err(FormatError::Parse {
            path: path.to_path_buf(),
            line,
            message: format!("`{key}` must be a non-negative integer, found {x}"),
        });
    }
    Ok(x as usize)
}

pub(super) fn join(v: &[f64]) -> String {
    v.iter()
        .map(|x| format!("{x}"))
        .collect::<Vec<_>>()
        .join(" ")
}
