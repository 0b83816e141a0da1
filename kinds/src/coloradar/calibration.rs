//! The calibration folder: the heat volume's bins ([`HeatmapConfig`]), the
//! antenna positions ([`AntennaConfig`]), the chirp ([`WaveformConfig`])
//! and the two sensor transforms, together a [`Calibration`]; read from
//! files or from memory ([`CalibrationTexts`]), written back, and the
//! MMWCAS defaults.
//!
//! ```text
//! <root>/calib/cascade/heatmap_cfg.txt      key value lines (bin counts, range bin width, angle tables)
//! <root>/calib/cascade/waveform_cfg.txt     key value lines (chirp parameters)
//! <root>/calib/cascade/antenna_cfg.txt      "tx i x y" / "rx i x y", half-wavelength units
//! <root>/calib/transforms/base_to_cascade.txt  "tx ty tz" then "qx qy qz qw" (T_base<-cascade)
//! <root>/calib/transforms/base_to_lidar.txt    same form (T_base<-lidar)
//! ```
//!
//! Range bin `i` is centred at `(i + 1) * range_bin_width` (the DC bin was
//! dropped). Angle tables are read from `heatmap_cfg.txt`, never recomputed.

use super::error::FormatError;
use super::text::{count, join, key_values, lookup, parse_floats, read_text, scalar};
use crate::pose::Pose;
use std::fs;
use std::io;
use std::path::Path;

/// `calib/cascade/heatmap_cfg.txt`: the heat volume's bins.
#[derive(Clone, Debug, PartialEq)]
pub struct HeatmapConfig {
    /// Range bins (128 for the MMWCAS).
    pub num_range_bins: usize,
    /// Azimuth bins (128).
    pub num_azimuth_bins: usize,
    /// Elevation bins (32).
    pub num_elevation_bins: usize,
    /// Metres per range bin; bin `i` is centred at `(i + 1) * range_bin_width`.
    pub range_bin_width: f64,
    /// Azimuth bin centres, radians, ascending (positive: left, +y).
    pub azimuth_bins: Vec<f64>,
    /// Elevation bin centres, radians, ascending (positive: up, +z).
    pub elevation_bins: Vec<f64>,
}

impl HeatmapConfig {
    /// Parses the text of `path`.
    pub fn parse(path: &Path, text: &str) -> Result<HeatmapConfig, FormatError> {
        let kv = key_values(path, text)?;
        let cfg = HeatmapConfig {
            num_range_bins: count(path, &kv, "num_range_bins")?,
            num_azimuth_bins: count(path, &kv, "num_azimuth_bins")?,
            num_elevation_bins: count(path, &kv, "num_elevation_bins")?,
            range_bin_width: scalar(path, &kv, "range_bin_width")?,
            azimuth_bins: lookup(path, &kv, "azimuth_bins")?.to_vec(),
            elevation_bins: lookup(path, &kv, "elevation_bins")?.to_vec(),
        };
        for (key, table, n) in [
            ("azimuth_bins", &cfg.azimuth_bins, cfg.num_azimuth_bins),
            (
                "elevation_bins",
                &cfg.elevation_bins,
                cfg.num_elevation_bins,
            ),
        ] {
            let line = kv.iter().find(|(k, _, _)| k == key).map_or(0, |x| x.2);
            if table.len() != n {
                return Err(FormatError::Parse {
                    path: path.to_path_buf(),
                    line,
                    message: format!("`{key}` has {} values, expected {n}", table.len()),
                });
            }
            if table.windows(2).any(|w| w[1] <= w[0]) {
                return Err(FormatError::Parse {
                    path: path.to_path_buf(),
                    line,
                    message: format!("`{key}` must be strictly ascending"),
                });
            }
        }
        if cfg.range_bin_width.is_nan() || cfg.range_bin_width <= 0.0 {
            return Err(FormatError::Parse {
                path: path.to_path_buf(),
                line: 0,
                message: "`range_bin_width` must be positive".into(),
            });
        }
        Ok(cfg)
    }

    /// The file's text.
    pub fn to_text(&self) -> String {
        format!(
            "num_range_bins {}\nnum_azimuth_bins {}\nnum_elevation_bins {}\nrange_bin_width {}\nazimuth_bins {}\nelevation_bins {}\n",
            self.num_range_bins,
            self.num_azimuth_bins,
            self.num_elevation_bins,
            self.range_bin_width,
            join(&self.azimuth_bins),
            join(&self.elevation_bins)
        )
    }

    /// Centre of range bin `i`, metres: `(i + 1) * range_bin_width`.
    pub fn range_of_bin(&self, i: usize) -> f64 {
        (i + 1) as f64 * self.range_bin_width
    }

    /// All range bin centres.
    pub fn ranges(&self) -> Vec<f64> {
        (0..self.num_range_bins)
            .map(|i| self.range_of_bin(i))
            .collect()
    }

    /// f32 values in one heatmap.
    pub fn heatmap_len(&self) -> usize {
        self.num_elevation_bins * self.num_azimuth_bins * self.num_range_bins * 2
    }

    /// Bytes in one heatmap file.
    pub fn heatmap_bytes(&self) -> u64 {
        self.heatmap_len() as u64 * 4
    }

    /// Index of element `(e, a, r, c)` in a heatmap.
    pub fn index(&self, e: usize, a: usize, r: usize, c: usize) -> usize {
        ((e * self.num_azimuth_bins + a) * self.num_range_bins + r) * 2 + c
    }

    /// "4194304 = 32 x 128 x 128 x 2 f32", for error messages.
    pub fn size_words(&self) -> String {
        format!(
            "{} = {} x {} x {} x 2 f32",
            self.heatmap_bytes(),
            self.num_elevation_bins,
            self.num_azimuth_bins,
            self.num_range_bins
        )
    }
}

/// `calib/cascade/antenna_cfg.txt`: element positions in half-wavelength
/// units, `[azimuth, elevation]` per element.
#[derive(Clone, Debug, PartialEq)]
pub struct AntennaConfig {
    /// Transmitters, in firing order.
    pub tx: Vec<[f64; 2]>,
    /// Receivers.
    pub rx: Vec<[f64; 2]>,
}

impl AntennaConfig {
    /// Parses "tx i x y" / "rx i x y" lines (other keys, such as `num_tx`, are
    /// ignored).
    pub fn parse(path: &Path, text: &str) -> Result<AntennaConfig, FormatError> {
        let mut tx = Vec::new();
        let mut rx = Vec::new();
        for (i, line) in text.lines().enumerate() {
            let words: Vec<&str> = line.split_whitespace().collect();
            let list = match words.first() {
                Some(&"tx") => &mut tx,
                Some(&"rx") => &mut rx,
                _ => continue,
            };
            if words.len() != 4 {
                return Err(FormatError::Parse {
                    path: path.to_path_buf(),
                    line: i + 1,
                    message: format!("expected \"{} index x y\"", words[0]),
                });
            }
            let v = parse_floats(path, i + 1, &words[1..])?;
            if v[0] as usize != list.len() {
                return Err(FormatError::Parse {
                    path: path.to_path_buf(),
                    line: i + 1,
                    message: format!("expected {} index {}, found {}", words[0], list.len(), v[0]),
                });
            }
            list.push([v[1], v[2]]);
        }
        for (key, l) in [("tx", &tx), ("rx", &rx)] {
            if l.is_empty() {
                return Err(FormatError::MissingKey {
                    path: path.to_path_buf(),
                    key: key.into(),
                });
            }
        }
        Ok(AntennaConfig { tx, rx })
    }

    /// The file's text.
    pub fn to_text(&self) -> String {
        let mut s = format!("num_tx {}\nnum_rx {}\n", self.tx.len(), self.rx.len());
        for (name, l) in [("tx", &self.tx), ("rx", &self.rx)] {
            for (i, p) in l.iter().enumerate() {
                s += &format!("{name} {i} {} {}\n", p[0], p[1]);
            }
        }
        s
    }

    /// The TI MMWCAS-RF-EVM board (REFERENCE §3).
    pub fn mmwcas() -> AntennaConfig {
        let tx_az = [11., 10., 9., 32., 28., 24., 20., 16., 12., 8., 4., 0.];
        let tx_el = [6., 4., 1., 0., 0., 0., 0., 0., 0., 0., 0., 0.];
        let rx_az = [
            11., 12., 13., 14., 50., 51., 52., 53., 46., 47., 48., 49., 0., 1., 2., 3.,
        ];
        AntennaConfig {
            tx: (0..12).map(|i| [tx_az[i], tx_el[i]]).collect(),
            rx: rx_az.iter().map(|&a| [a, 0.0]).collect(),
        }
    }
}

/// Speed of light, m/s.
pub const SPEED_OF_LIGHT: f64 = 299_792_458.0;

/// `calib/cascade/waveform_cfg.txt`: the chirp.
#[derive(Clone, Debug, PartialEq)]
pub struct WaveformConfig {
    /// Transmitters (time-multiplexed).
    pub num_tx: usize,
    /// Receivers.
    pub num_rx: usize,
    /// Complex ADC samples per chirp.
    pub num_adc_samples_per_chirp: usize,
    /// Chirps per TX per frame (loops).
    pub num_chirps_per_frame: usize,
    /// ADC sampling rate, Hz.
    pub adc_sample_frequency: f64,
    /// Chirp start frequency, Hz.
    pub start_frequency: f64,
    /// Frequency slope, Hz/s.
    pub frequency_slope: f64,
    /// Idle time before each ramp, s.
    pub idle_time: f64,
    /// ADC start after ramp start, s.
    pub adc_start_time: f64,
    /// Ramp end time, s.
    pub ramp_end_time: f64,
}

impl WaveformConfig {
    const KEYS: [&'static str; 10] = [
        "num_tx",
        "num_rx",
        "num_adc_samples_per_chirp",
        "num_chirps_per_frame",
        "adc_sample_frequency",
        "start_frequency",
        "frequency_slope",
        "idle_time",
        "adc_start_time",
        "ramp_end_time",
    ];

    /// Parses key value lines.
    pub fn parse(path: &Path, text: &str) -> Result<WaveformConfig, FormatError> {
        let kv = key_values(path, text)?;
        Ok(WaveformConfig {
            num_tx: count(path, &kv, "num_tx")?,
            num_rx: count(path, &kv, "num_rx")?,
            num_adc_samples_per_chirp: count(path, &kv, "num_adc_samples_per_chirp")?,
            num_chirps_per_frame: count(path, &kv, "num_chirps_per_frame")?,
            adc_sample_frequency: scalar(path, &kv, "adc_sample_frequency")?,
            start_frequency: scalar(path, &kv, "start_frequency")?,
            frequency_slope: scalar(path, &kv, "frequency_slope")?,
            idle_time: scalar(path, &kv, "idle_time")?,
            adc_start_time: scalar(path, &kv, "adc_start_time")?,
            ramp_end_time: scalar(path, &kv, "ramp_end_time")?,
        })
    }

    /// The file's text.
    pub fn to_text(&self) -> String {
        let v = [
            self.num_tx as f64,
            self.num_rx as f64,
            self.num_adc_samples_per_chirp as f64,
            self.num_chirps_per_frame as f64,
            self.adc_sample_frequency,
            self.start_frequency,
            self.frequency_slope,
            self.idle_time,
            self.adc_start_time,
            self.ramp_end_time,
        ];
        Self::KEYS
            .iter()
            .zip(v)
            .map(|(k, v)| format!("{k} {v}\n"))
            .collect()
    }

    /// The MMWCAS short-range MIMO waveform (REFERENCE §3).
    pub fn mmwcas() -> WaveformConfig {
        WaveformConfig {
            num_tx: 12,
            num_rx: 16,
            num_adc_samples_per_chirp: 256,
            num_chirps_per_frame: 16,
            adc_sample_frequency: 8e6,
            start_frequency: 77e9,
            frequency_slope: 79e12,
            idle_time: 5e-6,
            adc_start_time: 0.0,
            ramp_end_time: 40e-6,
        }
    }

    /// Wavelength at the start frequency, m.
    pub fn wavelength(&self) -> f64 {
        SPEED_OF_LIGHT / self.start_frequency
    }

    /// One chirp's period (idle + ramp), s.
    pub fn chirp_cycle(&self) -> f64 {
        self.idle_time + self.ramp_end_time
    }

    /// Metres per range FFT bin: c fs / (2 S N).
    pub fn range_resolution(&self) -> f64 {
        SPEED_OF_LIGHT * self.adc_sample_frequency
            / (2.0 * self.frequency_slope * self.num_adc_samples_per_chirp as f64)
    }

    /// m/s per Doppler bin: lambda / (2 Nchirps Ntx T_chirp).
    pub fn velocity_resolution(&self) -> f64 {
        self.wavelength()
            / (2.0 * self.num_chirps_per_frame as f64 * self.num_tx as f64 * self.chirp_cycle())
    }

    /// Values in one raw ADC frame (i16, I/Q interleaved).
    pub fn adc_len(&self) -> usize {
        self.num_tx * self.num_rx * self.num_chirps_per_frame * self.num_adc_samples_per_chirp * 2
    }
}

/// The calibration folder of a dataset.
#[derive(Clone, Debug, PartialEq)]
pub struct Calibration {
    /// Heat volume bins.
    pub heatmap: HeatmapConfig,
    /// T_base<-cascade.
    pub base_to_cascade: Pose,
    /// T_base<-lidar.
    pub base_to_lidar: Pose,
    /// Antenna positions.
    pub antenna: AntennaConfig,
    /// Chirp parameters.
    pub waveform: WaveformConfig,
}

/// The texts of the five calibration files, for [`Calibration::from_texts`].
#[derive(Clone, Copy, Debug)]
pub struct CalibrationTexts<'a> {
    /// `cascade/heatmap_cfg.txt`.
    pub heatmap: &'a str,
    /// `cascade/waveform_cfg.txt`.
    pub waveform: &'a str,
    /// `cascade/antenna_cfg.txt`.
    pub antenna: &'a str,
    /// `transforms/base_to_cascade.txt`.
    pub base_to_cascade: &'a str,
    /// `transforms/base_to_lidar.txt`.
    pub base_to_lidar: &'a str,
}

/// Paths of the calibration files below a `calib` folder.
pub mod calib_paths {
    /// Heatmap bins.
    pub const HEATMAP: &str = "cascade/heatmap_cfg.txt";
    /// Waveform.
    pub const WAVEFORM: &str = "cascade/waveform_cfg.txt";
    /// Antennas.
    pub const ANTENNA: &str = "cascade/antenna_cfg.txt";
    /// T_base<-cascade.
    pub const BASE_TO_CASCADE: &str = "transforms/base_to_cascade.txt";
    /// T_base<-lidar.
    pub const BASE_TO_LIDAR: &str = "transforms/base_to_lidar.txt";
}

fn sine_spaced(n: usize, max_deg: f64) -> Vec<f64> {
    let s = max_deg.to_radians().sin();
    (0..n)
        .map(|i| (-s + 2.0 * s * i as f64 / (n - 1) as f64).asin())
        .collect()
}

impl Calibration {
    /// Loads every calibration file below `calib_dir`.
    pub fn load(calib_dir: &Path) -> Result<Calibration, FormatError> {
        if !calib_dir.is_dir() {
            return Err(FormatError::Missing {
                path: calib_dir.to_path_buf(),
                what: "the calibration folder (cascade/heatmap_cfg.txt, transforms/base_to_*.txt, ...)".into(),
            });
        }
        let p = |rel: &str| calib_dir.join(rel);
        let transform = "\"tx ty tz\" and \"qx qy qz qw\" lines";
        Calibration::from_texts(
            calib_dir,
            &CalibrationTexts {
                heatmap: &read_text(
                    &p(calib_paths::HEATMAP),
                    "key value lines: num_range_bins, ..., elevation_bins",
                )?,
                waveform: &read_text(&p(calib_paths::WAVEFORM), "key value lines of the chirp")?,
                antenna: &read_text(
                    &p(calib_paths::ANTENNA),
                    "\"tx i x y\" / \"rx i x y\" lines",
                )?,
                base_to_cascade: &read_text(&p(calib_paths::BASE_TO_CASCADE), transform)?,
                base_to_lidar: &read_text(&p(calib_paths::BASE_TO_LIDAR), transform)?,
            },
        )
    }

    /// Parses the texts of the calibration files of `calib_dir` (which is only
    /// used to name the files in errors): the entry point for reading (or
    /// fuzzing) a calibration from memory.
    pub fn from_texts(
        calib_dir: &Path,
        texts: &CalibrationTexts<'_>,
    ) -> Result<Calibration, FormatError> {
        let p = |rel: &str| calib_dir.join(rel);
        Ok(Calibration {
            heatmap: HeatmapConfig::parse(&p(calib_paths::HEATMAP), texts.heatmap)?,
            base_to_cascade: Pose::parse(&p(calib_paths::BASE_TO_CASCADE), texts.base_to_cascade)?,
            base_to_lidar: Pose::parse(&p(calib_paths::BASE_TO_LIDAR), texts.base_to_lidar)?,
            antenna: AntennaConfig::parse(&p(calib_paths::ANTENNA), texts.antenna)?,
            waveform: WaveformConfig::parse(&p(calib_paths::WAVEFORM), texts.waveform)?,
        })
    }

    /// Writes every calibration file below `calib_dir`.
    pub fn write(&self, calib_dir: &Path) -> io::Result<()> {
        fs::create_dir_all(calib_dir.join("cascade"))?;
        fs::create_dir_all(calib_dir.join("transforms"))?;
        fs::write(calib_dir.join(calib_paths::HEATMAP), self.heatmap.to_text())?;
        fs::write(
            calib_dir.join(calib_paths::WAVEFORM),
            self.waveform.to_text(),
        )?;
        fs::write(calib_dir.join(calib_paths::ANTENNA), self.antenna.to_text())?;
        fs::write(
            calib_dir.join(calib_paths::BASE_TO_CASCADE),
            self.base_to_cascade.to_text(),
        )?;
        fs::write(
            calib_dir.join(calib_paths::BASE_TO_LIDAR),
            self.base_to_lidar.to_text(),
        )
    }

    /// The MMWCAS values: 128 range bins of 0.0592943951488 m, 128 azimuth
    /// bins evenly spaced in sine over +-78.32 deg, 32 elevation bins over
    /// +-72.97 deg, the TI board's antennas and waveform. The sensors sit at
    /// the base origin (identity transforms): a simulator sets its own.
    pub fn mmwcas_default() -> Calibration {
        Calibration {
            heatmap: HeatmapConfig {
                num_range_bins: 128,
                num_azimuth_bins: 128,
                num_elevation_bins: 32,
                range_bin_width: 0.0592943951488,
                azimuth_bins: sine_spaced(128, 78.32),
                elevation_bins: sine_spaced(32, 72.97),
            },
            base_to_cascade: Pose::IDENTITY,
            base_to_lidar: Pose::IDENTITY,
            antenna: AntennaConfig::mmwcas(),
            waveform: WaveformConfig::mmwcas(),
        }
    }
}
