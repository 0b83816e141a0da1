//! The graph file: parsing, validation, diagnostics and the resolved model.
//!
//! A graph is a TOML file:
//!
//! ```toml
//! [graph]
//! name = "radar-depth"          # required
//! description = "..."           # optional
//!
//! [runtime]                     # optional
//! mode = "threads"              # "threads" | "processes"
//! plugin_path = ["plugins/lib"] # relative to the graph file's folder
//! log_level = "info"
//! shm_budget = "512MiB"         # most shared memory for edges between processes
//! memory_budget = "4GiB"        # most memory for queues between threads (default 4 GiB)
//! record = "out/run.mcap"       # record the run to MCAP (threads mode; relative to this file)
//! record_ports = ["radar/tensor"] # what to record (default: every output port)
//!
//! [[node]]
//! id = "radar"                  # required, unique, [A-Za-z0-9_-]+
//! plugin = "tensor-source"      # a registered name or a shared-library path
//! params = { shape = [128, 16, 128], frames = 100 }
//! rate_hz = 10.0                # sources only; absent: as fast as possible
//! sync = "exact"                # "exact" | "latest" (multi-input firing)
//! sync_key = "sequence"         # "sequence" | "timestamp" (exact only)
//! queue = { depth = 4, policy = "block" }  # default of all inputs; "block" | "drop_oldest"
//! restart = "never"             # "never" | "on-failure"
//! max_restarts = 3              # with on-failure
//! restart_backoff_ms = 100      # with on-failure
//! isolate = false               # own process
//! deadline_ms = 50              # a longer `process` call is counted (see `deadline`)
//! on_deadline = "warn"          # "warn" | "restart" | "stop"
//! watchdog_ms = 5000            # hung after this long in one call ([runtime] watchdog_ms)
//!
//! [[node]]
//! id = "stats"
//! plugin = "stats-sink"
//! inputs = { tensor = "radar/tensor" }      # port = "node/port"
//! # or, with this input's own queue:
//! # inputs = { tensor = { from = "radar/tensor", depth = 8, policy = "drop_oldest" } }
//! # across processes, `spin = true` busy-polls instead of sleeping until woken:
//! # inputs = { tensor = { from = "radar/tensor", spin = true } }
//! # a silence longer than `timeout_ms` on an open input is counted and logged:
//! # inputs = { tensor = { from = "radar/tensor", timeout_ms = 500 } }
//! ```
//!
//! [`load_graph`] checks everything at once (syntax, keys, types, ids,
//! plugins, params, connections, cycles, schemas) and returns either a
//! [`Graph`] or [`GraphErrors`] with every problem, rendered like rustc's.

mod builder;
mod deadline;
mod diagnostic;
mod export;
mod load;
mod model;
mod overrides;
mod parse;
mod report;
mod resolve;
mod serialize;

#[cfg(test)]
mod tests;

pub use builder::GraphBuilder;
pub use deadline::{DEADLINE_ACTIONS, DEFAULT_WATCHDOG_MS, DeadlineAction, NodeDeadline};
pub use diagnostic::{Diagnostic, GraphErrors};
pub use export::{to_dot, to_mermaid};
pub use load::{MAX_GRAPH_FILE_BYTES, load_graph, load_graph_bytes, load_graph_str};
pub use model::*;
pub use overrides::ParamOverride;
pub use report::{
    EdgeMemory, MessageSize, SHM_IN_FLIGHT, SHM_LOANS, ShmMemory, check_report, crosses_processes,
    crossing_ports, edge_memory, in_process_edges, queue_memory_problem, shm_memory, shm_problems,
};
pub use serialize::to_toml;
