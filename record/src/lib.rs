//! Recording radarflow runs to MCAP.
//!
//! [`Recorder`] taps a threads-mode run (one MCAP channel per recorded
//! output port, topic `node/port`, each message as it travelled in the
//! `radarflow.message.v1` encoding of [`format`]), never stalling the graph:
//! when its queue is full a message is dropped and counted. [`info`] reads a
//! file back, a complete one from its summary, one cut short (a killed run)
//! up to its last complete chunk. [`replay`] reads a finished recording back
//! and [`replay_node`] replays nodes of a graph from it (`radarflow
//! replay`), the rest of the graph running live.
//!
//! The file format itself (records, chunks, zstd, summary, index) is the
//! `mcap` crate's; this crate adds only the message and schema encodings.
//! Processes mode and mixed runs cannot be recorded yet (their sends
//! happen in other processes): [`Recorder::create`] refuses them.

pub mod format;
pub mod info;
pub mod picture;
pub mod recorder;
pub mod recover;
pub mod replay;
pub mod replay_node;

pub use info::{FileInfo, info};
pub use picture::{Drawn, PictureError, picture};
pub use recorder::{
    ChannelSummary, DEFAULT_QUEUE_DEPTH, RecordCloser, RecordOptions, RecordSummary, Recorder,
};
pub use recover::{Recovered, recover};
pub use replay::{Recording, ReplayError};
pub use replay_node::{Pacing, ReplaceError, replace_nodes};

use radarflow_core::graph::{Graph, RuntimeMode};
use std::fmt;
use std::path::PathBuf;

/// Why recording could not start, or could not finish its file, or why a
/// file could not be read.
#[derive(Debug)]
pub enum RecordError {
    /// The graph does not run in threads mode (`"processes"`, or threads
    /// with `isolate = true` nodes): not recordable yet.
    Mode(&'static str),
    /// A port to record is not an output port of the graph.
    UnknownPort {
        /// As given.
        port: String,
        /// The graph's output ports.
        outputs: Vec<String>,
    },
    /// The file could not be created (or the writer thread not started).
    Create {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The file could not be read.
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// Writing or reading MCAP failed.
    Mcap {
        /// The file.
        path: PathBuf,
        /// The `mcap` crate's error.
        source: mcap::McapError,
    },
    /// The writer thread panicked (a bug).
    WriterPanicked,
    /// [`Recorder::finish`] ran already.
    Finished,
}

impl fmt::Display for RecordError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RecordError::Mode(what) => write!(
                f,
                "recording works in threads mode only for now; this graph runs in {what}: recording across processes is not built yet"
            ),
            RecordError::UnknownPort { port, outputs } => write!(
                f,
                "cannot record `{port}`: not an output port (\"node/port\") of this graph; its output ports are: {}",
                outputs.join(", ")
            ),
            RecordError::Create { path, .. } => {
                write!(f, "cannot create the recording {}", path.display())
            }
            RecordError::Read { path, .. } => write!(f, "cannot read {}", path.display()),
            RecordError::Mcap { path, .. } => write!(f, "MCAP file {}", path.display()),
            RecordError::WriterPanicked => f.write_str("the recording's writer thread panicked"),
            RecordError::Finished => f.write_str("the recording was finished already"),
        }
    }
}

impl std::error::Error for RecordError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            RecordError::Create { source, .. } | RecordError::Read { source, .. } => Some(source),
            RecordError::Mcap { source, .. } => Some(source),
            _ => None,
        }
    }
}

/// How `graph` runs, when that is not threads mode (then it cannot be
/// recorded yet): a phrase for the message.
pub fn unsupported_mode(graph: &Graph) -> Option<&'static str> {
    if graph.runtime.mode == RuntimeMode::Processes {
        Some("[runtime] mode = \"processes\"")
    } else if graph.nodes.iter().any(|n| n.isolate) {
        Some("threads mode with `isolate = true` nodes (a mixed run)")
    } else {
        None
    }
}

#[cfg(test)]
mod tests;
