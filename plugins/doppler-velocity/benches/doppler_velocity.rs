//! Microseconds per frame for a 16 x 128 depth image over a 16 x 128 x 128
//! radar volume (synthetic: a static scene at 1-7 m seen from a sensor at
//! (0.2, 1.2, 0.05) m/s, Doppler quantised to the 0.2247 m/s bins, 20% of
//! the pixels on movers): measurement extraction, then the `lsq` and
//! `robust` fits, and a whole frame (extraction + fit) for each mode.

use criterion::{Criterion, criterion_group, criterion_main};
use radarflow_core::message::{
    Message, MessageHeader, MessageLayout, OutputMessage, PooledBuffer, PortSchema, Storage,
};
use radarflow_kinds::{DepthImage, RadarVolume};
use radarflow_plugin_doppler_velocity::measurement::extract;
use radarflow_plugin_doppler_velocity::{
    DopplerConvention, EstimatorConfig, Mode, VelocityEstimator,
};
use std::hint::black_box;
use std::sync::Arc;

const NE: usize = 16;
const NA: usize = 128;
const NR: usize = 128;

fn message(schema: &PortSchema, fill: impl FnOnce(&mut OutputMessage)) -> Message {
    let layout = Arc::new(MessageLayout::for_schema(schema).unwrap());
    let mut out = OutputMessage::new(
        MessageHeader::default(),
        layout.clone(),
        Storage::Pooled(PooledBuffer::unpooled(layout.total_bytes())),
    );
    fill(&mut out);
    out.freeze()
}

fn inputs() -> (Message, Message) {
    let c = radarflow_kinds::coloradar::Calibration::mmwcas_default();
    let az: Vec<f32> = c.heatmap.azimuth_bins.iter().map(|&x| x as f32).collect();
    let el: Vec<f32> = c.heatmap.elevation_bins[8..24]
        .iter()
        .map(|&x| x as f32)
        .collect();
    let rw = c.heatmap.range_bin_width as f32;
    let rg: Vec<f32> = (0..NR).map(|i| (i + 1) as f32 * rw).collect();
    let v = [0.2f32, 1.2, 0.05];
    let res = 0.2247f32;
    let mut depth = vec![0.0f32; NE * NA];
    let mut heat = vec![0.0f32; NE * NA * NR * 2];
    for e in 0..NE {
        for a in 0..NA {
            let r = 1.0 + 6.0 * (((e * 37 + a * 11) % 97) as f32 / 97.0);
            depth[e * NA + a] = r;
            let u = [
                el[e].cos() * az[a].cos(),
                el[e].cos() * az[a].sin(),
                el[e].sin(),
            ];
            let mover = a % 5 == 0;
            let rr = -(u[0] * v[0] + u[1] * v[1] + u[2] * v[2]) + if mover { 0.9 } else { 0.0 };
            let bin = (r / rw).round() as usize - 1;
            heat[((e * NA + a) * NR + bin) * 2 + 1] = (rr / res).round() * res;
        }
    }
    let radar = message(&RadarVolume::schema(Some(NE), Some(NA), Some(NR)), |o| {
        o.tensor_mut::<f32>("heat")
            .unwrap()
            .data_mut()
            .copy_from_slice(&heat);
        o.tensor_mut::<f32>("azimuth")
            .unwrap()
            .data_mut()
            .copy_from_slice(&az);
        o.tensor_mut::<f32>("elevation")
            .unwrap()
            .data_mut()
            .copy_from_slice(&el);
        o.tensor_mut::<f32>("range")
            .unwrap()
            .data_mut()
            .copy_from_slice(&rg);
    });
    let img = message(&DepthImage::schema(Some(NE), Some(NA)), |o| {
        o.tensor_mut::<f32>("depth")
            .unwrap()
            .data_mut()
            .copy_from_slice(&depth);
        o.tensor_mut::<u8>("valid").unwrap().data_mut().fill(1);
        o.tensor_mut::<f32>("azimuth")
            .unwrap()
            .data_mut()
            .copy_from_slice(&az);
        o.tensor_mut::<f32>("elevation")
            .unwrap()
            .data_mut()
            .copy_from_slice(&el);
    });
    (radar, img)
}

fn bench(c: &mut Criterion) {
    let (radar, img) = inputs();
    let vol = RadarVolume::view(&radar).unwrap();
    let depth = DepthImage::view(&img).unwrap();
    let conv = DopplerConvention::default();
    let mut meas = Vec::new();
    extract(&vol, &depth, conv, &mut meas).unwrap();
    assert_eq!(meas.len(), NE * NA);
    let mut g = c.benchmark_group("doppler_velocity_16x128");
    g.bench_function("extract", |b| {
        b.iter(|| extract(&vol, &depth, conv, &mut meas).unwrap())
    });
    for (name, mode) in [("lsq", Mode::LeastSquares), ("robust", Mode::Robust)] {
        let mut est = VelocityEstimator::new(EstimatorConfig {
            mode,
            ..EstimatorConfig::default()
        })
        .unwrap();
        g.bench_function(format!("fit_{name}"), |b| {
            b.iter(|| black_box(est.estimate(black_box(&meas), 7)))
        });
        g.bench_function(format!("frame_{name}"), |b| {
            b.iter(|| {
                extract(&vol, &depth, conv, &mut meas).unwrap();
                black_box(est.estimate(&meas, 7))
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
