//! The life of one node on its own thread: create, start, fire on inputs (or
//! ticks, for sources), restart on failure if allowed, stop, and close its
//! outputs so end of stream flows downstream.

use crate::executor::NodeOutputs;
use crate::executor::StopSignal;
use crate::executor::edge::EdgeStats;
use crate::executor::input_sync::InputSync;
use crate::executor::input_watch::InputWatch;
use crate::executor::metrics::{NodeFailure, NodeOutcome};
use crate::executor::origin_stamp::OriginStamp;
use crate::executor::reservoir::Reservoir;
use crate::executor::watchdog::HungNode;
use crate::graph::{
    DeadlineAction, GraphNode, NodeDeadline, QueuePolicy, RESTART_HEALTHY_MS, RestartPolicy,
    SourceRate, restart_delay_ms,
};
use crate::message::{FrameId, Message, MessageHeader, monotonic_now_ns, oldest_origin};
use crate::node::{Node, PluginFactory};
use crate::plugin::{Flow, Inputs, NodeContext, OutputBackend, Outputs, PluginError};
use crossbeam_channel::{Receiver, RecvTimeoutError, Select};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, OnceLock};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// Live counters of a node, read by the progress display while it runs.
pub struct NodeShared {
    /// Times `process` ran.
    pub fired: AtomicU64,
    /// Frames a finite source will produce, or `u64::MAX` when unknown.
    pub expected: AtomicU64,
    /// Told the firing count after every firing (a process-mode child keeps
    /// it where its supervisor can read it after a crash).
    pub on_fire: Option<crate::executor::FireObserver>,
    /// Starts of this node in earlier processes of the run.
    pub earlier_starts: u32,
    /// Monotonic time (ns) the current `process` call began; 0 between
    /// calls. Read by the watchdog.
    pub busy_since_ns: AtomicU64,
    /// Header sequence of the frame the current call was given.
    pub busy_seq: AtomicU64,
    /// While the current call waits to send (a full downstream queue):
    /// since when, monotonic ns; 0 otherwise.
    pub sending_since_ns: AtomicU64,
    /// Time the current call has waited to send so far, ns.
    pub send_wait_ns: AtomicU64,
    /// `process` calls that took longer than the node's `deadline_ms`.
    pub deadline_misses: AtomicU64,
    /// Set when the node's thread has ended.
    pub ended: AtomicBool,
    /// Set once, when the watchdog declares the node hung.
    pub hung: OnceLock<HungNode>,
}

impl Default for NodeShared {
    fn default() -> Self {
        NodeShared {
            fired: AtomicU64::new(0),
            expected: AtomicU64::new(u64::MAX),
            on_fire: None,
            earlier_starts: 0,
            busy_since_ns: AtomicU64::new(0),
            busy_seq: AtomicU64::new(0),
            sending_since_ns: AtomicU64::new(0),
            send_wait_ns: AtomicU64::new(0),
            deadline_misses: AtomicU64::new(0),
            ended: AtomicBool::new(false),
            hung: OnceLock::new(),
        }
    }
}

impl NodeShared {
    /// A `process` call on frame `seq` begins at `now_ns` (monotonic).
    pub fn enter(&self, now_ns: u64, seq: u64) {
        self.busy_seq.store(seq, Ordering::Relaxed);
        self.send_wait_ns.store(0, Ordering::Relaxed);
        self.sending_since_ns.store(0, Ordering::Relaxed);
        self.busy_since_ns.store(now_ns.max(1), Ordering::Release);
    }

    /// The current call has returned.
    pub fn leave(&self) {
        self.busy_since_ns.store(0, Ordering::Release);
    }

    /// The current call starts waiting to send at `now_ns`.
    pub fn sending(&self, now_ns: u64) {
        self.sending_since_ns
            .store(now_ns.max(1), Ordering::Release);
    }

    /// The current call is done sending at `now_ns`.
    pub fn sent(&self, now_ns: u64) {
        let since = self.sending_since_ns.swap(0, Ordering::AcqRel);
        if since > 0 {
            self.send_wait_ns
                .fetch_add(now_ns.saturating_sub(since), Ordering::Relaxed);
        }
    }

    /// While a call runs: its frame, and its own time at `now_ns` (time
    /// waiting to send left out), ns. `None` between calls.
    pub fn busy_for(&self, now_ns: u64) -> Option<(u64, u64)> {
        let since = self.busy_since_ns.load(Ordering::Acquire);
        if since == 0 {
            return None;
        }
        let seq = self.busy_seq.load(Ordering::Relaxed);
        let sending = self.sending_since_ns.load(Ordering::Acquire);
        let waiting = self.send_wait_ns.load(Ordering::Relaxed)
            + if sending > 0 {
                now_ns.saturating_sub(sending)
            } else {
                0
            };
        Some((seq, now_ns.saturating_sub(since).saturating_sub(waiting)))
    }
}

thread_local! {
    /// While a node's plugin is being created and started on this thread:
    /// how many times it was started before in this run.
    static STARTED_BEFORE: std::cell::Cell<u32> = const { std::cell::Cell::new(0) };
}

/// Called from a plugin's `new` or `start`: how many times this node had
/// been started before in this run, in this process (in-process restarts
/// under `restart = "on-failure"`) and in earlier processes of it (a
/// process-mode child restarted after a crash); 0 at its first start, and
/// outside `new` / `start`.
///
/// A plugin that writes a file uses it to append to what its earlier
/// instances wrote instead of truncating it. (A plugin loaded from a shared
/// library has its own copy of this crate and reads 0; the plugin ABI is
/// unchanged.)
pub fn node_restarts() -> u32 {
    STARTED_BEFORE.with(|c| c.get())
}

/// Sets [`node_restarts`] for the duration of a plugin's creation.
struct StartingGuard;

impl StartingGuard {
    fn new(before: u32) -> StartingGuard {
        STARTED_BEFORE.with(|c| c.set(before));
        StartingGuard
    }
}

impl Drop for StartingGuard {
    fn drop(&mut self) {
        STARTED_BEFORE.with(|c| c.set(0));
    }
}

/// What a node thread reports when it ends.
pub struct NodeResult {
    pub outcome: NodeOutcome,
    /// `process` durations.
    pub process: Reservoir,
    /// Per firing on data with an origin (not a source's): from the origin
    /// (the source sending the oldest input's frame) to `process` starting.
    pub arrival_age: Reservoir,
    /// The same, to `process` returning: the end-to-end age of the outputs.
    pub completion_age: Reservoir,
    pub first_fire: Option<Instant>,
    pub last_fire: Option<Instant>,
    pub restarts: u32,
    pub errors: Vec<String>,
    pub failure: Option<NodeFailure>,
}

impl NodeResult {
    /// The result of a node the watchdog declared hung (its thread still
    /// stuck in `process`).
    pub fn hung(h: &HungNode) -> NodeResult {
        NodeResult {
            outcome: NodeOutcome::Failed,
            process: Reservoir::default(),
            arrival_age: Reservoir::default(),
            completion_age: Reservoir::default(),
            first_fire: None,
            last_fire: None,
            restarts: 0,
            errors: vec![h.to_string()],
            failure: Some(NodeFailure {
                node: h.node.clone(),
                plugin: h.plugin.clone(),
                message: h.to_string(),
                panicked: false,
            }),
        }
    }

    /// The result of a node thread that died of a runtime fault.
    pub fn crashed(node: &str, plugin: &str, payload: &(dyn std::any::Any + Send)) -> NodeResult {
        let message = crate::node::panic_message(payload);
        NodeResult {
            outcome: NodeOutcome::Failed,
            process: Reservoir::default(),
            arrival_age: Reservoir::default(),
            completion_age: Reservoir::default(),
            first_fire: None,
            last_fire: None,
            restarts: 0,
            errors: vec![message.clone()],
            failure: Some(NodeFailure {
                node: node.to_string(),
                plugin: plugin.to_string(),
                message,
                panicked: true,
            }),
        }
    }
}

/// Everything a node thread needs.
pub struct NodeTask<O> {
    pub node: GraphNode,
    pub ctx: NodeContext,
    pub input_names: Vec<String>,
    pub output_names: Vec<String>,
    pub receivers: Vec<Receiver<Message>>,
    pub input_stats: Vec<Arc<EdgeStats>>,
    /// Per input: the producer, `node/port` (for timeout messages).
    pub input_producers: Vec<String>,
    /// Per input: most messages held back by `exact` sync awaiting partners.
    pub sync_windows: Vec<usize>,
    pub outputs: O,
    pub stop: StopSignal,
    pub shared: Arc<NodeShared>,
}

impl<A> NodeTask<A> {
    /// The same task with other outputs.
    pub fn with_outputs<O>(self, outputs: O) -> NodeTask<O> {
        NodeTask {
            node: self.node,
            ctx: self.ctx,
            input_names: self.input_names,
            output_names: self.output_names,
            receivers: self.receivers,
            input_stats: self.input_stats,
            input_producers: self.input_producers,
            sync_windows: self.sync_windows,
            outputs,
            stop: self.stop,
            shared: self.shared,
        }
    }
}

/// What a node's firings measured.
struct Recorder {
    /// `process` durations.
    process: Reservoir,
    /// Origin to the start of `process` (see [`NodeResult::arrival_age`]).
    arrival_age: Reservoir,
    /// Origin to the end of `process` (see [`NodeResult::completion_age`]).
    completion_age: Reservoir,
    first: Option<Instant>,
    last: Option<Instant>,
}

impl Recorder {
    fn new() -> Recorder {
        Recorder {
            process: Reservoir::default(),
            arrival_age: Reservoir::default(),
            completion_age: Reservoir::default(),
            first: None,
            last: None,
        }
    }

    /// Records one firing that began at `start` (`start_mono_ns` on the
    /// origin clock) and took `ns`, on data whose origin is `origin_ns`.
    fn record(&mut self, start: Instant, start_mono_ns: u64, ns: u64, origin_ns: Option<u64>) {
        self.first.get_or_insert(start);
        self.last = Some(Instant::now());
        self.process.push(ns);
        if let Some(o) = origin_ns {
            let arrival = start_mono_ns.saturating_sub(o);
            self.arrival_age.push(arrival);
            self.completion_age.push(arrival.saturating_add(ns));
        }
    }
}

fn unix_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

struct Runner {
    task_id: String,
    plugin: String,
    factory: Arc<dyn PluginFactory>,
    params: crate::params::Params,
    ctx: NodeContext,
    restart: RestartPolicy,
    deadline: NodeDeadline,
    restarts: u32,
    /// Failures in a row, each within `RESTART_HEALTHY_MS` of its instance's creation
    /// (the restart delay doubles along such a series).
    failures_in_a_row: u32,
    /// When the current instance was created.
    started: Instant,
    errors: Vec<String>,
    failure: Option<NodeFailure>,
    stop: StopSignal,
    shared: Arc<NodeShared>,
}

impl Runner {
    fn create(&mut self) -> Result<Box<dyn Node>, PluginError> {
        let _starting =
            StartingGuard::new(self.shared.earlier_starts.saturating_add(self.restarts));
        self.started = Instant::now();
        let mut node = self.factory.create(&self.params, &self.ctx)?;
        node.start()?;
        if let Some(n) = node.expected_frames() {
            self.shared.expected.store(n, Ordering::Relaxed);
        }
        Ok(node)
    }

    /// The outcome of a node left without an instance: failed, unless a stop
    /// request cut a restart short.
    fn ended_without_node(&self) -> NodeOutcome {
        if self.failure.is_some() {
            NodeOutcome::Failed
        } else {
            NodeOutcome::Stopped
        }
    }

    /// What a firing's result means for the node: `None` to go on (after a
    /// restart, if the node failed and may restart), or how it ends.
    /// A call that missed its deadline (`late`) is handled by
    /// `on_deadline`: `restart` as a failure that may restart, `stop` as
    /// one that may not (a plugin error of the same call comes first).
    fn after_fire(
        &mut self,
        r: Result<Flow, PluginError>,
        late: Option<String>,
        node: &mut Option<Box<dyn Node>>,
        outputs: &impl NodeOutputs,
    ) -> Option<NodeOutcome> {
        if self.shared.hung.get().is_some() {
            // Declared hung while in this call: the run has gone on without
            // this node; it must not take up its inputs again.
            return Some(NodeOutcome::Failed);
        }
        let action = self.deadline.on_deadline;
        let (r, may_restart) = match (r, late) {
            (Ok(Flow::EndOfStream), Some(_)) if action == DeadlineAction::Restart => {
                // The stream ended with this call: nothing to restart for.
                (Ok(Flow::EndOfStream), true)
            }
            (Ok(_), Some(late)) if action != DeadlineAction::Warn => (
                Err(PluginError::new(late)),
                action == DeadlineAction::Restart,
            ),
            (r, _) => (r, true),
        };
        match r {
            Ok(Flow::Continue) if outputs.all_consumers_gone() => Some(self.no_consumers_left()),
            Ok(Flow::Continue) => None,
            Ok(Flow::EndOfStream) => Some(NodeOutcome::Finished),
            Err(e) => {
                *node = self.fail_with(e, node.take(), may_restart);
                node.is_none().then(|| self.ended_without_node())
            }
        }
    }

    /// The outcome of a node whose consumers have all ended: finished (end of
    /// stream travelled upstream), or stopped if the run is shutting down.
    fn no_consumers_left(&self) -> NodeOutcome {
        if self.stop.is_requested() {
            NodeOutcome::Stopped
        } else {
            NodeOutcome::Finished
        }
    }

    /// Handles a failure: restarts if the policy allows (returning the new
    /// node), otherwise records the failure and raises the stop signal so the
    /// rest of the graph shuts down cleanly.
    fn fail(&mut self, err: PluginError, old: Option<Box<dyn Node>>) -> Option<Box<dyn Node>> {
        self.fail_with(err, old, true)
    }

    /// [`Runner::fail`], never restarting unless `may_restart`.
    fn fail_with(
        &mut self,
        err: PluginError,
        old: Option<Box<dyn Node>>,
        may_restart: bool,
    ) -> Option<Box<dyn Node>> {
        tracing::error!(node = %self.task_id, plugin = %self.plugin, "{err}");
        self.errors.push(err.to_string());
        // Release what the failed instance holds (files, devices, ports)
        // before a new one is made.
        if let Some(mut old) = old
            && let Err(e) = old.stop()
        {
            self.errors.push(format!("stop: {e}"));
        }
        let mut err = err;
        loop {
            if let RestartPolicy::OnFailure {
                max_restarts,
                backoff_ms,
            } = self.restart
                && may_restart
                && self.restarts < max_restarts
            {
                if self.started.elapsed() >= Duration::from_millis(RESTART_HEALTHY_MS) {
                    self.failures_in_a_row = 0;
                }
                self.failures_in_a_row += 1;
                let wait = restart_delay_ms(backoff_ms, self.failures_in_a_row);
                self.restarts += 1;
                tracing::warn!(node = %self.task_id, restart = self.restarts, "restarting in {wait} ms");
                if self.stop.wait_timeout(Duration::from_millis(wait))
                    && self.ctx.input_schemas.is_empty()
                {
                    // A source asked to stop need not come back.
                    return None;
                }
                match self.create() {
                    Ok(node) => return Some(node),
                    Err(e) => {
                        tracing::error!(node = %self.task_id, "restart failed: {e}");
                        self.errors.push(e.to_string());
                        err = e;
                        continue;
                    }
                }
            }
            self.failure = Some(NodeFailure {
                node: self.task_id.clone(),
                plugin: self.plugin.clone(),
                message: err.message().to_string(),
                panicked: err.is_panic(),
            });
            self.stop.fail();
            return None;
        }
    }
}

/// One call to `process`. `origin_ns` is the oldest origin among the
/// inputs (`None` for a source): outputs inherit it, and the node's ages are
/// measured from it.
#[allow(clippy::too_many_arguments)]
fn fire(
    node: &mut dyn Node,
    inputs: &Inputs,
    names: &[String],
    outputs: &mut dyn NodeOutputs,
    header: MessageHeader,
    origin_ns: Option<u64>,
    rec: &mut Recorder,
    shared: &NodeShared,
    deadline: Option<(&str, Duration)>,
) -> (Result<Flow, PluginError>, Option<String>) {
    let mut timed = TimedSends {
        inner: outputs,
        shared,
    };
    let mut stamp = OriginStamp::new(&mut timed, origin_ns);
    let mut outs = Outputs::new(names, &mut stamp, header);
    let t0_mono = monotonic_now_ns();
    let t0 = Instant::now();
    shared.enter(t0_mono, header.sequence);
    let r = node.process(inputs, &mut outs);
    let took = t0.elapsed();
    let waited = Duration::from_nanos(shared.send_wait_ns.load(Ordering::Relaxed));
    shared.leave();
    rec.record(t0, t0_mono, took.as_nanos() as u64, origin_ns);
    let fired = shared.fired.fetch_add(1, Ordering::Relaxed) + 1;
    if let Some(observe) = &shared.on_fire {
        observe(fired);
    }
    let own = took.saturating_sub(waited);
    let late = deadline.filter(|(_, d)| own > *d).map(|(id, d)| {
        shared.deadline_misses.fetch_add(1, Ordering::Relaxed);
        let message = format!(
            "deadline: process took {} ms on frame {}, over deadline_ms = {}",
            own.as_millis(),
            header.sequence,
            d.as_millis()
        );
        tracing::warn!(node = %id, frame = header.sequence, took_ms = own.as_millis() as u64, "{message}");
        message
    });
    (r, late)
}

/// A node's outputs during one call, noting in [`NodeShared`] the time it
/// waits to lend or send (a full downstream queue), which is not its own.
struct TimedSends<'a> {
    inner: &'a mut dyn NodeOutputs,
    shared: &'a NodeShared,
}

impl TimedSends<'_> {
    fn timed<T>(&mut self, f: impl FnOnce(&mut dyn NodeOutputs) -> T) -> T {
        self.shared.sending(monotonic_now_ns());
        let r = f(&mut *self.inner);
        self.shared.sent(monotonic_now_ns());
        r
    }
}

impl OutputBackend for TimedSends<'_> {
    fn lend(
        &mut self,
        port: usize,
        shapes: Option<&[&[usize]]>,
        header: MessageHeader,
    ) -> Result<crate::message::OutputMessage, PluginError> {
        self.timed(|o| o.lend(port, shapes, header))
    }

    fn send(
        &mut self,
        port: usize,
        message: crate::message::OutputMessage,
    ) -> Result<(), PluginError> {
        self.timed(|o| o.send(port, message))
    }

    fn forward(&mut self, port: usize, message: &Message) -> Result<(), PluginError> {
        self.timed(|o| o.forward(port, message))
    }
}

/// Runs a node to its end. Called on the node's own thread.
pub fn run_node<O: NodeOutputs>(task: NodeTask<O>) -> NodeResult {
    let NodeTask {
        node: gnode,
        ctx,
        input_names,
        output_names,
        receivers,
        input_stats,
        input_producers,
        sync_windows,
        mut outputs,
        stop,
        shared,
    } = task;
    // Every log line of the node (the runtime's, its plugin's, a shared
    // library's forwarded ones) carries the node id and the plugin.
    let plugin_name = &gnode.factory.descriptor().name;
    let _span = tracing::info_span!("node", id = %gnode.id, plugin = %plugin_name).entered();
    // For `run_has_failed`, asked by the plugin's `stop`.
    let _current_run = crate::executor::stop_signal::CurrentRunGuard::new(&stop);
    let mut runner = Runner {
        task_id: gnode.id.clone(),
        plugin: gnode.factory.descriptor().name.clone(),
        factory: gnode.factory.clone(),
        params: gnode.params.clone(),
        ctx,
        restart: gnode.restart,
        deadline: gnode.deadline,
        restarts: 0,
        failures_in_a_row: 0,
        started: Instant::now(),
        errors: Vec::new(),
        failure: None,
        stop: stop.clone(),
        shared: shared.clone(),
    };
    let mut rec = Recorder::new();
    let mut node = match runner.create() {
        Ok(n) => Some(n),
        Err(e) => runner.fail(e, None),
    };
    let mut outcome = NodeOutcome::Failed;
    if node.is_some() {
        outcome = if receivers.is_empty() {
            run_source(
                &gnode,
                &mut node,
                &mut runner,
                &output_names,
                &mut outputs,
                &mut rec,
            )
        } else {
            run_consumer(
                &gnode,
                &mut node,
                &mut runner,
                &input_names,
                &output_names,
                &receivers,
                &input_stats,
                &input_producers,
                &sync_windows,
                &mut outputs,
                &mut rec,
            )
        };
    }
    if let Some(mut n) = node.take()
        && let Err(e) = n.stop()
    {
        runner.errors.push(format!("stop: {e}"));
        if runner.failure.is_none() {
            runner.failure = Some(NodeFailure {
                node: runner.task_id.clone(),
                plugin: runner.plugin.clone(),
                message: format!("stop: {}", e.message()),
                panicked: e.is_panic(),
            });
            outcome = NodeOutcome::Failed;
        }
    }
    // Tell producers we are gone before dropping receivers, then close our
    // outputs (dropping `outputs`) so consumers see end of stream.
    for s in &input_stats {
        s.consumer_gone();
    }
    drop(receivers);
    drop(outputs);
    if runner.failure.is_some() {
        outcome = NodeOutcome::Failed;
    }
    NodeResult {
        outcome,
        process: rec.process,
        arrival_age: rec.arrival_age,
        completion_age: rec.completion_age,
        first_fire: rec.first,
        last_fire: rec.last,
        restarts: runner.restarts,
        errors: runner.errors,
        failure: runner.failure,
    }
}

fn run_source<O: NodeOutputs>(
    gnode: &GraphNode,
    node: &mut Option<Box<dyn Node>>,
    runner: &mut Runner,
    output_names: &[String],
    outputs: &mut O,
    rec: &mut Recorder,
) -> NodeOutcome {
    let period = match gnode.rate {
        SourceRate::Hz(hz) if hz > 0.0 => Duration::try_from_secs_f64(1.0 / hz).ok(),
        _ => None,
    };
    let frame_id = FrameId::new(&gnode.id).unwrap_or_default();
    let mut next = Instant::now();
    let mut tick = 0u64;
    loop {
        if runner.stop.is_requested() {
            return NodeOutcome::Stopped;
        }
        if let Some(p) = period {
            let now = Instant::now();
            if next > now && runner.stop.wait_timeout(next - now) {
                return NodeOutcome::Stopped;
            }
            // After a stall (backpressure), keep the rate: no burst to catch up.
            next = (next + p).max(Instant::now());
        }
        let header = MessageHeader {
            sequence: tick,
            stamp_ns: unix_ns(),
            frame_id,
        };
        let Some(n) = node.as_mut() else {
            return runner.ended_without_node();
        };
        let deadline = runner.deadline.deadline().map(|d| (gnode.id.as_str(), d));
        let (r, late) = fire(
            n.as_mut(),
            &Inputs::empty(),
            output_names,
            outputs,
            header,
            None,
            rec,
            &runner.shared,
            deadline,
        );
        tick += 1;
        if let Some(end) = runner.after_fire(r, late, node, outputs) {
            return end;
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn run_consumer<O: NodeOutputs>(
    gnode: &GraphNode,
    node: &mut Option<Box<dyn Node>>,
    runner: &mut Runner,
    input_names: &[String],
    output_names: &[String],
    receivers: &[Receiver<Message>],
    input_stats: &[Arc<EdgeStats>],
    input_producers: &[String],
    sync_windows: &[usize],
    outputs: &mut O,
    rec: &mut Recorder,
) -> NodeOutcome {
    let timeouts: Vec<Option<Duration>> = gnode
        .inputs
        .iter()
        .map(|e| e.timeout_ms.map(Duration::from_millis))
        .collect();
    let mut watch = InputWatch::new(
        &gnode.id,
        input_names,
        input_producers,
        input_stats,
        &timeouts,
    );
    let deadline = runner.deadline.deadline().map(|d| (gnode.id.as_str(), d));
    let lossless: Vec<bool> = gnode
        .inputs
        .iter()
        .map(|e| e.queue.policy == QueuePolicy::Block)
        .collect();
    let mut sync = InputSync::new(
        gnode.sync,
        sync_windows.to_vec(),
        lossless,
        input_stats.to_vec(),
    );
    let single = receivers.len() == 1;
    let mut eligible = Vec::with_capacity(receivers.len());
    loop {
        let wait = watch.wait();
        let (i, got) = if single {
            match receivers[0].recv_timeout(wait) {
                Ok(m) => (0, Ok(m)),
                Err(RecvTimeoutError::Disconnected) => (0, Err(())),
                Err(RecvTimeoutError::Timeout) => {
                    watch.check(receivers);
                    if input_stats[0].producer_abandoned() && receivers[0].is_empty() {
                        return NodeOutcome::Finished;
                    }
                    continue;
                }
            }
        } else {
            // Wait only on inputs that may take a message now: an input whose
            // partners lag is left in its channel, so that under `block` its
            // producer waits instead of anything being dropped.
            eligible.clear();
            eligible.extend((0..receivers.len()).filter(|&j| sync.wants(j)));
            if eligible.is_empty() {
                return NodeOutcome::Finished;
            }
            let mut select = Select::new();
            for &j in &eligible {
                select.recv(&receivers[j]);
            }
            let Ok(op) = select.select_timeout(wait) else {
                watch.check(receivers);
                // A producer declared hung never closes its channel: take
                // the end of what it queued as its end of stream.
                for j in 0..receivers.len() {
                    if !watch.is_closed(j)
                        && input_stats[j].producer_abandoned()
                        && receivers[j].is_empty()
                    {
                        watch.closed(j);
                        if sync.close(j) {
                            return NodeOutcome::Finished;
                        }
                    }
                }
                continue;
            };
            let i = eligible[op.index()];
            (i, op.recv(&receivers[i]).map_err(|_| ()))
        };
        let ready = match got {
            Ok(msg) => {
                watch.arrived(i, msg.header().sequence);
                sync.push(i, msg)
            }
            Err(()) => {
                watch.closed(i);
                if single || sync.close(i) {
                    return NodeOutcome::Finished;
                }
                continue;
            }
        };
        for set in ready {
            let header = set
                .iter()
                .flatten()
                .next()
                .map(|m| *m.header())
                .unwrap_or_default();
            let Some(n) = node.as_mut() else {
                return runner.ended_without_node();
            };
            let origin = oldest_origin(set.iter().flatten().map(|m| m.origin_ns()));
            let inputs = Inputs::new(input_names, &set);
            let (r, late) = fire(
                n.as_mut(),
                &inputs,
                output_names,
                outputs,
                header,
                origin,
                rec,
                &runner.shared,
                deadline,
            );
            if let Some(end) = runner.after_fire(r, late, node, outputs) {
                return end;
            }
        }
        if sync.exhausted() {
            return NodeOutcome::Finished;
        }
    }
}
