//! The per-ray standard-deviation baseline of thesis Table 5.3: a direction
//! is in range when the spread of P along range is small,
//! `sqrt(sum_r P(r) (range(r) - d)^2) < threshold` with `d` the soft-argmax
//! depth. The threshold is the one with the best F-score on the training set
//! (fitted by `radarflow train`, stored in the weights), which is as fair to
//! the baseline as it can be made.

/// Standard deviation of P along range per direction. `prob` is
/// `[R][E * A]` (P of one frame), `range` `[R]`; writes `[E * A]` into `out`.
pub fn ray_std(prob: &[f32], range: &[f32], out: &mut Vec<f32>) {
    let nr = range.len();
    let pixels = prob.len() / nr.max(1);
    assert_eq!(prob.len(), nr * pixels);
    let mut mean = vec![0f64; pixels];
    let mut sq = vec![0f64; pixels];
    for (r, &x) in range.iter().enumerate() {
        let row = &prob[r * pixels..(r + 1) * pixels];
        let x = f64::from(x);
        for ((m, s), &p) in mean.iter_mut().zip(sq.iter_mut()).zip(row) {
            *m += f64::from(p) * x;
            *s += f64::from(p) * x * x;
        }
    }
    out.clear();
    out.extend(
        mean.iter()
            .zip(&sq)
            .map(|(m, s)| (s - m * m).max(0.0).sqrt() as f32),
    );
}

/// Precision, recall and F-score of the in-range class: `predicted` and
/// `truth` non-zero where in range. With no positive at all in either, the
/// F-score is 1 (nothing to find, nothing claimed).
pub fn f_score(predicted: &[u8], truth: &[u8]) -> f64 {
    let (mut tp, mut fp, mut fn_) = (0u64, 0u64, 0u64);
    for (&p, &t) in predicted.iter().zip(truth) {
        match (p != 0, t != 0) {
            (true, true) => tp += 1,
            (true, false) => fp += 1,
            (false, true) => fn_ += 1,
            (false, false) => {}
        }
    }
    if tp + fp + fn_ == 0 {
        return 1.0;
    }
    2.0 * tp as f64 / (2 * tp + fp + fn_) as f64
}

/// The threshold with the best F-score for `std < threshold` against
/// `truth`, and that F-score. One sort and one sweep over the candidates
/// (midpoints between consecutive distinct values, and beyond both ends).
pub fn fit_threshold(stds: &[f32], truth: &[u8]) -> (f32, f64) {
    let mut order: Vec<usize> = (0..stds.len()).collect();
    order.sort_by(|&a, &b| stds[a].total_cmp(&stds[b]));
    let positives = truth.iter().filter(|&&t| t != 0).count() as u64;
    // Threshold below everything: nothing predicted in range.
    let f = |tp: u64, predicted: u64| {
        let denom = predicted + positives;
        if denom == 0 {
            1.0
        } else {
            2.0 * tp as f64 / denom as f64
        }
    };
    let lowest = stds
        .get(*order.first().unwrap_or(&0))
        .copied()
        .unwrap_or(0.0);
    let mut best = (lowest - 1.0, f(0, 0));
    let (mut tp, mut predicted) = (0u64, 0u64);
    for (k, &i) in order.iter().enumerate() {
        predicted += 1;
        tp += u64::from(truth[i] != 0);
        let next = order.get(k + 1).map(|&j| stds[j]);
        if next == Some(stds[i]) {
            continue; // ties go together
        }
        let threshold = match next {
            Some(n) => 0.5 * (stds[i] + n),
            None => stds[i] + 1.0,
        };
        let score = f(tp, predicted);
        if score > best.1 {
            best = (threshold, score);
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_peaked_ray_has_a_small_spread_and_a_flat_one_a_large_one() {
        let range = [1.0, 2.0, 3.0, 4.0];
        // Two pixels: pixel 0 all mass at 2 m, pixel 1 uniform.
        let prob = [0.0, 0.25, 1.0, 0.25, 0.0, 0.25, 0.0, 0.25];
        let mut s = Vec::new();
        ray_std(&prob, &range, &mut s);
        assert!(s[0].abs() < 1e-6);
        assert!((s[1] - 1.25f32.sqrt()).abs() < 1e-6, "{s:?}");
    }

    #[test]
    fn f_score_of_hand_counted_masks() {
        // tp 2, fp 1, fn 1: F = 4 / 6.
        let p = [1, 1, 1, 0, 0];
        let t = [1, 1, 0, 1, 0];
        assert!((f_score(&p, &t) - 4.0 / 6.0).abs() < 1e-12);
        assert_eq!(f_score(&[0, 0], &[0, 0]), 1.0);
    }

    #[test]
    fn the_fitted_threshold_separates_separable_spreads() {
        let stds = [0.1, 0.2, 0.3, 2.0, 2.5, 0.2];
        let truth = [1, 1, 1, 0, 0, 1];
        let (t, f) = fit_threshold(&stds, &truth);
        assert!(t > 0.3 && t < 2.0, "{t}");
        assert_eq!(f, 1.0);
        let predicted: Vec<u8> = stds.iter().map(|&s| u8::from(s < t)).collect();
        assert_eq!(f_score(&predicted, &truth), f);
    }
}
