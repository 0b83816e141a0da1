//! A CostRegNet-like (MVSNet) 3D U-Net 8-16-32-64 built from this crate's layers, on one
//! 1x1x128x16x128 radar volume: inference (BN in eval mode) and one training step (forward with
//! batch statistics + backward), the same architecture `benches/ort_conv3d.py` gives ONNX Runtime.
//!
//! It is a benchmark of the building blocks, not the project's depth network (that lives in the
//! depth-net plugin). Weights are random (synthetic input, synthetic weights).
//!
//! `cargo bench -p radarflow-nn3d --bench unet [-- --rounds R --iters I]` prints
//! `RESULT <name> <ms>` lines.

use std::time::Instant;

use candle_core::{DType, Device, Module, Tensor};
use candle_nn::{VarBuilder, VarMap};
use radarflow_nn3d::{
    BatchNorm3d, Conv3d, Conv3dConfig, ConvTranspose3d, ConvTranspose3dConfig, residual_add,
    soft_argmax, softmax_along,
};

/// Conv 3x3x3 (padding 1, given stride) + BatchNorm3d + ReLU.
struct ConvBnRelu {
    conv: Conv3d,
    bn: BatchNorm3d,
}

impl ConvBnRelu {
    fn new(vb: VarBuilder, c_in: usize, c_out: usize, stride: usize) -> candle_core::Result<Self> {
        let cfg = Conv3dConfig {
            stride: [stride; 3],
            padding: [1; 3],
            dilation: [1; 3],
        };
        Ok(Self {
            conv: Conv3d::from_varbuilder(vb.pp("conv"), c_in, c_out, [3; 3], cfg, false)?,
            bn: BatchNorm3d::new(vb.pp("bn"), c_out, 1e-5, 0.1)?,
        })
    }

    fn forward(&self, x: &Tensor, train: bool) -> candle_core::Result<Tensor> {
        if train {
            self.bn.forward_relu_t(&self.conv.forward(x)?, true)
        } else {
            // Inference: batch norm + ReLU in the convolution's stores (ORT fuses them too).
            let (scale, shift) = self.bn.eval_affine()?;
            self.conv.forward_affine(x, &scale, &shift, true)
        }
    }
}

/// Transposed conv 3x3x3 stride 2 (doubling every axis) + BatchNorm3d + ReLU.
struct UpBnRelu {
    conv: ConvTranspose3d,
    bn: BatchNorm3d,
}

impl UpBnRelu {
    fn new(vb: VarBuilder, c_in: usize, c_out: usize) -> candle_core::Result<Self> {
        let cfg = ConvTranspose3dConfig {
            stride: [2; 3],
            padding: [1; 3],
            output_padding: [1; 3],
            dilation: [1; 3],
        };
        Ok(Self {
            conv: ConvTranspose3d::from_varbuilder(vb.pp("conv"), c_in, c_out, [3; 3], cfg, false)?,
            bn: BatchNorm3d::new(vb.pp("bn"), c_out, 1e-5, 0.1)?,
        })
    }

    fn forward(&self, x: &Tensor, train: bool) -> candle_core::Result<Tensor> {
        if train {
            self.bn.forward_relu_t(&self.conv.forward(x)?, true)
        } else {
            // Inference: batch norm + ReLU in the convolution's stores (ORT fuses them too).
            let (scale, shift) = self.bn.eval_affine()?;
            self.conv.forward_affine(x, &scale, &shift, true)
        }
    }
}

/// MVSNet's cost regularisation network with a 1-channel input.
struct CostRegNet {
    down: [ConvBnRelu; 7],
    up: [UpBnRelu; 3],
    prob: Conv3d,
    ranges: Tensor,
}

impl CostRegNet {
    fn new(vb: VarBuilder, bins: usize) -> candle_core::Result<Self> {
        let spec = [
            (1, 8, 1),
            (8, 16, 2),
            (16, 16, 1),
            (16, 32, 2),
            (32, 32, 1),
            (32, 64, 2),
            (64, 64, 1),
        ];
        let mut down = Vec::new();
        for (i, (c_in, c_out, s)) in spec.into_iter().enumerate() {
            down.push(ConvBnRelu::new(vb.pp(format!("conv{i}")), c_in, c_out, s)?);
        }
        let up = [
            UpBnRelu::new(vb.pp("conv7"), 64, 32)?,
            UpBnRelu::new(vb.pp("conv9"), 32, 16)?,
            UpBnRelu::new(vb.pp("conv11"), 16, 8)?,
        ];
        let prob = Conv3d::from_varbuilder(
            vb.pp("prob"),
            8,
            1,
            [3; 3],
            Conv3dConfig {
                padding: [1; 3],
                ..Default::default()
            },
            true,
        )?;
        let ranges =
            (Tensor::arange(0u32, bins as u32, vb.device())?.to_dtype(DType::F32)? * 0.059)?;
        let down = down
            .try_into()
            .map_err(|_| candle_core::Error::Msg("seven down blocks".into()))?;
        Ok(Self {
            down,
            up,
            prob,
            ranges,
        })
    }

    /// Returns (probability volume [N, R, E, A], depth [N, E, A]).
    fn forward(&self, x: &Tensor, train: bool) -> candle_core::Result<(Tensor, Tensor)> {
        let c0 = self.down[0].forward(x, train)?;
        let c2 = self.down[2].forward(&self.down[1].forward(&c0, train)?, train)?;
        let c4 = self.down[4].forward(&self.down[3].forward(&c2, train)?, train)?;
        let c6 = self.down[6].forward(&self.down[5].forward(&c4, train)?, train)?;
        let x = residual_add(&c4, &self.up[0].forward(&c6, train)?)?;
        let x = residual_add(&c2, &self.up[1].forward(&x, train)?)?;
        let x = residual_add(&c0, &self.up[2].forward(&x, train)?)?;
        let logits = if train {
            self.prob.forward(&x)?
        } else {
            self.prob.forward_eval(&x)?
        }
        .squeeze(1)?;
        let prob = softmax_along(&logits, 1)?;
        let depth = soft_argmax(&prob, &self.ranges, 1)?;
        Ok((prob, depth))
    }
}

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
    let varmap = VarMap::new();
    let net = CostRegNet::new(VarBuilder::from_varmap(&varmap, DType::F32, &dev), 128)?;
    let x = Tensor::randn(0f32, 1.0, (1, 1, 128, 16, 128), &dev)?;
    let target = Tensor::rand(0f32, 7.5, (1, 16, 128), &dev)?;
    let prob_weight = varmap
        .data()
        .lock()
        .map_err(|_| candle_core::Error::Msg("var map lock poisoned".into()))?["prob.weight"]
        .clone();
    for _ in 0..rounds {
        let infer = median_ms(iters, || {
            let (_, depth) = net.forward(&x, false).expect("u-net inference");
            assert_eq!(depth.dims(), &[1, 16, 128]);
        });
        println!("RESULT nn3d_unet_inference {infer:.3}");
        let step = median_ms(iters.div_ceil(3), || {
            let (_, depth) = net.forward(&x, true).expect("u-net training forward");
            let loss = (depth - &target)
                .expect("loss")
                .sqr()
                .expect("loss")
                .mean_all()
                .expect("loss");
            let grads = loss.backward().expect("u-net backward");
            assert!(grads.get(prob_weight.as_tensor()).is_some());
        });
        println!("RESULT nn3d_unet_train_step {step:.3}");
    }
    Ok(())
}
