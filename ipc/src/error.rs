//! The errors of process isolation, one type per operation: starting a
//! child ([`LaunchError`]), opening a node's shared-memory ports
//! ([`PortError`]), running a node in a child ([`ChildError`]), running the
//! parent's threads of a mixed run ([`MixedError`]) and supervising a run
//! ([`SuperviseError`]). Each names the node or file it is about, and
//! [`std::error::Error::source`] gives the error under it (an
//! [`std::io::Error`], a graph's diagnostics...).

use radarflow_core::graph::GraphErrors;
use std::fmt;
use std::path::PathBuf;

/// What the iceoryx2 transport was doing when it failed.
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TransportOp {
    /// Creating this process's iceoryx2 node.
    OpenNode,
    /// Opening (or creating) an edge's service.
    OpenService,
    /// Creating a publisher or a notifier on a service.
    CreatePublisher,
    /// Loaning a sample.
    Loan,
    /// Describing a message in a sample's header (rank, tensor count).
    Describe,
    /// Sending a sample.
    Publish,
    /// Subscribing, or creating a listener, on a service.
    Subscribe,
    /// Waiting for samples (the waitset).
    Wait,
    /// Taking a received sample.
    Receive,
    /// Starting a receiving thread.
    Spawn,
}

/// iceoryx2's own error, as its `Debug` text (its error types differ per
/// call; the text names the variant).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct IceoryxError(pub String);

impl fmt::Display for IceoryxError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for IceoryxError {}

/// A failure of the iceoryx2 transport: the operation, what it was about,
/// and the error under it (iceoryx2's, or the OS's).
#[derive(Debug)]
pub struct TransportError {
    /// The operation that failed.
    pub op: TransportOp,
    /// What it was about, in words (service name, sizes).
    pub message: String,
    source: Option<Box<dyn std::error::Error + Send + Sync + 'static>>,
}

impl TransportError {
    /// A failure found by radarflow itself (no error under it).
    pub fn new(op: TransportOp, message: impl Into<String>) -> TransportError {
        TransportError {
            op,
            message: message.into(),
            source: None,
        }
    }

    /// A failure of an iceoryx2 call, whose error is `e`.
    pub fn iox(op: TransportOp, message: impl Into<String>, e: impl fmt::Debug) -> TransportError {
        TransportError {
            op,
            message: message.into(),
            source: Some(Box::new(IceoryxError(format!("{e:?}")))),
        }
    }

    /// A failure whose cause is `source` (an `io::Error`, say).
    pub fn caused_by(
        op: TransportOp,
        message: impl Into<String>,
        source: impl std::error::Error + Send + Sync + 'static,
    ) -> TransportError {
        TransportError {
            op,
            message: message.into(),
            source: Some(Box::new(source)),
        }
    }
}

impl fmt::Display for TransportError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        // The cause is part of the sentence (as everywhere in this crate),
        // and also reachable through `source()`.
        match &self.source {
            Some(e) => write!(f, "{}: {e}", self.message),
            None => f.write_str(&self.message),
        }
    }
}

impl std::error::Error for TransportError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        self.source
            .as_deref()
            .map(|e| e as &(dyn std::error::Error + 'static))
    }
}

/// A child process for a node could not be started.
#[derive(Debug)]
pub struct LaunchError {
    /// The node the process was for.
    pub node: String,
    /// The program that was to run it.
    pub program: PathBuf,
    /// Why the OS refused.
    pub source: std::io::Error,
}

impl fmt::Display for LaunchError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "cannot start a process for node `{}` ({}): {}",
            self.node,
            self.program.display(),
            self.source
        )
    }
}

impl std::error::Error for LaunchError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        Some(&self.source)
    }
}

/// A node's shared-memory port could not be opened.
#[derive(Debug)]
pub enum PortError {
    /// A port crosses processes but has no service (the input, or the
    /// producing port, is named).
    NoService {
        /// `node/port` of the port.
        port: String,
    },
    /// An input's producer has no schema for the port it reads.
    NoSchema {
        /// `node/port` of the input.
        input: String,
    },
    /// The transport failed on a port.
    Transport {
        /// `node/port` of the port.
        port: String,
        /// What failed.
        source: TransportError,
    },
}

impl fmt::Display for PortError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PortError::NoService { port } => {
                write!(f, "port `{port}` has no shared-memory service")
            }
            PortError::NoSchema { input } => {
                write!(f, "input `{input}`: no schema for its producer")
            }
            PortError::Transport { port, source } => write!(f, "port `{port}`: {source}"),
        }
    }
}

impl std::error::Error for PortError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            PortError::Transport { source, .. } => Some(source),
            _ => None,
        }
    }
}

/// What went wrong in a child process running one node (see
/// [`crate::child`]); [`ChildError::exit_code`] is the status it exits with.
#[derive(Debug)]
pub enum ChildError {
    /// The command line of the child was not understood.
    Usage(String),
    /// The graph file the supervisor wrote could not be read.
    ReadGraph {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The graph did not load with this process's registry (a plugin the
    /// parent has and this program lacks, say).
    Graph(GraphErrors),
    /// The graph has no node of that id.
    NoSuchNode {
        /// The id asked for.
        node: String,
    },
    /// The node's iceoryx2 node could not be opened.
    Transport {
        /// The node.
        node: String,
        /// What failed.
        source: TransportError,
    },
    /// A port of the node could not be opened.
    Port {
        /// The node.
        node: String,
        /// What failed.
        source: PortError,
    },
    /// A file beside the report (live counts) could not be created.
    CreateFile {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A helper thread could not be started.
    Thread(std::io::Error),
    /// The report could not be written.
    WriteReport {
        /// The report file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
}

impl ChildError {
    /// The exit status of a child that ends with this error: 2, "could not
    /// run the node" (1 is a node that ran and failed).
    pub fn exit_code(&self) -> u8 {
        2
    }
}

impl fmt::Display for ChildError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ChildError::Usage(m) => write!(f, "{m}"),
            ChildError::ReadGraph { path, source } => {
                write!(f, "cannot read graph file {}: {source}", path.display())
            }
            ChildError::Graph(e) => write!(f, "{e}"),
            ChildError::NoSuchNode { node } => write!(f, "the graph has no node `{node}`"),
            ChildError::Transport { node, source } => write!(f, "node `{node}`: {source}"),
            ChildError::Port { node, source } => write!(f, "node `{node}`: {source}"),
            ChildError::CreateFile { path, source } => {
                write!(f, "cannot create {}: {source}", path.display())
            }
            ChildError::Thread(e) => write!(f, "cannot start a thread: {e}"),
            ChildError::WriteReport { path, source } => {
                write!(f, "cannot write {}: {source}", path.display())
            }
        }
    }
}

impl std::error::Error for ChildError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            ChildError::Usage(_) | ChildError::NoSuchNode { .. } => None,
            ChildError::ReadGraph { source, .. }
            | ChildError::CreateFile { source, .. }
            | ChildError::WriteReport { source, .. }
            | ChildError::Thread(source) => Some(source),
            ChildError::Graph(e) => Some(e),
            ChildError::Transport { source, .. } => Some(source),
            ChildError::Port { source, .. } => Some(source),
        }
    }
}

/// The parent's own nodes of a mixed run could not run (see
/// [`crate::mixed`]).
#[derive(Debug)]
pub enum MixedError {
    /// A port of one of the parent's nodes could not be opened.
    Port {
        /// The node.
        node: String,
        /// What failed.
        source: PortError,
    },
    /// The threads executor refused to start the parent's nodes.
    Start(radarflow_core::executor::RunError),
    /// The thread running the parent's nodes panicked.
    Panicked,
}

impl fmt::Display for MixedError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MixedError::Port { node, source } => write!(f, "node `{node}`: {source}"),
            MixedError::Start(e) => write!(f, "{e}"),
            MixedError::Panicked => f.write_str("the thread running the in-process nodes panicked"),
        }
    }
}

impl std::error::Error for MixedError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            MixedError::Port { source, .. } => Some(source),
            MixedError::Start(e) => Some(e),
            MixedError::Panicked => None,
        }
    }
}

/// A processes-mode or mixed run could not start, or its supervision
/// broke down (see [`crate::supervisor::run_processes`]). A node that
/// crashes or fails is not one of these: it is in the run's report.
#[derive(Debug)]
pub enum SuperviseError {
    /// The edges between processes need more shared memory than
    /// `[runtime] shm_budget` allows (one line per problem).
    ShmBudget(Vec<String>),
    /// The supervisor's iceoryx2 node or an edge's service could not be
    /// opened.
    Transport(TransportError),
    /// The run's folder (reports, the resolved graph) could not be made.
    RunDir {
        /// The file or folder.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A child could not be started.
    Launch(LaunchError),
    /// The parent's own nodes of a mixed run could not run.
    Mixed(MixedError),
}

impl fmt::Display for SuperviseError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SuperviseError::ShmBudget(problems) => f.write_str(&problems.join("\n")),
            SuperviseError::Transport(e) => write!(f, "{e}"),
            SuperviseError::RunDir { path, source } => {
                write!(f, "cannot create {}: {source}", path.display())
            }
            SuperviseError::Launch(e) => write!(f, "{e}"),
            SuperviseError::Mixed(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for SuperviseError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            SuperviseError::ShmBudget(_) => None,
            SuperviseError::Transport(e) => Some(e),
            SuperviseError::RunDir { source, .. } => Some(source),
            SuperviseError::Launch(e) => Some(e),
            SuperviseError::Mixed(e) => Some(e),
        }
    }
}

impl From<LaunchError> for SuperviseError {
    fn from(e: LaunchError) -> SuperviseError {
        SuperviseError::Launch(e)
    }
}

impl From<MixedError> for SuperviseError {
    fn from(e: MixedError) -> SuperviseError {
        SuperviseError::Mixed(e)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::error::Error;

    #[test]
    fn errors_name_the_node_and_chain_down_to_the_io_error() {
        let launch = LaunchError {
            node: "gain".into(),
            program: "/opt/robot/bin/robot".into(),
            source: std::io::Error::from(std::io::ErrorKind::NotFound),
        };
        let e = crate::runner::RunError::from(SuperviseError::from(launch));
        assert!(e.to_string().contains("node `gain`"), "{e}");
        assert!(e.to_string().contains("/opt/robot/bin/robot"), "{e}");
        let supervise = e.source().expect("the supervisor's error");
        let launch = supervise.source().expect("the launch error");
        let io = launch.source().expect("the io error");
        assert_eq!(
            io.downcast_ref::<std::io::Error>().map(|e| e.kind()),
            Some(std::io::ErrorKind::NotFound)
        );
        let child = ChildError::Port {
            node: "stats".into(),
            source: PortError::Transport {
                port: "stats/in".into(),
                source: TransportError::iox(
                    TransportOp::Subscribe,
                    "cannot subscribe to \"radarflow/r/src/out\"",
                    "ServiceDoesNotExist",
                ),
            },
        };
        assert_eq!(
            child.to_string(),
            "node `stats`: port `stats/in`: cannot subscribe to \"radarflow/r/src/out\": \"ServiceDoesNotExist\""
        );
        let transport = child
            .source()
            .and_then(|p| p.source())
            .expect("the transport's error");
        let t = transport
            .downcast_ref::<TransportError>()
            .expect("a TransportError");
        assert_eq!(t.op, TransportOp::Subscribe);
        let iox = transport.source().expect("iceoryx2's error");
        assert!(iox.downcast_ref::<IceoryxError>().is_some());
    }
}
