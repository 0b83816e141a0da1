//! [`FormatError`]: everything that can be wrong with a ColoRadar folder,
//! each variant naming the file; and the mapping of an I/O error on a path
//! of the layout to it (a missing file is [`FormatError::Missing`]).

use std::fmt;
use std::io;
use std::path::{Path, PathBuf};

/// Everything that can be wrong with a ColoRadar folder. Every variant names
/// the file and what was expected.
#[derive(Debug)]
pub enum FormatError {
    /// A file or folder the layout requires is absent.
    Missing {
        /// The path looked for.
        path: PathBuf,
        /// What it should hold.
        what: String,
    },
    /// The file exists but could not be read.
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        error: io::Error,
    },
    /// A binary file of the wrong length.
    WrongSize {
        /// The file.
        path: PathBuf,
        /// Its length in bytes.
        actual: u64,
        /// What its length should be, in words ("4194304 = 32 x 128 x 128 x 2 f32").
        expected: String,
    },
    /// A text line that does not parse.
    Parse {
        /// The file.
        path: PathBuf,
        /// 1-based line number (0: the file as a whole).
        line: usize,
        /// What was expected there.
        message: String,
    },
    /// A NaN (or infinite) value in a heatmap.
    NotFinite {
        /// The file.
        path: PathBuf,
        /// Element index of the first bad value.
        index: usize,
    },
    /// A NaN (or infinite) coordinate or intensity in a LiDAR scan.
    NotFinitePoint {
        /// The file.
        path: PathBuf,
        /// 0-based index of the first bad point (its row in the file).
        point: usize,
        /// Which of `x y z intensity` is bad.
        column: &'static str,
    },
    /// A key missing from a calibration file.
    MissingKey {
        /// The file.
        path: PathBuf,
        /// The key.
        key: String,
    },
    /// A data folder and its timestamps disagree on the frame count.
    CountMismatch {
        /// The data folder (or file).
        data: PathBuf,
        /// Frames found there.
        data_count: usize,
        /// The timestamps file.
        stamps: PathBuf,
        /// Stamps listed.
        stamp_count: usize,
    },
}

impl fmt::Display for FormatError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            FormatError::Missing { path, what } => {
                write!(f, "{}: missing, expected {what}", path.display())
            }
            FormatError::Io { path, error } => write!(f, "{}: {error}", path.display()),
            FormatError::WrongSize {
                path,
                actual,
                expected,
            } => write!(f, "{}: {actual} bytes, expected {expected}", path.display()),
            FormatError::Parse {
                path,
                line,
                message,
            } => {
                if *line == 0 {
                    write!(f, "{}: {message}", path.display())
                } else {
                    write!(f, "{}:{line}: {message}", path.display())
                }
            }
            FormatError::NotFinite { path, index } => write!(
                f,
                "{}: non-finite value (NaN or inf) at element {index}, expected finite f32 intensities and Doppler",
                path.display()
            ),
            FormatError::NotFinitePoint {
                path,
                point,
                column,
            } => write!(
                f,
                "{}: non-finite `{column}` (NaN or inf) in point {point}, expected finite f32 rows x y z intensity",
                path.display()
            ),
            FormatError::MissingKey { path, key } => {
                write!(f, "{}: missing key `{key}`", path.display())
            }
            FormatError::CountMismatch {
                data,
                data_count,
                stamps,
                stamp_count,
            } => write!(
                f,
                "{}: {data_count} frames but {} lists {stamp_count} timestamps, expected one per frame",
                data.display(),
                stamps.display()
            ),
        }
    }
}

impl std::error::Error for FormatError {}

pub(super) fn io_err(path: &Path) -> impl FnOnce(io::Error) -> FormatError + '_ {
    move |error| {
        if error.kind() == io::ErrorKind::NotFound {
            FormatError::Missing {
                path: path.to_path_buf(),
                what: "a file of the ColoRadar layout".into(),
            }
        } else {
            FormatError::Io {
                path: path.to_path_buf(),
                error,
            }
        }
    }
}
