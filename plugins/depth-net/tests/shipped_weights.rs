//! The shipped weights load (compiled in) and, on a fixed generated frame
//! (simulated office, seed 99, frame 3: a scene and seed not trained on;
//! synthetic), give outputs in the range recorded when they were trained.

use radarflow_plugin_depth_net::inference::{FrameInference, infer_frame};
use radarflow_plugin_depth_net::network::DepthNet;
use radarflow_plugin_depth_net::weights::WeightsSource;
use radarflow_plugin_sim::{SceneKind, SimOptions, Simulator};

/// Recorded with the shipped weights: mean soft-argmax depth over the frame
/// (m) and the fraction of directions the head calls in range (> 0.4).
const RECORDED_MEAN_DEPTH: f32 = 3.3181;
const RECORDED_IN_RANGE: f32 = 0.6304;

#[test]
fn the_shipped_weights_give_the_recorded_outputs_on_a_fixed_frame() {
    let net = DepthNet::load(&WeightsSource::Builtin).unwrap();
    let sim = Simulator::new(SceneKind::Office, 99, &SimOptions::default()).unwrap();
    let (ne, na, nr) = (16, 128, 128);
    let mut heat = vec![0f32; ne * na * nr * 2];
    sim.radar_frame(3, 8..24, 2, &mut heat);
    let range: Vec<f32> = sim
        .calib
        .heatmap
        .ranges()
        .iter()
        .map(|&r| r as f32)
        .collect();
    assert_eq!(range, net.meta.range, "trained on these range bins");

    let mut out = FrameInference::default();
    infer_frame(&net, &heat, (ne, na, nr), &range, &mut Vec::new(), &mut out).unwrap();
    assert_eq!(out.prob.len(), nr * ne * na);
    // P sums to 1 along range for every direction.
    for p in 0..ne * na {
        let s: f32 = (0..nr).map(|r| out.prob[r * ne * na + p]).sum();
        assert!((s - 1.0).abs() < 1e-3, "pixel {p}: {s}");
    }
    // Soft-argmax depths lie between the first and last bin centre.
    let (lo, hi) = (range[0], range[nr - 1]);
    assert!(out.depth.iter().all(|&d| d >= lo - 1e-3 && d <= hi + 1e-3));
    let mean = out.depth.iter().sum::<f32>() / out.depth.len() as f32;
    let in_range =
        out.in_range.iter().filter(|&&p| p > 0.4).count() as f32 / out.in_range.len() as f32;
    println!("mean depth {mean:.4} m, in range {in_range:.4}");
    assert!(
        (mean - RECORDED_MEAN_DEPTH).abs() < 0.05,
        "mean depth {mean}"
    );
    assert!(
        (in_range - RECORDED_IN_RANGE).abs() < 0.02,
        "in range {in_range}"
    );
}
