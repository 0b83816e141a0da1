//! The detectors over a dense `[elev][azim][range]` intensity volume.
//!
//! **CA-CFAR** (cell averaging, 3D): for a cell under test, the guard window
//! is the box of half-widths `guard` around it (the cell included) and the
//! outer window the box of half-widths `guard + train`; the training cells
//! are the outer window minus the guard window. Both boxes are clipped at
//! the volume's borders (no wrap, azimuth included), so the number of
//! training cells `N` is counted per cell, and so is the threshold factor
//! `alpha = N (Pfa^(-1/N) - 1)`, which keeps the design false-alarm rate for
//! exponentially distributed (square-law) noise at the borders too. The cell
//! is a detection if `x > alpha * mean(training)`. Window sums come from a
//! summed-volume table (f64 prefix sums), eight look-ups per box, O(1) per
//! cell whatever the window size.
//!
//! **OS-CFAR** (ordered statistic, along range only): the training cells are
//! the `train[2]` range bins on each side beyond `guard[2]` guard bins, in
//! the cell's own beam (clipped at the ends of the beam); the noise estimate
//! is the `k`-th smallest of the `N` training values with
//! `k = ceil(rank * N)` (at least 1), and `alpha` solves
//! `Pfa = prod_{i=0}^{k-1} (N - i) / (N - i + alpha)` (exponential noise),
//! by bisection, once per `N`. The elevation and azimuth window widths are
//! not used in this mode.
//!
//! Range bins below `min_range_bin` are never tested (near field), but they
//! do serve as training cells of the bins beyond.

/// Which detector.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Mode {
    /// Cell averaging over a 3D window.
    Ca,
    /// Ordered statistic along range; `rank` in (0, 1] picks
    /// `k = ceil(rank * N)` among the `N` training cells.
    Os {
        /// Fraction of the training cells giving the order statistic.
        rank: f64,
    },
}

/// Window sizes, design false-alarm rate and mode.
#[derive(Clone, Debug, PartialEq)]
pub struct CfarConfig {
    /// Guard half-widths (elevation, azimuth, range), in bins.
    pub guard: [usize; 3],
    /// Training half-widths beyond the guard (elevation, azimuth, range).
    pub train: [usize; 3],
    /// Design probability of false alarm per tested cell.
    pub pfa: f64,
    /// Range bins below this index are not tested.
    pub min_range_bin: usize,
    /// Detector.
    pub mode: Mode,
}

impl Default for CfarConfig {
    fn default() -> Self {
        CfarConfig {
            guard: [1, 1, 2],
            train: [1, 2, 4],
            pfa: 1e-3,
            min_range_bin: 10,
            mode: Mode::Ca,
        }
    }
}

/// CA-CFAR threshold factor for `n` training cells.
pub fn ca_alpha(n: usize, pfa: f64) -> f64 {
    if n == 0 {
        return f64::INFINITY;
    }
    let n = n as f64;
    n * (pfa.powf(-1.0 / n) - 1.0)
}

/// False-alarm rate of OS-CFAR with factor `alpha`, rank `k` of `n`.
pub fn os_pfa(n: usize, k: usize, alpha: f64) -> f64 {
    (0..k)
        .map(|i| {
            let m = (n - i) as f64;
            m / (m + alpha)
        })
        .product()
}

/// OS-CFAR threshold factor for rank `k` of `n` training cells.
pub fn os_alpha(n: usize, k: usize, pfa: f64) -> f64 {
    if n == 0 || k == 0 || k > n {
        return f64::INFINITY;
    }
    // os_pfa decreases in alpha; bracket, then bisect.
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    while os_pfa(n, k, hi) > pfa {
        hi *= 2.0;
        if hi > 1e12 {
            return f64::INFINITY;
        }
    }
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if os_pfa(n, k, mid) > pfa {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    hi
}

/// A CFAR detector with its scratch buffers (reused across frames).
#[derive(Debug)]
pub struct Cfar {
    config: CfarConfig,
    /// Threshold factor by training-cell count.
    alpha: Vec<f64>,
    /// OS rank by training-cell count.
    rank: Vec<usize>,
    /// Summed-volume table, `(ne + 1) x (na + 1) x (nr + 1)`.
    sat: Vec<f64>,
}

impl Cfar {
    /// A detector; checks the configuration.
    pub fn new(config: CfarConfig) -> Result<Cfar, String> {
        if !(config.pfa > 0.0 && config.pfa < 1.0) {
            return Err(format!("pfa must lie in (0, 1), not {}", config.pfa));
        }
        let (alpha, rank) = match config.mode {
            Mode::Ca => {
                if config.train.iter().all(|&t| t == 0) {
                    return Err("CA-CFAR needs training cells on some axis".into());
                }
                let max_n: usize = (0..3)
                    .map(|i| 2 * (config.guard[i] + config.train[i]) + 1)
                    .product();
                let alpha = (0..=max_n).map(|n| ca_alpha(n, config.pfa)).collect();
                (alpha, Vec::new())
            }
            Mode::Os { rank } => {
                if !(rank > 0.0 && rank <= 1.0) {
                    return Err(format!("OS rank must lie in (0, 1], not {rank}"));
                }
                if config.train[2] == 0 {
                    return Err("OS-CFAR needs training cells along range".into());
                }
                let max_n = 2 * config.train[2];
                let ks: Vec<usize> = (0..=max_n)
                    .map(|n| ((rank * n as f64).ceil() as usize).clamp(1, n.max(1)))
                    .collect();
                let alpha = (0..=max_n)
                    .map(|n| os_alpha(n, ks[n], config.pfa))
                    .collect();
                (alpha, ks)
            }
        };
        Ok(Cfar {
            config,
            alpha,
            rank,
            sat: Vec::new(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &CfarConfig {
        &self.config
    }

    /// Threshold factor for `n` training cells (infinite when none).
    pub fn alpha(&self, n: usize) -> f64 {
        self.alpha.get(n).copied().unwrap_or(f64::INFINITY)
    }

    /// Detects over `intensity`, the first of every `stride` values of a
    /// `[elev][azim][range]` volume of `dims` (stride 2 for a radar-volume's
    /// interleaved heat, 1 for a plain intensity array). Appends the flat
    /// cell index `(e * na + a) * nr + r` of every detection to `hits`, in
    /// ascending order, so the first hit of a beam is its nearest. Splits the
    /// elevation rows over `threads` threads.
    pub fn detect(
        &mut self,
        intensity: &[f32],
        stride: usize,
        dims: (usize, usize, usize),
        threads: usize,
        hits: &mut Vec<usize>,
    ) {
        let (ne, na, nr) = dims;
        assert!(stride >= 1 && intensity.len() >= ne * na * nr * stride);
        hits.clear();
        if ne * na * nr == 0 {
            return;
        }
        if self.config.mode == Mode::Ca {
            self.build_sat(intensity, stride, dims);
        }
        let threads = threads.clamp(1, ne);
        let this = &*self;
        if threads == 1 {
            this.detect_rows(intensity, stride, dims, 0..ne, hits);
            return;
        }
        let per = ne.div_ceil(threads);
        let parts: Vec<Vec<usize>> = std::thread::scope(|s| {
            let handles: Vec<_> = (0..threads)
                .map(|t| {
                    let rows = (t * per).min(ne)..((t + 1) * per).min(ne);
                    s.spawn(move || {
                        let mut v = Vec::new();
                        this.detect_rows(intensity, stride, dims, rows, &mut v);
                        v
                    })
                })
                .collect();
            handles
                .into_iter()
                .map(|h| h.join().expect("cfar worker panicked"))
                .collect()
        });
        for p in parts {
            hits.extend_from_slice(&p);
        }
    }

    fn build_sat(&mut self, x: &[f32], stride: usize, (ne, na, nr): (usize, usize, usize)) {
        let (sa, sr) = (na + 1, nr + 1);
        let slab = sa * sr;
        self.sat.clear();
        self.sat.resize((ne + 1) * slab, 0.0);
        let sat = &mut self.sat;
        for e in 0..ne {
            let (done, rest) = sat.split_at_mut((e + 1) * slab);
            let prev = &done[e * slab..];
            let cur = &mut rest[..slab];
            // Row a + 1 of slab e + 1: prefix along range, plus the row
            // above (prefix along azimuth), plus the slab before (elevation).
            for a in 0..na {
                let src = &x[(e * na + a) * nr * stride..];
                let (up, row) = cur.split_at_mut((a + 1) * sr);
                let up = &up[a * sr..];
                let row = &mut row[..sr];
                let mut run = 0.0f64;
                for r in 0..nr {
                    run += f64::from(src[r * stride]);
                    row[r + 1] = run + up[r + 1];
                }
            }
            for (c, p) in cur.iter_mut().zip(prev) {
                *c += p;
            }
        }
    }

    fn detect_rows(
        &self,
        x: &[f32],
        stride: usize,
        (ne, na, nr): (usize, usize, usize),
        rows: std::ops::Range<usize>,
        hits: &mut Vec<usize>,
    ) {
        let r_start = self.config.min_range_bin.min(nr);
        match self.config.mode {
            Mode::Ca => self.ca_rows(x, stride, (ne, na, nr), rows, r_start, hits),
            Mode::Os { .. } => self.os_rows(x, stride, (ne, na, nr), rows, r_start, hits),
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn ca_rows(
        &self,
        x: &[f32],
        stride: usize,
        (ne, na, nr): (usize, usize, usize),
        rows: std::ops::Range<usize>,
        r_start: usize,
        hits: &mut Vec<usize>,
    ) {
        let [ge, ga, gr] = self.config.guard;
        let [te, ta, tr] = self.config.train;
        let (sa, sr) = (na + 1, nr + 1);
        let sat = &self.sat[..];
        // Clipped half-open bounds [lo, hi) of a window of half-width h.
        let span = |c: usize, h: usize, n: usize| (c.saturating_sub(h), (c + h + 1).min(n));
        let row = |e: usize, a: usize| (e * sa + a) * sr;
        // Sum over [e0, e1) x [a0, a1) x [r0, r1) by inclusion-exclusion,
        // with the four corner rows precomputed per beam.
        #[inline(always)]
        fn boxsum(sat: &[f64], c: [usize; 4], r0: usize, r1: usize) -> f64 {
            let [p11, p01, p10, p00] = c;
            (sat[p11 + r1] - sat[p01 + r1] - sat[p10 + r1] + sat[p00 + r1])
                - (sat[p11 + r0] - sat[p01 + r0] - sat[p10 + r0] + sat[p00 + r0])
        }
        for e in rows {
            let (eo0, eo1) = span(e, ge + te, ne);
            let (eg0, eg1) = span(e, ge, ne);
            for a in 0..na {
                let (ao0, ao1) = span(a, ga + ta, na);
                let (ag0, ag1) = span(a, ga, na);
                let co = [row(eo1, ao1), row(eo0, ao1), row(eo1, ao0), row(eo0, ao0)];
                let cg = [row(eg1, ag1), row(eg0, ag1), row(eg1, ag0), row(eg0, ag0)];
                let area_o = (eo1 - eo0) * (ao1 - ao0);
                let area_g = (eg1 - eg0) * (ag1 - ag0);
                let beam = (e * na + a) * nr;
                for r in r_start..nr {
                    let (ro0, ro1) = span(r, gr + tr, nr);
                    let (rg0, rg1) = span(r, gr, nr);
                    let n = area_o * (ro1 - ro0) - area_g * (rg1 - rg0);
                    let noise = boxsum(sat, co, ro0, ro1) - boxsum(sat, cg, rg0, rg1);
                    let v = f64::from(x[(beam + r) * stride]);
                    // x > alpha * noise / n, without the division.
                    if n > 0 && v * n as f64 > self.alpha[n] * noise {
                        hits.push(beam + r);
                    }
                }
            }
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn os_rows(
        &self,
        x: &[f32],
        stride: usize,
        (_ne, na, nr): (usize, usize, usize),
        rows: std::ops::Range<usize>,
        r_start: usize,
        hits: &mut Vec<usize>,
    ) {
        let (g, t) = (self.config.guard[2], self.config.train[2]);
        let mut buf: Vec<f32> = Vec::with_capacity(2 * t);
        for e in rows {
            for a in 0..na {
                let beam = (e * na + a) * nr;
                let at = |r: usize| x[(beam + r) * stride];
                for r in r_start..nr {
                    buf.clear();
                    let lo_end = r.saturating_sub(g);
                    let lo_start = r.saturating_sub(g + t);
                    buf.extend((lo_start..lo_end).map(at));
                    let hi_start = (r + g + 1).min(nr);
                    let hi_end = (r + g + t + 1).min(nr);
                    buf.extend((hi_start..hi_end).map(at));
                    let n = buf.len();
                    if n == 0 {
                        continue;
                    }
                    // The k-th smallest lies between the extremes: most noise
                    // cells are decided without ordering the window.
                    let (lo, hi) = buf
                        .iter()
                        .fold((f32::INFINITY, f32::NEG_INFINITY), |(l, h), &v| {
                            (l.min(v), h.max(v))
                        });
                    let (cell, alpha) = (f64::from(at(r)), self.alpha[n]);
                    let detected = if cell <= alpha * f64::from(lo) {
                        false
                    } else if cell > alpha * f64::from(hi) {
                        true
                    } else {
                        let k = self.rank[n];
                        let (_, kth, _) = buf.select_nth_unstable_by(k - 1, |p, q| p.total_cmp(q));
                        cell > alpha * f64::from(*kth)
                    };
                    if detected {
                        hits.push(beam + r);
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// SplitMix64: a small seeded generator for the tests.
    struct Rng(u64);

    impl Rng {
        fn next_u64(&mut self) -> u64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        }
        /// Uniform in (0, 1].
        fn uniform(&mut self) -> f64 {
            ((self.next_u64() >> 11) as f64 + 1.0) / (1u64 << 53) as f64
        }
        /// Exponential with the given mean (square-law noise power).
        fn exp(&mut self, mean: f64) -> f32 {
            (-mean * self.uniform().ln()) as f32
        }
    }

    fn noise(dims: (usize, usize, usize), seed: u64) -> Vec<f32> {
        let mut rng = Rng(seed);
        (0..dims.0 * dims.1 * dims.2)
            .map(|_| rng.exp(1.0))
            .collect()
    }

    fn false_alarm_rate(config: CfarConfig, dims: (usize, usize, usize), threads: usize) -> f64 {
        let x = noise(dims, 42);
        let tested = dims.0 * dims.1 * (dims.2 - config.min_range_bin);
        let mut cfar = Cfar::new(config.clone()).unwrap();
        let mut hits = Vec::new();
        cfar.detect(&x, 1, dims, threads, &mut hits);
        let rate = hits.len() as f64 / tested as f64;
        eprintln!(
            "{config:?}: {} false alarms in {tested} cells, rate {rate:.2e}",
            hits.len()
        );
        rate
    }

    #[test]
    fn alpha_matches_the_closed_form() {
        // N = 1: alpha = Pfa^-1 - 1.
        assert!((ca_alpha(1, 0.01) - 99.0).abs() < 1e-9);
        // N = 2, Pfa = 0.25: 2 (0.25^-0.5 - 1) = 2.
        assert!((ca_alpha(2, 0.25) - 2.0).abs() < 1e-12);
        assert_eq!(ca_alpha(0, 0.1), f64::INFINITY);
        // OS with k = 1 of n: Pfa = n / (n + alpha) => alpha = n (1/Pfa - 1).
        assert!((os_alpha(4, 1, 0.1) - 36.0).abs() < 1e-6);
        let a = os_alpha(16, 12, 1e-3);
        assert!((os_pfa(16, 12, a) - 1e-3).abs() < 1e-9);
    }

    #[test]
    fn the_summed_volume_table_gives_the_window_sums() {
        // Against a brute-force sum on a small volume of distinct values.
        let dims = (3, 4, 5);
        let x: Vec<f32> = (0..60).map(|i| (i * 7 % 11) as f32 + 0.5).collect();
        let mut c = Cfar::new(CfarConfig::default()).unwrap();
        c.build_sat(&x, 1, dims);
        let (sa, sr) = (5, 6);
        let s = |e: usize, a: usize, r: usize| c.sat[(e * sa + a) * sr + r];
        let brute = |e1: usize, a1: usize, r1: usize| -> f64 {
            let mut t = 0.0;
            for e in 0..e1 {
                for a in 0..a1 {
                    for r in 0..r1 {
                        t += f64::from(x[(e * 4 + a) * 5 + r]);
                    }
                }
            }
            t
        };
        for e in 0..=3 {
            for a in 0..=4 {
                for r in 0..=5 {
                    assert_eq!(s(e, a, r), brute(e, a, r), "({e}, {a}, {r})");
                }
            }
        }
    }

    #[test]
    fn ca_cfar_on_pure_noise_keeps_the_design_false_alarm_rate() {
        for pfa in [1e-2, 1e-3] {
            let config = CfarConfig {
                pfa,
                ..CfarConfig::default()
            };
            let rate = false_alarm_rate(config, (16, 64, 128), 2);
            assert!(
                rate > pfa / 2.0 && rate < pfa * 2.0,
                "pfa {pfa}: measured {rate}"
            );
        }
    }

    #[test]
    fn os_cfar_equals_a_sort_per_cell_reference() {
        let dims = (3, 8, 64);
        let mut x = noise(dims, 11);
        // Some strong and some marginal cells, so every branch is taken.
        for (i, v) in x.iter_mut().enumerate() {
            if i % 37 == 0 {
                *v *= 40.0;
            } else if i % 23 == 0 {
                *v *= 6.0;
            }
        }
        let config = CfarConfig {
            guard: [0, 0, 1],
            train: [0, 0, 5],
            pfa: 1e-2,
            min_range_bin: 3,
            mode: Mode::Os { rank: 0.7 },
        };
        let mut cfar = Cfar::new(config.clone()).unwrap();
        let mut hits = Vec::new();
        cfar.detect(&x, 1, dims, 2, &mut hits);
        let (g, t) = (1usize, 5usize);
        let mut want = Vec::new();
        for beam in 0..dims.0 * dims.1 {
            for r in 3..dims.2 {
                let mut w: Vec<f32> = (r.saturating_sub(g + t)..r.saturating_sub(g))
                    .chain((r + g + 1).min(dims.2)..(r + g + t + 1).min(dims.2))
                    .map(|q| x[beam * dims.2 + q])
                    .collect();
                w.sort_by(|p, q| p.total_cmp(q));
                let n = w.len();
                let k = ((0.7 * n as f64).ceil() as usize).max(1);
                if f64::from(x[beam * dims.2 + r]) > os_alpha(n, k, 1e-2) * f64::from(w[k - 1]) {
                    want.push(beam * dims.2 + r);
                }
            }
        }
        assert!(!want.is_empty());
        assert_eq!(hits, want);
    }

    #[test]
    fn os_cfar_on_pure_noise_keeps_the_design_false_alarm_rate() {
        let pfa = 1e-3;
        let config = CfarConfig {
            pfa,
            guard: [0, 0, 2],
            train: [0, 0, 12],
            mode: Mode::Os { rank: 0.75 },
            ..CfarConfig::default()
        };
        let rate = false_alarm_rate(config, (16, 64, 128), 1);
        assert!(rate > pfa / 2.0 && rate < pfa * 2.0, "measured {rate}");
    }

    #[test]
    fn point_targets_in_noise_are_detected_at_their_bins() {
        let dims = (8, 32, 64);
        let mut x = noise(dims, 7);
        let idx = |e: usize, a: usize, r: usize| (e * dims.1 + a) * dims.2 + r;
        // Targets well above the threshold, one at each border (no wrap in
        // azimuth: a target at azimuth 0 must not raise azimuth 31's noise).
        let targets = [(3, 10, 30), (0, 0, 12), (7, 31, 63), (5, 20, 50)];
        for &(e, a, r) in &targets {
            x[idx(e, a, r)] = 500.0;
        }
        // A strong target inside the near field is never reported.
        x[idx(4, 4, 5)] = 500.0;
        for mode in [Mode::Ca, Mode::Os { rank: 0.75 }] {
            let config = CfarConfig {
                pfa: 1e-6,
                mode,
                ..CfarConfig::default()
            };
            let mut cfar = Cfar::new(config).unwrap();
            let mut hits = Vec::new();
            cfar.detect(&x, 1, dims, 2, &mut hits);
            let mut want: Vec<usize> = targets.iter().map(|&(e, a, r)| idx(e, a, r)).collect();
            want.sort();
            assert_eq!(hits, want, "{mode:?}");
        }
        // Interleaved with a Doppler channel (stride 2) gives the same.
        let heat: Vec<f32> = x.iter().flat_map(|&v| [v, -1.0]).collect();
        let mut cfar = Cfar::new(CfarConfig {
            pfa: 1e-6,
            ..CfarConfig::default()
        })
        .unwrap();
        let mut hits = Vec::new();
        cfar.detect(&heat, 2, dims, 1, &mut hits);
        assert_eq!(hits.len(), targets.len());
    }

    #[test]
    fn bad_configurations_are_refused() {
        let bad = |c: CfarConfig| Cfar::new(c).is_err();
        assert!(bad(CfarConfig {
            pfa: 0.0,
            ..CfarConfig::default()
        }));
        assert!(bad(CfarConfig {
            train: [0, 0, 0],
            ..CfarConfig::default()
        }));
        assert!(bad(CfarConfig {
            mode: Mode::Os { rank: 1.5 },
            ..CfarConfig::default()
        }));
    }
}
