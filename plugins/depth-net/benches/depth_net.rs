//! Learned depth speed on a full frame (16 elevation x 128 azimuth x 128
//! range, synthetic input): `inference`: depth-net + range classifier, ms per
//! frame; `train_step`: one Adam step on a batch of 4 azimuth crops of 32
//! columns (the `radarflow train` default), from which samples/s follow.
//! Threads: whatever candle and nn3d use (all cores; run with
//! RAYON_NUM_THREADS=2 on a bigger machine to compare with 2-thread peers).
//! Set `RADARFLOW_BENCH_DEFAULT_HEAP=1` to measure with glibc's default heap
//! (page faults on every frame's fresh buffers) instead of the binary's setting.

use candle_core::{Device, Tensor};
use criterion::{Criterion, criterion_group, criterion_main};
use radarflow_plugin_depth_net::adam::{Adam, AdamConfig};
use radarflow_plugin_depth_net::inference::{FrameInference, infer_frame};
use radarflow_plugin_depth_net::loss::loss;
use radarflow_plugin_depth_net::network::DepthNet;
use radarflow_plugin_depth_net::normalisation::InputNorm;
use radarflow_plugin_depth_net::weights::Metadata;
use std::hint::black_box;

const NE: usize = 16;
const NA: usize = 128;
const NR: usize = 128;

fn meta() -> Metadata {
    Metadata {
        norm: InputNorm {
            mean: 1.0,
            std: 0.5,
        },
        std_threshold: 1.0,
        range: (0..NR).map(|i| (i + 1) as f32 * 0.0593).collect(),
    }
}

/// A deterministic pseudo-random heat volume (synthetic).
fn heat() -> Vec<f32> {
    let mut s = 0x2545_f491_4f6c_dd1du64;
    (0..NE * NA * NR * 2)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 40) as f32 / (1u64 << 24) as f32 * 5.0
        })
        .collect()
}

fn benches(c: &mut Criterion) {
    // As the `radarflow` binary runs plugins: freed frame buffers stay in the process.
    if std::env::var_os("RADARFLOW_BENCH_DEFAULT_HEAP").is_some() {
        eprintln!("heap: glibc defaults (RADARFLOW_BENCH_DEFAULT_HEAP is set)");
    } else {
        match radarflow_core::retained_heap::retain_freed_heap_memory() {
            Ok(()) => eprintln!("heap: freed memory retained"),
            Err(e) => eprintln!("heap: left at its defaults: {e}"),
        }
    }
    let (net, varmap) = DepthNet::for_training(meta(), 1).unwrap();
    let heat = heat();
    let range = meta().range;
    let mut scratch = Vec::new();
    let mut out = FrameInference::default();
    c.bench_function("depth_net/inference_full_frame", |b| {
        b.iter(|| {
            infer_frame(
                &net,
                black_box(&heat),
                (NE, NA, NR),
                &range,
                &mut scratch,
                &mut out,
            )
            .unwrap();
            black_box(&out.depth);
        })
    });

    let dev = Device::Cpu;
    let (bsz, w) = (4, 32);
    let x = Tensor::randn(0f32, 1.0, (bsz, 1, NR, NE, w), &dev).unwrap();
    let label = Tensor::full(3.0f32, (bsz, NE, w), &dev).unwrap();
    let mask = Tensor::ones((bsz, NE, w), candle_core::DType::F32, &dev).unwrap();
    let r = Tensor::new(range.as_slice(), &dev).unwrap();
    let mut adam = Adam::new(&varmap, AdamConfig::default()).unwrap();
    c.bench_function("depth_net/train_step_4x32", |b| {
        b.iter(|| {
            let o = net.forward_t(&x, &r, true).unwrap();
            let l = loss(&o.depth, &o.class_logits, &label, &mask).unwrap();
            adam.step(&l.total.backward().unwrap()).unwrap();
        })
    });
}

criterion_group! {
    name = depth_net;
    config = Criterion::default().sample_size(10);
    targets = benches
}
criterion_main!(depth_net);
