//! [`Runner`]: the one entry that runs a graph in whatever mode it asks
//! for, for the `radarflow` CLI and for programs that embed radarflow.
//!
//! ```no_run
//! use radarflow_core::PluginRegistry;
//! use radarflow_core::executor::StopSignal;
//! use radarflow_ipc::runner::Runner;
//!
//! fn main() -> std::process::ExitCode {
//!     let mut runner = Runner::new(PluginRegistry::new() /* and your plugins */);
//!     // Started as a node's process by a processes-mode or mixed run of
//!     // this same program: serve that node, with this registry, and exit.
//!     if let Some(code) = runner.serve_child_if_requested() {
//!         return code;
//!     }
//!     let graph = runner
//!         .load(std::path::Path::new("graph.toml"), &[])
//!         .expect("a valid graph"); // or a graph built in code
//!     let report = runner.run(&graph, StopSignal::new()).expect("the run starts");
//!     eprint!("{report}");
//!     std::process::ExitCode::SUCCESS
//! }
//! ```
//!
//! The mode comes from the graph ([`Plan::of`]): every node a thread
//! (the core executor), every node a process (`[runtime] mode =
//! "processes"`), or threads with `isolate = true` nodes in processes
//! (mixed). A node's process is this same program started again with
//! [`ChildArgs`], so plugins linked into an embedding program (not only the
//! `radarflow` binary's) run in processes mode too, and the child gets the
//! graph from the supervisor ([`radarflow_core::graph::to_toml`] in the
//! run's folder), so a graph built in code runs there as well.

use crate::child::ChildArgs;
use crate::error::SuperviseError;
use crate::supervisor::{Launch, PID_DIR_ENV, run_processes};
use radarflow_core::PluginRegistry;
use radarflow_core::executor::{self, Progress, RunReport, SendTap, StopSignal};
use radarflow_core::graph::{self, Graph, GraphErrors, ParamOverride};
use std::ffi::OsString;
use std::fmt;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

/// Where a node runs. A third kind (a node on another machine, over a
/// network transport such as Zenoh) would be a new variant here, decided in
/// [`Plan::of`], with its own [`EdgeTransport`].
#[non_exhaustive]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NodeHost {
    /// A thread of the running process (the core executor).
    Thread,
    /// A child process of its own, supervised by the running process.
    Process,
}

/// How messages cross an edge, given where its two ends run.
#[non_exhaustive]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EdgeTransport {
    /// A bounded in-process channel: both ends are threads of one process.
    Channel,
    /// An iceoryx2 service in shared memory: the ends are in two processes
    /// of one machine.
    SharedMemory,
}

/// The kind of run a graph needs, as [`Runner::run`] dispatches on it.
#[non_exhaustive]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// Every node a thread of this process.
    Threads,
    /// Every node a child process (`[runtime] mode = "processes"`).
    Processes,
    /// Threads mode with `isolate = true` nodes: those in child processes,
    /// the rest threads of this process.
    Mixed,
}

/// Where each node of a graph runs: the decision [`Runner::run`] acts on.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Plan {
    hosts: Vec<NodeHost>,
}

impl Plan {
    /// The plan of `graph`: `[runtime] mode = "processes"` puts every node
    /// in a process, `isolate = true` puts that node in one, and every other
    /// node is a thread.
    pub fn of(graph: &Graph) -> Plan {
        Plan {
            hosts: (0..graph.nodes.len())
                .map(|i| {
                    if graph.is_isolated(i) {
                        NodeHost::Process
                    } else {
                        NodeHost::Thread
                    }
                })
                .collect(),
        }
    }

    /// Where node `node` (an index into [`Graph::nodes`]) runs.
    pub fn host(&self, node: usize) -> NodeHost {
        self.hosts[node]
    }

    /// How an edge from node `from` to node `to` carries its messages.
    pub fn edge(&self, from: usize, to: usize) -> EdgeTransport {
        match (self.hosts[from], self.hosts[to]) {
            (NodeHost::Thread, NodeHost::Thread) => EdgeTransport::Channel,
            _ => EdgeTransport::SharedMemory,
        }
    }

    /// The kind of run: threads when no node is a process, processes when
    /// every node is (a graph without nodes is a threads run), else mixed.
    pub fn mode(&self) -> Mode {
        let processes = self
            .hosts
            .iter()
            .filter(|h| **h == NodeHost::Process)
            .count();
        if processes == 0 {
            Mode::Threads
        } else if processes == self.hosts.len() {
            Mode::Processes
        } else {
            Mode::Mixed
        }
    }
}

/// Why [`Runner::run`] could not run a graph, or lost its result. A node
/// that fails is not one of these: it is in the [`RunReport`].
#[derive(Debug)]
pub enum RunError {
    /// A threads-mode run could not start.
    Threads(executor::RunError),
    /// A processes-mode or mixed run could not start, or its supervision
    /// broke down.
    Processes(SuperviseError),
    /// The program to start as a node's process could not be found
    /// (`std::env::current_exe` failed and none was configured).
    ChildProgram(std::io::Error),
    /// A [`Runner::send_tap`] (a recorder) was given for a graph that does
    /// not run in threads mode: taps see in-process sends only, so
    /// recording a processes-mode or mixed run is not built yet.
    TapNeedsThreads(Mode),
    /// The run ended, but its metrics could not be written
    /// ([`Runner::metrics_file`]); the report is here.
    Metrics {
        /// The metrics file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
        /// The run's report.
        report: Box<RunReport>,
    },
}

impl fmt::Display for RunError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RunError::Threads(e) => write!(f, "{e}"),
            RunError::Processes(e) => write!(f, "{e}"),
            RunError::ChildProgram(e) => write!(
                f,
                "cannot find this program to start node processes with: {e}"
            ),
            RunError::TapNeedsThreads(mode) => write!(f, "{}", tap_refusal(*mode)),
            RunError::Metrics { path, source, .. } => {
                write!(f, "cannot write metrics to {}: {source}", path.display())
            }
        }
    }
}

impl std::error::Error for RunError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            RunError::Threads(e) => Some(e),
            RunError::Processes(e) => Some(e),
            RunError::ChildProgram(e) => Some(e),
            RunError::TapNeedsThreads(_) => None,
            RunError::Metrics { source, .. } => Some(source),
        }
    }
}

impl From<executor::RunError> for RunError {
    fn from(e: executor::RunError) -> RunError {
        RunError::Threads(e)
    }
}

impl From<SuperviseError> for RunError {
    fn from(e: SuperviseError) -> RunError {
        RunError::Processes(e)
    }
}

/// Why a graph of `mode` cannot be recorded (or tapped) yet: the sentence
/// the CLI prints for `--record` on a processes-mode or mixed graph.
pub fn tap_refusal(mode: Mode) -> String {
    tap_refusal_for("recording (--record, [runtime] record)", "record it", mode)
}

/// The same refusal for another user of the send tap: `feature` works in
/// threads mode only, `to_do` says what the user wanted ("watch it live").
pub fn tap_refusal_for(feature: &str, to_do: &str, mode: Mode) -> String {
    let what = match mode {
        Mode::Processes => "[runtime] mode = \"processes\"",
        _ => "threads mode with `isolate = true` nodes (a mixed run)",
    };
    format!(
        "{feature} works in threads mode only for now; this graph runs in {what}: tapping ports across processes is not built yet (run it with mode = \"threads\" and no isolated node to {to_do})"
    )
}

type ProgressFn = Box<dyn Fn(Progress) + Send + Sync>;
type ChildStartFn = Box<dyn Fn(&Graph)>;

/// Runs graphs in the mode each asks for, with one plugin registry, and
/// serves as a node's process when this program was started as one.
///
/// Built with [`Runner::new`] and the builder methods; the defaults are the
/// CLI's: node processes are this program (`std::env::current_exe`), pids
/// go to `$RADARFLOW_PID_DIR` when it is set, the drain timeout is
/// `$RADARFLOW_DRAIN_TIMEOUT_S` or 15 s. The runner installs no signal
/// handler: stop a run with its [`StopSignal`] (see
/// [`crate::signals::watch_stop_signals`] for Ctrl-C and SIGTERM).
pub struct Runner {
    registry: PluginRegistry,
    plugin_paths: Vec<PathBuf>,
    program: Option<PathBuf>,
    child_args: Vec<OsString>,
    pid_dir: Option<PathBuf>,
    drain_timeout: Option<Duration>,
    abort: Arc<AtomicBool>,
    metrics: Option<PathBuf>,
    progress: Option<ProgressFn>,
    on_child_start: Option<ChildStartFn>,
    tap: Option<Arc<dyn SendTap>>,
}

impl fmt::Debug for Runner {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Runner")
            .field("plugin_paths", &self.plugin_paths)
            .field("program", &self.program)
            .field("child_args", &self.child_args)
            .field("pid_dir", &self.pid_dir)
            .field("drain_timeout", &self.drain_timeout)
            .field("metrics", &self.metrics)
            .finish_non_exhaustive()
    }
}

impl Runner {
    /// A runner whose graphs (and node processes) use the plugins of
    /// `registry`.
    pub fn new(registry: PluginRegistry) -> Runner {
        Runner {
            registry,
            plugin_paths: Vec::new(),
            program: None,
            child_args: Vec::new(),
            pid_dir: std::env::var_os(PID_DIR_ENV).map(PathBuf::from),
            drain_timeout: None,
            abort: Arc::new(AtomicBool::new(false)),
            metrics: None,
            progress: None,
            on_child_start: None,
            tap: None,
        }
    }

    /// Folders to search for shared-library plugins, before the registry's
    /// own; node processes search them too.
    pub fn plugin_paths(mut self, dirs: impl IntoIterator<Item = PathBuf>) -> Runner {
        let dirs: Vec<PathBuf> = dirs.into_iter().collect();
        self.registry.prepend_search_path(dirs.iter().cloned());
        self.plugin_paths.splice(0..0, dirs);
        self
    }

    /// The program started as a node's process, instead of this one. It
    /// must call [`Runner::serve_child_if_requested`] (or
    /// [`crate::child::serve`]) with a registry that has the graph's plugins.
    pub fn child_program(mut self, program: impl Into<PathBuf>) -> Runner {
        self.program = Some(program.into());
        self
    }

    /// Extra arguments for every node process, after its own (the CLI
    /// passes `--log`); a child reads them as [`ChildArgs::extra`].
    pub fn child_args<A: Into<OsString>>(mut self, args: impl IntoIterator<Item = A>) -> Runner {
        self.child_args.extend(args.into_iter().map(Into::into));
        self
    }

    /// The folder where each node process's pid is written as `<node>.pid`,
    /// or none; the default is `$RADARFLOW_PID_DIR`.
    pub fn pid_dir(mut self, dir: Option<PathBuf>) -> Runner {
        self.pid_dir = dir;
        self
    }

    /// How long node processes may drain after a stop before they are told
    /// to finish now (and, 10 s or this long later, killed).
    pub fn drain_timeout(mut self, timeout: Duration) -> Runner {
        self.drain_timeout = Some(timeout);
        self
    }

    /// Writes each run's report as JSON to `path` when the run ends.
    pub fn metrics_file(mut self, path: impl Into<PathBuf>) -> Runner {
        self.metrics = Some(path.into());
        self
    }

    /// Called about every 100 ms while a threads-mode run goes on, with the
    /// frames done so far (for a progress bar).
    pub fn on_progress(mut self, f: impl Fn(Progress) + Send + Sync + 'static) -> Runner {
        self.progress = Some(Box::new(f));
        self
    }

    /// A tap on every send of the run's output ports (a recorder, see
    /// [`executor::SendTap`]). Threads mode only for now: [`Runner::run`]
    /// refuses a processes-mode or mixed graph with
    /// [`RunError::TapNeedsThreads`].
    pub fn send_tap(mut self, tap: Arc<dyn SendTap>) -> Runner {
        self.tap = Some(tap);
        self
    }

    /// Called in a node's process once its graph is loaded, before the node
    /// starts (to set up logging at the graph's `log_level`, say).
    pub fn on_child_start(mut self, f: impl Fn(&Graph) + 'static) -> Runner {
        self.on_child_start = Some(Box::new(f));
        self
    }

    /// The flag that aborts a processes-mode or mixed run: raised (a second
    /// Ctrl-C), every node process is killed at once, then reaped and its
    /// shared memory removed. A threads-mode run ignores it.
    pub fn abort_handle(&self) -> Arc<AtomicBool> {
        self.abort.clone()
    }

    /// The registry graphs are loaded with.
    pub fn registry(&self) -> &PluginRegistry {
        &self.registry
    }

    /// The registry, to register more plugins.
    pub fn registry_mut(&mut self) -> &mut PluginRegistry {
        &mut self.registry
    }

    /// Loads the graph file at `path` with this runner's registry (see
    /// [`graph::load_graph`]).
    pub fn load(&mut self, path: &Path, overrides: &[ParamOverride]) -> Result<Graph, GraphErrors> {
        graph::load_graph(path, &mut self.registry, overrides)
    }

    /// Runs `graph` to its end in the mode its [`Plan`] says and returns the
    /// report. `stop` stops the sources and lets everything in flight
    /// drain; [`Runner::abort_handle`] kills node processes at once.
    pub fn run(&self, graph: &Graph, stop: StopSignal) -> Result<RunReport, RunError> {
        let mode = Plan::of(graph).mode();
        if self.tap.is_some() && mode != Mode::Threads {
            return Err(RunError::TapNeedsThreads(mode));
        }
        let report = match mode {
            Mode::Threads => self.run_threads(graph, stop)?,
            Mode::Processes | Mode::Mixed => {
                let program = match &self.program {
                    Some(p) => p.clone(),
                    None => std::env::current_exe().map_err(RunError::ChildProgram)?,
                };
                let launch = Launch {
                    program,
                    plugin_paths: self.plugin_paths.clone(),
                    args: self.child_args.clone(),
                    pid_dir: self.pid_dir.clone(),
                    drain_timeout: self.drain_timeout,
                };
                run_processes(graph, &launch, stop, self.abort.clone())?
            }
        };
        if let Some(path) = &self.metrics {
            let written = std::fs::File::create(path).and_then(|f| {
                serde_json::to_writer_pretty(f, &report).map_err(std::io::Error::from)
            });
            if let Err(source) = written {
                return Err(RunError::Metrics {
                    path: path.clone(),
                    source,
                    report: Box::new(report),
                });
            }
        }
        Ok(report)
    }

    fn run_threads(&self, graph: &Graph, stop: StopSignal) -> Result<RunReport, RunError> {
        let options = executor::RunOptions {
            tap: self.tap.clone(),
        };
        let running = executor::start_with_options(graph, stop, options)?;
        if let Some(progress) = &self.progress {
            while !running.is_finished() {
                progress(running.progress());
                std::thread::sleep(Duration::from_millis(100));
            }
        }
        Ok(running.wait())
    }

    /// When this process was started as a node's process (its first
    /// argument is [`ChildArgs::SUBCOMMAND`]), runs that node with this
    /// runner's registry and returns the exit status to end with; `None`
    /// otherwise. Call it first thing in `main` of a program that runs
    /// processes-mode or mixed graphs with its own plugins.
    pub fn serve_child_if_requested(&mut self) -> Option<ExitCode> {
        match ChildArgs::from_env()? {
            Ok(args) => Some(self.serve_child(&args)),
            Err(e) => {
                eprintln!("error: {e}");
                Some(ExitCode::from(e.exit_code()))
            }
        }
    }

    /// Runs the node of `args` in this process (see [`crate::child::serve`])
    /// and returns the exit status: 0 ended, 1 failed, 2 could not run.
    pub fn serve_child(&mut self, args: &ChildArgs) -> ExitCode {
        let hook = &self.on_child_start;
        ExitCode::from(crate::child::serve(args, &mut self.registry, |g| {
            if let Some(h) = hook {
                h(g);
            }
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_plan_puts_isolated_nodes_in_processes() {
        let plan = |hosts: &[NodeHost]| Plan {
            hosts: hosts.to_vec(),
        };
        use NodeHost::{Process, Thread};
        assert_eq!(plan(&[Thread, Thread]).mode(), Mode::Threads);
        assert_eq!(plan(&[]).mode(), Mode::Threads);
        assert_eq!(plan(&[Process, Process]).mode(), Mode::Processes);
        let mixed = plan(&[Thread, Process, Thread]);
        assert_eq!(mixed.mode(), Mode::Mixed);
        assert_eq!(mixed.edge(0, 2), EdgeTransport::Channel);
        assert_eq!(mixed.edge(0, 1), EdgeTransport::SharedMemory);
        assert_eq!(mixed.edge(1, 2), EdgeTransport::SharedMemory);
    }
}
