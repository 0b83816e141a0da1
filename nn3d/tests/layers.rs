//! The layers: a finite-difference check of Conv3d and ConvTranspose3d gradients, and BatchNorm3d's
//! training and evaluation behaviour.

use candle_core::{DType, Device, Module, Tensor, Var};
use candle_nn::{VarBuilder, VarMap};
use radarflow_nn3d::{BatchNorm3d, Conv3d, Conv3dConfig, ConvTranspose3d, ConvTranspose3dConfig};

fn lcg_tensor(seed: u64, shape: &[usize]) -> Vec<f32> {
    let n: usize = shape.iter().product();
    let mut s = seed;
    (0..n)
        .map(|_| {
            s = s
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            ((s >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
        })
        .collect()
}

/// loss = sum(layer(x) * r), accumulated in f64 so finite differences see little rounding.
fn loss(layer: &dyn Module, x: &Tensor, r: &Tensor) -> f64 {
    layer
        .forward(x)
        .unwrap()
        .to_dtype(DType::F64)
        .unwrap()
        .mul(r)
        .unwrap()
        .sum_all()
        .unwrap()
        .to_scalar::<f64>()
        .unwrap()
}

/// Central differences of `loss` with respect to a few entries of `var`, against `analytic`.
fn check_entries(var: &Var, analytic: &Tensor, eval: &dyn Fn() -> f64, what: &str) {
    let base = var
        .as_tensor()
        .flatten_all()
        .unwrap()
        .to_vec1::<f32>()
        .unwrap();
    let grad = analytic.flatten_all().unwrap().to_vec1::<f32>().unwrap();
    let shape = var.as_tensor().shape().clone();
    let eps = 1e-2f32;
    let stride = (base.len() / 7).max(1);
    for i in (0..base.len()).step_by(stride) {
        let mut v = base.clone();
        v[i] = base[i] + eps;
        var.set(&Tensor::from_vec(v.clone(), &shape, &Device::Cpu).unwrap())
            .unwrap();
        let plus = eval();
        v[i] = base[i] - eps;
        var.set(&Tensor::from_vec(v, &shape, &Device::Cpu).unwrap())
            .unwrap();
        let minus = eval();
        let numeric = (plus - minus) / (2.0 * eps as f64);
        assert!(
            (numeric - grad[i] as f64).abs() <= 2e-3 * (1.0 + numeric.abs()),
            "{what}[{i}]: finite difference {numeric} vs autograd {}",
            grad[i]
        );
    }
    var.set(&Tensor::from_vec(base, &shape, &Device::Cpu).unwrap())
        .unwrap();
}

#[test]
fn conv3d_layer_gradients_match_finite_differences() {
    let dev = Device::Cpu;
    let varmap = VarMap::new();
    let vb = VarBuilder::from_varmap(&varmap, DType::F32, &dev);
    let cfg = Conv3dConfig {
        stride: [2, 1, 1],
        padding: [1, 0, 1],
        dilation: [1, 1, 2],
    };
    let layer = Conv3d::from_varbuilder(vb.pp("conv"), 2, 3, [3, 2, 3], cfg, true).unwrap();
    let x = Var::from_vec(lcg_tensor(1, &[1, 2, 5, 4, 6]), (1, 2, 5, 4, 6), &dev).unwrap();
    let out_shape = layer.forward(x.as_tensor()).unwrap().shape().clone();
    assert_eq!(out_shape.dims(), &[1, 3, 3, 3, 4]);
    let r = Tensor::from_vec(lcg_tensor(2, out_shape.dims()), &out_shape, &dev)
        .unwrap()
        .to_dtype(DType::F64)
        .unwrap();
    let grads = layer
        .forward(x.as_tensor())
        .unwrap()
        .to_dtype(DType::F64)
        .unwrap()
        .mul(&r)
        .unwrap()
        .sum_all()
        .unwrap()
        .backward()
        .unwrap();
    let vars = varmap.data().lock().unwrap().clone();
    let (w, b) = (&vars["conv.weight"], &vars["conv.bias"]);
    let eval = || loss(&layer, x.as_tensor(), &r);
    check_entries(&x, grads.get(&x).unwrap(), &eval, "dx");
    check_entries(w, grads.get(w).unwrap(), &eval, "dw");
    check_entries(b, grads.get(b).unwrap(), &eval, "db");
}

#[test]
fn conv_transpose3d_layer_gradients_match_finite_differences() {
    let dev = Device::Cpu;
    let varmap = VarMap::new();
    let vb = VarBuilder::from_varmap(&varmap, DType::F32, &dev);
    let cfg = ConvTranspose3dConfig {
        stride: [2, 1, 2],
        padding: [1, 0, 0],
        output_padding: [1, 0, 0],
        dilation: [1, 1, 1],
    };
    let layer = ConvTranspose3d::from_varbuilder(vb.pp("up"), 3, 2, [3, 2, 2], cfg, true).unwrap();
    let x = Var::from_vec(lcg_tensor(3, &[1, 3, 3, 2, 3]), (1, 3, 3, 2, 3), &dev).unwrap();
    let out_shape = layer.forward(x.as_tensor()).unwrap().shape().clone();
    // (3-1)*2 - 2 + 2 + 1 + 1 = 6; (2-1) + 1 + 1 = 3; (3-1)*2 + 1 + 1 = 6
    assert_eq!(out_shape.dims(), &[1, 2, 6, 3, 6]);
    let r = Tensor::from_vec(lcg_tensor(4, out_shape.dims()), &out_shape, &dev)
        .unwrap()
        .to_dtype(DType::F64)
        .unwrap();
    let grads = layer
        .forward(x.as_tensor())
        .unwrap()
        .to_dtype(DType::F64)
        .unwrap()
        .mul(&r)
        .unwrap()
        .sum_all()
        .unwrap()
        .backward()
        .unwrap();
    let vars = varmap.data().lock().unwrap().clone();
    let (w, b) = (&vars["up.weight"], &vars["up.bias"]);
    assert_eq!(w.as_tensor().dims(), &[3, 2, 3, 2, 2]);
    let eval = || loss(&layer, x.as_tensor(), &r);
    check_entries(&x, grads.get(&x).unwrap(), &eval, "dx");
    check_entries(w, grads.get(w).unwrap(), &eval, "dw");
    check_entries(b, grads.get(b).unwrap(), &eval, "db");
}

/// Per-channel mean and biased variance of a [N, C, D, H, W] tensor.
fn channel_stats(t: &Tensor) -> Vec<(f64, f64)> {
    let c = t.dim(1).unwrap();
    (0..c)
        .map(|ch| {
            let v = t
                .narrow(1, ch, 1)
                .unwrap()
                .flatten_all()
                .unwrap()
                .to_vec1::<f32>()
                .unwrap();
            let n = v.len() as f64;
            let mean = v.iter().map(|&x| x as f64).sum::<f64>() / n;
            let var = v.iter().map(|&x| (x as f64 - mean).powi(2)).sum::<f64>() / n;
            (mean, var)
        })
        .collect()
}

#[test]
fn batch_norm3d_training_normalises_and_updates_running_stats() {
    let dev = Device::Cpu;
    let varmap = VarMap::new();
    let vb = VarBuilder::from_varmap(&varmap, DType::F32, &dev);
    let bn = BatchNorm3d::new(vb.pp("bn"), 2, 1e-5, 0.1).unwrap();
    // Channel 0 around 3 with spread 2, channel 1 around -1 with spread 0.5.
    let raw = lcg_tensor(9, &[2, 2, 3, 4, 5]);
    let x = Tensor::from_vec(raw, (2, 2, 3, 4, 5), &dev).unwrap();
    let scale = Tensor::new(&[2.0f32, 0.5], &dev)
        .unwrap()
        .reshape((1, 2, 1, 1, 1))
        .unwrap();
    let shift = Tensor::new(&[3.0f32, -1.0], &dev)
        .unwrap()
        .reshape((1, 2, 1, 1, 1))
        .unwrap();
    let x = x
        .broadcast_mul(&scale)
        .unwrap()
        .broadcast_add(&shift)
        .unwrap();
    let stats = channel_stats(&x);

    let y = bn.forward_t(&x, true).unwrap();
    for (mean, var) in channel_stats(&y) {
        assert!(mean.abs() < 1e-5, "normalised mean {mean}");
        assert!((var - 1.0).abs() < 1e-3, "normalised variance {var}");
    }
    let n = 2.0 * 3.0 * 4.0 * 5.0;
    let rm = bn.running_mean().to_vec1::<f32>().unwrap();
    let rv = bn.running_var().to_vec1::<f32>().unwrap();
    for ch in 0..2 {
        let (mean, var) = stats[ch];
        assert!(
            (rm[ch] as f64 - 0.1 * mean).abs() < 1e-5,
            "running mean {rm:?}"
        );
        let want_var = 0.9 + 0.1 * var * n / (n - 1.0);
        assert!(
            (rv[ch] as f64 - want_var).abs() < 1e-5,
            "running var {rv:?}"
        );
    }
    // The running statistics are the VarMap's, so they are saved with the weights.
    let saved = varmap.data().lock().unwrap()["bn.running_mean"]
        .as_tensor()
        .to_vec1::<f32>()
        .unwrap();
    assert_eq!(saved, rm);

    // Evaluation uses the running statistics: (x - rm) / sqrt(rv + eps).
    let e = bn.forward_t(&x, false).unwrap();
    let xv = x.flatten_all().unwrap().to_vec1::<f32>().unwrap();
    let ev = e.flatten_all().unwrap().to_vec1::<f32>().unwrap();
    let per_channel = 3 * 4 * 5;
    for (i, (xi, ei)) in xv.iter().zip(&ev).enumerate() {
        let ch = (i / per_channel) % 2;
        let want = (xi - rm[ch]) / (rv[ch] + 1e-5).sqrt();
        assert!((ei - want).abs() < 1e-5, "eval output {ei} vs {want}");
    }
    // Evaluation leaves the running statistics alone.
    assert_eq!(bn.running_mean().to_vec1::<f32>().unwrap(), rm);
}

#[test]
fn batch_norm3d_trains_its_affine_parameters() {
    let dev = Device::Cpu;
    let varmap = VarMap::new();
    let vb = VarBuilder::from_varmap(&varmap, DType::F32, &dev);
    let bn = BatchNorm3d::new(vb.pp("bn"), 3, 1e-5, 0.1).unwrap();
    let x = Tensor::from_vec(lcg_tensor(5, &[1, 3, 2, 2, 4]), (1, 3, 2, 2, 4), &dev).unwrap();
    let target = Tensor::from_vec(lcg_tensor(6, &[1, 3, 2, 2, 4]), (1, 3, 2, 2, 4), &dev).unwrap();
    let grads = (bn.forward_t(&x, true).unwrap() - &target)
        .unwrap()
        .sqr()
        .unwrap()
        .sum_all()
        .unwrap()
        .backward()
        .unwrap();
    let vars = varmap.data().lock().unwrap().clone();
    assert!(grads.get(vars["bn.weight"].as_tensor()).is_some());
    assert!(grads.get(vars["bn.bias"].as_tensor()).is_some());
    assert!(grads.get(vars["bn.running_mean"].as_tensor()).is_none());
}

#[test]
fn batch_norm3d_rejects_bad_input_and_parameters() {
    let dev = Device::Cpu;
    let varmap = VarMap::new();
    let vb = VarBuilder::from_varmap(&varmap, DType::F32, &dev);
    assert!(BatchNorm3d::new(vb.pp("a"), 2, -1.0, 0.1).is_err());
    assert!(BatchNorm3d::new(vb.pp("b"), 2, 1e-5, 1.5).is_err());
    let bn = BatchNorm3d::new(vb.pp("c"), 2, 1e-5, 0.1).unwrap();
    let wrong_channels = Tensor::zeros((1, 3, 2, 2, 2), DType::F32, &dev).unwrap();
    assert!(bn.forward_t(&wrong_channels, false).is_err());
    let single = Tensor::zeros((1, 2, 1, 1, 1), DType::F32, &dev).unwrap();
    assert!(bn.forward_t(&single, true).is_err());
}

#[test]
fn batch_norm3d_training_gradients_match_finite_differences() {
    let dev = Device::Cpu;
    let varmap = VarMap::new();
    let vb = VarBuilder::from_varmap(&varmap, DType::F32, &dev);
    let bn = BatchNorm3d::new(vb.pp("bn"), 2, 1e-5, 0.1).unwrap();
    let x = Var::from_vec(lcg_tensor(11, &[2, 2, 2, 3, 3]), (2, 2, 2, 3, 3), &dev).unwrap();
    let r = Tensor::from_vec(lcg_tensor(12, &[2, 2, 2, 3, 3]), (2, 2, 2, 3, 3), &dev)
        .unwrap()
        .to_dtype(DType::F64)
        .unwrap();
    let loss_of = |x: &Tensor| {
        bn.forward_t(x, true)
            .unwrap()
            .to_dtype(DType::F64)
            .unwrap()
            .mul(&r)
            .unwrap()
            .sum_all()
            .unwrap()
    };
    let grads = loss_of(x.as_tensor()).backward().unwrap();
    let eval = || loss_of(x.as_tensor()).to_scalar::<f64>().unwrap();
    check_entries(
        &x,
        grads.get(&x).unwrap(),
        &eval,
        "dx through batch statistics",
    );
    let vars = varmap.data().lock().unwrap().clone();
    let w = &vars["bn.weight"];
    check_entries(w, grads.get(w).unwrap(), &eval, "d gamma");
}

#[test]
fn batch_norm3d_fused_relu_equals_relu_of_the_output() {
    let dev = Device::Cpu;
    let varmap = VarMap::new();
    let bn = BatchNorm3d::new(
        VarBuilder::from_varmap(&varmap, DType::F32, &dev),
        2,
        1e-5,
        0.0,
    )
    .unwrap();
    let x = Tensor::from_vec(lcg_tensor(21, &[1, 2, 2, 3, 4]), (1, 2, 2, 3, 4), &dev).unwrap();
    for train in [true, false] {
        let fused = bn.forward_relu_t(&x, train).unwrap();
        let plain = bn.forward_t(&x, train).unwrap().relu().unwrap();
        let d = (fused - plain).unwrap().abs().unwrap().max_all().unwrap();
        assert!(d.to_scalar::<f32>().unwrap() < 1e-6, "train = {train}");
    }
}
