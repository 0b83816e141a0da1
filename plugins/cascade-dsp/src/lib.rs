//! `cascade-dsp`: raw MMWCAS ADC frames (i16 I/Q `[tx 12][rx 16][chirp 16][sample 256][2]`)
//! to the ColoRadar heat volume `[elev][azim][range][intensity, Doppler]`.
//!
//! The chain (REFERENCE §3), with every FFT planned once in `new` and every
//! buffer reused (no allocation per frame):
//!
//! 1. i16 I/Q -> complex f32.
//! 2. Phase/frequency calibration per (tx, rx): **not applied**. ColoRadar's
//!    `phase_frequency_calib.txt` (JSON) is not parsed yet; raw captures of a
//!    real board will show the uncalibrated array's larger sidelobes. Data
//!    from [`synthesize`] needs none.
//! 3. Hann window, 256-point range FFT, keep bins 1..=128 (DC dropped), so
//!    output range bin `i` is FFT bin `i + 1`, at `(i + 1) * range_bin_width`.
//! 4. Hann window, 16-point Doppler FFT over the chirps of each (tx, rx, range).
//! 5. Each (tx, rx) goes to virtual element (tx_az + rx_az, tx_el + rx_el)
//!    (half-wavelength units from `antenna_cfg.txt`) of a 128 x 32 grid,
//!    zero-padded; elements at the same position are summed.
//! 6. 2D FFT (azimuth then elevation), fftshift, magnitude.
//! 7. Doppler collapse: intensity = max over Doppler bins; Doppler = velocity
//!    of that bin, `(k - 8) * v_res` with `k` the shifted bin and
//!    `v_res = lambda / (2 Nchirps Ntx T_chirp)`.
//!
//! # Conventions
//!
//! - Signal model: the beat signal of a target is `exp(+j phase)`, phase
//!   growing with sample (beat frequency `2 S R / c`), with chirp time
//!   (`4 pi v t / lambda`, `v` the range rate, positive when receding), and
//!   with virtual-element position (`2 pi f p`, `p` in half-wavelength units,
//!   azimuth positions increasing towards +y = left, elevation towards +z = up).
//! - Angle bins: before the angle FFT each element is multiplied by
//!   `exp(-j pi p / N)`, a half-bin shift, so that after fftshift bin `j` is
//!   spatial frequency `f_j = (j - (N - 1) / 2) / N` cycles per element:
//!   symmetric about 0, like ColoRadar's tables. Bin `j` is labelled with
//!   entry `j` of the table in `heatmap_cfg.txt` (ascending, evenly spaced in
//!   sine: `sin(table_j) = 2 s_max N / (N - 1) * f_j`). Positive azimuth = left,
//!   positive elevation = up. The FFT measures direction cosines
//!   (`cos(el) sin(az)`, `sin(el)`); like ColoRadar, the tables label them
//!   `sin(az)`, `sin(el)`, exact at zero elevation.
//! - Doppler: positive = receding (range growing). TDM-MIMO motion (each TX
//!   fires 45 us after the previous) is not compensated.
//! - Intensity: linear magnitude divided by the window sums (range x
//!   Doppler), so a unit-amplitude target adds ~1 per virtual channel.

#![warn(missing_docs)]

use radarflow_core::prelude::*;
use radarflow_kinds::RadarVolume;
use radarflow_kinds::coloradar::{Calibration, SPEED_OF_LIGHT};
use rustfft::num_complex::Complex32;
use rustfft::{Fft, FftPlanner};
use std::f32::consts::PI;
use std::sync::Arc;

/// The raw frame's dimensions: tx, rx, chirps, samples.
pub const ADC_SHAPE: [usize; 5] = [12, 16, 16, 256, 2];
/// Azimuth bins of the output.
pub const AZIMUTH_BINS: usize = 128;
/// Elevation bins of the full (uncropped) grid.
pub const ELEVATION_BINS: usize = 32;
/// Range bins kept.
pub const RANGE_BINS: usize = 128;

fn hann(n: usize) -> Vec<f32> {
    (0..n)
        .map(|i| 0.5 - 0.5 * (2.0 * PI * i as f32 / n as f32).cos())
        .collect()
}

/// The processing chain, independent of the plugin plumbing.
pub struct CascadeChain {
    ntx: usize,
    nrx: usize,
    nchirp: usize,
    nsamp: usize,
    elev: std::ops::Range<usize>,
    v_res: f32,
    scale: f32,
    win_r: Vec<f32>,
    win_d: Vec<f32>,
    fft_r: Arc<dyn Fft<f32>>,
    fft_d: Arc<dyn Fft<f32>>,
    fft_a: Arc<dyn Fft<f32>>,
    fft_e: Arc<dyn Fft<f32>>,
    /// Virtual element of each (tx, rx): (azimuth, elevation) grid position.
    element: Vec<(usize, usize)>,
    /// Elevation rows that hold elements.
    rows: Vec<usize>,
    /// Half-bin shift per azimuth and elevation position.
    shift_a: Vec<Complex32>,
    shift_e: Vec<Complex32>,
    /// [tx][rx][chirp][sample], then range-FFT output.
    chirps: Vec<Complex32>,
    /// [tx][rx][range][chirp], range bins 1..=128, then Doppler spectra.
    cube: Vec<Complex32>,
    /// [elev][azim] grid, then [azim][elev] transposed.
    grid: Vec<Complex32>,
    grid_t: Vec<Complex32>,
    scratch: Vec<Complex32>,
}

impl CascadeChain {
    /// Plans the FFTs for this calibration and elevation crop.
    pub fn new(calib: &Calibration, elev: std::ops::Range<usize>) -> Result<CascadeChain, String> {
        let w = &calib.waveform;
        let h = &calib.heatmap;
        let a = &calib.antenna;
        let want = [
            ("num_tx", w.num_tx, ADC_SHAPE[0]),
            ("num_rx", w.num_rx, ADC_SHAPE[1]),
            ("num_chirps_per_frame", w.num_chirps_per_frame, ADC_SHAPE[2]),
            (
                "num_adc_samples_per_chirp",
                w.num_adc_samples_per_chirp,
                ADC_SHAPE[3],
            ),
            ("antenna_cfg.txt tx lines", a.tx.len(), ADC_SHAPE[0]),
            ("antenna_cfg.txt rx lines", a.rx.len(), ADC_SHAPE[1]),
            ("num_azimuth_bins", h.num_azimuth_bins, AZIMUTH_BINS),
            ("num_elevation_bins", h.num_elevation_bins, ELEVATION_BINS),
            ("num_range_bins", h.num_range_bins, RANGE_BINS),
        ];
        for (key, got, expected) in want {
            if got != expected {
                return Err(format!(
                    "calibration: {key} = {got}, expected {expected} (the MMWCAS raw frame layout)"
                ));
            }
        }
        if elev.start >= elev.end || elev.end > ELEVATION_BINS {
            return Err(format!(
                "elevation crop {elev:?} is not within 0..{ELEVATION_BINS}"
            ));
        }
        let (ntx, nrx, nchirp, nsamp) = (ADC_SHAPE[0], ADC_SHAPE[1], ADC_SHAPE[2], ADC_SHAPE[3]);
        let mut element = Vec::with_capacity(ntx * nrx);
        for t in &a.tx {
            for r in &a.rx {
                let (pa, pe) = (t[0] + r[0], t[1] + r[1]);
                if pa < 0.0 || pe < 0.0 || pa.fract() != 0.0 || pe.fract() != 0.0 {
                    return Err(format!(
                        "antenna_cfg.txt: virtual element ({pa}, {pe}) is not a non-negative whole number of half wavelengths"
                    ));
                }
                let (pa, pe) = (pa as usize, pe as usize);
                if pa >= AZIMUTH_BINS || pe >= ELEVATION_BINS {
                    return Err(format!(
                        "antenna_cfg.txt: virtual element ({pa}, {pe}) outside the {AZIMUTH_BINS} x {ELEVATION_BINS} grid"
                    ));
                }
                element.push((pa, pe));
            }
        }
        let mut rows: Vec<usize> = element.iter().map(|e| e.1).collect();
        rows.sort_unstable();
        rows.dedup();
        let mut planner = FftPlanner::<f32>::new();
        let fft_r = planner.plan_fft_forward(nsamp);
        let fft_d = planner.plan_fft_forward(nchirp);
        let fft_a = planner.plan_fft_forward(AZIMUTH_BINS);
        let fft_e = planner.plan_fft_forward(ELEVATION_BINS);
        let scratch_len = [&fft_r, &fft_d, &fft_a, &fft_e]
            .iter()
            .map(|f| f.get_inplace_scratch_len())
            .max()
            .unwrap_or(0);
        let half = |n: usize| -> Vec<Complex32> {
            (0..n)
                .map(|p| Complex32::from_polar(1.0, -PI * p as f32 / n as f32))
                .collect()
        };
        let (win_r, win_d) = (hann(nsamp), hann(nchirp));
        let scale = 1.0 / (win_r.iter().sum::<f32>() * win_d.iter().sum::<f32>());
        Ok(CascadeChain {
            ntx,
            nrx,
            nchirp,
            nsamp,
            elev,
            v_res: w.velocity_resolution() as f32,
            scale,
            win_r,
            win_d,
            fft_r,
            fft_d,
            fft_a,
            fft_e,
            element,
            rows,
            shift_a: half(AZIMUTH_BINS),
            shift_e: half(ELEVATION_BINS),
            chirps: vec![Complex32::default(); ntx * nrx * nchirp * nsamp],
            cube: vec![Complex32::default(); ntx * nrx * RANGE_BINS * nchirp],
            grid: vec![Complex32::default(); ELEVATION_BINS * AZIMUTH_BINS],
            grid_t: vec![Complex32::default(); ELEVATION_BINS * AZIMUTH_BINS],
            scratch: vec![Complex32::default(); scratch_len],
        })
    }

    /// Values in the output heat tensor: cropped elevation x 128 x 128 x 2.
    pub fn heat_len(&self) -> usize {
        self.elev.len() * AZIMUTH_BINS * RANGE_BINS * 2
    }

    /// Processes one raw frame into `heat` ([elev crop][azim][range][2]).
    pub fn process(&mut self, adc: &[i16], heat: &mut [f32]) {
        let (ntx, nrx, nc, ns) = (self.ntx, self.nrx, self.nchirp, self.nsamp);
        assert_eq!(adc.len(), ntx * nrx * nc * ns * 2);
        assert_eq!(heat.len(), self.heat_len());

        // 1 + 3: complex, range window, range FFT of every chirp in one call.
        for (i, (z, iq)) in self.chirps.iter_mut().zip(adc.chunks_exact(2)).enumerate() {
            let w = self.win_r[i % ns];
            *z = Complex32::new(iq[0] as f32 * w, iq[1] as f32 * w);
        }
        self.fft_r
            .process_with_scratch(&mut self.chirps, &mut self.scratch);
        // Keep bins 1..=128, transposed so each Doppler series is contiguous,
        // with the Doppler window applied.
        for ch in 0..ntx * nrx {
            for c in 0..nc {
                let src = &self.chirps[(ch * nc + c) * ns..][..ns];
                let w = self.win_d[c];
                for r in 0..RANGE_BINS {
                    self.cube[(ch * RANGE_BINS + r) * nc + c] = src[r + 1] * w;
                }
            }
        }
        // 4: Doppler FFT of every (tx, rx, range) in one call.
        self.fft_d
            .process_with_scratch(&mut self.cube, &mut self.scratch);

        // 5-7 per range bin and Doppler bin.
        let ne = self.elev.len();
        for v in heat.chunks_exact_mut(2) {
            v[0] = -1.0;
            v[1] = 0.0;
        }
        for r in 0..RANGE_BINS {
            for k in 0..nc {
                self.grid.fill(Complex32::default());
                for (ch, &(pa, pe)) in self.element.iter().enumerate() {
                    let x = self.cube[(ch * RANGE_BINS + r) * nc + k];
                    self.grid[pe * AZIMUTH_BINS + pa] += x * self.shift_a[pa] * self.shift_e[pe];
                }
                // Azimuth FFT of the occupied rows only (the others stay zero).
                for &row in &self.rows {
                    self.fft_a.process_with_scratch(
                        &mut self.grid[row * AZIMUTH_BINS..][..AZIMUTH_BINS],
                        &mut self.scratch,
                    );
                }
                for e in 0..ELEVATION_BINS {
                    for a in 0..AZIMUTH_BINS {
                        self.grid_t[a * ELEVATION_BINS + e] = self.grid[e * AZIMUTH_BINS + a];
                    }
                }
                self.fft_e
                    .process_with_scratch(&mut self.grid_t, &mut self.scratch);
                // fftshift: output bin j is FFT bin (j + N/2) mod N.
                let vel = ((k + nc / 2) % nc) as f32;
                let vel = (vel - (nc / 2) as f32) * self.v_res;
                for eo in 0..ne {
                    let fe = (self.elev.start + eo + ELEVATION_BINS / 2) % ELEVATION_BINS;
                    for a in 0..AZIMUTH_BINS {
                        let fa = (a + AZIMUTH_BINS / 2) % AZIMUTH_BINS;
                        let m = self.grid_t[fa * ELEVATION_BINS + fe].norm() * self.scale;
                        let o = ((eo * AZIMUTH_BINS + a) * RANGE_BINS + r) * 2;
                        if m > heat[o] {
                            heat[o] = m;
                            heat[o + 1] = vel;
                        }
                    }
                }
            }
        }
    }
}

/// A point scatterer for [`synthesize`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PointTarget {
    /// Range, m.
    pub range: f64,
    /// Azimuth, rad (positive: left).
    pub azimuth: f64,
    /// Elevation, rad (positive: up).
    pub elevation: f64,
    /// Range rate, m/s (positive: receding).
    pub radial_velocity: f64,
    /// Amplitude in ADC counts per channel.
    pub amplitude: f64,
}

/// Synthesises a raw ADC frame (i16 `[tx][rx][chirp][sample][I/Q]`) for point
/// targets, under the conventions of this module: beat frequency from range,
/// phase progression over chirp time (TDM: TX `t` of loop `c` fires at
/// `(c * Ntx + t) * T_chirp`) from radial velocity, and phase across the
/// virtual array from direction, scaled so that a direction whose sine equals
/// a table entry lands on that bin.
pub fn synthesize(calib: &Calibration, targets: &[PointTarget]) -> Vec<i16> {
    let w = &calib.waveform;
    let h = &calib.heatmap;
    let (ntx, nrx, nc, ns) = (
        w.num_tx,
        w.num_rx,
        w.num_chirps_per_frame,
        w.num_adc_samples_per_chirp,
    );
    // Cycles per element per unit direction cosine, from the tables' spread.
    let k_of = |table: &[f64]| {
        let n = table.len() as f64;
        let s = table[table.len() - 1].sin();
        (n - 1.0) / (2.0 * s * n)
    };
    let (ka, ke) = (k_of(&h.azimuth_bins), k_of(&h.elevation_bins));
    let lambda = w.wavelength();
    let tc = w.chirp_cycle();
    let mut out = vec![0f64; ntx * nrx * nc * ns * 2];
    for t in targets {
        let fb = 2.0 * w.frequency_slope * t.range / SPEED_OF_LIGHT;
        let ua = t.elevation.cos() * t.azimuth.sin();
        let ue = t.elevation.sin();
        for (ti, tx) in calib.antenna.tx.iter().enumerate() {
            for (ri, rx) in calib.antenna.rx.iter().enumerate() {
                let (pa, pe) = (tx[0] + rx[0], tx[1] + rx[1]);
                let space = 2.0 * std::f64::consts::PI * (ka * ua * pa + ke * ue * pe);
                for c in 0..nc {
                    let time = (c * ntx + ti) as f64 * tc;
                    let r = t.range + t.radial_velocity * time;
                    let base = 4.0 * std::f64::consts::PI * r / lambda + space;
                    let o = (((ti * nrx + ri) * nc + c) * ns) * 2;
                    for n in 0..ns {
                        let ph = base
                            + 2.0 * std::f64::consts::PI * fb * n as f64 / w.adc_sample_frequency;
                        out[o + 2 * n] += t.amplitude * ph.cos();
                        out[o + 2 * n + 1] += t.amplitude * ph.sin();
                    }
                }
            }
        }
    }
    out.iter()
        .map(|&x| x.round().clamp(i16::MIN as f64, i16::MAX as f64) as i16)
        .collect()
}

/// The `cascade-dsp` plugin.
pub struct CascadeDsp {
    chain: CascadeChain,
    azimuth: Vec<f32>,
    elevation: Vec<f32>,
    range: Vec<f32>,
}

fn adc_schema() -> PortSchema {
    PortSchema::tensors(vec![TensorSchema::new(
        "adc",
        DType::I16,
        Shape::fixed(&ADC_SHAPE),
    )])
}

/// `elevation_bins`: a non-empty `[first, end)` within the grid.
fn rows(v: &[usize]) -> Result<(), String> {
    match v {
        [lo, hi] if lo < hi && *hi <= ELEVATION_BINS => Ok(()),
        _ => Err(format!("must be [first, end) within 0..{ELEVATION_BINS}")),
    }
}

/// Params of `cascade-dsp`.
#[derive(Params)]
pub struct CascadeParams {
    /// calibration folder (relative to the graph file)
    calib: String,
    /// elevation rows kept, [first, end)
    #[param(default = [8, 24], range = 0..=32, check = rows)]
    elevation_bins: Vec<usize>,
}

impl CascadeParams {
    /// The rows kept, `rows` checked.
    fn crop(&self) -> (usize, usize) {
        (self.elevation_bins[0], self.elevation_bins[1])
    }
}

/// Ports of `cascade-dsp`.
#[derive(Ports)]
pub struct CascadePorts {
    /// raw frame
    #[input(schema = adc_schema())]
    adc: Port,
    /// heat volume, frame `cascade`
    #[output(schema = RadarVolume::schema(None, Some(AZIMUTH_BINS), Some(RANGE_BINS)))]
    radar: Port,
}
const IO: CascadePorts = CascadePorts::PORTS;

impl Stage for CascadeDsp {
    const NAME: &'static str = "cascade-dsp";
    const SUMMARY: &'static str =
        "Raw MMWCAS ADC frames to the heat volume (range, Doppler, angle FFTs).";
    const DOC: &'static str = "Input `adc`: i16 [12, 16, 16, 256, 2] (tx, rx, chirp, sample, I/Q). Uses `antenna_cfg.txt`, \
                  `waveform_cfg.txt` and `heatmap_cfg.txt` of `calib`. Output like the coloradar source's \
                  `radar`. Phase/frequency calibration is not applied (see the crate docs).";
    const VERSION: &'static str = env!("CARGO_PKG_VERSION");
    type Params = CascadeParams;
    type Ports = CascadePorts;

    fn output_schemas(params: &CascadeParams, _: &PortSchemas) -> Result<PortSchemas, String> {
        let (lo, hi) = params.crop();
        Ok(schemas([(
            IO.radar,
            RadarVolume::schema(Some(hi - lo), Some(AZIMUTH_BINS), Some(RANGE_BINS)),
        )]))
    }

    fn new(params: CascadeParams, ctx: &NodeContext) -> Result<Self, PluginError> {
        let dir = ctx.resolve_path(&params.calib);
        let calib = Calibration::load(&dir).map_err(|e| e.to_string())?;
        let (lo, hi) = params.crop();
        let chain = CascadeChain::new(&calib, lo..hi)?;
        let h = &calib.heatmap;
        Ok(CascadeDsp {
            chain,
            azimuth: h.azimuth_bins.iter().map(|&x| x as f32).collect(),
            elevation: h.elevation_bins[lo..hi].iter().map(|&x| x as f32).collect(),
            range: h.ranges().iter().map(|&x| x as f32).collect(),
        })
    }

    fn process(&mut self, inputs: &Inputs, outputs: &mut Outputs) -> Result<Flow, PluginError> {
        let msg = inputs.require(IO.adc)?;
        let adc = msg.tensor::<i16>("adc")?;
        let mut out = outputs.lend(IO.radar)?;
        *out.header_mut() = MessageHeader {
            frame_id: FrameId::new("cascade").unwrap_or_default(),
            ..*msg.header()
        };
        self.chain
            .process(adc.data(), out.tensor_mut::<f32>("heat")?.data_mut());
        out.tensor_mut::<f32>("azimuth")?
            .data_mut()
            .copy_from_slice(&self.azimuth);
        out.tensor_mut::<f32>("elevation")?
            .data_mut()
            .copy_from_slice(&self.elevation);
        out.tensor_mut::<f32>("range")?
            .data_mut()
            .copy_from_slice(&self.range);
        outputs.send(IO.radar, out)?;
        Ok(Flow::Continue)
    }
}

/// Registers this crate's plugins (`CascadeDsp`) in `registry`: what the
/// `radarflow` binary's `builtin_registry` calls for every plugin crate in its
/// `[dependencies]`.
pub fn register(registry: &mut radarflow_core::PluginRegistry) {
    registry.register::<CascadeDsp>();
}

#[cfg(test)]
mod tests {
    use super::*;

    fn peak(chain: &CascadeChain, heat: &[f32]) -> (usize, usize, usize, f32, f32) {
        let ne = chain.elev.len();
        let mut best = (0, 0, 0, -1.0f32, 0.0f32);
        for e in 0..ne {
            for a in 0..AZIMUTH_BINS {
                for r in 0..RANGE_BINS {
                    let o = ((e * AZIMUTH_BINS + a) * RANGE_BINS + r) * 2;
                    if heat[o] > best.3 {
                        best = (e, a, r, heat[o], heat[o + 1]);
                    }
                }
            }
        }
        best
    }

    fn run(target: PointTarget) -> (usize, usize, usize, f32, f32) {
        let calib = Calibration::mmwcas_default();
        let mut chain = CascadeChain::new(&calib, 0..32).unwrap();
        let adc = synthesize(&calib, &[target]);
        let mut heat = vec![0f32; chain.heat_len()];
        chain.process(&adc, &mut heat);
        peak(&chain, &heat)
    }

    #[test]
    fn a_point_target_lands_in_its_range_azimuth_and_doppler_bins() {
        let calib = Calibration::mmwcas_default();
        let h = &calib.heatmap;
        for (range, az_bin, v) in [(3.0, 90usize, 0.5), (5.2, 30, -0.9), (1.5, 64, 0.0)] {
            let t = PointTarget {
                range,
                azimuth: h.azimuth_bins[az_bin] + 0.003,
                elevation: 0.0,
                radial_velocity: v,
                amplitude: 200.0,
            };
            let (e, a, r, i, d) = run(t);
            let want_r = (range / h.range_bin_width).round() as usize - 1;
            assert_eq!(r, want_r, "range bin for {range} m");
            assert!(
                (h.range_of_bin(r) - range).abs() <= h.range_bin_width,
                "range {} vs {range}",
                h.range_of_bin(r)
            );
            assert!(
                a.abs_diff(az_bin) <= 1,
                "azimuth bin {a}, expected {az_bin}"
            );
            assert!(i > 0.0);
            // Elevation 0 is between rows 15 and 16 of the symmetric table.
            assert!(e == 15 || e == 16, "elevation row {e}");
            let v_res = calib.waveform.velocity_resolution() as f32;
            assert!((d - v as f32).abs() <= v_res, "Doppler {d} for {v} m/s");
            if v != 0.0 {
                assert_eq!(d.signum(), (v as f32).signum(), "Doppler sign");
            }
        }
    }

    #[test]
    fn positive_azimuth_is_left_and_crop_keeps_rows() {
        let calib = Calibration::mmwcas_default();
        let h = &calib.heatmap;
        let t = PointTarget {
            range: 4.0,
            azimuth: 0.5,
            elevation: h.elevation_bins[20],
            radial_velocity: 0.0,
            amplitude: 200.0,
        };
        let (e, a, ..) = run(t);
        assert!(h.azimuth_bins[a] > 0.3, "left target at bin {a}");
        assert!(e.abs_diff(20) <= 1, "elevation row {e}");
        let mut chain = CascadeChain::new(&calib, 8..24).unwrap();
        let mut heat = vec![0f32; chain.heat_len()];
        chain.process(&synthesize(&calib, &[t]), &mut heat);
        let (ec, ac, ..) = peak(&chain, &heat);
        assert_eq!((ec + 8, ac), (e, a));
    }

    #[test]
    fn check_refuses_an_empty_or_oversized_crop() {
        let p = |lo: i64, hi: i64| {
            Params::new()
                .with("calib", ParamValue::String("calib".into()))
                .with(
                    "elevation_bins",
                    ParamValue::List(vec![ParamValue::Int(lo), ParamValue::Int(hi)]),
                )
        };
        let e = <CascadeDsp as Plugin>::output_schemas(&p(9, 3), &PortSchemas::new()).unwrap_err();
        assert_eq!(
            e,
            "param `elevation_bins` = [9, 3]: must be [first, end) within 0..32"
        );
        assert!(<CascadeDsp as Plugin>::output_schemas(&p(0, 32), &PortSchemas::new()).is_ok());
    }
}
