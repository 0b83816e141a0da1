//! CFAR per frame on a full 32 x 128 x 128 volume (interleaved heat, as a
//! radar-volume message carries it), CA and OS modes, 1 and 2 threads.

use criterion::{Criterion, criterion_group, criterion_main};
use radarflow_plugin_cfar::{Cfar, CfarConfig, Mode};
use std::hint::black_box;

fn volume(dims: (usize, usize, usize)) -> Vec<f32> {
    // Exponential noise from a small LCG (deterministic), Doppler zero.
    let mut s: u64 = 0x2545_F491_4F6C_DD1D;
    let mut out = Vec::with_capacity(dims.0 * dims.1 * dims.2 * 2);
    for _ in 0..dims.0 * dims.1 * dims.2 {
        s = s
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        let u = ((s >> 11) as f64 + 1.0) / (1u64 << 53) as f64;
        out.push(-u.ln() as f32);
        out.push(0.0);
    }
    out
}

fn bench(c: &mut Criterion) {
    let dims = (32, 128, 128);
    let heat = volume(dims);
    let mut hits = Vec::new();
    for (name, mode) in [("ca", Mode::Ca), ("os", Mode::Os { rank: 0.75 })] {
        let config = CfarConfig {
            mode,
            ..CfarConfig::default()
        };
        for threads in [1, 2] {
            let mut cfar = Cfar::new(config.clone()).unwrap();
            c.bench_function(
                &format!("cfar {name} 32x128x128, {threads} thread(s)"),
                |b| {
                    b.iter(|| {
                        cfar.detect(black_box(&heat), 2, dims, threads, &mut hits);
                        black_box(hits.len())
                    })
                },
            );
        }
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
