//! radarflow-ipc: process isolation for radarflow graphs.
//!
//! In `[runtime] mode = "processes"` every node runs in a child process of
//! the `radarflow` binary and every edge is an iceoryx2 publish-subscribe
//! service in shared memory: the buffer a producing plugin is lent **is** the
//! loaned sample, and the consumer's message **is** the received sample.
//!
//! - [`transport`]: one edge as iceoryx2 services (header layout, spec,
//!   publisher, subscriber with WaitSet wake-up or spinning).
//! - [`io`]: a node's outputs and inputs over that transport, as the core
//!   executor drives them.
//! - [`child`]: the hidden `radarflow __node` side: one node in its process.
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
pub mod io;
pub mod mixed;
pub mod signals;
pub mod supervisor;
pub mod transport;
