//! Deterministic random sampling for RANSAC: SplitMix64 (Steele, Lea and
//! Flood, 2014), so the same seed and input always give the same estimate,
//! on every platform, with no dependency.

/// A seeded SplitMix64 generator.
#[derive(Clone, Debug)]
pub struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    /// A generator from a seed.
    pub fn new(seed: u64) -> SplitMix64 {
        SplitMix64 { state: seed }
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// A uniform index in `0..n` (`n > 0`), by rejection (no modulo bias).
    pub fn below(&mut self, n: usize) -> usize {
        let n = n as u64;
        let zone = u64::MAX - u64::MAX % n;
        loop {
            let x = self.next_u64();
            if x < zone {
                return (x % n) as usize;
            }
        }
    }

    /// Three distinct indices in `0..n` (`n >= 3`).
    pub fn distinct_triple(&mut self, n: usize) -> [usize; 3] {
        let a = self.below(n);
        let mut b = self.below(n - 1);
        if b >= a {
            b += 1;
        }
        let (lo, hi) = (a.min(b), a.max(b));
        let mut c = self.below(n - 2);
        if c >= lo {
            c += 1;
        }
        if c >= hi {
            c += 1;
        }
        [a, b, c]
    }
}

/// Mixes a frame number into a seed, so frames draw different samples.
pub fn frame_seed(seed: u64, frame: u64) -> u64 {
    SplitMix64::new(seed ^ frame.rotate_left(32)).next_u64()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn triples_are_distinct_in_range_and_reproducible() {
        let mut a = SplitMix64::new(7);
        let mut b = SplitMix64::new(7);
        let mut hits = [0usize; 5];
        for _ in 0..2000 {
            let t = a.distinct_triple(5);
            assert_eq!(t, b.distinct_triple(5));
            assert!(t[0] != t[1] && t[1] != t[2] && t[0] != t[2] && t.iter().all(|&i| i < 5));
            for i in t {
                hits[i] += 1;
            }
        }
        // Every index is drawn about 3/5 of the time.
        assert!(hits.iter().all(|&h| (1050..1350).contains(&h)), "{hits:?}");
        assert_ne!(frame_seed(1, 2), frame_seed(1, 3));
    }
}
