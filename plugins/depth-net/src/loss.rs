//! The training loss (thesis eq. 4.2): binary cross-entropy of the in-range
//! mask plus the Huber cost of the depth error on the in-range pixels.
//!
//! The thesis writes the Huber term as a sum over in-range pixels; here it is
//! the mean over them (and the BCE the mean over all pixels), so the two
//! terms stay on comparable scales whatever the batch and crop size.

use candle_core::{Result, Tensor};

/// Huber threshold, metres: quadratic below, linear (robust to a LiDAR
/// return the radar cannot see, thesis §4.3.5) above.
pub const HUBER_DELTA: f64 = 0.5;

/// The two terms and their sum, as scalars.
pub struct LossTerms {
    /// BCE(mask) + Huber(depth), differentiable.
    pub total: Tensor,
    /// The mask term.
    pub bce: Tensor,
    /// The depth term.
    pub huber: Tensor,
}

/// Elementwise Huber cost of `err` with threshold `delta`:
/// `0.5 e^2` for `|e| <= delta`, `delta (|e| - 0.5 delta)` beyond.
pub fn huber(err: &Tensor, delta: f64) -> Result<Tensor> {
    let a = err.abs()?;
    let q = a.clamp(0.0, delta)?;
    // 0.5 q^2 + delta (a - q): both branches in one expression.
    (q.sqr()? * 0.5)? + ((a - q)? * delta)?
}

/// The loss of a batch. `depth` `[N, E, A]` (predicted), `class_logits`
/// `[N, 2, E, A]`, `label` `[N, E, A]` (LiDAR depth), `mask` `[N, E, A]`
/// (1 in range, 0 not; f32).
pub fn loss(
    depth: &Tensor,
    class_logits: &Tensor,
    label: &Tensor,
    mask: &Tensor,
) -> Result<LossTerms> {
    let logp = candle_nn::ops::log_softmax(class_logits, 1)?;
    let lp_out = logp.narrow(1, 0, 1)?.squeeze(1)?;
    let lp_in = logp.narrow(1, 1, 1)?.squeeze(1)?;
    let one_minus = (1.0 - mask)?;
    let bce = ((mask * lp_in)? + (one_minus * lp_out)?)?
        .mean_all()?
        .neg()?;
    let cost = (huber(&(depth - label)?, HUBER_DELTA)? * mask)?;
    let n_in = mask.sum_all()?.maximum(1.0)?;
    let huber = cost.sum_all()?.div(&n_in)?;
    let total = (&bce + &huber)?;
    Ok(LossTerms { total, bce, huber })
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    fn scalar(t: &Tensor) -> f32 {
        t.to_scalar::<f32>().unwrap()
    }

    #[test]
    fn huber_is_quadratic_then_linear() {
        let e = Tensor::new(&[0.05f32, -0.05, 0.3, -1.1], &Device::Cpu).unwrap();
        let h = huber(&e, 0.1).unwrap().to_vec1::<f32>().unwrap();
        let want = [0.00125, 0.00125, 0.1 * (0.3 - 0.05), 0.1 * (1.1 - 0.05)];
        for (g, w) in h.iter().zip(want) {
            assert!((g - w).abs() < 1e-6, "{h:?}");
        }
    }

    #[test]
    fn the_loss_counts_depth_only_where_in_range() {
        let dev = Device::Cpu;
        // One image of 1 x 2 pixels: pixel 0 in range (label 2 m, predicted
        // 3 m, beyond the Huber threshold), pixel 1 out of range (ignored).
        let depth = Tensor::new(&[[[3.0f32, 9.0]]], &dev).unwrap();
        let label = Tensor::new(&[[[2.0f32, 10.0]]], &dev).unwrap();
        let mask = Tensor::new(&[[[1.0f32, 0.0]]], &dev).unwrap();
        // Logits: pixel 0 says in range with p = 1/(1+e^-2), pixel 1 the same.
        let logits = Tensor::new(&[[[[0.0f32, 0.0]], [[2.0, 2.0]]]], &dev).unwrap();
        let l = loss(&depth, &logits, &label, &mask).unwrap();
        let p_in = 1.0 / (1.0 + (-2f32).exp());
        let bce = -(p_in.ln() + (1.0 - p_in).ln()) / 2.0;
        assert!((scalar(&l.bce) - bce).abs() < 1e-5);
        let h = (HUBER_DELTA * (1.0 - 0.5 * HUBER_DELTA)) as f32;
        assert!((scalar(&l.huber) - h).abs() < 1e-6);
        assert!((scalar(&l.total) - bce - h).abs() < 1e-5);
    }
}
