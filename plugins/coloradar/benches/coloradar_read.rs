//! ColoRadar heatmap reading: the reader against a plain `std::fs::read` of
//! the same bytes, side by side in one run.
//!
//! - `std_fs_read`: `std::fs::read(heatmap_N.bin)` (4 MiB into a new Vec).
//! - `reader_full`: `Sequence::read_heatmap_into`, all 32 rows, one
//!   `read_exact` into a reused buffer, plus the NaN/inf check.
//! - `reader_crop_8_24`: the same for rows 8..24 (what the source reads by
//!   default, 2 MiB).
//! - `source_graph`: the `coloradar` source (`rate = "fast"`, all four
//!   outputs, default crop) in a graph with a sink that drops messages,
//!   per frame, including graph start-up amortised over the sequence.
//!
//! Files are in the page cache after the first pass (a replay from a warm
//! disk); 32 frames cycle. Run: `cargo bench -p radarflow-plugin-coloradar`.

use criterion::{Criterion, Throughput, criterion_group};
use radarflow_core::PluginRegistry;
use radarflow_core::executor::{self, StopSignal};
use radarflow_core::graph::load_graph_str;
use radarflow_core::prelude::*;
use radarflow_kinds::Pose;
use radarflow_kinds::coloradar::*;
use radarflow_plugin_coloradar::ColoradarSource;
use std::path::Path;
use std::time::Duration;

const FRAMES: usize = 32;

struct Drop4;

impl Plugin for Drop4 {
    fn descriptor() -> PluginDescriptor {
        PluginDescriptor::new("drop", "drops messages")
            .input(PortSpec::new("radar", PortSchema::any(), ""))
            .input(PortSpec::new("lidar", PortSchema::any(), ""))
            .input(PortSpec::new("pose", PortSchema::any(), ""))
            .input(PortSpec::new("imu", PortSchema::any(), ""))
    }
    fn new(_: &Params, _: &NodeContext) -> Result<Self, PluginError> {
        Ok(Drop4)
    }
    fn process(&mut self, inputs: &Inputs, _: &mut Outputs) -> Result<Flow, PluginError> {
        std::hint::black_box(inputs.first());
        Ok(Flow::Continue)
    }
}

fn write(root: &Path) {
    Calibration::mmwcas_default()
        .write(&root.join("calib"))
        .unwrap();
    let mut w = SequenceWriter::create(&root.join("seq")).unwrap();
    let heat: Vec<f32> = (0..32 * 128 * 128 * 2).map(|k| (k % 977) as f32).collect();
    let scan: Vec<[f32; 4]> = (0..65536)
        .map(|i| [2.0 + (i % 100) as f32 * 0.01, 0.1, 0.2, 1.0])
        .collect();
    for n in 0..FRAMES as u64 {
        let t = 1_000_000_000 + n * 200_000_000;
        w.write_heatmap(t, &heat).unwrap();
        w.write_lidar(t, &scan).unwrap();
        w.write_pose(t, &Pose::IDENTITY).unwrap();
        w.write_imu(t, [0.0; 3], [0.0; 3]).unwrap();
    }
    w.finish().unwrap();
}

fn bench(c: &mut Criterion) {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path());
    let seq = Sequence::open(&dir.path().join("seq"), None).unwrap();
    let bytes = seq.calib.heatmap.heatmap_bytes();
    let mut g = c.benchmark_group("coloradar_read");
    g.sample_size(30)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3));
    g.throughput(Throughput::Bytes(bytes));
    let mut n = 0;
    g.bench_function("std_fs_read", |b| {
        b.iter(|| {
            n = (n + 1) % FRAMES;
            std::hint::black_box(std::fs::read(seq.heatmap_path(n)).unwrap())
        })
    });
    let mut buf = vec![0f32; seq.calib.heatmap.heatmap_len()];
    g.bench_function("reader_full", |b| {
        b.iter(|| {
            n = (n + 1) % FRAMES;
            seq.read_heatmap_into(n, 0..32, &mut buf).unwrap();
            std::hint::black_box(&buf);
        })
    });
    g.throughput(Throughput::Bytes(bytes / 2));
    let mut half = vec![0f32; buf.len() / 2];
    g.bench_function("reader_crop_8_24", |b| {
        b.iter(|| {
            n = (n + 1) % FRAMES;
            seq.read_heatmap_into(n, 8..24, &mut half).unwrap();
            std::hint::black_box(&half);
        })
    });
    g.finish();

    let text = "[graph]\nname = \"bench\"\n[[node]]\nid = \"replay\"\nplugin = \"coloradar\"\n\
                params = { sequence = \"seq\", rate = \"fast\" }\n[[node]]\nid = \"sink\"\nplugin = \"drop\"\n\
                inputs = { radar = \"replay/radar\", lidar = \"replay/lidar\", pose = \"replay/pose\", imu = \"replay/imu\" }\n\
                sync = \"exact\"\n";
    let mut reg = PluginRegistry::new();
    reg.register::<ColoradarSource>().register::<Drop4>();
    let graph = load_graph_str(text, &dir.path().join("g.toml"), &mut reg, &[]).unwrap();
    let mut g = c.benchmark_group("coloradar_source");
    g.sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(5));
    g.throughput(Throughput::Elements(FRAMES as u64));
    g.bench_function("source_graph_32_frames", |b| {
        b.iter(|| {
            let r = executor::run(&graph, StopSignal::new()).unwrap();
            assert!(r.succeeded());
        })
    });
    g.finish();
}

criterion_group!(benches, bench);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
}
