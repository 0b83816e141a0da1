//! Error types, one per operation: loading or saving weights, reading a
//! training set, training.

use radarflow_kinds::coloradar::FormatError;
use std::fmt;
use std::path::PathBuf;

/// Loading or saving a weights file failed.
#[derive(Debug)]
pub enum WeightsError {
    /// The file could not be read or written.
    Io {
        /// The file.
        path: PathBuf,
        /// What the OS said.
        error: std::io::Error,
    },
    /// The bytes are not a safetensors file candle can read.
    Format {
        /// Where the bytes came from (a path, or "built-in weights").
        source: String,
        /// candle's message.
        error: candle_core::Error,
    },
    /// The path is not a regular file (a directory, a device such as
    /// `/dev/zero`, a FIFO): refused before anything is read from it.
    NotAFile {
        /// The path.
        path: PathBuf,
        /// What it is instead.
        kind: &'static str,
    },
    /// The file, or its declared header, is larger than the loader accepts.
    TooLarge {
        /// Where the bytes came from.
        source: String,
        /// What is too large (`file`, `header`).
        what: &'static str,
        /// Its size in bytes.
        size: u64,
        /// The most accepted, bytes.
        max: u64,
    },
    /// The safetensors layout (header length, header, declared tensor sizes
    /// against the file's size) is wrong; found before the tensors are read.
    Layout {
        /// Where the bytes came from.
        source: String,
        /// What is wrong.
        message: String,
    },
    /// A tensor the network needs is absent or has the wrong shape.
    Tensor {
        /// Where the bytes came from.
        source: String,
        /// The tensor and what is wrong with it.
        message: String,
    },
}

impl fmt::Display for WeightsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            WeightsError::Io { path, error } => write!(f, "{}: {error}", path.display()),
            WeightsError::Format { source, error } => {
                write!(f, "{source}: not a readable safetensors file: {error}")
            }
            WeightsError::NotAFile { path, kind } => write!(
                f,
                "{}: {kind}, not a regular file; expected a safetensors weights file",
                path.display()
            ),
            WeightsError::TooLarge {
                source,
                what,
                size,
                max,
            } => write!(
                f,
                "{source}: {what} of {size} bytes, expected at most {max} bytes (a depth-net weights file)"
            ),
            WeightsError::Layout { source, message } => {
                write!(f, "{source}: not a depth-net safetensors file: {message}")
            }
            WeightsError::Tensor { source, message } => write!(f, "{source}: {message}"),
        }
    }
}

impl std::error::Error for WeightsError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            WeightsError::Io { error, .. } => Some(error),
            WeightsError::Format { error, .. } => Some(error),
            _ => None,
        }
    }
}

/// Reading training or validation sequences failed.
#[derive(Debug)]
pub enum DatasetError {
    /// A folder given on the command line holds no ColoRadar sequence.
    NoSequence(PathBuf),
    /// A sequence folder is malformed (see the coloradar reader's message).
    Sequence(FormatError),
    /// A sequence's bins differ from the first one's.
    Mismatch {
        /// The sequence.
        path: PathBuf,
        /// What differs.
        message: String,
    },
    /// No frame at all was found.
    Empty,
}

impl fmt::Display for DatasetError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DatasetError::NoSequence(p) => write!(
                f,
                "{}: no ColoRadar sequence (a folder with cascade/heatmaps) in or below it",
                p.display()
            ),
            DatasetError::Sequence(e) => write!(f, "{e}"),
            DatasetError::Mismatch { path, message } => write!(f, "{}: {message}", path.display()),
            DatasetError::Empty => write!(f, "the sequences hold no radar frame"),
        }
    }
}

impl std::error::Error for DatasetError {}

impl From<FormatError> for DatasetError {
    fn from(e: FormatError) -> Self {
        DatasetError::Sequence(e)
    }
}

/// Training failed.
#[derive(Debug)]
pub enum TrainError {
    /// An option is out of its range.
    Option(String),
    /// The training or validation data.
    Dataset(DatasetError),
    /// Reading the checkpoint or writing weights.
    Weights(WeightsError),
    /// A tensor operation failed (a bug or out of memory).
    Tensor(candle_core::Error),
}

impl fmt::Display for TrainError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            TrainError::Option(m) => write!(f, "{m}"),
            TrainError::Dataset(e) => write!(f, "{e}"),
            TrainError::Weights(e) => write!(f, "{e}"),
            TrainError::Tensor(e) => write!(f, "tensor operation failed: {e}"),
        }
    }
}

impl std::error::Error for TrainError {}

impl From<DatasetError> for TrainError {
    fn from(e: DatasetError) -> Self {
        TrainError::Dataset(e)
    }
}

impl From<WeightsError> for TrainError {
    fn from(e: WeightsError) -> Self {
        TrainError::Weights(e)
    }
}

impl From<candle_core::Error> for TrainError {
    fn from(e: candle_core::Error) -> Self {
        TrainError::Tensor(e)
    }
}
