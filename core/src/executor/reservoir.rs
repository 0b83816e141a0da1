//! A bounded, unbiased sample of durations for percentile reports.

/// Most samples kept per series; beyond, reservoir sampling keeps an
/// unbiased subset so long runs still report fair percentiles.
pub const MAX_SAMPLES: usize = 1 << 20;

/// Durations in nanoseconds: the first [`MAX_SAMPLES`] kept, later ones
/// replacing kept ones at random (reservoir sampling), with the true count
/// and maximum.
#[derive(Debug)]
pub struct Reservoir {
    /// Kept samples.
    pub samples: Vec<u64>,
    /// Samples offered.
    pub seen: u64,
    /// Largest sample offered.
    pub max: u64,
    rng: u64,
}

impl Default for Reservoir {
    fn default() -> Self {
        Reservoir {
            samples: Vec::new(),
            seen: 0,
            max: 0,
            rng: 0x9E37_79B9_7F4A_7C15,
        }
    }
}

impl Reservoir {
    /// Offers one duration.
    pub fn push(&mut self, ns: u64) {
        self.seen += 1;
        self.max = self.max.max(ns);
        if self.samples.len() < MAX_SAMPLES {
            self.samples.push(ns);
        } else {
            // xorshift64: cheap, deterministic reservoir replacement.
            self.rng ^= self.rng << 13;
            self.rng ^= self.rng >> 7;
            self.rng ^= self.rng << 17;
            let j = self.rng % self.seen;
            if (j as usize) < MAX_SAMPLES {
                self.samples[j as usize] = ns;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keeps_count_and_max_of_every_sample() {
        let mut r = Reservoir::default();
        for ns in [5, 1, 9, 3] {
            r.push(ns);
        }
        assert_eq!((r.seen, r.max), (4, 9));
        assert_eq!(r.samples, vec![5, 1, 9, 3]);
    }
}
