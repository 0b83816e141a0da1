//! Seeded standard-normal draws (Box-Muller over ChaCha8), so a drift run is
//! reproducible from its seed on every machine.

use rand_chacha::ChaCha8Rng;
use rand_core::{Rng, SeedableRng};

/// A seeded source of independent standard-normal values.
pub struct Gaussian {
    rng: ChaCha8Rng,
    spare: Option<f64>,
}

impl Gaussian {
    /// A source seeded with `seed`.
    pub fn new(seed: u64) -> Gaussian {
        Gaussian {
            rng: ChaCha8Rng::seed_from_u64(seed),
            spare: None,
        }
    }

    fn uniform(&mut self) -> f64 {
        (self.rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// One N(0, 1) value.
    pub fn sample(&mut self) -> f64 {
        if let Some(x) = self.spare.take() {
            return x;
        }
        let u1 = 1.0 - self.uniform(); // (0, 1]: ln is finite
        let u2 = self.uniform();
        let r = (-2.0 * u1.ln()).sqrt();
        let (s, c) = (std::f64::consts::TAU * u2).sin_cos();
        self.spare = Some(r * s);
        r * c
    }

    /// Three independent N(0, sigma^2) values.
    pub fn vector3(&mut self, sigma: f64) -> [f64; 3] {
        [
            sigma * self.sample(),
            sigma * self.sample(),
            sigma * self.sample(),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_are_reproducible_and_standard_normal() {
        let (mut a, mut b) = (Gaussian::new(5), Gaussian::new(5));
        let xs: Vec<f64> = (0..20_000).map(|_| a.sample()).collect();
        assert!(xs.iter().all(|&x| x == b.sample()));
        let n = xs.len() as f64;
        let mean = xs.iter().sum::<f64>() / n;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
        assert!(mean.abs() < 0.03, "mean {mean}");
        assert!((var - 1.0).abs() < 0.04, "variance {var}");
        assert_ne!(Gaussian::new(6).sample(), Gaussian::new(5).sample());
    }
}
