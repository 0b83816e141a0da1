//! Per-hop latency of messages through chains of nodes in threads mode,
//! against a plain memcpy of the same payload, for payloads 4 KiB to 16 MiB.
//!
//! One message is in flight at a time (ping-pong): the source stamps it just
//! before `send`, relays forward it unchanged (zero copy), and the sink takes
//! the time on arrival. Per-hop latency = (arrival - stamp) / hops, where a
//! chain of N nodes has N - 1 hops. Criterion reports the mean per hop; the
//! summary table printed at the end gives p50 and p99 of the per-message
//! figures, side by side with memcpy, from the same run.
//!
//! Run: `cargo bench --bench transport` (add `-- --quick` for a fast pass).

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group};
use crossbeam_channel::{Receiver, Sender, bounded};
use radarflow_core::executor::{self, StopSignal};
use radarflow_core::graph::load_graph_str;
use radarflow_core::prelude::*;
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::{Mutex, OnceLock};
use std::time::{Duration, Instant};

const PAYLOADS: [usize; 5] = [4 << 10, 64 << 10, 1 << 20, 4 << 20, 16 << 20];
const CHAINS: [usize; 2] = [2, 6];

fn epoch() -> Instant {
    static EPOCH: OnceLock<Instant> = OnceLock::new();
    *EPOCH.get_or_init(Instant::now)
}

fn now_ns() -> u64 {
    epoch().elapsed().as_nanos() as u64
}

/// Channels between the benchmark loop and the running graph.
static WIRES: Mutex<Option<(Receiver<()>, Sender<u64>)>> = Mutex::new(None);

/// Sends one message of `bytes` bytes per token it receives.
struct PingSource {
    tokens: Receiver<()>,
}

impl Plugin for PingSource {
    fn descriptor() -> PluginDescriptor {
        PluginDescriptor::new("ping-source", "bench source")
            .param(ParamSpec::required("bytes", ParamKind::Int, "payload size"))
            .output(PortSpec::new("out", PortSchema::any(), ""))
    }
    fn output_schemas(p: &Params, _: &PortSchemas) -> Result<PortSchemas, String> {
        let n = p.usize("bytes").map_err(|e| e.0)?;
        let s = PortSchema::tensors(vec![TensorSchema::new(
            "payload",
            DType::U8,
            Shape::fixed(&[n]),
        )]);
        Ok(PortSchemas::from([("out".to_string(), s)]))
    }
    fn new(_: &Params, _: &NodeContext) -> Result<Self, PluginError> {
        let wires = WIRES.lock().unwrap().as_ref().map(|(t, _)| t.clone());
        Ok(PingSource {
            tokens: wires.ok_or("no bench wires")?,
        })
    }
    fn process(&mut self, _: &Inputs, o: &mut Outputs) -> Result<Flow, PluginError> {
        if self.tokens.recv().is_err() {
            return Ok(Flow::EndOfStream);
        }
        let mut m = o.lend("out")?;
        m.header_mut().stamp_ns = now_ns();
        o.send("out", m)?;
        Ok(Flow::Continue)
    }
}

/// Forwards its input unchanged.
struct Relay;

impl Plugin for Relay {
    fn descriptor() -> PluginDescriptor {
        PluginDescriptor::new("relay", "bench relay")
            .input(PortSpec::new("in", PortSchema::any(), ""))
            .output(PortSpec::new("out", PortSchema::any(), ""))
    }
    fn output_schemas(_: &Params, inputs: &PortSchemas) -> Result<PortSchemas, String> {
        Ok(PortSchemas::from([(
            "out".to_string(),
            inputs["in"].clone(),
        )]))
    }
    fn new(_: &Params, _: &NodeContext) -> Result<Self, PluginError> {
        Ok(Relay)
    }
    fn process(&mut self, i: &Inputs, o: &mut Outputs) -> Result<Flow, PluginError> {
        o.forward("out", i.require("in")?)?;
        Ok(Flow::Continue)
    }
}

/// Reports the age of every message it receives.
struct PongSink {
    results: Sender<u64>,
}

impl Plugin for PongSink {
    fn descriptor() -> PluginDescriptor {
        PluginDescriptor::new("pong-sink", "bench sink").input(PortSpec::new(
            "in",
            PortSchema::any(),
            "",
        ))
    }
    fn new(_: &Params, _: &NodeContext) -> Result<Self, PluginError> {
        let wires = WIRES.lock().unwrap().as_ref().map(|(_, r)| r.clone());
        Ok(PongSink {
            results: wires.ok_or("no bench wires")?,
        })
    }
    fn process(&mut self, i: &Inputs, _: &mut Outputs) -> Result<Flow, PluginError> {
        let age = now_ns().saturating_sub(i.require("in")?.header().stamp_ns);
        let _ = self.results.send(age);
        Ok(Flow::Continue)
    }
}

fn chain_toml(nodes: usize, bytes: usize) -> String {
    let mut s = format!(
        "[graph]\nname = \"chain-{nodes}\"\n\n[[node]]\nid = \"n0\"\nplugin = \"ping-source\"\nparams = {{ bytes = {bytes} }}\n"
    );
    for i in 1..nodes - 1 {
        s += &format!(
            "\n[[node]]\nid = \"n{i}\"\nplugin = \"relay\"\ninputs = {{ in = \"n{}/out\" }}\n",
            i - 1
        );
    }
    s += &format!(
        "\n[[node]]\nid = \"n{}\"\nplugin = \"pong-sink\"\ninputs = {{ in = \"n{}/out\" }}\n",
        nodes - 1,
        nodes - 2
    );
    s
}

/// Per-hop samples (ns) of every configuration, for the summary table.
static SAMPLES: Mutex<BTreeMap<(String, usize), Vec<f64>>> = Mutex::new(BTreeMap::new());

fn record(name: &str, bytes: usize, ns: f64) {
    SAMPLES
        .lock()
        .unwrap()
        .entry((name.to_string(), bytes))
        .or_default()
        .push(ns);
}

fn bench_chains(c: &mut Criterion) {
    let mut group = c.benchmark_group("hop");
    group
        .sample_size(30)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2));
    for nodes in CHAINS {
        for bytes in PAYLOADS {
            let (token_tx, token_rx) = bounded::<()>(1);
            let (result_tx, result_rx) = bounded::<u64>(1);
            *WIRES.lock().unwrap() = Some((token_rx, result_tx));
            let mut registry = radarflow::builtin_registry();
            registry
                .register::<PingSource>()
                .register::<Relay>()
                .register::<PongSink>();
            let graph = load_graph_str(
                &chain_toml(nodes, bytes),
                Path::new("bench.toml"),
                &mut registry,
                &[],
            )
            .unwrap_or_else(|e| panic!("{e}"));
            let running = executor::start(&graph, StopSignal::new()).expect("start");
            // One ping proves both ends have taken their wires (nodes are
            // created on their own threads); then drop ours, so that closing
            // the token channel ends the source.
            token_tx.send(()).expect("graph alive");
            result_rx.recv().expect("graph alive");
            *WIRES.lock().unwrap() = None;
            let hops = (nodes - 1) as f64;
            let name = format!("threads/{nodes}-nodes");
            group.throughput(Throughput::Bytes(bytes as u64));
            group.bench_function(BenchmarkId::new(&name, bytes), |b| {
                b.iter_custom(|iters| {
                    let mut total = Duration::ZERO;
                    for _ in 0..iters {
                        token_tx.send(()).expect("graph alive");
                        let age = result_rx.recv().expect("graph alive");
                        record(&name, bytes, age as f64 / hops);
                        total += Duration::from_nanos((age as f64 / hops) as u64);
                    }
                    total
                })
            });
            drop(token_tx);
            let report = running.wait();
            assert!(report.succeeded(), "{report}");
        }
    }
    group.finish();
}

fn bench_memcpy(c: &mut Criterion) {
    let mut group = c.benchmark_group("hop");
    group
        .sample_size(30)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2));
    for bytes in PAYLOADS {
        let src = vec![1u8; bytes];
        let mut dst = vec![0u8; bytes];
        group.throughput(Throughput::Bytes(bytes as u64));
        group.bench_function(BenchmarkId::new("memcpy", bytes), |b| {
            b.iter_custom(|iters| {
                let mut total = Duration::ZERO;
                for _ in 0..iters {
                    let t0 = Instant::now();
                    dst.copy_from_slice(std::hint::black_box(&src));
                    std::hint::black_box(&mut dst);
                    let dt = t0.elapsed();
                    record("memcpy", bytes, dt.as_nanos() as f64);
                    total += dt;
                }
                total
            })
        });
    }
    group.finish();
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    let rank = ((p / 100.0) * sorted.len() as f64).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1]
}

fn summary() {
    let samples = SAMPLES.lock().unwrap();
    let memcpy_p50: BTreeMap<usize, f64> = samples
        .iter()
        .filter(|((n, _), _)| n == "memcpy")
        .map(|((_, b), v)| {
            let mut v = v.clone();
            v.sort_by(f64::total_cmp);
            (*b, percentile(&v, 50.0))
        })
        .collect();
    println!(
        "\n| transport | payload | p50 per hop (us) | p99 per hop (us) | memcpy p50 / p50 | samples |"
    );
    println!("|---|---|---|---|---|---|");
    for ((name, bytes), v) in samples.iter() {
        let mut v = v.clone();
        v.sort_by(f64::total_cmp);
        let (p50, p99) = (percentile(&v, 50.0), percentile(&v, 99.0));
        let ratio = memcpy_p50
            .get(bytes)
            .map_or(String::from("-"), |m| format!("{:.2}x", m / p50));
        let size = if *bytes >= 1 << 20 {
            format!("{} MiB", bytes >> 20)
        } else {
            format!("{} KiB", bytes >> 10)
        };
        println!(
            "| {name} | {size} | {:.2} | {:.2} | {ratio} | {} |",
            p50 / 1e3,
            p99 / 1e3,
            v.len()
        );
    }
}

criterion_group!(benches, bench_memcpy, bench_chains);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
    summary();
}
