// throwaway: wall and process CPU time per inference frame
use radarflow_plugin_depth_net::inference::{FrameInference, infer_frame};
use radarflow_plugin_depth_net::network::DepthNet;
use radarflow_plugin_depth_net::normalisation::InputNorm;
use radarflow_plugin_depth_net::weights::Metadata;
fn cpu() -> f64 {
    let s = std::fs::read_to_string("/proc/self/stat").unwrap();
    let f: Vec<&str> = s.rsplit(')').next().unwrap().split_whitespace().collect();
    (f[11].parse::<f64>().unwrap() + f[12].parse::<f64>().unwrap()) / 100.0
}
fn main() {
    let (ne, na, nr) = (16, 128, 128);
    let meta = Metadata {
        norm: InputNorm {
            mean: 1.0,
            std: 0.5,
        },
        std_threshold: 1.0,
        range: (0..nr).map(|i| (i + 1) as f32 * 0.0593).collect(),
    };
    let (net, _v) = DepthNet::for_training(meta.clone(), 1).unwrap();
    let mut s = 0x2545_f491_4f6c_dd1du64;
    let heat: Vec<f32> = (0..ne * na * nr * 2)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 40) as f32 / (1u64 << 24) as f32 * 5.0
        })
        .collect();
    let mut scratch = Vec::new();
    let mut out = FrameInference::default();
    for _ in 0..3 {
        infer_frame(
            &net,
            &heat,
            (ne, na, nr),
            &meta.range,
            &mut scratch,
            &mut out,
        )
        .unwrap();
    }
    let n = 30;
    let (t0, c0) = (std::time::Instant::now(), cpu());
    let mut walls = vec![];
    for _ in 0..n {
        let t = std::time::Instant::now();
        infer_frame(
            &net,
            &heat,
            (ne, na, nr),
            &meta.range,
            &mut scratch,
            &mut out,
        )
        .unwrap();
        walls.push(t.elapsed().as_secs_f64() * 1e3);
    }
    walls.sort_by(|a, b| a.partial_cmp(b).unwrap());
    println!(
        "wall/frame mean {:.1} ms min {:.1} median {:.1}; cpu/frame {:.1} ms",
        t0.elapsed().as_secs_f64() * 1e3 / n as f64,
        walls[0],
        walls[n / 2],
        (cpu() - c0) * 1e3 / n as f64
    );
}
