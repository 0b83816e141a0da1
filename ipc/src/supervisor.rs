//! The parent of a processes-mode run: starts every node as a child process
//! of the same binary or of a configured program, such as an embedding
//! binary that serves as its own node process (in a mixed run, threads mode with `isolate = true`
//! nodes, only those; the others run as its threads, see [`crate::mixed`]), watches them (`waitpid`), restarts crashed ones under
//! `restart = "on-failure"`, stops sources on Ctrl-C / SIGTERM so the rest
//! drains, reaps every child on every path, removes the shared memory of
//! dead nodes (its own run's and stale ones of earlier runs) and gathers the
//! children's figures into one report.

use crate::child::{
    ChildArgs, ChildReport, FINISH_SIGNAL, InputReport, LiveCounts, PortReport, live_counts_path,
    read_live_counts, read_watchdog_note, spec_for,
};
pub use crate::error::{LaunchError, SuperviseError};
use crate::transport::{EdgeService, ShmPublisher, cleanup_dead_nodes, fnv1a, open_node};
use radarflow_core::executor::{
    EdgeMetrics, LatencySummary, NodeFailure, NodeMetrics, NodeOutcome, RunReport, StopSignal,
};
use radarflow_core::graph::{
    Graph, RESTART_HEALTHY_MS, RestartPolicy, crossing_ports, restart_delay_ms, shm_memory,
    shm_problems,
};
use std::ffi::OsString;
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// How long children may take to drain after a stop before they are told
/// to finish now ([`FINISH_SIGNAL`]: end their inputs, run their stop,
/// write their outputs); `RADARFLOW_DRAIN_TIMEOUT_S` overrides it.
const DRAIN_TIMEOUT: Duration = Duration::from_secs(15);
/// How long children told to finish now have before they are killed (at
/// most the drain timeout).
const FINISH_GRACE: Duration = Duration::from_secs(10);
/// How often a stand-in sends end of stream again while readers remain.
const STAND_IN_EVERY: Duration = Duration::from_millis(20);
/// Prefix of a run's folder in the temporary directory.
const RUN_DIR_PREFIX: &str = "radarflow-";
/// The file in a run's folder that the run holds locked while it lives.
const RUN_LOCK: &str = ".lock";
/// The file in a run's folder that says a node of the run failed for good (see
/// `StopSignal::set_failure_marker`).
pub const FAILURE_MARKER: &str = "failed";
/// The file in a run's folder that holds the resolved graph the children
/// load ([`radarflow_core::graph::to_toml`]).
pub const GRAPH_FILE: &str = "graph.toml";
/// The environment variable that overrides the drain timeout, in seconds.
pub const DRAIN_TIMEOUT_ENV: &str = "RADARFLOW_DRAIN_TIMEOUT_S";
/// The environment variable naming a folder where each child's pid is
/// written (`<node>.pid`), for tests, soak scripts and operators.
pub const PID_DIR_ENV: &str = "RADARFLOW_PID_DIR";

/// The drain timeout in force: `configured`, else [`DRAIN_TIMEOUT_ENV`],
/// else 15 s.
fn drain_timeout(configured: Option<Duration>) -> Duration {
    configured
        .or_else(|| {
            std::env::var(DRAIN_TIMEOUT_ENV)
                .ok()
                .and_then(|s| s.trim().parse::<f64>().ok())
                .and_then(|s| Duration::try_from_secs_f64(s).ok())
        })
        .unwrap_or(DRAIN_TIMEOUT)
}
/// How often children are polled.
const TICK: Duration = Duration::from_millis(5);

/// How to start a child: the program, and what it needs beyond the graph
/// (which the supervisor writes to the run's folder, [`GRAPH_FILE`]) to
/// build the same plugins as the parent. The child's command line is
/// [`ChildArgs`].
#[derive(Clone, Debug)]
pub struct Launch {
    /// The program that serves as a node's process: the `radarflow` binary
    /// or an embedding program (usually `std::env::current_exe()`).
    pub program: PathBuf,
    /// Folders the child searches for shared-library plugins (the parent's
    /// `--plugin-path`).
    pub plugin_paths: Vec<PathBuf>,
    /// Extra arguments, appended after the child's own ([`ChildArgs::extra`]).
    pub args: Vec<OsString>,
    /// Folder where each child's pid is written as `<node>.pid` (for tests
    /// and operators), if wanted ([`PID_DIR_ENV`] in the CLI).
    pub pid_dir: Option<PathBuf>,
    /// How long children may drain after a stop before they are told to
    /// finish now; `None`: [`DRAIN_TIMEOUT_ENV`], else 15 s.
    pub drain_timeout: Option<Duration>,
}

enum State {
    Running(Child),
    /// Restarting at this time.
    Waiting(Instant),
    Done,
}

struct Proc {
    index: usize,
    state: State,
    incarnation: u32,
    process_restarts: u32,
    /// Crashes in a row, each within [`RESTART_HEALTHY_MS`] of its start (the
    /// restart delay doubles along such a series).
    failures_in_a_row: u32,
    /// When the current incarnation was started.
    started: Instant,
    reports: Vec<ChildReport>,
    /// What crashed incarnations had done (from their live counts).
    lost: Vec<LiveCounts>,
    /// Per input: the highest sequence an earlier incarnation received.
    last_seen: Vec<Option<u64>>,
    /// Per input: frames skipped between one incarnation's last frame and
    /// the next one's first (a restarted consumer does not see that gap).
    restart_gaps: Vec<u64>,
    crashes: Vec<String>,
    failure: Option<NodeFailure>,
    stopped_before_start: bool,
    /// Whether its services have a stand-in (see [`StandIn`]).
    stood_in: bool,
}

impl Proc {
    /// Takes in the sequence spans, per input, of an incarnation that just
    /// ended: frames between the previous incarnation's highest and this
    /// one's first are gaps that neither saw.
    fn account_restart_gaps(&mut self, spans: &[Option<(u64, u64)>]) {
        for (k, span) in spans.iter().enumerate().take(self.last_seen.len()) {
            let Some((first, highest)) = *span else {
                continue;
            };
            if let Some(last) = self.last_seen[k]
                && first > last + 1
            {
                self.restart_gaps[k] += first - last - 1;
            }
            self.last_seen[k] = Some(self.last_seen[k].map_or(highest, |l| l.max(highest)));
        }
    }
}

fn signal_name(sig: i32) -> &'static str {
    match sig {
        libc::SIGKILL => "SIGKILL",
        libc::SIGSEGV => "SIGSEGV",
        libc::SIGABRT => "SIGABRT",
        libc::SIGTERM => "SIGTERM",
        libc::SIGINT => "SIGINT",
        libc::SIGBUS => "SIGBUS",
        libc::SIGFPE => "SIGFPE",
        libc::SIGILL => "SIGILL",
        _ => "a signal",
    }
}

fn describe_exit(status: ExitStatus) -> String {
    match (status.code(), status.signal()) {
        (_, Some(sig)) => format!("process killed by signal {sig} ({})", signal_name(sig)),
        (Some(code), None) => format!("process exited with code {code} without a report"),
        _ => "process ended".into(),
    }
}

fn new_run_id() -> String {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    format!("{:x}{:x}", std::process::id(), nanos & 0xffff_ffff_ffff)
}

fn send_signal(child: &Child, sig: i32) {
    // SAFETY: kill(2) on a child we have not reaped yet (its pid is ours).
    unsafe {
        libc::kill(child.id() as libc::pid_t, sig);
    }
}

/// Runs `graph` with every node in its own process (in threads mode: every
/// isolated node, the others as threads of this process); returns the
/// merged report. `stop` (Ctrl-C, SIGTERM) stops the sources and lets the rest
/// drain; `abort` (a second Ctrl-C) kills every child at once. Either way
/// every child is reaped and the run's shared memory removed.
pub fn run_processes(
    graph: &Graph,
    launch: &Launch,
    stop: StopSignal,
    abort: Arc<AtomicBool>,
) -> Result<RunReport, SuperviseError> {
    let problems = shm_problems(graph);
    if !problems.is_empty() {
        return Err(SuperviseError::ShmBudget(problems));
    }
    let started = Instant::now();
    let run_id = new_run_id();
    let node = open_node("rf-supervisor").map_err(SuperviseError::Transport)?;
    // Stale resources of an earlier run that was killed hard.
    cleanup_dead_nodes(&node);
    remove_stale_run_dirs(&std::env::temp_dir());
    let run_dir = std::env::temp_dir().join(format!("{RUN_DIR_PREFIX}{run_id}"));
    let lock = lock_run_dir(&run_dir)?;
    // A node's final failure, in any process of the run, is one file that every
    // process's `run_has_failed` sees (an evaluator keeps an earlier complete row).
    stop.set_failure_marker(run_dir.join(FAILURE_MARKER));
    // The children load the graph as this process has it: a graph built or
    // changed in code has no file that says so.
    let graph_file = run_dir.join(GRAPH_FILE);
    let mut result = std::fs::write(&graph_file, radarflow_core::graph::to_toml(graph))
        .map_err(|source| SuperviseError::RunDir {
            path: graph_file.clone(),
            source,
        })
        .and_then(|()| {
            supervise(
                graph,
                launch,
                &node,
                &run_id,
                &run_dir,
                &graph_file,
                &stop,
                &abort,
            )
        });
    let _ = std::fs::remove_dir_all(&run_dir);
    drop(lock);
    drop(node);
    // The children are reaped: whatever a killed one left is stale now.
    match open_node("rf-cleanup") {
        Ok(n) => cleanup_dead_nodes(&n),
        Err(e) => tracing::warn!("cleanup: {e}"),
    }
    crate::transport::remove_global_segment_if_unused();
    if let Ok(r) = &mut result {
        r.wall_s = started.elapsed().as_secs_f64();
    }
    result
}

/// Creates a run's folder and locks it for the run's life (the lock goes
/// with the process, however it ends), so a later run can tell the folder
/// of a dead run (see [`remove_stale_run_dirs`]).
fn lock_run_dir(run_dir: &Path) -> Result<std::fs::File, SuperviseError> {
    let failed = |path: &Path| {
        let path = path.to_path_buf();
        move |source| SuperviseError::RunDir { path, source }
    };
    std::fs::create_dir_all(run_dir).map_err(failed(run_dir))?;
    let path = run_dir.join(RUN_LOCK);
    let f = std::fs::File::create(&path).map_err(failed(&path))?;
    f.try_lock()
        .map_err(|e| failed(&path)(std::io::Error::from(e)))?;
    Ok(f)
}

/// Removes the folders that dead runs (killed hard, so they could not
/// clean up) left in `tmp`: a run's folder whose lock no live process
/// holds. A folder without a lock file is left alone for a minute (a run
/// may be creating it right now).
pub fn remove_stale_run_dirs(tmp: &Path) {
    let Ok(entries) = std::fs::read_dir(tmp) else {
        return;
    };
    for e in entries.flatten() {
        let name = e.file_name();
        let Some(name) = name.to_str() else { continue };
        if !name.starts_with(RUN_DIR_PREFIX) || !e.file_type().is_ok_and(|t| t.is_dir()) {
            continue;
        }
        let dir = e.path();
        let stale = match std::fs::File::open(dir.join(RUN_LOCK)) {
            // Lockable: its run is gone (the lock is released with it).
            Ok(f) => f.try_lock().is_ok(),
            Err(_) => e
                .metadata()
                .and_then(|m| m.modified())
                .ok()
                .and_then(|t| t.elapsed().ok())
                .is_some_and(|age| age > Duration::from_secs(60)),
        };
        if stale {
            match std::fs::remove_dir_all(&dir) {
                Ok(()) => tracing::debug!(dir = %dir.display(), "removed the folder of a dead run"),
                Err(err) => {
                    tracing::warn!(dir = %dir.display(), "cannot remove the folder of a dead run: {err}")
                }
            }
        }
    }
}

/// End of stream on behalf of a producer that ended for good (died, or
/// finished while a consumer was restarting), on one of its services. A reader sees only samples of a publisher it has connected to,
/// which it does when it next looks for samples; a marker sent by a
/// publisher that is gone by then is lost. So the stand-in lives on and
/// sends the marker again until no reader is left (each ends its input on
/// the first marker and unsubscribes; a reader that restarts later
/// subscribes anew and gets it too).
struct StandIn {
    service: Arc<EdgeService>,
    schema_hash: u64,
    publisher: Option<ShmPublisher>,
    last: Option<Instant>,
}

impl StandIn {
    fn new(service: Arc<EdgeService>, schema_hash: u64) -> StandIn {
        let mut s = StandIn {
            service,
            schema_hash,
            publisher: None,
            last: None,
        };
        s.tick();
        s
    }

    /// Sends the marker if a reader is left and it is time.
    fn tick(&mut self) {
        if self.last.is_some_and(|t| t.elapsed() < STAND_IN_EVERY) {
            return;
        }
        if self.last.is_some() && self.service.subscribers() == 0 {
            return;
        }
        self.last = Some(Instant::now());
        if self.publisher.is_none() {
            match ShmPublisher::stand_in(&self.service, self.schema_hash) {
                Ok(p) => self.publisher = Some(p),
                Err(e) => {
                    tracing::debug!(service = %self.service.spec.name, "stand-in: {e}");
                    return;
                }
            }
        }
        if let Some(p) = &mut self.publisher
            && let Err(e) = p.send_eos()
        {
            tracing::debug!(service = %self.service.spec.name, "stand-in: {e}");
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn supervise(
    graph: &Graph,
    launch: &Launch,
    node: &iceoryx2::node::Node<crate::transport::Svc>,
    run_id: &str,
    run_dir: &Path,
    graph_file: &Path,
    stop: &StopSignal,
    abort: &AtomicBool,
) -> Result<RunReport, SuperviseError> {
    // The supervisor holds every service for the whole run, so they outlive
    // any child's crash and restart.
    let memory = shm_memory(graph);
    let mut services = Vec::new();
    for m in &memory {
        services.push((
            m.from_node,
            m.from_port.clone(),
            Arc::new(
                EdgeService::open(node, &spec_for(graph, run_id, m))
                    .map_err(SuperviseError::Transport)?,
            ),
        ));
    }
    let origin = (!graph.file.as_os_str().is_empty()).then(|| graph.file.clone());
    let spawn = |index: usize, incarnation: u32| -> Result<Child, LaunchError> {
        let id = &graph.nodes[index].id;
        let args = ChildArgs {
            graph: graph_file.to_path_buf(),
            origin: origin.clone(),
            node: id.clone(),
            run_id: run_id.to_string(),
            report: run_dir.join(format!("{id}.{incarnation}.json")),
            incarnation,
            plugin_paths: launch.plugin_paths.clone(),
            extra: launch.args.clone(),
        };
        let mut cmd = Command::new(&launch.program);
        cmd.arg(ChildArgs::SUBCOMMAND)
            .args(args.to_args())
            .stdin(Stdio::null());
        // SAFETY: prctl is async-signal-safe; it makes the kernel kill the
        // child if the supervisor dies without reaping it.
        unsafe {
            cmd.pre_exec(|| {
                libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL);
                Ok(())
            });
        }
        let child = cmd.spawn().map_err(|source| LaunchError {
            node: id.clone(),
            program: launch.program.clone(),
            source,
        })?;
        if let Some(dir) = &launch.pid_dir {
            let _ = std::fs::write(dir.join(format!("{id}.pid")), child.id().to_string());
        }
        tracing::debug!(node = %id, pid = child.id(), "started");
        Ok(child)
    };

    let local_nodes = (0..graph.nodes.len()).any(|i| !graph.is_isolated(i));
    let children_done = Arc::new(AtomicBool::new(false));
    std::thread::scope(|scope| {
        // A mixed run: the parent's own nodes are threads, started beside
        // the children and supervised with them.
        let local = local_nodes.then(|| {
            let (stop, children_done) = (stop.clone(), children_done.clone());
            let (memory, services) = (&memory, &services);
            scope.spawn(move || {
                crate::mixed::run_local(graph, memory, services, stop, children_done)
            })
        });
        let procs = watch(
            graph,
            node,
            &services,
            run_dir,
            stop,
            abort,
            drain_timeout(launch.drain_timeout),
            &spawn,
        );
        children_done.store(true, Ordering::Release);
        let local = match local.map(|h| h.join()) {
            None => None,
            Some(Ok(r)) => Some(r),
            Some(Err(_)) => Some(Err(crate::error::MixedError::Panicked)),
        };
        let procs = procs?;
        let local = local.transpose()?;
        Ok(merge(graph, &procs, local.as_ref(), stop))
    })
}

type Spawn<'a> = dyn Fn(usize, u32) -> Result<Child, LaunchError> + 'a;

/// Starts every isolated node and watches the children until all have
/// ended for good.
#[allow(clippy::too_many_arguments)]
fn watch(
    graph: &Graph,
    node: &iceoryx2::node::Node<crate::transport::Svc>,
    services: &[(usize, String, Arc<EdgeService>)],
    run_dir: &Path,
    stop: &StopSignal,
    abort: &AtomicBool,
    drain_timeout: Duration,
    spawn: &Spawn<'_>,
) -> Result<Vec<Proc>, SuperviseError> {
    let mut procs: Vec<Proc> = Vec::new();
    let mut spawn_error = None;
    for index in (0..graph.nodes.len()).filter(|&i| graph.is_isolated(i)) {
        let state = match spawn(index, 0) {
            Ok(c) => State::Running(c),
            Err(e) => {
                spawn_error = Some(e);
                State::Done
            }
        };
        procs.push(Proc {
            index,
            state,
            incarnation: 0,
            process_restarts: 0,
            failures_in_a_row: 0,
            started: Instant::now(),
            reports: Vec::new(),
            lost: Vec::new(),
            last_seen: vec![None; graph.nodes[index].inputs.len()],
            restart_gaps: vec![0; graph.nodes[index].inputs.len()],
            crashes: Vec::new(),
            failure: None,
            stopped_before_start: false,
            stood_in: false,
        });
        if spawn_error.is_some() {
            break;
        }
    }
    if spawn_error.is_some() {
        stop.request();
    }

    let mut stop_sent: Option<Instant> = None;
    let mut finish_sent: Option<Instant> = None;
    let mut killed_all = false;
    let mut stand_ins: Vec<StandIn> = Vec::new();
    let mut local_stood = vec![false; services.len()];
    let finish_grace = drain_timeout.min(FINISH_GRACE);
    loop {
        let aborting = abort.load(Ordering::Acquire);
        for s in &mut stand_ins {
            s.tick();
        }
        if stop.is_requested() && stop_sent.is_none() {
            stop_sent = Some(Instant::now());
            for p in &mut procs {
                if !graph.nodes[p.index].inputs.is_empty() {
                    continue;
                }
                match &p.state {
                    State::Running(c) => send_signal(c, libc::SIGTERM),
                    State::Waiting(_) => {
                        p.state = State::Done;
                        p.stopped_before_start = true;
                    }
                    State::Done => {}
                }
            }
        }
        let overdue = stop_sent.is_some_and(|t| t.elapsed() > drain_timeout);
        if overdue && finish_sent.is_none() && !aborting {
            // A healthy node still waiting (on an input that never ends,
            // a full reader): it ends its inputs, runs its stop and writes
            // its outputs rather than being killed with its work.
            finish_sent = Some(Instant::now());
            tracing::warn!(
                "children did not drain in {drain_timeout:?}: telling them to finish now"
            );
            for p in &mut procs {
                match &p.state {
                    State::Running(c) => send_signal(c, FINISH_SIGNAL),
                    State::Waiting(_) => {
                        p.state = State::Done;
                        p.stopped_before_start = true;
                    }
                    State::Done => {}
                }
            }
        }
        let finish_overdue = finish_sent.is_some_and(|t| t.elapsed() > finish_grace);
        if (aborting || finish_overdue) && !killed_all {
            killed_all = true;
            if finish_overdue {
                tracing::warn!("children did not finish in {finish_grace:?} more: killing them");
            }
            for p in &mut procs {
                match &p.state {
                    State::Running(c) => send_signal(c, libc::SIGKILL),
                    State::Waiting(_) => p.state = State::Done,
                    State::Done => {}
                }
            }
        }
        let mut all_done = true;
        // Nodes whose processes have ended for good, as of this pass.
        let mut ended = vec![false; graph.nodes.len()];
        for p in &procs {
            ended[p.index] = matches!(p.state, State::Done);
        }
        // Whether every consumer of node `i` is a process that has ended
        // for good: then a restarted `i` would wait for readers that never
        // come (a source killed just after its end of stream) and its output
        // would go nowhere. (A restarted child also waits for its readers
        // only briefly, for the consumers still exiting: see `child`.)
        let nobody_left = |i: usize| {
            let mut consumers = (0..graph.nodes.len())
                .filter(|&j| graph.nodes[j].inputs.iter().any(|e| e.from_node == i))
                .peekable();
            consumers.peek().is_some() && consumers.all(|j| graph.is_isolated(j) && ended[j])
        };
        for p in &mut procs {
            let id = graph.nodes[p.index].id.clone();
            let status = match &mut p.state {
                State::Running(c) => match c.try_wait() {
                    Ok(Some(s)) => Some(s),
                    Ok(None) => None,
                    Err(e) => {
                        tracing::error!(node = %id, "waitpid: {e}");
                        None
                    }
                },
                State::Waiting(at) => {
                    if Instant::now() >= *at && nobody_left(p.index) {
                        // Its consumers all ended while it waited to restart.
                        let what = p.crashes.last().cloned().unwrap_or_default();
                        tracing::warn!(node = %id, "not restarted: every consumer has ended");
                        p.process_restarts -= 1;
                        p.failure = Some(NodeFailure {
                            node: id.clone(),
                            plugin: graph.nodes[p.index].factory.descriptor().name.clone(),
                            message: format!("{what} (not restarted: every consumer had ended)"),
                            panicked: false,
                        });
                        p.state = State::Done;
                        stop.fail();
                        continue;
                    }
                    if Instant::now() >= *at {
                        p.incarnation += 1;
                        match spawn(p.index, p.incarnation) {
                            Ok(c) => {
                                tracing::warn!(node = %id, restart = p.process_restarts, "restarted");
                                p.state = State::Running(c);
                                p.started = Instant::now();
                            }
                            Err(e) => {
                                p.failure = Some(NodeFailure {
                                    node: id.clone(),
                                    plugin: graph.nodes[p.index].factory.descriptor().name.clone(),
                                    message: e.to_string(),
                                    panicked: false,
                                });
                                p.state = State::Done;
                                stop.fail();
                            }
                        }
                    }
                    all_done = false;
                    continue;
                }
                State::Done => continue,
            };
            let Some(status) = status else {
                all_done = false;
                continue;
            };
            let report_file = run_dir.join(format!("{id}.{}.json", p.incarnation));
            let report: Option<ChildReport> = std::fs::read(&report_file)
                .ok()
                .and_then(|b| serde_json::from_slice(&b).ok());
            p.state = State::Done;
            let gnode = &graph.nodes[p.index];
            let spans: Vec<Option<(u64, u64)>> = match &report {
                Some(r) => gnode
                    .inputs
                    .iter()
                    .map(|e| {
                        r.inputs
                            .iter()
                            .find(|i| i.port == e.port)
                            .and_then(|i| i.sequence_span)
                    })
                    .collect(),
                None => read_live_counts(
                    &live_counts_path(&report_file),
                    gnode.factory.descriptor().outputs.len(),
                    gnode.inputs.len(),
                )
                .map(|c| c.spans)
                .unwrap_or_default(),
            };
            p.account_restart_gaps(&spans);
            match report {
                Some(r) => {
                    if let Some(f) = &r.failure {
                        p.failure = Some(f.clone());
                        stop.fail();
                    }
                    p.reports.push(r);
                }
                None => {
                    // A crash: the child died without a report (its
                    // watchdog may have left a note of why).
                    let what =
                        read_watchdog_note(&report_file).unwrap_or_else(|| describe_exit(status));
                    tracing::error!(node = %id, "{what}");
                    p.crashes.push(what.clone());
                    let ports = gnode.factory.descriptor().outputs.len();
                    if let Some(c) =
                        read_live_counts(&live_counts_path(&report_file), ports, gnode.inputs.len())
                    {
                        p.lost.push(c);
                    }
                    cleanup_dead_nodes(node);
                    let gnode = &graph.nodes[p.index];
                    let is_source = gnode.inputs.is_empty();
                    if p.started.elapsed() >= Duration::from_millis(RESTART_HEALTHY_MS) {
                        p.failures_in_a_row = 0;
                    }
                    p.failures_in_a_row += 1;
                    let may_restart = match gnode.restart {
                        RestartPolicy::OnFailure {
                            max_restarts,
                            backoff_ms,
                        } if p.process_restarts < max_restarts
                            && !killed_all
                            && finish_sent.is_none()
                            && !(is_source && stop.is_requested())
                            && !nobody_left(p.index) =>
                        {
                            Some(restart_delay_ms(backoff_ms, p.failures_in_a_row))
                        }
                        _ => None,
                    };
                    if let Some(wait) = may_restart {
                        p.process_restarts += 1;
                        tracing::warn!(node = %id, restart = p.process_restarts, "restarting in {wait} ms");
                        p.state = State::Waiting(Instant::now() + Duration::from_millis(wait));
                        all_done = false;
                    } else {
                        p.failure = Some(NodeFailure {
                            node: id.clone(),
                            plugin: gnode.factory.descriptor().name.clone(),
                            message: what,
                            panicked: false,
                        });
                        stop.fail();
                    }
                }
            }
        }
        // One of the parent's threads (a mixed run) closed a port that
        // feeds children: the same, for a child that restarts after it.
        for (k, (n, port, service)) in services.iter().enumerate() {
            if !local_stood[k]
                && !graph.is_isolated(*n)
                && service.producer_ended.load(Ordering::Acquire)
            {
                local_stood[k] = true;
                let schema = graph.nodes[*n]
                    .output_schemas
                    .get(port)
                    .map(|s| s.to_string())
                    .unwrap_or_default();
                stand_ins.push(StandIn::new(service.clone(), fnv1a(&schema)));
            }
        }
        // A node ended for good (crashed, failed, finished, or never
        // restarted): a consumer that has not seen its end of stream (one
        // that connects late: a restart, a slow start) would wait for it
        // forever. End its streams on its behalf.
        for p in procs
            .iter_mut()
            .filter(|p| matches!(p.state, State::Done) && !p.stood_in)
        {
            p.stood_in = true;
            let gnode = &graph.nodes[p.index];
            for (_, port, s) in services.iter().filter(|(n, _, _)| *n == p.index) {
                let schema = gnode
                    .output_schemas
                    .get(port)
                    .map(|s| s.to_string())
                    .unwrap_or_default();
                stand_ins.push(StandIn::new(s.clone(), fnv1a(&schema)));
            }
        }
        if all_done {
            break;
        }
        std::thread::sleep(TICK);
    }
    if let Some(e) = spawn_error {
        return Err(e.into());
    }
    Ok(procs)
}

fn merge(
    graph: &Graph,
    procs: &[Proc],
    local: Option<&crate::mixed::LocalRun>,
    stop: &StopSignal,
) -> RunReport {
    let mut nodes = Vec::new();
    let mut failures = Vec::new();
    let proc_of = |i: usize| procs.iter().find(|p| p.index == i);
    for (i, g) in graph.nodes.iter().enumerate() {
        let Some(p) = proc_of(i) else {
            // One of the parent's threads.
            let Some(local) = local else { continue };
            let Some(m) = local.report.node(&g.id) else {
                continue;
            };
            let mut m = m.clone();
            m.sent += local
                .outputs
                .iter()
                .filter(|(n, _)| *n == i)
                .map(|(_, p)| p.sent)
                .sum::<u64>();
            failures.extend(
                local
                    .report
                    .failures
                    .iter()
                    .filter(|f| f.node == g.id)
                    .cloned(),
            );
            nodes.push(m);
            continue;
        };
        let plugin = g.factory.descriptor().name.clone();
        let mut m = p.reports.last().map_or_else(
            || NodeMetrics {
                id: g.id.clone(),
                plugin: plugin.clone(),
                outcome: if p.stopped_before_start {
                    NodeOutcome::Stopped
                } else {
                    NodeOutcome::Failed
                },
                fired: 0,
                sent: 0,
                latency: LatencySummary::default(),
                arrival_age: LatencySummary::default(),
                completion_age: LatencySummary::default(),
                throughput_hz: 0.0,
                restarts: 0,
                errors: Vec::new(),
                deadline_misses: 0,
                input_timeouts: 0,
            },
            |r| r.metrics.clone(),
        );
        // Every incarnation's work: the reports, and the live counts of the
        // ones that crashed before they could report.
        m.fired = p.reports.iter().map(|r| r.metrics.fired).sum::<u64>()
            + p.lost.iter().map(|c| c.fired).sum::<u64>();
        m.sent = p.reports.iter().map(|r| r.metrics.sent).sum::<u64>()
            + p.lost.iter().flat_map(|c| &c.sent).sum::<u64>();
        m.deadline_misses = p.reports.iter().map(|r| r.metrics.deadline_misses).sum();
        m.input_timeouts = p.reports.iter().map(|r| r.metrics.input_timeouts).sum();
        m.restarts = p.process_restarts + p.reports.iter().map(|r| r.metrics.restarts).sum::<u32>();
        let mut errors = p.crashes.clone();
        errors.extend(
            p.reports
                .iter()
                .flat_map(|r| r.metrics.errors.iter().cloned()),
        );
        m.errors = errors;
        if let Some(f) = &p.failure {
            m.outcome = NodeOutcome::Failed;
            failures.push(f.clone());
        }
        nodes.push(m);
    }
    let mut edges = Vec::new();
    let no_outputs = Vec::new();
    let no_inputs = Vec::new();
    // One pass over the graph, not one per edge (that was quadratic in its size).
    let crossing = crossing_ports(graph);
    for (to, node) in graph.nodes.iter().enumerate() {
        for e in &node.inputs {
            let from = format!("{}/{}", graph.nodes[e.from_node].id, e.from_port);
            let to_name = format!("{}/{}", node.id, e.port);
            if !crossing.contains(&(e.from_node, e.from_port.as_str())) {
                // Between two of the parent's threads: a channel.
                if let Some(m) = local.and_then(|l| {
                    l.report
                        .edges
                        .iter()
                        .find(|m| m.from == from && m.to == to_name)
                }) {
                    edges.push(m.clone());
                }
                continue;
            }
            let (local_outputs, local_inputs) =
                local.map_or((&no_outputs, &no_inputs), |l| (&l.outputs, &l.inputs));
            let ports: Vec<&PortReport> = match proc_of(e.from_node) {
                Some(p) => p
                    .reports
                    .iter()
                    .flat_map(|r| r.outputs.iter())
                    .filter(|p| p.port == e.from_port)
                    .collect(),
                None => local_outputs
                    .iter()
                    .filter(|(n, p)| *n == e.from_node && p.port == e.from_port)
                    .map(|(_, p)| p)
                    .collect(),
            };
            let (mut sent, blocked_ns) = ports
                .iter()
                .fold((0, 0), |(s, b), p| (s + p.sent, b + p.blocked_ns));
            if let Some(p) = proc_of(e.from_node)
                && let Some(k) = graph.nodes[e.from_node]
                    .factory
                    .descriptor()
                    .outputs
                    .iter()
                    .position(|o| o.name == e.from_port)
            {
                sent += p.lost.iter().filter_map(|c| c.sent.get(k)).sum::<u64>();
            }
            let ins: Vec<&InputReport> = match proc_of(to) {
                Some(p) => p
                    .reports
                    .iter()
                    .flat_map(|r| r.inputs.iter())
                    .filter(|i| i.port == e.port)
                    .collect(),
                None => local_inputs
                    .iter()
                    .filter(|(n, i)| *n == to && i.port == e.port)
                    .map(|(_, i)| i)
                    .collect(),
            };
            edges.push(EdgeMetrics {
                from,
                to: to_name,
                sent,
                dropped_full: ins.iter().map(|i| i.dropped_full).sum(),
                dropped_unmatched: ins.iter().map(|i| i.dropped_unmatched).sum(),
                // iceoryx2 does not expose a subscriber's queue length.
                max_queued: 0,
                blocked_ms: blocked_ns as f64 / 1e6,
                timeouts: ins.iter().map(|i| i.timeouts).sum(),
                sequence_gaps: ins.iter().map(|i| i.sequence_gaps).sum::<u64>()
                    + proc_of(to)
                        .and_then(|p| {
                            let k = node.inputs.iter().position(|i| i.port == e.port)?;
                            p.restart_gaps.get(k).copied()
                        })
                        .unwrap_or(0),
                sequence_repeats: ins.iter().map(|i| i.sequence_repeats).sum(),
            });
        }
    }
    RunReport {
        graph: graph.name.clone(),
        wall_s: 0.0,
        interrupted: stop.is_requested() && failures.is_empty(),
        nodes,
        edges,
        failures,
        recording: Vec::new(),
    }
}
