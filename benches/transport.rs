//! Per-hop latency of messages through chains of nodes in threads mode,
//! across processes over iceoryx2 shared memory (event wake-up and
//! spinning), against a Unix-socket copy and a plain memcpy of the same
//! payload, for payloads 4 KiB to 16 MiB.
//!
//! The process rows drive the runtime's transport (`radarflow_ipc::transport`:
//! the same services, header, publisher and WaitSet loop as a child node)
//! between this process and a peer: the bench binary itself, started again
//! with `RF_BENCH_PEER` set. The producer stamps CLOCK_MONOTONIC in the
//! header just before `send`; the peer takes the age on receipt and sends it
//! back on a small pong service. The Unix-socket row writes the whole payload
//! through a `UnixStream` pair to a reader thread that reads all of it.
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
            let name = format!("threads, {nodes} nodes");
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

fn mono_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes the timespec it is given.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

mod shm {
    use radarflow_core::message::{MessageHeader, MessageLayout};
    use radarflow_ipc::transport::{EdgeService, ServiceSpec, ShmPublisher, ShmSubscriber};
    use std::ops::ControlFlow;
    use std::time::Duration;

    pub fn spec(name: String, bytes: usize) -> ServiceSpec {
        ServiceSpec {
            name,
            slot_bytes: bytes,
            readers: 1,
            depth: 1,
            in_flight: 3,
            loans: 2,
            safe_overflow: false,
        }
    }

    pub fn names(run: &str, spin: bool, bytes: usize) -> (String, String) {
        let m = if spin { "spin" } else { "event" };
        (
            format!("radarflow/bench-{run}/{m}-{bytes}/ping"),
            format!("radarflow/bench-{run}/{m}-{bytes}/pong"),
        )
    }

    /// The peer process: receive pings, answer with their age.
    pub fn peer(config: &str) {
        let mut it = config.split(':');
        let (run, spin, bytes) = (
            it.next().unwrap().to_string(),
            it.next().unwrap() == "spin",
            it.next().unwrap().parse::<usize>().unwrap(),
        );
        let (ping_name, pong_name) = names(&run, spin, bytes);
        let node = radarflow_ipc::transport::open_node("rf-bench-peer").unwrap();
        let ping = EdgeService::open(&node, &spec(ping_name, bytes)).unwrap();
        let pong = EdgeService::open(&node, &spec(pong_name, 8)).unwrap();
        let mut publisher = ShmPublisher::new(&pong, 0, !spin).unwrap();
        let sub = ShmSubscriber::new(&ping, 1, spin, Duration::from_secs(20)).unwrap();
        assert!(pong.wait_for_readers(1, Duration::from_secs(20)));
        let layout = MessageLayout::new(&[]);
        sub.receive_loop(
            || true,
            |sample| {
                let age = super::mono_ns().saturating_sub(sample.user_header().stamp_ns);
                if sample.user_header().is_eos() {
                    return ControlFlow::Break(());
                }
                drop(sample);
                let reply = publisher.loan(0).unwrap();
                let h = MessageHeader {
                    stamp_ns: age,
                    ..Default::default()
                };
                publisher.publish(reply, &h, None, &layout).unwrap();
                ControlFlow::Continue(())
            },
        )
        .unwrap();
    }
}

fn bench_processes(c: &mut Criterion) {
    use radarflow_ipc::transport::{EdgeService, ShmPublisher, ShmSubscriber, open_node};
    use std::ops::ControlFlow;
    let mut group = c.benchmark_group("hop");
    group
        .sample_size(30)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2));
    let run = format!("{:x}", std::process::id());
    let node = open_node("rf-bench").unwrap();
    let layout = radarflow_core::message::MessageLayout::new(&[]);
    for spin in [false, true] {
        for bytes in PAYLOADS {
            let (ping_name, pong_name) = shm::names(&run, spin, bytes);
            let ping = EdgeService::open(&node, &shm::spec(ping_name, bytes)).unwrap();
            let pong = EdgeService::open(&node, &shm::spec(pong_name, 8)).unwrap();
            let mut publisher = ShmPublisher::new(&ping, 0, !spin).unwrap();
            let mut peer = std::process::Command::new(std::env::current_exe().unwrap())
                .env(
                    "RF_BENCH_PEER",
                    format!("{run}:{}:{bytes}", if spin { "spin" } else { "event" }),
                )
                .spawn()
                .expect("peer");
            let sub = ShmSubscriber::new(&pong, 1, spin, Duration::from_secs(20)).unwrap();
            assert!(ping.wait_for_readers(1, Duration::from_secs(20)));
            let name = if spin {
                "processes, spinning"
            } else {
                "processes, event wake-up"
            };
            let mut hop = || {
                let sample = publisher.loan(bytes).unwrap();
                let h = MessageHeader {
                    stamp_ns: mono_ns(),
                    ..Default::default()
                };
                publisher.publish(sample, &h, None, &layout).unwrap();
                let mut age = 0;
                sub.receive_loop(
                    || true,
                    |s| {
                        age = s.user_header().stamp_ns;
                        ControlFlow::Break(())
                    },
                )
                .unwrap();
                age
            };
            hop();
            group.throughput(Throughput::Bytes(bytes as u64));
            group.bench_function(BenchmarkId::new(name, bytes), |b| {
                b.iter_custom(|iters| {
                    let mut total = Duration::ZERO;
                    for _ in 0..iters {
                        let age = hop();
                        record(name, bytes, age as f64);
                        total += Duration::from_nanos(age);
                    }
                    total
                })
            });
            publisher.send_eos().unwrap();
            let _ = peer.wait();
        }
    }
    group.finish();
}

fn bench_unix_socket(c: &mut Criterion) {
    use std::io::{Read, Write};
    use std::os::unix::net::UnixStream;
    let mut group = c.benchmark_group("hop");
    group
        .sample_size(30)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2));
    for bytes in PAYLOADS {
        let (mut a, mut b) = UnixStream::pair().unwrap();
        let reader = std::thread::spawn(move || {
            let mut buf = vec![0u8; bytes];
            while b.read_exact(&mut buf).is_ok() {
                let stamp = u64::from_le_bytes(buf[..8].try_into().unwrap());
                let age = mono_ns().saturating_sub(stamp);
                if b.write_all(&age.to_le_bytes()).is_err() {
                    break;
                }
            }
        });
        let mut payload = vec![1u8; bytes];
        let name = "unix socket copy";
        let mut hop = || {
            payload[..8].copy_from_slice(&mono_ns().to_le_bytes());
            a.write_all(&payload).unwrap();
            let mut age = [0u8; 8];
            a.read_exact(&mut age).unwrap();
            u64::from_le_bytes(age)
        };
        hop();
        group.throughput(Throughput::Bytes(bytes as u64));
        group.bench_function(BenchmarkId::new(name, bytes), |bch| {
            bch.iter_custom(|iters| {
                let mut total = Duration::ZERO;
                for _ in 0..iters {
                    let age = hop();
                    record(name, bytes, age as f64);
                    total += Duration::from_nanos(age);
                }
                total
            })
        });
        drop(a);
        let _ = reader.join();
    }
    group.finish();
}

criterion_group!(
    benches,
    bench_memcpy,
    bench_chains,
    bench_processes,
    bench_unix_socket
);

fn main() {
    if let Ok(config) = std::env::var("RF_BENCH_PEER") {
        shm::peer(&config);
        return;
    }
    benches();
    Criterion::default().configure_from_args().final_summary();
    summary();
    radarflow_ipc::transport::remove_global_segment_if_unused();
}
