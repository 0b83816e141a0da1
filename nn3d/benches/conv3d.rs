//! The conv3d layer benchmark of issue 6: 1x8x128x16x128 -> 8 channels, 3x3x3, padding 1
//! (0.906 GFLOP), forward and backward, against candle's conv2d on the same work.
//!
//! Equivalent 2D problem: a 3x3x3 convolution is, per output depth slice, a 3x3 2D convolution over
//! the 3 neighbouring input depth slices stacked as channels. So candle's conv2d gets a batch of
//! 128 depth slices, each with 8 * 3 = 24 input channels, 16x128 pixels, 3x3 kernel, padding 1,
//! 8 output channels: 2 * 128 * 8 * 24 * 9 * 16 * 128 FLOPs, exactly the 3D layer's. (Building
//! that stacked input costs extra and is not timed: the figure is candle's conv2d kernel alone.)
//!
//! With `RADARFLOW_NN3D_KERNELS=avx2` or `=gemm` the fallback kernels are timed instead (rows
//! tagged `_avx2` / `_gemm`; candle's conv2d is then skipped).
//!
//! `cargo bench -p radarflow-nn3d --bench conv3d [-- --rounds R --iters I]` prints one
//! `RESULT <name> <ms> <GFLOP/s>` line per case and round (median of I runs), which
//! `benches/ort_conv3d.py` reads when it runs this binary side by side with ONNX Runtime.

use std::time::Instant;

use candle_core::{DType, Device, Tensor, Var};
use radarflow_nn3d::{
    Conv3dConfig, ConvGeometry, KERNEL_CAP_ENV, backward_input_kernel, backward_weight_kernel,
    conv3d, forward_kernel,
};

/// Median wall time of `iters` calls of `f`, in milliseconds, after one warm-up call.
fn median_ms(iters: usize, mut f: impl FnMut()) -> f64 {
    f();
    let mut times: Vec<f64> = (0..iters)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    times.sort_by(f64::total_cmp);
    times[times.len() / 2]
}

fn arg(args: &[String], name: &str, default: usize) -> usize {
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn main() -> candle_core::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let rounds = arg(&args, "--rounds", 1);
    let iters = arg(&args, "--iters", 15);
    let dev = Device::Cpu;
    let cfg = Conv3dConfig {
        padding: [1; 3],
        ..Default::default()
    };
    let x = Var::randn(0f32, 1.0, (1, 8, 128, 16, 128), &dev)?;
    let w = Var::randn(0f32, 0.1, (8, 8, 3, 3, 3), &dev)?;
    let geometry = ConvGeometry::for_conv(x.dims(), w.dims(), &cfg)?;
    let gflop = geometry.flops() as f64 * 1e-9;
    let x2 = Tensor::randn(0f32, 1.0, (128, 24, 16, 128), &dev)?;
    let w2 = Tensor::randn(0f32, 0.1, (8, 24, 3, 3), &dev)?;
    let y = conv3d(x.as_tensor(), w.as_tensor(), &cfg)?;
    // Rows are tagged with the kernel family when RADARFLOW_NN3D_KERNELS caps it.
    let tag = match std::env::var(KERNEL_CAP_ENV) {
        Ok(cap) if cap == "gemm" || cap == "avx2" => format!("_{cap}"),
        _ => String::new(),
    };
    println!(
        "# conv3d 1x8x128x16x128 -> 8, k3 p1: {gflop:.3} GFLOP; rayon threads {}; kernels {:?} / {:?} / {:?}",
        rayon::current_num_threads(),
        forward_kernel(&geometry),
        backward_input_kernel(&geometry),
        backward_weight_kernel(&geometry),
    );
    for round in 0..rounds {
        let fwd = median_ms(iters, || {
            let y = conv3d(x.as_tensor(), w.as_tensor(), &cfg).expect("conv3d forward");
            assert_eq!(y.dims()[1], 8);
        });
        println!(
            "RESULT nn3d_conv3d_forward{tag} {fwd:.3} {:.1}",
            gflop / fwd * 1e3
        );
        // Backward of y (seeded with ones): the input and weight gradients, 2x the forward FLOPs.
        let bwd = median_ms(iters, || {
            let grads = y.backward().expect("conv3d backward");
            assert!(grads.get(&w).is_some());
        });
        println!(
            "RESULT nn3d_conv3d_backward{tag} {bwd:.3} {:.1}",
            2.0 * gflop / bwd * 1e3
        );
        if !tag.is_empty() {
            continue;
        }
        let c2 = median_ms(iters, || {
            let y = x2.conv2d(&w2, 1, 1, 1, 1).expect("candle conv2d");
            assert_eq!(y.dtype(), DType::F32);
        });
        println!(
            "RESULT candle_conv2d_equivalent {c2:.3} {:.1}",
            gflop / c2 * 1e3
        );
        eprintln!("# round {} of {rounds} done", round + 1);
    }
    Ok(())
}
