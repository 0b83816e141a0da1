//! Small vector helpers and the seeded random streams every part draws from.
//!
//! Every random draw of the simulator comes from a ChaCha8 stream keyed by
//! (sequence seed, purpose, index), so a frame's numbers do not depend on
//! which thread made it or in which order frames were made: the same seed
//! gives the same bytes.

use rand_chacha::ChaCha8Rng;
use rand_core::{Rng, SeedableRng};

/// A 3-vector, metres or unitless.
pub type V3 = [f64; 3];

/// a + b.
pub fn add(a: V3, b: V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// a - b.
pub fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// s * a.
pub fn scale(a: V3, s: f64) -> V3 {
    [a[0] * s, a[1] * s, a[2] * s]
}

/// a . b.
pub fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// a x b.
pub fn cross(a: V3, b: V3) -> V3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// |a|.
pub fn norm(a: V3) -> f64 {
    dot(a, a).sqrt()
}

/// a / |a| (zero stays zero).
pub fn normalize(a: V3) -> V3 {
    let n = norm(a);
    if n == 0.0 { a } else { scale(a, 1.0 / n) }
}

/// Purposes of the random streams (one per kind of draw).
#[derive(Clone, Copy, Debug)]
#[repr(u64)]
pub enum Stream {
    /// Scene layout.
    Scene = 1,
    /// Trajectory wiggle.
    Trajectory = 2,
    /// Radar scatterers, speckle and thermal noise of one frame.
    Radar = 3,
    /// LiDAR range noise of one scan.
    Lidar = 4,
    /// IMU noise of one sample.
    Imu = 5,
    /// IMU biases of a sequence.
    ImuBias = 6,
}

fn splitmix(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^ (x >> 31)
}

/// The random source of one (seed, purpose, index), e.g. the radar noise of
/// frame 17 of seed 3.
pub fn rng_for(seed: u64, stream: Stream, index: u64) -> Rand {
    let key = splitmix(seed ^ splitmix(stream as u64 ^ splitmix(index)));
    Rand(ChaCha8Rng::seed_from_u64(key))
}

/// A seeded random source with the few draws the simulator needs.
pub struct Rand(ChaCha8Rng);

impl Rand {
    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.0.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// Uniform integer in [lo, hi] (inclusive).
    pub fn int(&mut self, lo: i64, hi: i64) -> i64 {
        lo + (self.uniform() * (hi - lo + 1) as f64).floor() as i64
    }

    /// Bernoulli(p).
    pub fn chance(&mut self, p: f64) -> bool {
        self.uniform() < p
    }

    /// A pair of independent standard normal values (Box-Muller).
    pub fn normal_pair(&mut self) -> (f64, f64) {
        let u1 = 1.0 - self.uniform(); // (0, 1]
        let u2 = self.uniform();
        let r = (-2.0 * u1.ln()).sqrt();
        let (s, c) = (std::f64::consts::TAU * u2).sin_cos();
        (r * c, r * s)
    }

    /// One standard normal value.
    pub fn normal(&mut self) -> f64 {
        self.normal_pair().0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let a: Vec<f64> = (0..4)
            .map(|_| rng_for(1, Stream::Radar, 5).uniform())
            .collect();
        assert!(a.windows(2).all(|w| w[0] == w[1]));
        let mut x = rng_for(1, Stream::Radar, 5);
        let mut y = rng_for(1, Stream::Radar, 6);
        let mut z = rng_for(2, Stream::Radar, 5);
        let (x, y, z) = (x.uniform(), y.uniform(), z.uniform());
        assert!(x != y && x != z && y != z);
    }

    #[test]
    fn normals_have_unit_variance() {
        let mut r = rng_for(9, Stream::Imu, 0);
        let n = 200_000;
        let (mut s, mut s2) = (0.0, 0.0);
        for _ in 0..n {
            let x = r.normal();
            s += x;
            s2 += x * x;
        }
        let mean = s / n as f64;
        let var = s2 / n as f64 - mean * mean;
        assert!(
            mean.abs() < 0.01 && (var - 1.0).abs() < 0.01,
            "{mean} {var}"
        );
    }
}
