//! radarflow-ipc: process isolation for radarflow graphs, and the
//! [`Runner`] that runs a graph in any mode.
//!
//! In `[runtime] mode = "processes"` every node runs in a child process of
//! the `radarflow` binary (or of an embedding program that serves as its
//! own node process, see [`runner`]) and every edge is an iceoryx2 publish-subscribe
//! service in shared memory: the buffer a producing plugin is lent **is** the
//! loaned sample, and the consumer's message **is** the received sample.
//!
//! - [`runner`]: [`Runner`], which picks threads, processes or a mixed run
//!   from the graph, and the child entry of an embedding program.
//! - [`error`]: the error of each operation (launch, child, mixed, supervise).
//! - [`transport`]: one edge as iceoryx2 services (header layout, spec,
//!   publisher, subscriber with WaitSet wake-up or spinning).
//! - [`io`]: a node's outputs and inputs over that transport, as the core
//!   executor drives them.
//! - [`child`]: the hidden `__node` side: one node in its process.
//! - [`mixed`]: threads mode with `isolate = true` nodes: the parent's own
//!   nodes as threads, their edges to children over the same transport.
//! - [`signals`]: the parent's SIGINT / SIGTERM handling and the exit
//!   status of an interrupted run (all modes).
//! - [`supervisor`]: the parent: spawns, watches, restarts and reaps the
//!   children, cleans shared memory, gathers one report.
//!
//! Plugins do not depend on this crate: it plugs into
//! [`radarflow_core::executor::run_single_node`].

#![warn(missing_docs)]

pub mod child;
pub mod error;
pub mod io;
pub mod mixed;
pub mod runner;
pub mod signals;
pub mod supervisor;
pub mod transport;

pub use runner::Runner;
