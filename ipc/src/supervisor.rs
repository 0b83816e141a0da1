//! The parent of a processes-mode run: starts every node as a child process
//! of the same binary (in a mixed run, threads mode with `isolate = true`
//! nodes, only those; the others run as its threads, see [`crate::mixed`]), watches them (`waitpid`), restarts crashed ones under
//! `restart = "on-failure"`, stops sources on Ctrl-C / SIGTERM so the rest
//! drains, reaps every child on every path, removes the shared memory of
//! dead nodes (its own run's and stale ones of earlier runs) and gathers the
//! children's figures into one report.

use crate::child::{ChildReport, InputReport, PortReport, spec_for};
use crate::transport::{EdgeService, ShmPublisher, cleanup_dead_nodes, fnv1a, open_node};
use radarflow_core::executor::{
    EdgeMetrics, LatencySummary, NodeFailure, NodeMetrics, NodeOutcome, RunReport, StopSignal,
};
use radarflow_core::graph::{Graph, RestartPolicy, crosses_processes, shm_memory, shm_problems};
use std::ffi::OsString;
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// How long children may take to drain after a stop before they are killed.
const DRAIN_TIMEOUT: Duration = Duration::from_secs(15);
/// How often children are polled.
const TICK: Duration = Duration::from_millis(5);

/// How to start a child: the binary, the graph file, and the arguments
/// that make it load the graph as the parent did (`--set`, `--plugin-path`,
/// `--log`).
#[derive(Clone, Debug)]
pub struct Launch {
    /// The `radarflow` binary (usually `std::env::current_exe()`).
    pub exe: PathBuf,
    /// The graph file.
    pub graph_file: PathBuf,
    /// Extra arguments, appended after the hidden subcommand's own.
    pub args: Vec<OsString>,
    /// Folder where each child's pid is written as `<node>.pid` (for tests
    /// and operators), if wanted.
    pub pid_dir: Option<PathBuf>,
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
    reports: Vec<ChildReport>,
    crashes: Vec<String>,
    failure: Option<NodeFailure>,
    stopped_before_start: bool,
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
) -> Result<RunReport, String> {
    let problems = shm_problems(graph);
    if !problems.is_empty() {
        return Err(problems.join("\n"));
    }
    let started = Instant::now();
    let run_id = new_run_id();
    let node = open_node("rf-supervisor")?;
    // Stale resources of an earlier run that was killed hard.
    cleanup_dead_nodes(&node);
    let run_dir = std::env::temp_dir().join(format!("radarflow-{run_id}"));
    std::fs::create_dir_all(&run_dir)
        .map_err(|e| format!("cannot create {}: {e}", run_dir.display()))?;
    let mut result = supervise(graph, launch, &node, &run_id, &run_dir, &stop, &abort);
    let _ = std::fs::remove_dir_all(&run_dir);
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

fn supervise(
    graph: &Graph,
    launch: &Launch,
    node: &iceoryx2::node::Node<crate::transport::Svc>,
    run_id: &str,
    run_dir: &Path,
    stop: &StopSignal,
    abort: &AtomicBool,
) -> Result<RunReport, String> {
    // The supervisor holds every service for the whole run, so they outlive
    // any child's crash and restart.
    let memory = shm_memory(graph);
    let mut services = Vec::new();
    for m in &memory {
        services.push((
            m.from_node,
            m.from_port.clone(),
            Arc::new(EdgeService::open(node, &spec_for(graph, run_id, m))?),
        ));
    }
    let spawn = |index: usize, incarnation: u32| -> Result<Child, String> {
        let id = &graph.nodes[index].id;
        let mut cmd = Command::new(&launch.exe);
        cmd.arg("__node")
            .arg("--graph")
            .arg(&launch.graph_file)
            .args(["--node", id, "--run-id", run_id, "--report"])
            .arg(run_dir.join(format!("{id}.{incarnation}.json")))
            .args(&launch.args)
            .stdin(Stdio::null());
        // SAFETY: prctl is async-signal-safe; it makes the kernel kill the
        // child if the supervisor dies without reaping it.
        unsafe {
            cmd.pre_exec(|| {
                libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL);
                Ok(())
            });
        }
        let child = cmd
            .spawn()
            .map_err(|e| format!("cannot start a process for node `{id}`: {e}"))?;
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
        let procs = watch(graph, node, &services, run_dir, stop, abort, &spawn);
        children_done.store(true, Ordering::Release);
        let local = match local.map(|h| h.join()) {
            None => None,
            Some(Ok(r)) => Some(r),
            Some(Err(_)) => Some(Err(
                "the thread running the in-process nodes panicked".into()
            )),
        };
        let procs = procs?;
        let local = local.transpose()?;
        Ok(merge(graph, &procs, local.as_ref(), stop))
    })
}

type Spawn<'a> = dyn Fn(usize, u32) -> Result<Child, String> + 'a;

/// Starts every isolated node and watches the children until all have
/// ended for good.
fn watch(
    graph: &Graph,
    node: &iceoryx2::node::Node<crate::transport::Svc>,
    services: &[(usize, String, Arc<EdgeService>)],
    run_dir: &Path,
    stop: &StopSignal,
    abort: &AtomicBool,
    spawn: &Spawn<'_>,
) -> Result<Vec<Proc>, String> {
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
            reports: Vec::new(),
            crashes: Vec::new(),
            failure: None,
            stopped_before_start: false,
        });
        if spawn_error.is_some() {
            break;
        }
    }
    if spawn_error.is_some() {
        stop.request();
    }

    let mut stop_sent: Option<Instant> = None;
    let mut killed_all = false;
    loop {
        let aborting = abort.load(Ordering::Acquire);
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
        let overdue = stop_sent.is_some_and(|t| t.elapsed() > DRAIN_TIMEOUT);
        if (aborting || overdue) && !killed_all {
            killed_all = true;
            if overdue {
                tracing::warn!("children did not drain in {DRAIN_TIMEOUT:?}: killing them");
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
                    if Instant::now() >= *at {
                        p.incarnation += 1;
                        match spawn(p.index, p.incarnation) {
                            Ok(c) => {
                                tracing::warn!(node = %id, restart = p.process_restarts, "restarted");
                                p.state = State::Running(c);
                            }
                            Err(e) => {
                                p.failure = Some(NodeFailure {
                                    node: id.clone(),
                                    plugin: graph.nodes[p.index].factory.descriptor().name.clone(),
                                    message: e,
                                    panicked: false,
                                });
                                p.state = State::Done;
                                stop.request();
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
            match report {
                Some(r) => {
                    if let Some(f) = &r.failure {
                        p.failure = Some(f.clone());
                        stop.request();
                    }
                    p.reports.push(r);
                }
                None => {
                    // A crash: the child died without a word.
                    let what = describe_exit(status);
                    tracing::error!(node = %id, "{what}");
                    p.crashes.push(what.clone());
                    cleanup_dead_nodes(node);
                    let gnode = &graph.nodes[p.index];
                    let is_source = gnode.inputs.is_empty();
                    let may_restart = match gnode.restart {
                        RestartPolicy::OnFailure {
                            max_restarts,
                            backoff_ms,
                        } if p.process_restarts < max_restarts
                            && !killed_all
                            && !(is_source && stop.is_requested()) =>
                        {
                            Some(backoff_ms.saturating_mul(1 << p.process_restarts.min(16)))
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
                        // Its consumers would wait for it forever: end their
                        // streams on its behalf.
                        for (_, _, s) in services.iter().filter(|(n, _, _)| *n == p.index) {
                            let schema = gnode
                                .output_schemas
                                .values()
                                .next()
                                .map(|s| s.to_string())
                                .unwrap_or_default();
                            match ShmPublisher::with_max_len(s, 1, fnv1a(&schema), true)
                                .and_then(|mut stand_in| stand_in.send_eos())
                            {
                                Ok(()) => {}
                                Err(e) => tracing::warn!(service = %s.spec.name, "{e}"),
                            }
                        }
                        stop.request();
                    }
                }
            }
        }
        if all_done {
            break;
        }
        std::thread::sleep(TICK);
    }
    if let Some(e) = spawn_error {
        return Err(e);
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
            },
            |r| r.metrics.clone(),
        );
        m.fired = p.reports.iter().map(|r| r.metrics.fired).sum();
        m.sent = p.reports.iter().map(|r| r.metrics.sent).sum();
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
    for (to, node) in graph.nodes.iter().enumerate() {
        for e in &node.inputs {
            let from = format!("{}/{}", graph.nodes[e.from_node].id, e.from_port);
            let to_name = format!("{}/{}", node.id, e.port);
            if !crosses_processes(graph, e.from_node, &e.from_port) {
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
            let (sent, blocked_ns) = ports
                .iter()
                .fold((0, 0), |(s, b), p| (s + p.sent, b + p.blocked_ns));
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
                sequence_gaps: ins.iter().map(|i| i.sequence_gaps).sum(),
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
    }
}
