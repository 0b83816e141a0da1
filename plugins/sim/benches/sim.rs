//! Simulator throughput: the heat-volume synthesis of one frame (scatterer
//! sampling, snapshot, beamforming, Doppler collapse) on one and two
//! threads, and one LiDAR scan.
//!
//! `cargo bench -p radarflow-plugin-sim --bench sim`

use criterion::{Criterion, criterion_group, criterion_main};
use radarflow_kinds::coloradar::Calibration;
use radarflow_plugin_sim::lidar::LidarModel;
use radarflow_plugin_sim::math::{Stream, rng_for};
use radarflow_plugin_sim::radar::{RadarModel, RadarSim};
use radarflow_plugin_sim::scene::{Scene, SceneKind};
use radarflow_plugin_sim::trajectory::Trajectory;
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let scene = Scene::generate(SceneKind::Hallway, 1);
    let traj = Trajectory::new(&scene, 1);
    let sim = RadarSim::new(&Calibration::mmwcas_default(), RadarModel::default()).unwrap();
    let pose = traj.pose(20.0);
    let v = pose.inverse().rotate(traj.velocity(20.0));
    let mut out = vec![0f32; 32 * 128 * 128 * 2];
    let mut g = c.benchmark_group("sim");
    g.sample_size(10);
    let echoes = sim.echoes(&scene, &pose, v, &mut rng_for(1, Stream::Radar, 0));
    eprintln!("hallway frame: {} echoes", echoes.len());
    g.bench_function("radar_scatterers_hallway", |b| {
        b.iter(|| {
            black_box(
                sim.echoes(&scene, &pose, v, &mut rng_for(1, Stream::Radar, 0))
                    .len(),
            )
        })
    });
    g.bench_function("radar_render_1_thread", |b| {
        b.iter(|| sim.render(black_box(&echoes), 1, 0, 0..32, 1, &mut out))
    });
    for threads in [1, 2] {
        g.bench_function(format!("radar_frame_{threads}_threads"), |b| {
            b.iter(|| sim.frame(&scene, &pose, v, 1, 0, 0..32, threads, &mut out))
        });
    }
    let lidar = LidarModel::default();
    g.bench_function("lidar_scan_hallway", |b| {
        b.iter(|| {
            black_box(
                lidar
                    .scan(&scene, &pose, &mut rng_for(1, Stream::Lidar, 0))
                    .len(),
            )
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
