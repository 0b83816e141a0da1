//! End to end through candle's autograd and optimiser: a tiny encoder-decoder of this crate's
//! layers (strided conv, batch norm, ReLU, transposed conv, softmax + soft-argmax) learns to map a
//! fixed volume to a fixed depth image, so the loss must fall.

use candle_core::{DType, Device, Module, Tensor};
use candle_nn::{AdamW, Optimizer, ParamsAdamW, VarBuilder, VarMap};
use radarflow_nn3d::{
    BatchNorm3d, Conv3d, Conv3dConfig, ConvTranspose3d, ConvTranspose3dConfig, soft_argmax,
    softmax_along,
};

/// `n` values in [-1, 1) from a 64-bit LCG.
fn lcg(seed: u64, n: usize) -> Vec<f32> {
    let mut s = seed.wrapping_add(0x9e37_79b9_7f4a_7c15);
    (0..n)
        .map(|_| {
            s = s
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            ((s >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
        })
        .collect()
}

#[test]
fn a_tiny_network_of_these_layers_trains() {
    let dev = Device::Cpu;
    let varmap = VarMap::new();
    let vb = VarBuilder::from_varmap(&varmap, DType::F32, &dev);
    let down = Conv3d::from_varbuilder(
        vb.pp("down"),
        1,
        4,
        [3, 3, 3],
        Conv3dConfig {
            stride: [2, 2, 2],
            padding: [1, 1, 1],
            dilation: [1, 1, 1],
        },
        false,
    )
    .unwrap();
    let bn = BatchNorm3d::new(vb.pp("bn"), 4, 1e-5, 0.1).unwrap();
    let up = ConvTranspose3d::from_varbuilder(
        vb.pp("up"),
        4,
        1,
        [3, 3, 3],
        ConvTranspose3dConfig {
            stride: [2, 2, 2],
            padding: [1, 1, 1],
            output_padding: [1, 1, 1],
            dilation: [1, 1, 1],
        },
        true,
    )
    .unwrap();
    // Deterministic weights and data (candle's CPU generator cannot be seeded), so the test
    // cannot flake: conv weights uniform in ±0.3, biases 0.
    for (name, var) in varmap.data().lock().unwrap().iter() {
        let dims = var.as_tensor().dims().to_vec();
        let n: usize = dims.iter().product();
        let values: Vec<f32> = if dims.len() == 5 {
            lcg(name.len() as u64, n).iter().map(|v| 0.3 * v).collect()
        } else if name.ends_with("bias") {
            vec![0.0; n]
        } else {
            continue;
        };
        var.set(&Tensor::from_vec(values, dims, &dev).unwrap())
            .unwrap();
    }
    // [N=2, C=1, R=8 range bins, E=4, A=8]; ranges 0.5 m per bin.
    let x = Tensor::from_vec(lcg(1, 2 * 8 * 4 * 8), (2, 1, 8, 4, 8), &dev).unwrap();
    let target = Tensor::from_vec(lcg(2, 2 * 4 * 8), (2, 4, 8), &dev)
        .unwrap()
        .affine(1.25, 1.75)
        .unwrap();
    let ranges = (Tensor::arange(0u32, 8, &dev)
        .unwrap()
        .to_dtype(DType::F32)
        .unwrap()
        * 0.5)
        .unwrap();
    let loss_of = |train: bool| {
        let h = bn
            .forward_t(&down.forward(&x).unwrap(), train)
            .unwrap()
            .relu()
            .unwrap();
        let logits = up.forward(&h).unwrap().squeeze(1).unwrap();
        let depth = soft_argmax(&softmax_along(&logits, 1).unwrap(), &ranges, 1).unwrap();
        (depth - &target)
            .unwrap()
            .sqr()
            .unwrap()
            .mean_all()
            .unwrap()
    };
    let params = ParamsAdamW {
        lr: 0.05,
        weight_decay: 0.0,
        ..Default::default()
    };
    let mut opt = AdamW::new(varmap.all_vars(), params).unwrap();
    let first = loss_of(true).to_scalar::<f32>().unwrap();
    for _ in 0..60 {
        opt.backward_step(&loss_of(true)).unwrap();
    }
    let last = loss_of(true).to_scalar::<f32>().unwrap();
    assert!(last < 0.5 * first, "loss {first} -> {last}");
    // The running statistics moved and evaluation mode runs.
    assert!(
        bn.running_mean()
            .abs()
            .unwrap()
            .sum_all()
            .unwrap()
            .to_scalar::<f32>()
            .unwrap()
            > 0.0
    );
    assert!(loss_of(false).to_scalar::<f32>().unwrap().is_finite());
}
