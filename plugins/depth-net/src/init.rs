//! Seeded parameter initialisation, so a training run is reproducible for its
//! `--seed` (candle's own random initialisers draw from an unseeded source).
//!
//! Every 5-D tensor whose name ends in `weight` (conv and transposed-conv
//! kernels) gets He-uniform values, bound sqrt(6 / fan_in) with fan_in =
//! `shape[1] * kD * kH * kW` (PyTorch's convention for both kinds); every
//! other variable keeps its constant initial value (biases 0, batch-norm
//! scale 1, shift 0, running statistics 0 / 1). Tensors are visited in name
//! order, each with its own stream keyed by the seed and its name.

use candle_core::{Device, Result, Tensor};
use candle_nn::VarMap;
use rand_chacha::ChaCha8Rng;
use rand_core::{Rng, SeedableRng};

/// A 64-bit FNV-1a hash of a name, to key its random stream.
fn name_key(name: &str) -> u64 {
    name.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

/// Initialises the kernels of `varmap` from `seed`.
pub fn initialise(varmap: &VarMap, seed: u64) -> Result<()> {
    let data = varmap
        .data()
        .lock()
        .map_err(|_| candle_core::Error::Msg("the var map's lock was poisoned".to_string()))?;
    let mut names: Vec<&String> = data.keys().collect();
    names.sort();
    for name in names {
        let var = &data[name];
        let dims = var.dims().to_vec();
        if dims.len() != 5 || !name.ends_with("weight") {
            continue;
        }
        let fan_in: usize = dims[1..].iter().product();
        let bound = (6.0 / fan_in as f64).sqrt();
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ name_key(name));
        let n: usize = dims.iter().product();
        let values: Vec<f32> = (0..n)
            .map(|_| {
                let u = (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
                ((2.0 * u - 1.0) * bound) as f32
            })
            .collect();
        var.set(&Tensor::from_vec(values, dims, &Device::Cpu)?)?;
    }
    Ok(())
}
