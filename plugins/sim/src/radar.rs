//! The cascade radar's heat volume from a physical model.
//!
//! Per frame:
//!
//! 1. **Scatterers** ([`RadarSim::echoes`]). Rays are cast from the radar on
//!    a jittered grid evenly spaced in (sin az, sin el) (default 256 x 64)
//!    over the front hemisphere; where a ray first meets a surface, a point
//!    scatterer stands for the patch of surface the ray's cell covers, of
//!    area `dA = R^2 dOmega / cos(theta)`. That is "density by area": the
//!    scatterers' summed cross-section per square metre of surface is the
//!    material's backscatter coefficient `sigma0(theta)` (diffuse lobe plus
//!    specular lobe, [`crate::scene::Material::backscatter`]). Where a cell's
//!    footprint spans more than half a range bin (grazing floor, walls seen
//!    edge-on) it is split into up to `max_subsamples` scatterers so surfaces
//!    stay continuous in range. Glass reflects weakly and passes the ray on
//!    (two-way amplitude factor = its one-way power transmission). Visibility
//!    and occlusion come from the ray cast.
//! 2. **Echoes.** Each scatterer's beat-signal amplitude (ADC counts) is
//!    `reflectivity_scale * sqrt(sigma) / R^2` times the two-way element
//!    pattern `cos(az)^0.8 cos(el)^5.6` (wide in azimuth, narrow in
//!    elevation, [`RadarSim::element_pattern`]), the carrier phase
//!    `exp(j 4 pi R / lambda)`, and a speckle factor `sqrt(1 - s) + sqrt(s) CN(0, 1)`
//!    (unit mean power; `s = speckle`). Multipath: for every large flat
//!    surface (floor, ceiling, long walls) that the bounce point lies on, the
//!    scatterer's mirror image adds a "mixed" path (out direct, back via the
//!    mirror, and the reverse: range (R + R')/2, amplitude x fresnel x
//!    multipath_gain x R/R') and a double bounce (range R', amplitude x
//!    fresnel^2 x multipath_gain x (R/R')^2): delayed, weaker copies.
//!    Doppler: a static scene seen from a radar moving at `v` (radar frame)
//!    has range rate `-u . v` along the (unit) direction `u`; the heat
//!    volume's Doppler channel is this range rate, m/s: **negative when
//!    approaching**.
//! 3. **Snapshot** ([`RadarSim::render`]). Every echo adds, to the
//!    range-Doppler-virtual-element cube, its amplitude times the exact
//!    Hann-windowed 256-point range DFT response (6 bins around its range)
//!    times the Hann-windowed 16-point Doppler DFT response (5 bins around
//!    its velocity, aliased past +-v_max) times the phase of each virtual
//!    element `exp(j pi g (tx . u_tx + rx . u_rx))` of the real MMWCAS array
//!    (positions from `AntennaConfig`, half-wavelength units), plus the
//!    TDM-MIMO phase `exp(j 2 pi f_d k T_chirp)` of transmitter slot k (the
//!    chain of REFERENCE section 3 does not compensate it). Where several
//!    (tx, rx) pairs share a virtual position the first (in firing order)
//!    is kept: 86 azimuth positions on the main row plus three sparse rows
//!    at elevation 1, 4 and 6, 134 elements. Thermal noise is white complex
//!    Gaussian at the ADC (`noise_sigma` counts per I/Q component), passed
//!    through the same windows (so neighbouring range and Doppler bins are
//!    correlated exactly as in the real chain).
//! 4. **Beamforming.** Per (range, Doppler) cell, a zero-padded 128-point
//!    FFT over azimuth positions per elevation row, then an exact DFT over
//!    the (sparse) elevation rows, evaluated at the sines of the
//!    `heatmap_cfg` angle tables. `g`, the antenna pitch in carrier
//!    half-wavelengths, is read from the azimuth table (its sine step is
//!    `2 / (128 g)`; g = 1.0132 for the MMWCAS tables), so a target appears
//!    in the bin whose table angle is its direction. No angle window: the
//!    sidelobes and the elevation ambiguity of the sparse array are those
//!    of the real chain.
//! 5. **Doppler collapse**, as the real chain: intensity = peak magnitude
//!    over the 16 Doppler bins, Doppler = velocity of that bin,
//!    `(d - 8) * v_res`.
//!
//! **Intensity scale.** The intensity is the magnitude of the unnormalised
//! FFT chain applied to ADC counts (range FFT gain 128 for Hann, Doppler 8,
//! angle up to 134), times `intensity_scale` (default 1). With the default
//! `noise_sigma = 2` the noise-only beam before the collapse is circular
//! complex Gaussian with rms `sqrt(2 * 134) * 64 * 2 * 3/8 = 786`
//! ([`RadarSim::noise_rms`]); after the peak over Doppler the noise floor's
//! mean is 1.73x that (measured; the max of 16 Hann-correlated Rayleigh values). A point echo of amplitude A counts peaks at
//! `A * 128 * 8 * 134`. CFAR calibration against real numbers is issue 5:
//! the physical knobs are in [`RadarModel`].
//!
//! **Calibration (issue 5).** The defaults of [`RadarModel`] were chosen so
//! that 3D CA-CFAR (the `cfar` plugin's defaults) scores on generated
//! hallway and lab sequences what it scores on real ColoRadar data in the
//! thesis (AbsRel 0.30-0.45, RMSE 1.5-1.9 m, delta < 1.25 0.48-0.65): thermal
//! noise 2 counts rms (strong walls 45-50 dB over the floor, the dynamic
//! range of real cascade heat maps) and a residual calibration error of
//! 15 deg / 1 dB rms per channel, which lifts the angular sidelobes to about
//! -33 dB of the peak power (its mean over all directions), as an imperfectly calibrated cascade has them. The
//! sweep and its table are in `docs/calibration/`. With ideal channels
//! (`channel_phase_error_deg = 0`) CFAR scores far better than on real data:
//! the simulator would be too easy.

use crate::math::{Rand, Stream, V3, add as add3, dot, norm, rng_for, scale, sub};
use crate::scene::Scene;
use radarflow_kinds::Pose;
use radarflow_kinds::coloradar::Calibration;
use rustfft::num_complex::Complex32;
use rustfft::{Fft, FftPlanner};
use std::f64::consts::PI;
use std::ops::Range;
use std::sync::Arc;

/// The physical parameters of the radar model, with documented defaults.
#[derive(Clone, Debug, PartialEq)]
pub struct RadarModel {
    /// Thermal noise at the ADC, counts rms per I/Q component (default 2).
    pub noise_sigma: f64,
    /// Beat-signal amplitude, ADC counts, of a 1 m^2 cross-section at 1 m
    /// on boresight (default 50: a concrete wall at 4 m stands about 47-52 dB
    /// over the noise floor at normal incidence).
    pub reflectivity_scale: f64,
    /// Extra amplitude factor of multipath bounces on top of the mirror's
    /// Fresnel coefficient (default 0.5; 0 turns multipath off).
    pub multipath_gain: f64,
    /// Fraction of each scatterer's power that is Rayleigh (complex
    /// Gaussian) speckle, 0..1 (default 1).
    pub speckle: f64,
    /// Two-way element pattern in azimuth: amplitude x cos(az)^exponent
    /// (default 0.8: -3 dB two-way at +-50 deg, a wide patch).
    pub element_exponent_azimuth: f64,
    /// Two-way element pattern in elevation: amplitude x cos(el)^exponent
    /// (default 5.6: -3 dB two-way at +-20 deg; the board's series-fed
    /// patches are narrow in elevation, which keeps the floor and ceiling
    /// near nadir and zenith weak).
    pub element_exponent_elevation: f64,
    /// Rays across sin(azimuth) (default 128: one per azimuth bin).
    pub rays_azimuth: usize,
    /// Rays across sin(elevation) (default 32: one per elevation bin).
    pub rays_elevation: usize,
    /// Most scatterers one ray cell is split into (default 12).
    pub max_subsamples: usize,
    /// Apply the TDM-MIMO motion phase per transmitter slot (default true).
    pub tdm_motion_phase: bool,
    /// Echoes whose peak would be below this fraction of the noise rms are
    /// skipped (default 0.01; their summed power is negligible).
    pub min_echo_snr: f64,
    /// Multiplies the output intensity (default 1).
    pub intensity_scale: f64,
    /// Residual phase error of each (tx, rx) channel after calibration, deg
    /// rms (default 15). A fixed property of one board: drawn once from a
    /// fixed seed, the same for every sequence. It raises the angular
    /// sidelobe floor (about `sigma^2 / 134` of the peak power for
    /// `sigma` in radians) as the imperfect phase/frequency calibration of a
    /// real cascade does.
    pub channel_phase_error_deg: f64,
    /// Residual gain error of each (tx, rx) channel after calibration, dB rms
    /// (default 1), drawn with the phase error.
    pub channel_gain_error_db: f64,
}

impl Default for RadarModel {
    fn default() -> Self {
        RadarModel {
            noise_sigma: 2.0,
            reflectivity_scale: 50.0,
            multipath_gain: 0.5,
            speckle: 1.0,
            element_exponent_azimuth: 0.8,
            element_exponent_elevation: 5.6,
            rays_azimuth: 128,
            rays_elevation: 32,
            max_subsamples: 12,
            tdm_motion_phase: true,
            min_echo_snr: 0.01,
            intensity_scale: 1.0,
            channel_phase_error_deg: 15.0,
            channel_gain_error_db: 1.0,
        }
    }
}

impl RadarModel {
    /// No noise, no speckle, no multipath (for tests of the array response).
    pub fn noiseless() -> Self {
        RadarModel {
            noise_sigma: 0.0,
            speckle: 0.0,
            multipath_gain: 0.0,
            channel_phase_error_deg: 0.0,
            channel_gain_error_db: 0.0,
            ..RadarModel::default()
        }
    }
}

/// A delayed copy within one [`Echo`]: range, range rate and amplitude.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tap {
    /// Half the path length, m (what the range FFT measures).
    pub range: f64,
    /// Rate of change of `range`, m/s (negative: approaching).
    pub radial_velocity: f64,
    /// Complex beat-signal amplitude, ADC counts (before the element
    /// pattern): real part.
    pub re: f64,
    /// Imaginary part.
    pub im: f64,
}

/// Propagation paths that leave and arrive along one pair of directions:
/// the scatterers of one ray cell (or their mirror images), each a [`Tap`].
/// Sharing the directions, they share the virtual array's steering vector.
#[derive(Clone, Debug, PartialEq)]
pub struct Echo {
    /// Unit direction the wave leaves the transmitters in (radar frame).
    pub dir_tx: V3,
    /// Unit direction the wave arrives at the receivers from (radar frame).
    pub dir_rx: V3,
    /// The delayed copies.
    pub taps: Vec<Tap>,
}

impl Echo {
    /// A direct echo from a point at `p` (radar frame) with a real
    /// amplitude, seen from a radar moving at `v` (radar frame).
    pub fn point(p: V3, amplitude: f64, v: V3) -> Echo {
        let r = norm(p);
        let u = scale(p, 1.0 / r);
        Echo {
            dir_tx: u,
            dir_rx: u,
            taps: vec![Tap {
                range: r,
                radial_velocity: -dot(u, v),
                re: amplitude,
                im: 0.0,
            }],
        }
    }
}

/// One virtual element kept on the imaging grid.
#[derive(Clone, Copy, Debug)]
struct Element {
    az: usize,
    row: usize,
    tx: usize,
    rx: usize,
}

const LUT_HALF: f64 = 4.0;
const LUT_STEPS: f64 = 512.0;

/// Hann-windowed N-point DFT response at `eps` bins off a tone.
fn hann_response(eps: f64, n: usize) -> (f64, f64) {
    let nf = n as f64;
    let dirichlet = |x: f64| -> (f64, f64) {
        let den = (PI * x / nf).sin();
        let mag = if den.abs() < 1e-12 {
            nf
        } else {
            (PI * x).sin() / den
        };
        let ph = PI * x * (nf - 1.0) / nf;
        (mag * ph.cos(), mag * ph.sin())
    };
    let (a, b, c) = (dirichlet(eps), dirichlet(eps + 1.0), dirichlet(eps - 1.0));
    (
        0.5 * a.0 - 0.25 * (b.0 + c.0),
        0.5 * a.1 - 0.25 * (b.1 + c.1),
    )
}

/// A table of [`hann_response`] over [-4, 4] bins, linearly interpolated.
struct ResponseTable {
    values: Vec<(f64, f64)>,
}

impl ResponseTable {
    fn new(n: usize) -> Self {
        let count = (2.0 * LUT_HALF * LUT_STEPS) as usize + 2;
        ResponseTable {
            values: (0..count)
                .map(|i| hann_response(-LUT_HALF + i as f64 / LUT_STEPS, n))
                .collect(),
        }
    }

    #[inline]
    fn at(&self, eps: f64) -> (f64, f64) {
        let x = ((eps + LUT_HALF) * LUT_STEPS).clamp(0.0, (self.values.len() - 2) as f64);
        let i = x as usize;
        let f = x - i as f64;
        let (a, b) = (self.values[i], self.values[i + 1]);
        (a.0 + f * (b.0 - a.0), a.1 + f * (b.1 - a.1))
    }
}

/// Range bins rendered by one thread: (intensity, Doppler) per [bin][elev][azim].
type Chunk = (Range<usize>, Vec<(f32, f32)>);

/// The simulator of one cascade radar: geometry, waveform and model.
pub struct RadarSim {
    /// The physical parameters.
    pub model: RadarModel,
    n_range: usize,
    n_az: usize,
    n_el: usize,
    n_samples: usize,
    n_chirps: usize,
    range_bin: f64,
    wavelength: f64,
    v_res: f64,
    chirp_cycle: f64,
    g: f64,
    tx: Vec<[f64; 2]>,
    rx: Vec<[f64; 2]>,
    elements: Vec<Element>,
    /// Complex gain error of each (tx, rx) channel, `[tx * n_rx + rx]`.
    channel_error: Vec<(f64, f64)>,
    row_positions: Vec<usize>,
    az_pretwiddle: Vec<Complex32>,
    /// [elevation bin][row]
    el_phasor: Vec<Vec<Complex32>>,
    fft: Arc<dyn Fft<f32>>,
    range_lut: ResponseTable,
    doppler_lut: ResponseTable,
    azimuth: Vec<f32>,
    elevation: Vec<f32>,
    ranges: Vec<f32>,
}

/// An evenly-spaced-in-sine table's first sine and step.
fn sine_grid(table: &[f64], what: &str) -> Result<(f64, f64), String> {
    let n = table.len();
    if n < 2 {
        return Err(format!("{what} table has {n} bins"));
    }
    let s: Vec<f64> = table.iter().map(|a| a.sin()).collect();
    let step = (s[n - 1] - s[0]) / (n - 1) as f64;
    if step <= 0.0 {
        return Err(format!("{what} table is not ascending"));
    }
    for (i, &x) in s.iter().enumerate() {
        if (x - (s[0] + step * i as f64)).abs() > 1e-4 * step.max(1e-3) * n as f64 {
            return Err(format!(
                "{what} table is not evenly spaced in sine (bin {i}): the FFT beamformer needs it"
            ));
        }
    }
    Ok((s[0], step))
}

impl RadarSim {
    /// A simulator for the radar described by `calib` (angle tables, range
    /// bins, antenna positions, waveform).
    pub fn new(calib: &Calibration, model: RadarModel) -> Result<RadarSim, String> {
        let h = &calib.heatmap;
        let w = &calib.waveform;
        let a = &calib.antenna;
        let (s_az0, step_az) = sine_grid(&h.azimuth_bins, "azimuth")?;
        let n_az = h.num_azimuth_bins;
        let g = 2.0 / (n_az as f64 * step_az);
        let s_el: Vec<f64> = h.elevation_bins.iter().map(|e| e.sin()).collect();
        // Virtual array on the integer grid, first pair per position kept.
        let int = |x: f64, what: &str| -> Result<usize, String> {
            let r = x.round();
            if (x - r).abs() > 1e-6 || r < 0.0 {
                return Err(format!(
                    "antenna {what} position {x} is not a non-negative integer number of half wavelengths"
                ));
            }
            Ok(r as usize)
        };
        let mut seen = std::collections::HashSet::new();
        let mut raw = Vec::new();
        for (ti, t) in a.tx.iter().enumerate() {
            for (ri, r) in a.rx.iter().enumerate() {
                let az = int(t[0] + r[0], "azimuth")?;
                let el = int(t[1] + r[1], "elevation")?;
                if az >= n_az {
                    return Err(format!(
                        "virtual azimuth position {az} does not fit {n_az} bins"
                    ));
                }
                if seen.insert((az, el)) {
                    raw.push((az, el, ti, ri));
                }
            }
        }
        let mut row_positions: Vec<usize> = raw.iter().map(|x| x.1).collect();
        row_positions.sort_unstable();
        row_positions.dedup();
        let elements = raw
            .iter()
            .map(|&(az, el, tx, rx)| Element {
                az,
                row: row_positions.iter().position(|&p| p == el).unwrap_or(0),
                tx,
                rx,
            })
            .collect();
        let cis = |ph: f64| Complex32::new(ph.cos() as f32, ph.sin() as f32);
        let az_pretwiddle = (0..n_az).map(|p| cis(-PI * g * p as f64 * s_az0)).collect();
        let el_phasor = s_el
            .iter()
            .map(|&s| {
                row_positions
                    .iter()
                    .map(|&p| cis(-PI * g * p as f64 * s))
                    .collect()
            })
            .collect();
        let fft = FftPlanner::new().plan_fft_forward(n_az);
        let n_tx = a.tx.len();
        // One board's residual calibration error, the same in every run.
        let mut board = rng_for(0x00B0_A2D0, Stream::Radar, u64::MAX);
        let channel_error = (0..n_tx * a.rx.len())
            .map(|_| {
                let (p, g) = board.normal_pair();
                let phase = (p * model.channel_phase_error_deg).to_radians();
                let gain = 10f64.powf(g * model.channel_gain_error_db / 20.0);
                (gain * phase.cos(), gain * phase.sin())
            })
            .collect();
        let chirp_cycle = w.idle_time + w.ramp_end_time;
        let wavelength = w.wavelength();
        let v_res = wavelength / (2.0 * w.num_chirps_per_frame as f64 * n_tx as f64 * chirp_cycle);
        Ok(RadarSim {
            model,
            n_range: h.num_range_bins,
            n_az,
            n_el: h.num_elevation_bins,
            n_samples: w.num_adc_samples_per_chirp,
            n_chirps: w.num_chirps_per_frame,
            range_bin: h.range_bin_width,
            wavelength,
            v_res,
            chirp_cycle,
            g,
            tx: a.tx.clone(),
            rx: a.rx.clone(),
            elements,
            channel_error,
            row_positions,
            az_pretwiddle,
            el_phasor,
            fft,
            range_lut: ResponseTable::new(w.num_adc_samples_per_chirp),
            doppler_lut: ResponseTable::new(w.num_chirps_per_frame),
            azimuth: h.azimuth_bins.iter().map(|&x| x as f32).collect(),
            elevation: h.elevation_bins.iter().map(|&x| x as f32).collect(),
            ranges: h.ranges().iter().map(|&x| x as f32).collect(),
        })
    }

    /// (elevation, azimuth, range) bins of the full volume.
    pub fn dims(&self) -> (usize, usize, usize) {
        (self.n_el, self.n_az, self.n_range)
    }

    /// Azimuth bin centres, radians.
    pub fn azimuth(&self) -> &[f32] {
        &self.azimuth
    }

    /// Elevation bin centres, radians.
    pub fn elevation(&self) -> &[f32] {
        &self.elevation
    }

    /// Range bin centres, m.
    pub fn ranges(&self) -> &[f32] {
        &self.ranges
    }

    /// Doppler resolution, m/s (0.2247 for the MMWCAS waveform).
    pub fn velocity_resolution(&self) -> f64 {
        self.v_res
    }

    /// Virtual elements kept on the grid (134 for the MMWCAS).
    pub fn num_elements(&self) -> usize {
        self.elements.len()
    }

    /// Antenna pitch in carrier half-wavelengths, read from the tables.
    pub fn pitch_factor(&self) -> f64 {
        self.g
    }

    /// Distinct elevation positions of the virtual array (0, 1, 4, 6).
    pub fn elevation_rows(&self) -> &[usize] {
        &self.row_positions
    }

    /// Virtual element positions (azimuth, elevation), half-wavelength units.
    pub fn element_positions(&self) -> Vec<(usize, usize)> {
        self.elements
            .iter()
            .map(|e| (e.az, self.row_positions[e.row]))
            .collect()
    }

    /// Peak beam magnitude of a unit-amplitude point echo on the grid.
    pub fn point_gain(&self) -> f64 {
        (self.n_samples as f64 / 2.0) * (self.n_chirps as f64 / 2.0) * self.elements.len() as f64
    }

    /// Rms magnitude of a noise-only beam before the Doppler collapse:
    /// `sqrt(2 * elements) * sqrt(samples * chirps) * noise_sigma * 3/8`.
    pub fn noise_rms(&self) -> f64 {
        let per_axis = 3.0 / 8.0;
        (2.0 * self.elements.len() as f64).sqrt()
            * ((self.n_samples * self.n_chirps) as f64).sqrt()
            * self.model.noise_sigma
            * per_axis
    }

    /// Two-way amplitude pattern of the elements toward unit direction `u`
    /// (radar frame).
    pub fn element_pattern(&self, u: V3) -> f64 {
        if u[0] <= 0.0 {
            return 0.0;
        }
        let cos_el = (1.0 - u[2] * u[2]).max(0.0).sqrt();
        let cos_az = (u[0] / cos_el.max(1e-12)).min(1.0);
        let m = &self.model;
        cos_az.powf(m.element_exponent_azimuth) * cos_el.powf(m.element_exponent_elevation)
    }

    /// Farthest range that reaches the kept bins, m.
    pub fn max_range(&self) -> f64 {
        (self.n_range + 3) as f64 * self.range_bin
    }

    /// Samples the scene's scatterers seen from `pose` (T_world<-radar) and
    /// returns their echoes (direct and multipath); `v` is the radar's
    /// velocity in its own frame.
    pub fn echoes(&self, scene: &Scene, pose: &Pose, v: V3, rng: &mut Rand) -> Vec<Echo> {
        self.echoes_with_motion(scene, pose, v, rng, &|_, _| [0.0; 3])
    }

    /// [`RadarSim::echoes`] of a scene with moving patches: `target_velocity(patch, point)`
    /// is the world-frame velocity of a surface point, and its echoes get the
    /// range rate `-u . (v - v_target)` (multipath copies use the same
    /// relative velocity; see [`crate::movers`]).
    pub fn echoes_with_motion(
        &self,
        scene: &Scene,
        pose: &Pose,
        v_sensor: V3,
        rng: &mut Rand,
        target_velocity: &dyn Fn(usize, V3) -> V3,
    ) -> Vec<Echo> {
        let m = &self.model;
        let inv = pose.inverse();
        let o = pose.translation;
        let r_max = self.max_range();
        let mirrors: Vec<usize> = if m.multipath_gain > 0.0 {
            (0..scene.patches.len())
                .filter(|&i| {
                    let p = &scene.patches[i];
                    p.mirror && p.plane_distance(o).abs() < r_max
                })
                .collect()
        } else {
            Vec::new()
        };
        let (na, ne) = (m.rays_azimuth, m.rays_elevation);
        let (du, dv) = (2.0 / na as f64, 2.0 / ne as f64);
        let skip_below = m.min_echo_snr * self.noise_rms() / self.point_gain();
        let k4 = 4.0 * PI / self.wavelength;
        let tap = |range: f64, vel: f64, a: f64, (sr, si): (f64, f64)| {
            let (ps, pc) = (k4 * range).sin_cos();
            let (cr, ci) = (a * sr, a * si);
            Tap {
                range,
                radial_velocity: vel,
                re: cr * pc - ci * ps,
                im: cr * ps + ci * pc,
            }
        };
        let strong = |taps: &[Tap]| {
            taps.iter()
                .map(|t| (t.re * t.re + t.im * t.im).sqrt())
                .sum::<f64>()
                >= skip_below
        };
        let mut out = Vec::new();
        // (point, range, amplitude, speckle) of the cell being traced
        let mut pts: Vec<(V3, f64, f64, (f64, f64))> = Vec::new();
        for ia in 0..na {
            for ie in 0..ne {
                let uy = -1.0 + (ia as f64 + rng.uniform()) * du;
                let uz = -1.0 + (ie as f64 + rng.uniform()) * dv;
                let q = uy * uy + uz * uz;
                if q >= 0.98 {
                    continue;
                }
                let ux = (1.0 - q).sqrt();
                let d_omega = du * dv / ux;
                let u_r = [ux, uy, uz];
                let dir = pose.rotate(u_r);
                let mut origin = o;
                let mut trans = 1.0;
                for _layer in 0..3 {
                    let remaining = r_max - norm(sub(origin, o));
                    let Some(hit) = scene.cast(origin, dir, remaining, |_| false) else {
                        break;
                    };
                    let patch = &scene.patches[hit.patch];
                    let r = norm(sub(hit.point, o));
                    let c = dot(hit.normal, dir).abs().max(1e-3);
                    let extent = r * (1.0 - c * c).sqrt() / c * dv.max(du);
                    let k = ((extent / (0.5 * self.range_bin)).ceil() as usize)
                        .clamp(1, m.max_subsamples.max(1));
                    let sigma0 = patch.material.backscatter(c);
                    pts.clear();
                    let mut add = |p: V3, area: f64, rng: &mut Rand| {
                        let rr = norm(sub(p, o));
                        if !(0.05..=r_max).contains(&rr) {
                            return;
                        }
                        let amp = m.reflectivity_scale * (sigma0 * area).sqrt() / (rr * rr) * trans;
                        let sp = if m.speckle > 0.0 {
                            let (a, b) = rng.normal_pair();
                            let s = (m.speckle / 2.0).sqrt();
                            ((1.0 - m.speckle).sqrt() + s * a, s * b)
                        } else {
                            (1.0, 0.0)
                        };
                        pts.push((p, rr, amp, sp));
                    };
                    if k == 1 {
                        add(hit.point, r * r * d_omega / c, rng);
                    } else {
                        for _ in 0..k {
                            let sy = -1.0 + (ia as f64 + rng.uniform()) * du;
                            let sz = -1.0 + (ie as f64 + rng.uniform()) * dv;
                            let sq = sy * sy + sz * sz;
                            if sq >= 1.0 {
                                continue;
                            }
                            let sd = pose.rotate([(1.0 - sq).sqrt(), sy, sz]);
                            if let Some(t) = patch.intersect(o, sd, r_max) {
                                add(add3(o, scale(sd, t)), t * t * d_omega / c / k as f64, rng);
                            }
                        }
                    }
                    let v = sub(v_sensor, inv.rotate(target_velocity(hit.patch, hit.point)));
                    let vel = -dot(u_r, v);
                    let taps: Vec<Tap> = pts
                        .iter()
                        .map(|&(_, rr, a, sp)| tap(rr, vel, a, sp))
                        .collect();
                    if strong(&taps) {
                        out.push(Echo {
                            dir_tx: u_r,
                            dir_rx: u_r,
                            taps,
                        });
                    }
                    for &mi in &mirrors {
                        let mp = &scene.patches[mi];
                        let (ds, dp) = (mp.plane_distance(o), mp.plane_distance(hit.point));
                        if ds * dp <= 0.0 || dp.abs() < 0.05 || ds.abs() < 0.05 {
                            continue;
                        }
                        let di = sub(sub(hit.point, scale(mp.normal, 2.0 * dp)), o);
                        let bounce = add3(o, scale(di, ds / (ds + dp)));
                        if !mp.contains(bounce) {
                            continue;
                        }
                        let u_i = inv.rotate(scale(di, 1.0 / norm(di)));
                        let gamma = mp.material.props().fresnel * m.multipath_gain;
                        let (vm, vd) = (-(dot(u_r, v) + dot(u_i, v)) / 2.0, -dot(u_i, v));
                        let (mut mixed, mut double) = (Vec::new(), Vec::new());
                        for &(p, rr, a, sp) in &pts {
                            let ri =
                                norm(sub(sub(p, scale(mp.normal, 2.0 * mp.plane_distance(p))), o));
                            if (rr + ri) / 2.0 <= r_max {
                                mixed.push(tap((rr + ri) / 2.0, vm, a * gamma * rr / ri, sp));
                            }
                            if ri <= r_max {
                                double.push(tap(
                                    ri,
                                    vd,
                                    a * gamma * gamma * (rr / ri) * (rr / ri),
                                    sp,
                                ));
                            }
                        }
                        if strong(&mixed) {
                            out.push(Echo {
                                dir_tx: u_r,
                                dir_rx: u_i,
                                taps: mixed.clone(),
                            });
                            out.push(Echo {
                                dir_tx: u_i,
                                dir_rx: u_r,
                                taps: mixed,
                            });
                        }
                        if strong(&double) {
                            out.push(Echo {
                                dir_tx: u_i,
                                dir_rx: u_i,
                                taps: double,
                            });
                        }
                    }
                    let tr = patch.material.props().transmission;
                    if tr <= 0.0 {
                        break;
                    }
                    trans *= tr;
                    origin = add3(hit.point, scale(dir, 1e-4));
                }
            }
        }
        out
    }

    /// Adds the echoes' contributions for range bins `bins` to a snapshot
    /// cube laid out `[range bin - bins.start][doppler][element]`, planar.
    fn accumulate(&self, echoes: &[Echo], bins: Range<usize>, re: &mut [f32], im: &mut [f32]) {
        let nel = self.elements.len();
        let nd = self.n_chirps;
        let m = &self.model;
        let mut ere = vec![0f32; nel];
        let mut eim = vec![0f32; nel];
        let mut tx_ph = vec![(0.0f64, 0.0f64); self.tx.len()];
        let n_rx = self.rx.len();
        let mut rx_ph = vec![(0.0f64, 0.0f64); n_rx];
        let mut coef: Vec<(f64, f64)> = Vec::new();
        let half_d = (nd / 2) as f64;
        for e in echoes {
            let Some(first) = e.taps.first() else {
                continue;
            };
            // Main lobe of the Hann range response: FFT bins floor(beta) - 1 ..= floor(beta) + 2.
            let (mut kmin, mut kmax) = (i64::MAX, i64::MIN);
            for t in &e.taps {
                let k0 = (t.range / self.range_bin).floor() as i64;
                kmin = kmin.min(k0 - 1);
                kmax = kmax.max(k0 + 2);
            }
            let lo = kmin.max(bins.start as i64 + 1);
            let hi = kmax.min(bins.end as i64);
            if lo > hi {
                continue;
            }
            let pat = (self.element_pattern(e.dir_tx) * self.element_pattern(e.dir_rx)).sqrt();
            if pat == 0.0 {
                continue;
            }
            coef.clear();
            coef.resize((hi - lo + 1) as usize, (0.0, 0.0));
            for t in &e.taps {
                let beta = t.range / self.range_bin;
                let k0 = beta.floor() as i64;
                for k in (k0 - 1).max(lo)..=(k0 + 2).min(hi) {
                    let (rr, ri) = self.range_lut.at(beta - k as f64);
                    let c = &mut coef[(k - lo) as usize];
                    c.0 += (t.re * rr - t.im * ri) * pat;
                    c.1 += (t.re * ri + t.im * rr) * pat;
                }
            }
            let vel = first.radial_velocity;
            let f_d = 2.0 * vel / self.wavelength;
            let pg = PI * self.g;
            for (k, t) in self.tx.iter().enumerate() {
                let mut ph = pg * (t[0] * e.dir_tx[1] + t[1] * e.dir_tx[2]);
                if m.tdm_motion_phase {
                    ph += 2.0 * PI * f_d * k as f64 * self.chirp_cycle;
                }
                tx_ph[k] = ph.sin_cos();
            }
            for (k, r) in self.rx.iter().enumerate() {
                rx_ph[k] = (pg * (r[0] * e.dir_rx[1] + r[1] * e.dir_rx[2])).sin_cos();
            }
            for ((er, ei), el) in ere.iter_mut().zip(eim.iter_mut()).zip(&self.elements) {
                let (s1, c1) = tx_ph[el.tx];
                let (s2, c2) = rx_ph[el.rx];
                let (pr, pi) = (c1 * c2 - s1 * s2, s1 * c2 + c1 * s2);
                let (gr, gi) = self.channel_error[el.tx * n_rx + el.rx];
                *er = (pr * gr - pi * gi) as f32;
                *ei = (pr * gi + pi * gr) as f32;
            }
            // Main lobe of the Doppler response (shifted index d: velocity (d - nd/2) v_res).
            let bd = vel / self.v_res;
            let mut dop = [(0usize, 0.0f64, 0.0f64); 4];
            let mut n_dop = 0;
            for d in 0..nd {
                let eps = (bd - (d as f64 - half_d) + half_d).rem_euclid(nd as f64) - half_d;
                if eps.abs() < 2.0 && n_dop < 4 {
                    let (r, i) = self.doppler_lut.at(eps);
                    dop[n_dop] = (d, r, i);
                    n_dop += 1;
                }
            }
            for (ki, &(xr, xi)) in coef.iter().enumerate() {
                if xr == 0.0 && xi == 0.0 {
                    continue;
                }
                let rb = (lo as usize + ki) - 1 - bins.start;
                for &(d, dr, di) in &dop[..n_dop] {
                    let (cr, ci) = ((xr * dr - xi * di) as f32, (xr * di + xi * dr) as f32);
                    let base = (rb * nd + d) * nel;
                    let (sr, si) = (&mut re[base..base + nel], &mut im[base..base + nel]);
                    for ((a, b), (x, y)) in sr
                        .iter_mut()
                        .zip(si.iter_mut())
                        .zip(ere.iter().zip(eim.iter()))
                    {
                        *a += cr * x - ci * y;
                        *b += cr * y + ci * x;
                    }
                }
            }
        }
    }

    /// Adds windowed thermal noise for range bins `bins`; row k of the
    /// unwindowed noise comes from its own random stream, so the result does
    /// not depend on how bins are split between threads.
    fn add_noise(&self, seed: u64, frame: u64, bins: Range<usize>, re: &mut [f32], im: &mut [f32]) {
        if self.model.noise_sigma <= 0.0 {
            return;
        }
        let nel = self.elements.len();
        let nd = self.n_chirps;
        let sd = self.model.noise_sigma * ((self.n_samples * self.n_chirps) as f64).sqrt();
        let row = |k: usize| -> Vec<(f32, f32)> {
            let mut r = rng_for(seed, Stream::Radar, (frame << 20) | (1 << 19) | k as u64);
            (0..nd * nel)
                .map(|_| {
                    let (a, b) = r.normal_pair();
                    ((a * sd) as f32, (b * sd) as f32)
                })
                .collect()
        };
        // FFT bin k = heatmap bin + 1; windowing mixes k-1, k, k+1.
        let mut prev = row(bins.start);
        let mut cur = row(bins.start + 1);
        let mut tmp = vec![(0f32, 0f32); nd * nel];
        for (bi, b) in bins.clone().enumerate() {
            let next = row(b + 2);
            for i in 0..nd * nel {
                tmp[i] = (
                    0.5 * cur[i].0 - 0.25 * (prev[i].0 + next[i].0),
                    0.5 * cur[i].1 - 0.25 * (prev[i].1 + next[i].1),
                );
            }
            let base = bi * nd * nel;
            for d in 0..nd {
                let (dm, dp) = ((d + nd - 1) % nd, (d + 1) % nd);
                for n in 0..nel {
                    let (a, l, r) = (tmp[d * nel + n], tmp[dm * nel + n], tmp[dp * nel + n]);
                    re[base + d * nel + n] += 0.5 * a.0 - 0.25 * (l.0 + r.0);
                    im[base + d * nel + n] += 0.5 * a.1 - 0.25 * (l.1 + r.1);
                }
            }
            prev = cur;
            cur = next;
        }
    }

    /// The complex beams of range bin `b` of a snapshot chunk: `[doppler][elev
    /// in elev][azim]`.
    fn beams_of(
        &self,
        re: &[f32],
        im: &[f32],
        bi: usize,
        elev: &Range<usize>,
        out: &mut Vec<Complex32>,
        scratch: &mut [Complex32],
    ) {
        let nel = self.elements.len();
        let nd = self.n_chirps;
        let na = self.n_az;
        let nrows = self.row_positions.len();
        let ne = elev.len();
        out.clear();
        out.resize(nd * ne * na, Complex32::new(0.0, 0.0));
        let mut rows = vec![Complex32::new(0.0, 0.0); nrows * na];
        for d in 0..nd {
            rows.iter_mut().for_each(|x| *x = Complex32::new(0.0, 0.0));
            let base = (bi * nd + d) * nel;
            for (n, el) in self.elements.iter().enumerate() {
                let v = Complex32::new(re[base + n], im[base + n]);
                rows[el.row * na + el.az] = v * self.az_pretwiddle[el.az];
            }
            for r in 0..nrows {
                self.fft
                    .process_with_scratch(&mut rows[r * na..(r + 1) * na], scratch);
            }
            for (ei, e) in elev.clone().enumerate() {
                let ph = &self.el_phasor[e];
                let o = &mut out[(d * ne + ei) * na..(d * ne + ei + 1) * na];
                for (r, p) in ph.iter().enumerate() {
                    let row = &rows[r * na..(r + 1) * na];
                    for a in 0..na {
                        o[a] += row[a] * p;
                    }
                }
            }
        }
    }

    /// Renders the heat volume of `echoes` plus thermal noise (stream
    /// (`seed`, `frame`)) for elevation bins `elev` into `out`, laid out
    /// `[elev.len()][128][128][2]`, using up to `threads` threads. The
    /// result does not depend on `threads`.
    pub fn render(
        &self,
        echoes: &[Echo],
        seed: u64,
        frame: u64,
        elev: Range<usize>,
        threads: usize,
        out: &mut [f32],
    ) {
        let (na, nr) = (self.n_az, self.n_range);
        let ne = elev.len();
        assert!(
            elev.end <= self.n_el,
            "elevation bins {elev:?} outside 0..{}",
            self.n_el
        );
        assert_eq!(out.len(), ne * na * nr * 2, "output buffer size");
        let threads = threads.clamp(1, nr);
        let chunk = nr.div_ceil(threads);
        let parts: Vec<Range<usize>> = (0..threads)
            .map(|t| (t * chunk).min(nr)..((t + 1) * chunk).min(nr))
            .filter(|r| !r.is_empty())
            .collect();
        let work = |bins: Range<usize>| -> Vec<(f32, f32)> {
            let nel = self.elements.len();
            let size = bins.len() * self.n_chirps * nel;
            let (mut re, mut im) = (vec![0f32; size], vec![0f32; size]);
            self.accumulate(echoes, bins.clone(), &mut re, &mut im);
            self.add_noise(seed, frame, bins.clone(), &mut re, &mut im);
            let mut beams = Vec::new();
            let mut scratch = vec![Complex32::new(0.0, 0.0); self.fft.get_inplace_scratch_len()];
            // [bin][e][a] -> (intensity, doppler)
            let mut res = vec![(0f32, 0f32); bins.len() * ne * na];
            let scale = self.model.intensity_scale as f32;
            let half = (self.n_chirps / 2) as f32;
            for bi in 0..bins.len() {
                self.beams_of(&re, &im, bi, &elev, &mut beams, &mut scratch);
                let cell = &mut res[bi * ne * na..(bi + 1) * ne * na];
                let mut best = vec![(-1f32, 0usize); ne * na];
                for d in 0..self.n_chirps {
                    let b = &beams[d * ne * na..(d + 1) * ne * na];
                    for (x, bst) in b.iter().zip(best.iter_mut()) {
                        let p = x.norm_sqr();
                        if p > bst.0 {
                            *bst = (p, d);
                        }
                    }
                }
                for (c, (p, d)) in cell.iter_mut().zip(best) {
                    *c = (p.sqrt() * scale, (d as f32 - half) * self.v_res as f32);
                }
            }
            res
        };
        let results: Vec<Chunk> = if parts.len() == 1 {
            vec![(parts[0].clone(), work(parts[0].clone()))]
        } else {
            std::thread::scope(|s| {
                let handles: Vec<_> = parts
                    .iter()
                    .map(|p| {
                        let p = p.clone();
                        let w = &work;
                        s.spawn(move || (p.clone(), w(p)))
                    })
                    .collect();
                handles
                    .into_iter()
                    .map(|h| h.join().expect("radar render thread panicked"))
                    .collect()
            })
        };
        for (bins, res) in results {
            for (bi, r) in bins.enumerate() {
                let cell = &res[bi * ne * na..(bi + 1) * ne * na];
                for e in 0..ne {
                    for a in 0..na {
                        let (i, v) = cell[e * na + a];
                        let idx = ((e * na + a) * nr + r) * 2;
                        out[idx] = i;
                        out[idx + 1] = v;
                    }
                }
            }
        }
    }

    /// One full frame: scatterers of `scene` seen from `pose` (T_world<-radar)
    /// moving at `v` (radar frame), rendered for elevation bins `elev`.
    #[allow(clippy::too_many_arguments)]
    pub fn frame(
        &self,
        scene: &Scene,
        pose: &Pose,
        v: V3,
        seed: u64,
        frame: u64,
        elev: Range<usize>,
        threads: usize,
        out: &mut [f32],
    ) {
        self.frame_with_motion(scene, pose, v, seed, frame, elev, threads, out, &|_, _| {
            [0.0; 3]
        });
    }

    /// [`RadarSim::frame`] of a scene with moving patches (see
    /// [`RadarSim::echoes_with_motion`]).
    #[allow(clippy::too_many_arguments)]
    pub fn frame_with_motion(
        &self,
        scene: &Scene,
        pose: &Pose,
        v: V3,
        seed: u64,
        frame: u64,
        elev: Range<usize>,
        threads: usize,
        out: &mut [f32],
        target_velocity: &dyn Fn(usize, V3) -> V3,
    ) {
        let mut rng = rng_for(seed, Stream::Radar, frame << 20);
        let echoes = self.echoes_with_motion(scene, pose, v, &mut rng, target_velocity);
        self.render(&echoes, seed, frame, elev, threads, out);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sim(model: RadarModel) -> RadarSim {
        RadarSim::new(&Calibration::mmwcas_default(), model).unwrap()
    }

    fn peak(vol: &[f32]) -> (usize, usize, usize) {
        let (na, nr) = (128, 128);
        let mut best = (0.0, 0);
        for (i, c) in vol.chunks_exact(2).enumerate() {
            if c[0] > best.0 {
                best = (c[0], i);
            }
        }
        let i = best.1;
        (i / (na * nr), (i / nr) % na, i % nr)
    }

    fn nearest(table: &[f32], x: f64) -> usize {
        (0..table.len())
            .min_by(|&a, &b| {
                (table[a] as f64 - x)
                    .abs()
                    .total_cmp(&(table[b] as f64 - x).abs())
            })
            .unwrap()
    }

    fn at(vol: &[f32], e: usize, a: usize, r: usize, c: usize) -> f32 {
        vol[((e * 128 + a) * 128 + r) * 2 + c]
    }

    #[test]
    fn the_mmwcas_virtual_array_is_sparse_in_elevation() {
        let s = sim(RadarModel::noiseless());
        assert_eq!(s.num_elements(), 134);
        assert_eq!(s.elevation_rows(), &[0, 1, 4, 6]);
        let main_row = s.element_positions().iter().filter(|p| p.1 == 0).count();
        assert_eq!(main_row, 86);
        assert!(
            (s.pitch_factor() - 1.0132).abs() < 1e-3,
            "{}",
            s.pitch_factor()
        );
        assert!((s.velocity_resolution() - 0.2247).abs() < 1e-3);
    }

    /// Mean power over the range slice of a boresight point target, outside
    /// its main lobe, relative to the peak power.
    fn sidelobe_floor(model: RadarModel) -> f64 {
        let s = sim(model);
        let echo = Echo::point([3.0, 0.0, 0.0], 1.0, [0.0; 3]);
        let mut vol = vec![0f32; 32 * 128 * 128 * 2];
        s.render(&[echo], 0, 0, 0..32, 2, &mut vol);
        let (pe, pa, pr) = peak(&vol);
        let top = (at(&vol, pe, pa, pr, 0) as f64).powi(2);
        let (mut sum, mut n) = (0.0, 0usize);
        for e in 0..32 {
            for a in 0..128usize {
                if a.abs_diff(pa) > 8 {
                    sum += (at(&vol, e, a, pr, 0) as f64).powi(2);
                    n += 1;
                }
            }
        }
        sum / n as f64 / top
    }

    #[test]
    fn channel_calibration_errors_lift_the_angular_sidelobes_as_predicted() {
        let ideal = sidelobe_floor(RadarModel::noiseless());
        let sigma_deg = 15.0;
        let with_error = sidelobe_floor(RadarModel {
            channel_phase_error_deg: sigma_deg,
            ..RadarModel::noiseless()
        });
        // Random phase errors of rms sigma scatter about sigma^2 / N of the
        // peak power evenly over all directions (N = 134 elements).
        let predicted = sigma_deg.to_radians().powi(2) / 134.0;
        assert!(with_error > ideal, "{with_error} vs ideal {ideal}");
        let added = with_error - ideal;
        assert!(
            added > predicted / 3.0 && added < predicted * 3.0,
            "added floor {added:.2e}, predicted {predicted:.2e}"
        );
    }

    #[test]
    fn a_point_scatterer_peaks_in_its_bins_with_the_sparse_array_sidelobes() {
        let s = sim(RadarModel::noiseless());
        let (r, az, el) = (3.0f64, 20f64.to_radians(), 10f64.to_radians());
        let p = [
            r * el.cos() * az.cos(),
            r * el.cos() * az.sin(),
            r * el.sin(),
        ];
        let echo = Echo::point(p, 1.0, [0.0; 3]);
        let mut vol = vec![0f32; 32 * 128 * 128 * 2];
        s.render(&[echo], 0, 0, 0..32, 2, &mut vol);
        let (pe, pa, pr) = peak(&vol);
        let want_r = (r / 0.0592943951488).round() as usize - 1;
        let want_a = nearest(s.azimuth(), az);
        let want_e = nearest(s.elevation(), el);
        assert!(
            pr.abs_diff(want_r) <= 1,
            "range bin {pr}, expected {want_r}"
        );
        assert!(
            pa.abs_diff(want_a) <= 1,
            "azimuth bin {pa}, expected {want_a}"
        );
        assert!(
            pe.abs_diff(want_e) <= 1,
            "elevation bin {pe}, expected {want_e}"
        );
        // Peak height: gain x element pattern x range/Doppler responses.
        let top = at(&vol, pe, pa, pr, 0) as f64;
        assert!(
            top > 0.7 * s.point_gain() * p[0] / r && top <= s.point_gain(),
            "{top}"
        );
        // Doppler of a static scene from a static radar: 0.
        assert_eq!(at(&vol, pe, pa, pr, 1), 0.0);

        // Elevation cut through the peak: the array factor of the virtual
        // array, with the ambiguity of its sparse rows.
        let cut: Vec<f64> = (0..32).map(|e| at(&vol, e, pa, pr, 0) as f64).collect();
        let (uy, uz) = (p[1] / r, p[2] / r);
        let sa = (s.azimuth()[pa] as f64).sin();
        let g = s.pitch_factor();
        let af: Vec<f64> = (0..32)
            .map(|e| {
                let se = (s.elevation()[e] as f64).sin();
                let (mut re, mut im) = (0.0, 0.0);
                for (x, z) in s.element_positions() {
                    let ph = PI * g * (x as f64 * (uy - sa) + z as f64 * (uz - se));
                    re += ph.cos();
                    im += ph.sin();
                }
                (re * re + im * im).sqrt()
            })
            .collect();
        let (cmax, amax) = (
            cut.iter().cloned().fold(0.0, f64::max),
            af.iter().cloned().fold(0.0, f64::max),
        );
        for e in 0..32 {
            let d = (cut[e] / cmax - af[e] / amax).abs();
            assert!(
                d < 0.02,
                "elevation bin {e}: {} vs array factor {}",
                cut[e] / cmax,
                af[e] / amax
            );
        }
        // Secondary maxima (elevation ambiguity), and no deep null: the
        // range-azimuth slices at all elevations look alike (thesis Fig. 4.1).
        let secondary: Vec<usize> = (1usize..31)
            .filter(|&e| {
                e.abs_diff(pe) > 2
                    && cut[e] > cut[e - 1]
                    && cut[e] > cut[e + 1]
                    && cut[e] > 0.3 * cmax
            })
            .collect();
        assert!(
            !secondary.is_empty(),
            "no secondary elevation maxima: {cut:?}"
        );
        let cmin = cut.iter().cloned().fold(f64::MAX, f64::min);
        assert!(cmin > 0.2 * cmax, "elevation cut min/max {}", cmin / cmax);
        // Azimuth sidelobes above -26 dB outside the main lobe.
        let acut: Vec<f64> = (0..128).map(|a| at(&vol, pe, a, pr, 0) as f64).collect();
        let side = (1usize..127)
            .filter(|&a| a.abs_diff(pa) > 3 && acut[a] > acut[a - 1] && acut[a] > acut[a + 1])
            .map(|a| acut[a] / top)
            .fold(0.0, f64::max);
        assert!(side > 0.05 && side < 0.9, "highest azimuth sidelobe {side}");
    }

    #[test]
    fn moving_toward_a_scatterer_gives_negative_doppler() {
        let s = sim(RadarModel::noiseless());
        for (v, want) in [(1.0, -1.0), (-1.0, 1.0), (0.5, -0.5)] {
            let echo = Echo::point([3.0, 0.0, 0.0], 1.0, [v, 0.0, 0.0]);
            assert_eq!(echo.taps[0].radial_velocity, -v);
            let mut vol = vec![0f32; 16 * 128 * 128 * 2];
            s.render(&[echo], 0, 0, 8..24, 1, &mut vol);
            let (e, a, r) = peak(&vol);
            let d = at(&vol, e, a, r, 1) as f64;
            assert!(
                (d - want).abs() <= s.velocity_resolution() / 2.0 + 1e-6,
                "v {v}: Doppler {d}"
            );
        }
    }

    #[test]
    fn noise_only_volumes_have_the_documented_statistics() {
        let s = sim(RadarModel::default());
        // Before the collapse: circular Gaussian beams of rms noise_rms().
        let bins = 40..44;
        let nel = s.num_elements();
        let size = bins.len() * 16 * nel;
        let (mut re, mut im) = (vec![0f32; size], vec![0f32; size]);
        s.add_noise(5, 0, bins.clone(), &mut re, &mut im);
        let mut beams = Vec::new();
        let mut scratch = vec![Complex32::new(0.0, 0.0); s.fft.get_inplace_scratch_len()];
        let mut sum = 0.0;
        let mut n = 0;
        for bi in 0..bins.len() {
            s.beams_of(&re, &im, bi, &(0..32), &mut beams, &mut scratch);
            sum += beams.iter().map(|b| b.norm_sqr() as f64).sum::<f64>();
            n += beams.len();
        }
        let rms = (sum / n as f64).sqrt();
        assert!(
            (rms / s.noise_rms() - 1.0).abs() < 0.03,
            "{rms} vs {}",
            s.noise_rms()
        );
        // After the peak over Doppler: mean about 1.73 x rms, Doppler spread
        // over the bins (mean -v_res / 2).
        let mut vol = vec![0f32; 32 * 128 * 128 * 2];
        s.render(&[], 5, 0, 0..32, 2, &mut vol);
        let cells = vol.len() / 2;
        let mean_i = vol.iter().step_by(2).map(|&x| x as f64).sum::<f64>() / cells as f64;
        let mean_d = vol
            .iter()
            .skip(1)
            .step_by(2)
            .map(|&x| x as f64)
            .sum::<f64>()
            / cells as f64;
        let ratio = mean_i / s.noise_rms();
        assert!(
            (ratio - 1.73).abs() < 0.05,
            "collapsed noise mean / rms = {ratio}"
        );
        assert!(
            (mean_d + s.velocity_resolution() / 2.0).abs() < 0.03,
            "{mean_d}"
        );
        // Thread count does not change the bytes.
        let mut one = vec![0f32; 32 * 128 * 128 * 2];
        s.render(&[], 5, 0, 0..32, 1, &mut one);
        assert!(one == vol);
    }
}
