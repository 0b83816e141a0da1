//! Executor behaviour on small graphs built in code.

use super::*;
use crate::graph::{
    DeadlineAction, Edge, GraphNode, NodeDeadline, QueueConfig, QueuePolicy, RestartPolicy,
    RuntimeConfig, SourceLocation, SourceRate, SyncKey, SyncPolicy,
};
use crate::message::{DType, Message, PortSchema, Shape, TensorSchema};
use crate::node::{PluginFactory, StaticFactory};
use crate::params::{ParamKind, ParamSpec, ParamValue, Params};
use crate::plugin::{
    Flow, Inputs, Outputs, Plugin, PluginDescriptor, PluginError, PortSchemas, PortSpec,
};
use std::collections::HashMap;
use std::sync::{Mutex, OnceLock};
use std::time::Duration;

fn vector() -> PortSchema {
    PortSchema::tensors(vec![TensorSchema::new("v", DType::F32, Shape::fixed(&[3]))])
}

/// Emits `frames` messages; element k of frame n = n * 10 + k.
struct Counter {
    frames: u64,
    n: u64,
}

impl Plugin for Counter {
    fn descriptor() -> PluginDescriptor {
        PluginDescriptor::new("counter", "test source")
            .param(ParamSpec::optional(
                "frames",
                ParamKind::Int,
                ParamValue::Int(5),
                "",
            ))
            .output(PortSpec::new("out", vector(), ""))
    }
    fn new(p: &Params, _: &NodeContext) -> Result<Self, PluginError> {
        Ok(Counter {
            frames: p.usize("frames")? as u64,
            n: 0,
        })
    }
    fn process(&mut self, _: &Inputs, o: &mut Outputs) -> Result<Flow, PluginError> {
        if self.frames > 0 && self.n == self.frames {
            return Ok(Flow::EndOfStream);
        }
        let mut m = o.lend("out")?;
        for (k, x) in m.tensor_mut::<f32>("v")?.data_mut().iter_mut().enumerate() {
            *x = (self.n * 10 + k as u64) as f32;
        }
        o.send("out", m)?;
        self.n += 1;
        Ok(Flow::Continue)
    }
    fn expected_frames(&self) -> Option<u64> {
        Some(self.frames)
    }
}

/// Doubles `v` after `sleep_ms`; fails (or panics) on sequence `fail_at` in
/// its first life.
struct Doubler {
    id: String,
    fail_at: i64,
    panic: bool,
    sleep: Duration,
}

static LIVES: OnceLock<Mutex<HashMap<String, u32>>> = OnceLock::new();
static STOPS: OnceLock<Mutex<HashMap<String, u32>>> = OnceLock::new();
/// Per node, what `node_restarts()` said in each `new`.
static RESTARTS_SEEN: OnceLock<Mutex<HashMap<String, Vec<u32>>>> = OnceLock::new();

impl Plugin for Doubler {
    fn descriptor() -> PluginDescriptor {
        PluginDescriptor::new("doubler", "test stage")
            .param(ParamSpec::optional(
                "fail_at",
                ParamKind::Int,
                ParamValue::Int(-1),
                "",
            ))
            .param(ParamSpec::optional(
                "panic",
                ParamKind::Bool,
                ParamValue::Bool(false),
                "",
            ))
            .param(ParamSpec::optional(
                "sleep_ms",
                ParamKind::Int,
                ParamValue::Int(0),
                "",
            ))
            .input(PortSpec::new("in", vector(), ""))
            .output(PortSpec::new("out", vector(), ""))
    }
    fn new(p: &Params, ctx: &NodeContext) -> Result<Self, PluginError> {
        RESTARTS_SEEN
            .get_or_init(Default::default)
            .lock()
            .unwrap()
            .entry(ctx.node_id.clone())
            .or_default()
            .push(crate::executor::node_restarts());
        let mut lives = LIVES.get_or_init(Default::default).lock().unwrap();
        let life = lives.entry(ctx.node_id.clone()).or_insert(0);
        *life += 1;
        let fail_at = if *life == 1 { p.int("fail_at")? } else { -1 };
        Ok(Doubler {
            id: ctx.node_id.clone(),
            fail_at,
            panic: p.bool("panic")?,
            sleep: Duration::from_millis(p.usize("sleep_ms")? as u64),
        })
    }
    fn stop(&mut self) -> Result<(), PluginError> {
        *STOPS
            .get_or_init(Default::default)
            .lock()
            .unwrap()
            .entry(self.id.clone())
            .or_insert(0) += 1;
        Ok(())
    }
    fn process(&mut self, i: &Inputs, o: &mut Outputs) -> Result<Flow, PluginError> {
        std::thread::sleep(self.sleep);
        let x = i.require("in")?;
        if x.header().sequence as i64 == self.fail_at {
            if self.panic {
                panic!("doubler exploded at {}", self.fail_at);
            }
            return Err(PluginError::new("doubler refused"));
        }
        let x = x.tensor::<f32>("v")?;
        let mut m = o.lend("out")?;
        for (y, &v) in m
            .tensor_mut::<f32>("v")?
            .data_mut()
            .iter_mut()
            .zip(x.data())
        {
            *y = 2.0 * v;
        }
        o.send("out", m)?;
        Ok(Flow::Continue)
    }
}

/// Relays its input unchanged (zero copy), after `sleep_ms`.
struct Relay {
    sleep: Duration,
}

impl Plugin for Relay {
    fn descriptor() -> PluginDescriptor {
        PluginDescriptor::new("relay", "")
            .param(ParamSpec::optional(
                "sleep_ms",
                ParamKind::Int,
                ParamValue::Int(0),
                "",
            ))
            .input(PortSpec::new("in", PortSchema::any(), ""))
            .output(PortSpec::new("out", PortSchema::any(), ""))
    }
    fn new(p: &Params, _: &NodeContext) -> Result<Self, PluginError> {
        Ok(Relay {
            sleep: Duration::from_millis(p.usize("sleep_ms")? as u64),
        })
    }
    fn process(&mut self, i: &Inputs, o: &mut Outputs) -> Result<Flow, PluginError> {
        std::thread::sleep(self.sleep);
        o.forward("out", i.require("in")?)?;
        Ok(Flow::Continue)
    }
}

static COLLECTED: OnceLock<Mutex<HashMap<String, Vec<Vec<Message>>>>> = OnceLock::new();

fn collected(key: &str) -> Vec<Vec<Message>> {
    COLLECTED
        .get_or_init(Default::default)
        .lock()
        .unwrap()
        .get(key)
        .cloned()
        .unwrap_or_default()
}

/// Keeps every input set it fires on, under `key`; sleeps `sleep_ms` per call.
struct Collect {
    key: String,
    sleep: Duration,
    limit: usize,
    seen: usize,
}

impl Plugin for Collect {
    fn descriptor() -> PluginDescriptor {
        PluginDescriptor::new("collect", "")
            .param(ParamSpec::required("key", ParamKind::String, ""))
            .param(ParamSpec::optional(
                "sleep_ms",
                ParamKind::Int,
                ParamValue::Int(0),
                "",
            ))
            .param(ParamSpec::optional(
                "limit",
                ParamKind::Int,
                ParamValue::Int(0),
                "end after this many",
            ))
            .input(PortSpec::new("a", PortSchema::any(), ""))
            .input(PortSpec::new("b", PortSchema::any(), ""))
    }
    fn new(p: &Params, _: &NodeContext) -> Result<Self, PluginError> {
        Ok(Collect {
            key: p.str("key")?.to_string(),
            sleep: Duration::from_millis(p.usize("sleep_ms")? as u64),
            limit: p.usize("limit")?,
            seen: 0,
        })
    }
    fn process(&mut self, i: &Inputs, _: &mut Outputs) -> Result<Flow, PluginError> {
        std::thread::sleep(self.sleep);
        let set = i.iter().filter_map(|(_, m)| m.cloned()).collect();
        COLLECTED
            .get_or_init(Default::default)
            .lock()
            .unwrap()
            .entry(self.key.clone())
            .or_default()
            .push(set);
        self.seen += 1;
        if self.limit > 0 && self.seen == self.limit {
            return Ok(Flow::EndOfStream);
        }
        Ok(Flow::Continue)
    }
    fn stop(&mut self) -> Result<(), PluginError> {
        STOP_SAW_FAILURE
            .get_or_init(Default::default)
            .lock()
            .unwrap()
            .insert(self.key.clone(), crate::executor::run_has_failed());
        Ok(())
    }
}

/// Per `Collect` key: what `run_has_failed` said in its `stop`.
static STOP_SAW_FAILURE: OnceLock<Mutex<HashMap<String, bool>>> = OnceLock::new();

fn stop_saw_failure(key: &str) -> Option<bool> {
    STOP_SAW_FAILURE
        .get_or_init(Default::default)
        .lock()
        .unwrap()
        .get(key)
        .copied()
}

struct Builder {
    nodes: Vec<GraphNode>,
}

impl Builder {
    fn new() -> Builder {
        Builder { nodes: Vec::new() }
    }

    fn add<P: Plugin>(
        &mut self,
        id: &str,
        params: &[(&str, ParamValue)],
        inputs: &[(&str, &str, &str, QueueConfig)],
    ) -> &mut GraphNode {
        let factory: Arc<dyn PluginFactory> = Arc::new(StaticFactory::<P>::new());
        let mut p = Params::new();
        for spec in &factory.descriptor().params {
            if let Some(d) = &spec.default {
                p.insert(&spec.name, d.clone());
            }
        }
        for (k, v) in params {
            p.insert(k, v.clone());
        }
        let mut edges = Vec::new();
        let mut input_schemas = PortSchemas::new();
        for (port, from, from_port, queue) in inputs {
            let from_node = self.nodes.iter().position(|n| n.id == *from).unwrap();
            input_schemas.insert(
                port.to_string(),
                self.nodes[from_node].output_schemas[*from_port].clone(),
            );
            edges.push(Edge {
                port: port.to_string(),
                from_node,
                from_port: from_port.to_string(),
                queue: *queue,
                timeout_ms: None,
            });
        }
        let output_schemas = factory.output_schemas(&p, &input_schemas).unwrap();
        self.nodes.push(GraphNode {
            id: id.to_string(),
            plugin_ref: factory.descriptor().name.clone(),
            factory,
            params: p,
            inputs: edges,
            input_schemas,
            output_schemas,
            rate: SourceRate::Unlimited,
            sync: SyncPolicy::Exact(SyncKey::Sequence),
            restart: RestartPolicy::Never,
            isolate: false,
            deadline: Default::default(),
            location: SourceLocation::default(),
        });
        self.nodes.last_mut().unwrap()
    }

    fn graph(&self) -> Graph {
        Graph {
            name: "test".into(),
            description: String::new(),
            file: Default::default(),
            runtime: RuntimeConfig::default(),
            nodes: self.nodes.clone(),
            topo_order: (0..self.nodes.len()).collect(),
        }
    }
}

const Q: QueueConfig = QueueConfig {
    depth: 4,
    policy: QueuePolicy::Block,
    spin: false,
};

fn run_with_timeout(g: &Graph) -> RunReport {
    let running = start(g, StopSignal::new()).unwrap();
    let t0 = std::time::Instant::now();
    while !running.is_finished() {
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "graph did not end by itself"
        );
        std::thread::sleep(Duration::from_millis(2));
    }
    running.wait()
}

fn values(sets: &[Vec<Message>], input: usize) -> Vec<Vec<f32>> {
    sets.iter()
        .map(|s| s[input].tensor::<f32>("v").unwrap().data().to_vec())
        .collect()
}

#[test]
fn a_three_node_chain_gives_exact_outputs_and_ends_by_itself() {
    let mut b = Builder::new();
    b.add::<Counter>("src", &[("frames", ParamValue::Int(4))], &[]);
    b.add::<Doubler>("dbl", &[], &[("in", "src", "out", Q)]);
    b.add::<Collect>(
        "sink",
        &[("key", ParamValue::String("chain".into()))],
        &[("a", "dbl", "out", Q)],
    );
    let report = run_with_timeout(&b.graph());
    assert!(report.succeeded(), "{report}");
    let got = values(&collected("chain"), 0);
    assert_eq!(
        got,
        vec![
            vec![0., 2., 4.],
            vec![20., 22., 24.],
            vec![40., 42., 44.],
            vec![60., 62., 64.]
        ]
    );
    let seqs: Vec<u64> = collected("chain")
        .iter()
        .map(|s| s[0].header().sequence)
        .collect();
    assert_eq!(
        seqs,
        vec![0, 1, 2, 3],
        "sequence numbers flow through unchanged"
    );
    assert_eq!(report.node("src").unwrap().outcome, NodeOutcome::Finished);
    assert_eq!(report.node("dbl").unwrap().fired, 4);
    assert_eq!(report.total_dropped(), 0);
}

#[test]
fn end_to_end_ages_add_up_the_stages_along_a_chain() {
    // src (20 Hz, so nothing queues) -> dbl (sends new messages) -> relay
    // (forwards) -> sink, each of the three sleeping 10 ms per frame.
    const SLEEP_MS: u64 = 10;
    let sleep = ParamValue::Int(SLEEP_MS as i64);
    let mut b = Builder::new();
    b.add::<Counter>("src", &[("frames", ParamValue::Int(6))], &[])
        .rate = SourceRate::Hz(20.0);
    b.add::<Doubler>(
        "dbl",
        &[("sleep_ms", sleep.clone())],
        &[("in", "src", "out", Q)],
    );
    b.add::<Relay>(
        "relay",
        &[("sleep_ms", sleep.clone())],
        &[("in", "dbl", "out", Q)],
    );
    b.add::<Collect>(
        "sink",
        &[
            ("key", ParamValue::String("ages".into())),
            ("sleep_ms", sleep),
        ],
        &[("a", "relay", "out", Q)],
    );
    let report = run_with_timeout(&b.graph());
    assert!(report.succeeded(), "{report}");
    let ms = |us: f64| us / 1000.0;
    let src = report.node("src").unwrap();
    assert_eq!(
        src.completion_age.count, 0,
        "a source's data starts when sent"
    );
    // Each stage finishes at least one more sleep after the source sent; a
    // generous bound (a loaded 2-core CI machine) catches a clock mix-up.
    for (k, id) in ["dbl", "relay", "sink"].iter().enumerate() {
        let n = report.node(id).unwrap();
        let (arrival, done) = (&n.arrival_age, &n.completion_age);
        assert_eq!(done.count, 6, "{id}");
        let at_least = ((k as u64 + 1) * SLEEP_MS) as f64;
        assert!(
            ms(done.p50_us) >= at_least && done.max_us >= done.p99_us,
            "{id}: done {done:?}, want >= {at_least} ms"
        );
        assert!(
            ms(arrival.p50_us) >= (k as u64 * SLEEP_MS) as f64,
            "{id}: {arrival:?}"
        );
        assert!(arrival.p50_us <= done.p50_us, "{id}: {arrival:?} {done:?}");
        assert!(ms(done.max_us) < at_least + 1000.0, "{id}: {done:?}");
    }
    // The messages the sink saw carry the origin through a send and a
    // forward: set, and in source order.
    let origins: Vec<u64> = collected("ages")
        .iter()
        .map(|s| s[0].origin_ns().expect("an origin"))
        .collect();
    assert_eq!(origins.len(), 6);
    assert!(origins.windows(2).all(|w| w[0] < w[1]), "{origins:?}");
}

#[test]
fn an_exact_join_takes_the_oldest_input_as_origin() {
    // A slow branch (relay, 30 ms) and a fast one joined: the join's age is
    // measured from the source, so it includes the slow branch.
    let mut b = Builder::new();
    b.add::<Counter>("src", &[("frames", ParamValue::Int(3))], &[])
        .rate = SourceRate::Hz(10.0);
    b.add::<Relay>(
        "slow",
        &[("sleep_ms", ParamValue::Int(30))],
        &[("in", "src", "out", Q)],
    );
    b.add::<Doubler>("fast", &[], &[("in", "src", "out", Q)]);
    b.add::<Collect>(
        "join",
        &[("key", ParamValue::String("join-ages".into()))],
        &[("a", "slow", "out", Q), ("b", "fast", "out", Q)],
    );
    let report = run_with_timeout(&b.graph());
    assert!(report.succeeded(), "{report}");
    let join = report.node("join").unwrap();
    assert_eq!(join.arrival_age.count, 3);
    assert!(
        join.arrival_age.p50_us >= 30_000.0,
        "{:?}",
        join.arrival_age
    );
    for set in collected("join-ages") {
        // Both branches stem from the same source message: same origin.
        assert_eq!(set[0].origin_ns(), set[1].origin_ns());
    }
}

#[test]
fn fan_out_and_relays_share_one_buffer() {
    let mut b = Builder::new();
    b.add::<Counter>("src", &[("frames", ParamValue::Int(3))], &[]);
    b.add::<Relay>("r1", &[], &[("in", "src", "out", Q)]);
    b.add::<Relay>("r2", &[], &[("in", "r1", "out", Q)]);
    b.add::<Collect>(
        "sink",
        &[("key", ParamValue::String("fan".into()))],
        &[("a", "src", "out", Q), ("b", "r2", "out", Q)],
    );
    let report = run_with_timeout(&b.graph());
    assert!(report.succeeded(), "{report}");
    let sets = collected("fan");
    assert_eq!(sets.len(), 3);
    for s in &sets {
        assert!(
            s[0].same_buffer(&s[1]),
            "a relayed message is the producer's buffer, not a copy"
        );
    }
}

#[test]
fn drop_oldest_counts_every_drop() {
    let mut b = Builder::new();
    let q = QueueConfig {
        depth: 2,
        policy: QueuePolicy::DropOldest,
        spin: false,
    };
    b.add::<Counter>("src", &[("frames", ParamValue::Int(200))], &[]);
    b.add::<Collect>(
        "sink",
        &[
            ("key", ParamValue::String("drops".into())),
            ("sleep_ms", ParamValue::Int(1)),
        ],
        &[("a", "src", "out", q)],
    );
    let report = run_with_timeout(&b.graph());
    assert!(report.succeeded(), "{report}");
    let received = collected("drops").len() as u64;
    let e = &report.edges[0];
    assert!(
        e.dropped_full > 0,
        "a fast source into a slow sink must drop: {report}"
    );
    assert_eq!(
        received + e.dropped_full,
        200,
        "every message is either received or counted as dropped"
    );
    assert!(e.max_queued <= 2);
}

#[test]
fn block_loses_nothing() {
    let mut b = Builder::new();
    let q = QueueConfig {
        depth: 2,
        policy: QueuePolicy::Block,
        spin: false,
    };
    b.add::<Counter>("src", &[("frames", ParamValue::Int(100))], &[]);
    b.add::<Collect>(
        "sink",
        &[
            ("key", ParamValue::String("block".into())),
            ("sleep_ms", ParamValue::Int(1)),
        ],
        &[("a", "src", "out", q)],
    );
    let report = run_with_timeout(&b.graph());
    assert!(report.succeeded(), "{report}");
    let seqs: Vec<u64> = collected("block")
        .iter()
        .map(|s| s[0].header().sequence)
        .collect();
    assert_eq!(seqs, (0..100).collect::<Vec<_>>());
    assert_eq!(report.total_dropped(), 0);
    assert!(
        report.edges[0].blocked_ms > 0.0,
        "the source waited on the full queue"
    );
}

#[test]
fn exact_sync_joins_two_branches_by_sequence() {
    let mut b = Builder::new();
    b.add::<Counter>("src", &[("frames", ParamValue::Int(6))], &[]);
    b.add::<Doubler>("left", &[], &[("in", "src", "out", Q)]);
    b.add::<Relay>("right", &[], &[("in", "src", "out", Q)]);
    b.add::<Collect>(
        "join",
        &[("key", ParamValue::String("join".into()))],
        &[("a", "left", "out", Q), ("b", "right", "out", Q)],
    );
    let report = run_with_timeout(&b.graph());
    assert!(report.succeeded(), "{report}");
    let sets = collected("join");
    assert_eq!(sets.len(), 6);
    for s in &sets {
        assert_eq!(s[0].header().sequence, s[1].header().sequence);
        let (l, r) = (
            s[0].tensor::<f32>("v").unwrap(),
            s[1].tensor::<f32>("v").unwrap(),
        );
        assert_eq!(l.data()[1], 2.0 * r.data()[1]);
    }
}

#[test]
fn a_panicking_node_fails_by_name_and_the_rest_shuts_down() {
    let mut b = Builder::new();
    b.add::<Counter>("src", &[("frames", ParamValue::Int(0))], &[]);
    b.add::<Doubler>(
        "boom",
        &[
            ("fail_at", ParamValue::Int(3)),
            ("panic", ParamValue::Bool(true)),
        ],
        &[("in", "src", "out", Q)],
    );
    b.add::<Collect>(
        "sink",
        &[("key", ParamValue::String("panic".into()))],
        &[("a", "boom", "out", Q)],
    );
    let report = run_with_timeout(&b.graph());
    assert!(!report.succeeded());
    assert_eq!(report.failures.len(), 1, "{report}");
    let f = &report.failures[0];
    assert_eq!(
        (f.node.as_str(), f.plugin.as_str(), f.panicked),
        ("boom", "doubler", true)
    );
    assert!(f.message.contains("doubler exploded at 3"), "{}", f.message);
    assert_eq!(
        collected("panic").len(),
        3,
        "what was sent before the panic arrives"
    );
    assert_eq!(
        report.node("src").unwrap().outcome,
        NodeOutcome::Stopped,
        "the endless source was stopped"
    );
    assert_eq!(report.node("sink").unwrap().outcome, NodeOutcome::Finished);
    assert_eq!(
        stop_saw_failure("panic"),
        Some(true),
        "the sink's stop knows the run failed (an evaluator keeps its earlier complete row)"
    );
}

#[test]
fn on_failure_restarts_and_the_run_completes() {
    let mut b = Builder::new();
    b.add::<Counter>("src", &[("frames", ParamValue::Int(8))], &[]);
    b.add::<Doubler>(
        "flaky",
        &[("fail_at", ParamValue::Int(2))],
        &[("in", "src", "out", Q)],
    )
    .restart = RestartPolicy::OnFailure {
        max_restarts: 2,
        backoff_ms: 1,
    };
    b.add::<Collect>(
        "sink",
        &[("key", ParamValue::String("restart".into()))],
        &[("a", "flaky", "out", Q)],
    );
    let report = run_with_timeout(&b.graph());
    assert!(report.succeeded(), "{report}");
    let n = report.node("flaky").unwrap();
    assert_eq!(n.restarts, 1);
    assert_eq!(n.errors, vec!["doubler refused".to_string()]);
    let seqs: Vec<u64> = collected("restart")
        .iter()
        .map(|s| s[0].header().sequence)
        .collect();
    assert_eq!(
        seqs,
        vec![0, 1, 3, 4, 5, 6, 7],
        "the failed message is lost, the gap is visible"
    );
    assert_eq!(
        stop_saw_failure("restart"),
        Some(false),
        "a failure that a restart recovered is not a failed run"
    );
    let stops = STOPS.get_or_init(Default::default).lock().unwrap()["flaky"];
    assert_eq!(
        stops, 2,
        "the failed instance was stopped before its replacement, and the replacement at the end"
    );
}

#[test]
fn a_stop_request_ends_an_endless_source_cleanly() {
    let mut b = Builder::new();
    b.add::<Counter>("src", &[("frames", ParamValue::Int(0))], &[])
        .rate = SourceRate::Hz(1000.0);
    b.add::<Collect>(
        "sink",
        &[("key", ParamValue::String("stop".into()))],
        &[("a", "src", "out", Q)],
    );
    let stop = StopSignal::new();
    let running = start(&b.graph(), stop.clone()).unwrap();
    std::thread::sleep(Duration::from_millis(50));
    stop.request();
    let report = running.wait();
    assert!(report.succeeded() && report.interrupted, "{report}");
    let src = report.node("src").unwrap();
    assert_eq!(src.outcome, NodeOutcome::Stopped);
    assert_eq!(
        collected("stop").len() as u64,
        src.fired,
        "everything produced was delivered"
    );
    assert!(
        src.fired > 5 && src.fired < 500,
        "rate_hz paces the source: {}",
        src.fired
    );
}

#[test]
fn processes_mode_is_refused_here() {
    let mut b = Builder::new();
    b.add::<Counter>("src", &[], &[]);
    let mut g = b.graph();
    g.runtime.mode = crate::graph::RuntimeMode::Processes;
    assert!(matches!(
        start(&g, StopSignal::new()),
        Err(RunError::UnsupportedMode(_))
    ));
}

#[test]
fn exact_sync_behind_a_slow_branch_loses_nothing_under_block() {
    let mut b = Builder::new();
    let q = QueueConfig {
        depth: 2,
        policy: QueuePolicy::Block,
        spin: false,
    };
    b.add::<Counter>("src", &[("frames", ParamValue::Int(40))], &[]);
    b.add::<Relay>(
        "slow",
        &[("sleep_ms", ParamValue::Int(2))],
        &[("in", "src", "out", q)],
    );
    b.add::<Collect>(
        "join",
        &[("key", ParamValue::String("slowjoin".into()))],
        &[("a", "slow", "out", q), ("b", "src", "out", q)],
    );
    let report = run_with_timeout(&b.graph());
    assert!(report.succeeded(), "{report}");
    let seqs: Vec<u64> = collected("slowjoin")
        .iter()
        .map(|s| s[0].header().sequence)
        .collect();
    assert_eq!(seqs, (0..40).collect::<Vec<_>>(), "{report}");
    assert_eq!(report.total_dropped(), 0, "{report}");
}

#[test]
fn a_sink_that_has_seen_enough_ends_an_endless_pipeline() {
    let mut b = Builder::new();
    b.add::<Counter>("src", &[("frames", ParamValue::Int(0))], &[]);
    b.add::<Relay>("mid", &[], &[("in", "src", "out", Q)]);
    b.add::<Collect>(
        "sink",
        &[
            ("key", ParamValue::String("enough".into())),
            ("limit", ParamValue::Int(5)),
        ],
        &[("a", "mid", "out", Q)],
    );
    let report = run_with_timeout(&b.graph());
    assert!(report.succeeded(), "{report}");
    assert_eq!(collected("enough").len(), 5);
    assert_eq!(
        report.node("src").unwrap().outcome,
        NodeOutcome::Finished,
        "end of stream travels upstream too"
    );
}

#[test]
fn an_exact_join_ends_when_one_input_can_never_match_again() {
    let mut b = Builder::new();
    b.add::<Counter>("finite", &[("frames", ParamValue::Int(5))], &[]);
    b.add::<Counter>("endless", &[("frames", ParamValue::Int(0))], &[]);
    b.add::<Collect>(
        "join",
        &[("key", ParamValue::String("finite-join".into()))],
        &[("a", "finite", "out", Q), ("b", "endless", "out", Q)],
    );
    let report = run_with_timeout(&b.graph());
    assert!(report.succeeded(), "{report}");
    assert_eq!(collected("finite-join").len(), 5);
    assert_eq!(
        report.node("endless").unwrap().outcome,
        NodeOutcome::Finished
    );
}

#[test]
fn a_restarted_node_knows_it_is_a_restart() {
    let mut b = Builder::new();
    b.add::<Counter>("src", &[("frames", ParamValue::Int(6))], &[]);
    b.add::<Doubler>(
        "knows",
        &[("fail_at", ParamValue::Int(2))],
        &[("in", "src", "out", Q)],
    )
    .restart = RestartPolicy::OnFailure {
        max_restarts: 2,
        backoff_ms: 1,
    };
    b.add::<Collect>(
        "sink",
        &[("key", ParamValue::String("knows".into()))],
        &[("a", "knows", "out", Q)],
    );
    let report = run_with_timeout(&b.graph());
    assert!(report.succeeded(), "{report}");
    let seen = RESTARTS_SEEN.get_or_init(Default::default).lock().unwrap()["knows"].clone();
    assert_eq!(seen, vec![0, 1], "first start, then one restart");
    assert_eq!(
        crate::executor::node_restarts(),
        0,
        "outside a plugin's creation there is no restart to tell"
    );
}

/// Relays its input; sleeps `sleep_ms` first on frame `sleep_at`, and never
/// returns on frame `hang_at` (-1: never).
struct Stall {
    sleep: Duration,
    sleep_at: i64,
    hang_at: i64,
}

impl Plugin for Stall {
    fn descriptor() -> PluginDescriptor {
        let int = |name: &str, default: i64| {
            ParamSpec::optional(name, ParamKind::Int, ParamValue::Int(default), "")
        };
        PluginDescriptor::new("stall", "")
            .param(int("sleep_ms", 0))
            .param(int("sleep_at", -1))
            .param(int("hang_at", -1))
            .input(PortSpec::new("in", PortSchema::any(), ""))
            .output(PortSpec::new("out", PortSchema::any(), ""))
    }
    fn new(p: &Params, _: &NodeContext) -> Result<Self, PluginError> {
        Ok(Stall {
            sleep: Duration::from_millis(p.usize("sleep_ms")? as u64),
            sleep_at: p.int("sleep_at")?,
            hang_at: p.int("hang_at")?,
        })
    }
    fn process(&mut self, i: &Inputs, o: &mut Outputs) -> Result<Flow, PluginError> {
        let input = i.require("in")?;
        let seq = input.header().sequence as i64;
        if seq == self.hang_at {
            loop {
                std::thread::park();
            }
        }
        if seq == self.sleep_at {
            std::thread::sleep(self.sleep);
        }
        o.forward("out", input)?;
        Ok(Flow::Continue)
    }
}

/// src (6 frames) -> stall (with `params`, `deadline`) -> sink `key`.
fn stall_chain(key: &str, params: &[(&str, ParamValue)], deadline: NodeDeadline) -> Builder {
    let mut b = Builder::new();
    b.add::<Counter>("src", &[("frames", ParamValue::Int(6))], &[]);
    b.add::<Stall>("stall", params, &[("in", "src", "out", Q)])
        .deadline = deadline;
    b.add::<Collect>(
        "sink",
        &[("key", ParamValue::String(key.into()))],
        &[("a", "stall", "out", Q)],
    );
    b
}

fn sequences(key: &str) -> Vec<u64> {
    collected(key)
        .iter()
        .map(|s| s[0].header().sequence)
        .collect()
}

const SLOW_FRAME_2: [(&str, ParamValue); 2] = [
    ("sleep_ms", ParamValue::Int(150)),
    ("sleep_at", ParamValue::Int(2)),
];

fn deadline(action: DeadlineAction) -> NodeDeadline {
    NodeDeadline {
        deadline_ms: Some(50),
        on_deadline: action,
        watchdog_ms: None,
    }
}

#[test]
fn a_call_past_its_deadline_is_counted_and_the_run_goes_on_under_warn() {
    let g = stall_chain("late-warn", &SLOW_FRAME_2, deadline(DeadlineAction::Warn)).graph();
    let report = run_with_timeout(&g);
    assert!(report.succeeded(), "{report}");
    assert_eq!(report.node("stall").unwrap().deadline_misses, 1, "{report}");
    assert_eq!(report.node("src").unwrap().deadline_misses, 0);
    assert_eq!(sequences("late-warn"), vec![0, 1, 2, 3, 4, 5]);
    assert!(
        report
            .to_string()
            .contains("deadline: stall missed its deadline 1 time"),
        "{report}"
    );
}

#[test]
fn on_deadline_stop_fails_the_node_naming_the_deadline_and_the_frame() {
    let g = stall_chain("late-stop", &SLOW_FRAME_2, deadline(DeadlineAction::Stop)).graph();
    let report = run_with_timeout(&g);
    assert!(!report.succeeded(), "{report}");
    let f = &report.failures[0];
    assert_eq!(f.node, "stall");
    assert!(
        f.message.contains("on frame 2") && f.message.contains("deadline_ms = 50"),
        "{f}"
    );
    // The late call's output was sent before the node failed; the sink
    // drained what reached it and stopped cleanly.
    let seen = sequences("late-stop");
    assert_eq!(&seen[..3], &[0, 1, 2], "{seen:?}");
    assert_eq!(report.node("sink").unwrap().outcome, NodeOutcome::Finished);
}

#[test]
fn on_deadline_restart_recreates_the_instance_within_max_restarts() {
    let mut b = stall_chain(
        "late-restart",
        &SLOW_FRAME_2,
        deadline(DeadlineAction::Restart),
    );
    b.nodes[1].restart = RestartPolicy::OnFailure {
        max_restarts: 2,
        backoff_ms: 1,
    };
    let report = run_with_timeout(&b.graph());
    assert!(report.succeeded(), "{report}");
    let stall = report.node("stall").unwrap();
    assert_eq!((stall.restarts, stall.deadline_misses), (1, 1), "{report}");
    assert_eq!(sequences("late-restart"), vec![0, 1, 2, 3, 4, 5]);
    // With no restart left, the same miss fails the node.
    let mut b = stall_chain(
        "late-no-restart",
        &SLOW_FRAME_2,
        deadline(DeadlineAction::Restart),
    );
    b.nodes[1].restart = RestartPolicy::OnFailure {
        max_restarts: 0,
        backoff_ms: 1,
    };
    let report = run_with_timeout(&b.graph());
    assert_eq!(report.failures.len(), 1, "{report}");
    assert!(report.failures[0].message.contains("deadline"), "{report}");
}

#[test]
fn a_hung_node_stops_the_run_naming_its_frame_while_the_rest_drains() {
    let params = [("hang_at", ParamValue::Int(3))];
    let nd = NodeDeadline {
        watchdog_ms: Some(200),
        ..NodeDeadline::default()
    };
    let g = stall_chain("hung", &params, nd).graph();
    let t0 = std::time::Instant::now();
    let report = run_with_timeout(&g);
    assert!(
        t0.elapsed() < Duration::from_secs(5),
        "took {:?}",
        t0.elapsed()
    );
    assert_eq!(report.failures.len(), 1, "{report}");
    let f = &report.failures[0];
    assert_eq!((f.node.as_str(), f.plugin.as_str()), ("stall", "stall"));
    assert!(
        f.message.starts_with("watchdog: stuck in process for") && f.message.contains("on frame 3"),
        "{f}"
    );
    // Everything before the hang reached the sink, which ended cleanly.
    assert_eq!(sequences("hung"), vec![0, 1, 2]);
    assert_eq!(report.node("sink").unwrap().outcome, NodeOutcome::Finished);
    assert_ne!(report.node("src").unwrap().outcome, NodeOutcome::Failed);
}

#[test]
fn a_silent_input_is_counted_once_per_silence() {
    let mut b = Builder::new();
    b.add::<Counter>("src", &[("frames", ParamValue::Int(3))], &[])
        .rate = SourceRate::Hz(4.0);
    b.add::<Collect>(
        "sink",
        &[("key", ParamValue::String("silent".into()))],
        &[("a", "src", "out", Q)],
    )
    .inputs[0]
        .timeout_ms = Some(100);
    let report = run_with_timeout(&b.graph());
    assert!(report.succeeded(), "{report}");
    assert_eq!(sequences("silent"), vec![0, 1, 2]);
    // 250 ms between frames: the two gaps between the three frames are
    // silences of 100 ms or more (and maybe the wait for the end).
    let t = report.node("sink").unwrap().input_timeouts;
    assert!((2..=3).contains(&t), "{t} timeouts\n{report}");
    assert_eq!(report.edges[0].timeouts, t);
}

#[test]
fn a_call_that_returns_after_being_declared_hung_still_fails_the_run() {
    let params = [
        ("sleep_ms", ParamValue::Int(1000)),
        ("sleep_at", ParamValue::Int(2)),
    ];
    let nd = NodeDeadline {
        watchdog_ms: Some(100),
        ..NodeDeadline::default()
    };
    let g = stall_chain("late-return", &params, nd).graph();
    let report = run_with_timeout(&g);
    assert_eq!(report.failures.len(), 1, "{report}");
    assert!(
        report.failures[0].message.contains("on frame 2"),
        "{report}"
    );
    assert_eq!(
        sequences("late-return"),
        vec![0, 1],
        "the sink did not wait for it"
    );
}

#[test]
fn a_graph_built_in_code_is_held_to_the_memory_budget() {
    // 4 frames of 3 f32 per queue slot; 1,000,000 slots are 12 MB, over a
    // budget of 1 MB. Loading from a file refuses this; building in code
    // skips the loader, so the executor checks again.
    let deep = QueueConfig {
        depth: 1_000_000,
        ..Q
    };
    let mut b = Builder::new();
    b.add::<Counter>("src", &[("frames", ParamValue::Int(4))], &[]);
    b.add::<Doubler>("dbl", &[], &[("in", "src", "out", deep)]);
    let mut g = b.graph();
    g.runtime.memory_budget = Some(1 << 20);
    let e = start(&g, StopSignal::new()).err().expect("refused");
    let text = e.to_string();
    assert!(matches!(e, RunError::MemoryBudget(_)), "{text}");
    assert!(
        text.contains("memory_budget") && text.contains("src/out"),
        "{text}"
    );
    g.runtime.memory_budget = None;
    assert!(
        run_with_timeout(&g).succeeded(),
        "within the default budget it runs"
    );
}

/// Keeps every message of the ports it takes (only `dbl/out`).
#[derive(Default)]
struct KeepTap {
    seen: Mutex<Vec<(usize, Message)>>,
}

impl SendTap for KeepTap {
    fn channel(&self, node: &str, port: &str) -> Option<usize> {
        (node == "dbl" && port == "out").then_some(7)
    }
    fn on_send(&self, channel: usize, message: &Message) {
        self.seen.lock().unwrap().push((channel, message.clone()));
    }
    fn report(&self) -> Vec<TapChannelMetrics> {
        vec![TapChannelMetrics {
            topic: "dbl/out".into(),
            taken: self.seen.lock().unwrap().len() as u64,
            dropped: 0,
        }]
    }
}

#[test]
fn a_send_tap_sees_the_ports_it_takes_without_a_copy() {
    let mut b = Builder::new();
    b.add::<Counter>("src", &[("frames", ParamValue::Int(3))], &[]);
    b.add::<Doubler>("dbl", &[], &[("in", "src", "out", Q)]);
    b.add::<Collect>(
        "sink",
        &[("key", ParamValue::String("tapped".into()))],
        &[("a", "dbl", "out", Q)],
    );
    let tap = Arc::new(KeepTap::default());
    let options = RunOptions {
        tap: Some(tap.clone()),
    };
    let report = start_with_options(&b.graph(), StopSignal::new(), options)
        .unwrap()
        .wait();
    assert!(report.succeeded(), "{report}");
    let seen = tap.seen.lock().unwrap();
    assert_eq!(seen.len(), 3, "only dbl/out is tapped");
    let sink = collected("tapped");
    for ((channel, m), s) in seen.iter().zip(&sink) {
        assert_eq!(*channel, 7);
        assert!(m.same_buffer(&s[0]), "the tap holds the sent buffer itself");
    }
    assert_eq!(report.recording.len(), 1);
    assert_eq!(report.recording[0].taken, 3);
    let json = serde_json::to_value(&report).unwrap();
    assert_eq!(json["recording"][0]["topic"], "dbl/out");
}

/// Takes every port of node `node`, counting what it sees per port.
struct NodeTap {
    node: &'static str,
    ports: Mutex<Vec<String>>,
    seen: Mutex<Vec<usize>>,
}

impl SendTap for NodeTap {
    fn channel(&self, node: &str, port: &str) -> Option<usize> {
        (node == self.node).then(|| {
            let mut p = self.ports.lock().unwrap();
            p.push(port.to_string());
            p.len() - 1
        })
    }
    fn on_send(&self, channel: usize, _: &Message) {
        self.seen.lock().unwrap().push(channel);
    }
}

#[test]
fn a_tap_set_delivers_each_port_to_the_taps_that_took_it() {
    let mut b = Builder::new();
    b.add::<Counter>("src", &[("frames", ParamValue::Int(4))], &[]);
    b.add::<Doubler>("dbl", &[], &[("in", "src", "out", Q)]);
    b.add::<Collect>(
        "sink",
        &[("key", ParamValue::String("tapset".into()))],
        &[("a", "dbl", "out", Q)],
    );
    let keep = Arc::new(KeepTap::default());
    let src = Arc::new(NodeTap {
        node: "src",
        ports: Mutex::default(),
        seen: Mutex::default(),
    });
    let set = Arc::new(crate::executor::TapSet::new(vec![
        keep.clone(),
        src.clone(),
    ]));
    let options = RunOptions { tap: Some(set) };
    let report = start_with_options(&b.graph(), StopSignal::new(), options)
        .unwrap()
        .wait();
    assert!(report.succeeded(), "{report}");
    assert_eq!(
        keep.seen.lock().unwrap().len(),
        4,
        "dbl/out to the first tap"
    );
    assert!(keep.seen.lock().unwrap().iter().all(|(c, _)| *c == 7));
    assert_eq!(*src.ports.lock().unwrap(), ["out"]);
    assert_eq!(
        *src.seen.lock().unwrap(),
        [0, 0, 0, 0],
        "src/out to the second"
    );
    assert_eq!(report.recording.len(), 1, "the reports of both taps");
}
