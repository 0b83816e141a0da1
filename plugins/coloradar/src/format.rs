//! The ColoRadar dataset layout (Kramer et al., IJRR 2021): read and write.
//!
//! ```text
//! <root>/calib/cascade/heatmap_cfg.txt      key value lines (bin counts, range bin width, angle tables)
//! <root>/calib/cascade/waveform_cfg.txt     key value lines (chirp parameters)
//! <root>/calib/cascade/antenna_cfg.txt      "tx i x y" / "rx i x y", half-wavelength units
//! <root>/calib/transforms/base_to_cascade.txt  "tx ty tz" then "qx qy qz qw" (T_base<-cascade)
//! <root>/calib/transforms/base_to_lidar.txt    same form (T_base<-lidar)
//! <root>/<seq>/cascade/heatmaps/data/heatmap_N.bin   f32 LE [elev][azim][range][2]
//! <root>/<seq>/cascade/heatmaps/timestamps.txt       one stamp (seconds) per line
//! <root>/<seq>/cascade/adc_samples/data/frame_N.bin  i16 LE [tx][rx][chirp][sample][I/Q] (optional)
//! <root>/<seq>/lidar/pointclouds/lidar_pointcloud_N.bin  f32 rows x y z intensity
//! <root>/<seq>/lidar/timestamps.txt
//! <root>/<seq>/groundtruth/groundtruth_poses.txt     "x y z qx qy qz qw" (base in world)
//! <root>/<seq>/groundtruth/timestamps.txt
//! <root>/<seq>/imu/imu_data.txt                      "ax ay az gx gy gz"
//! <root>/<seq>/imu/timestamps.txt
//! ```
//!
//! Heatmap element `(e, a, r, c)` sits at `((e * A + a) * R + r) * 2 + c`
//! (c = 0 intensity, c = 1 Doppler); range bin `i` is centred at
//! `(i + 1) * range_bin_width` (the DC bin was dropped). Angle tables are read
//! from `heatmap_cfg.txt`, never recomputed.

use std::fmt;
use std::fs::{self, File};
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

/// Everything that can be wrong with a ColoRadar folder. Every variant names
/// the file and what was expected.
#[derive(Debug)]
pub enum FormatError {
    /// A file or folder the layout requires is absent.
    Missing {
        /// The path looked for.
        path: PathBuf,
        /// What it should hold.
        what: String,
    },
    /// The file exists but could not be read.
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        error: io::Error,
    },
    /// A binary file of the wrong length.
    WrongSize {
        /// The file.
        path: PathBuf,
        /// Its length in bytes.
        actual: u64,
        /// What its length should be, in words ("4194304 = 32 x 128 x 128 x 2 f32").
        expected: String,
    },
    /// A text line that does not parse.
    Parse {
        /// The file.
        path: PathBuf,
        /// 1-based line number (0: the file as a whole).
        line: usize,
        /// What was expected there.
        message: String,
    },
    /// A NaN (or infinite) value in a heatmap.
    NotFinite {
        /// The file.
        path: PathBuf,
        /// Element index of the first bad value.
        index: usize,
    },
    /// A NaN (or infinite) coordinate or intensity in a LiDAR scan.
    NotFinitePoint {
        /// The file.
        path: PathBuf,
        /// 0-based index of the first bad point (its row in the file).
        point: usize,
        /// Which of `x y z intensity` is bad.
        column: &'static str,
    },
    /// A key missing from a calibration file.
    MissingKey {
        /// The file.
        path: PathBuf,
        /// The key.
        key: String,
    },
    /// A data folder and its timestamps disagree on the frame count.
    CountMismatch {
        /// The data folder (or file).
        data: PathBuf,
        /// Frames found there.
        data_count: usize,
        /// The timestamps file.
        stamps: PathBuf,
        /// Stamps listed.
        stamp_count: usize,
    },
}

impl fmt::Display for FormatError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            FormatError::Missing { path, what } => {
                write!(f, "{}: missing, expected {what}", path.display())
            }
            FormatError::Io { path, error } => write!(f, "{}: {error}", path.display()),
            FormatError::WrongSize {
                path,
                actual,
                expected,
            } => write!(f, "{}: {actual} bytes, expected {expected}", path.display()),
            FormatError::Parse {
                path,
                line,
                message,
            } => {
                if *line == 0 {
                    write!(f, "{}: {message}", path.display())
                } else {
                    write!(f, "{}:{line}: {message}", path.display())
                }
            }
            FormatError::NotFinite { path, index } => write!(
                f,
                "{}: non-finite value (NaN or inf) at element {index}, expected finite f32 intensities and Doppler",
                path.display()
            ),
            FormatError::NotFinitePoint {
                path,
                point,
                column,
            } => write!(
                f,
                "{}: non-finite `{column}` (NaN or inf) in point {point}, expected finite f32 rows x y z intensity",
                path.display()
            ),
            FormatError::MissingKey { path, key } => {
                write!(f, "{}: missing key `{key}`", path.display())
            }
            FormatError::CountMismatch {
                data,
                data_count,
                stamps,
                stamp_count,
            } => write!(
                f,
                "{}: {data_count} frames but {} lists {stamp_count} timestamps, expected one per frame",
                data.display(),
                stamps.display()
            ),
        }
    }
}

impl std::error::Error for FormatError {}

fn io_err(path: &Path) -> impl FnOnce(io::Error) -> FormatError + '_ {
    move |error| {
        if error.kind() == io::ErrorKind::NotFound {
            FormatError::Missing {
                path: path.to_path_buf(),
                what: "a file of the ColoRadar layout".into(),
            }
        } else {
            FormatError::Io {
                path: path.to_path_buf(),
                error,
            }
        }
    }
}

/// Largest text file of the layout the reader takes (an hour of 1 kHz IMU
/// samples is about 300 MB): a bigger one is refused before it is read, so a
/// wrong path cannot fill the memory.
pub const MAX_TEXT_BYTES: u64 = 1 << 30;

fn read_text(path: &Path, what: &str) -> Result<String, FormatError> {
    use std::io::Read;
    if !path.is_file() {
        return Err(FormatError::Missing {
            path: path.to_path_buf(),
            what: what.to_string(),
        });
    }
    let file = File::open(path).map_err(io_err(path))?;
    let len = file.metadata().map_err(io_err(path))?.len();
    if len > MAX_TEXT_BYTES {
        return Err(FormatError::WrongSize {
            path: path.to_path_buf(),
            actual: len,
            expected: format!("at most {MAX_TEXT_BYTES} bytes of {what}"),
        });
    }
    let mut bytes = Vec::with_capacity(len as usize);
    file.take(MAX_TEXT_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(io_err(path))?;
    text_of(path, &bytes).map(str::to_string)
}

/// The bytes of a text file of the layout as text; an error names the line
/// of the first byte that is not UTF-8. The entry point for reading (or
/// fuzzing) the text parsers from bytes.
pub fn text_of<'a>(path: &Path, bytes: &'a [u8]) -> Result<&'a str, FormatError> {
    std::str::from_utf8(bytes).map_err(|e| {
        let at = e.valid_up_to();
        FormatError::Parse {
            path: path.to_path_buf(),
            line: bytes[..at].iter().filter(|&&b| b == b'\n').count() + 1,
            message: format!("byte {at} is not UTF-8, expected text"),
        }
    })
}

fn parse_floats(path: &Path, line_no: usize, words: &[&str]) -> Result<Vec<f64>, FormatError> {
    words
        .iter()
        .map(|w| match w.parse::<f64>() {
            Ok(x) if x.is_finite() => Ok(x),
            Ok(_) => Err(FormatError::Parse {
                path: path.to_path_buf(),
                line: line_no,
                message: format!("`{w}` is not a finite number, expected a finite value"),
            }),
            Err(_) => Err(FormatError::Parse {
                path: path.to_path_buf(),
                line: line_no,
                message: format!("`{w}` is not a number"),
            }),
        })
        .collect()
}

/// Parses "key v1 v2 ..." lines into (key, values, line number).
fn key_values(path: &Path, text: &str) -> Result<Vec<(String, Vec<f64>, usize)>, FormatError> {
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let words: Vec<&str> = line.split_whitespace().collect();
        let Some((key, rest)) = words.split_first() else {
            continue;
        };
        if key.starts_with('#') {
            continue;
        }
        out.push((key.to_string(), parse_floats(path, i + 1, rest)?, i + 1));
    }
    Ok(out)
}

fn lookup<'a>(
    path: &Path,
    kv: &'a [(String, Vec<f64>, usize)],
    key: &str,
) -> Result<&'a [f64], FormatError> {
    kv.iter()
        .find(|(k, _, _)| k == key)
        .map(|(_, v, _)| v.as_slice())
        .ok_or_else(|| FormatError::MissingKey {
            path: path.to_path_buf(),
            key: key.to_string(),
        })
}

fn scalar(path: &Path, kv: &[(String, Vec<f64>, usize)], key: &str) -> Result<f64, FormatError> {
    let v = lookup(path, kv, key)?;
    let line = kv.iter().find(|(k, _, _)| k == key).map_or(0, |x| x.2);
    match v {
        [x] => Ok(*x),
        _ => Err(FormatError::Parse {
            path: path.to_path_buf(),
            line,
            message: format!("`{key}` takes one value, found {}", v.len()),
        }),
    }
}

fn count(path: &Path, kv: &[(String, Vec<f64>, usize)], key: &str) -> Result<usize, FormatError> {
    let x = scalar(path, kv, key)?;
    if x < 0.0 || x.fract() != 0.0 || x > 1e9 {
        let line = kv.iter().find(|(k, _, _)| k == key).map_or(0, |x| x.2);
        return Err(FormatError::Parse {
            path: path.to_path_buf(),
            line,
            message: format!("`{key}` must be a non-negative integer, found {x}"),
        });
    }
    Ok(x as usize)
}

fn join(v: &[f64]) -> String {
    v.iter()
        .map(|x| format!("{x}"))
        .collect::<Vec<_>>()
        .join(" ")
}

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

/// A rigid transform T_parent<-child: translation and unit quaternion
/// (x, y, z, w), ColoRadar's order.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Transform {
    /// Translation, metres.
    pub translation: [f64; 3],
    /// Rotation, quaternion qx qy qz qw.
    pub rotation: [f64; 4],
}

fn qmul(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    let [ax, ay, az, aw] = a;
    let [bx, by, bz, bw] = b;
    [
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ]
}

fn qnormalise(q: [f64; 4]) -> [f64; 4] {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    if n == 0.0 {
        [0.0, 0.0, 0.0, 1.0]
    } else {
        [q[0] / n, q[1] / n, q[2] / n, q[3] / n]
    }
}

/// How far from 1 the norm of a stored quaternion may be (rounding in the
/// file); anything further, a zero quaternion above all, is refused rather
/// than silently normalised (a zero quaternion would become the identity).
pub const QUATERNION_NORM_TOLERANCE: f64 = 1e-2;

/// Checks that `q` (qx qy qz qw, line `line` of `path`) is a unit quaternion
/// within [`QUATERNION_NORM_TOLERANCE`], and returns it normalised.
fn unit_quaternion(path: &Path, line: usize, q: [f64; 4]) -> Result<[f64; 4], FormatError> {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    if (n - 1.0).abs() > QUATERNION_NORM_TOLERANCE || !n.is_finite() {
        return Err(FormatError::Parse {
            path: path.to_path_buf(),
            line,
            message: format!(
                "quaternion `{}` has norm {n}, expected a unit quaternion qx qy qz qw (norm 1 within {QUATERNION_NORM_TOLERANCE})",
                join(&q)
            ),
        });
    }
    Ok(qnormalise(q))
}

/// Spherical linear interpolation of unit quaternions (shortest arc).
pub fn slerp(a: [f64; 4], b: [f64; 4], t: f64) -> [f64; 4] {
    let mut dot = a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3];
    let mut b = b;
    if dot < 0.0 {
        dot = -dot;
        b = [-b[0], -b[1], -b[2], -b[3]];
    }
    if dot > 0.9995 {
        let q = std::array::from_fn(|i| a[i] + t * (b[i] - a[i]));
        return qnormalise(q);
    }
    let theta = dot.clamp(-1.0, 1.0).acos();
    let s = theta.sin();
    let wa = ((1.0 - t) * theta).sin() / s;
    let wb = (t * theta).sin() / s;
    qnormalise(std::array::from_fn(|i| wa * a[i] + wb * b[i]))
}

impl Transform {
    /// The identity.
    pub const IDENTITY: Transform = Transform {
        translation: [0.0; 3],
        rotation: [0.0, 0.0, 0.0, 1.0],
    };

    /// Parses the two-line form: "tx ty tz", then "qx qy qz qw".
    pub fn parse(path: &Path, text: &str) -> Result<Transform, FormatError> {
        let lines: Vec<(usize, Vec<&str>)> = text
            .lines()
            .enumerate()
            .map(|(i, l)| (i + 1, l.split_whitespace().collect::<Vec<_>>()))
            .filter(|(_, w)| !w.is_empty())
            .collect();
        let get = |k: usize, n: usize, what: &str| -> Result<Vec<f64>, FormatError> {
            let Some((line, words)) = lines.get(k) else {
                return Err(FormatError::Parse {
                    path: path.to_path_buf(),
                    line: 0,
                    message: format!("expected line {} \"{what}\"", k + 1),
                });
            };
            if words.len() != n {
                return Err(FormatError::Parse {
                    path: path.to_path_buf(),
                    line: *line,
                    message: format!("expected {n} numbers \"{what}\", found {}", words.len()),
                });
            }
            parse_floats(path, *line, words)
        };
        let t = get(0, 3, "tx ty tz")?;
        let q = get(1, 4, "qx qy qz qw")?;
        let q_line = lines.get(1).map_or(0, |(line, _)| *line);
        Ok(Transform {
            translation: [t[0], t[1], t[2]],
            rotation: unit_quaternion(path, q_line, [q[0], q[1], q[2], q[3]])?,
        })
    }

    /// The file's text.
    pub fn to_text(&self) -> String {
        format!("{}\n{}\n", join(&self.translation), join(&self.rotation))
    }

    /// Rotates a vector.
    pub fn rotate(&self, v: [f64; 3]) -> [f64; 3] {
        let [qx, qy, qz, qw] = self.rotation;
        // v' = v + 2w (q x v) + 2 q x (q x v)
        let c1 = [
            qy * v[2] - qz * v[1],
            qz * v[0] - qx * v[2],
            qx * v[1] - qy * v[0],
        ];
        let c2 = [
            qy * c1[2] - qz * c1[1],
            qz * c1[0] - qx * c1[2],
            qx * c1[1] - qy * c1[0],
        ];
        std::array::from_fn(|i| v[i] + 2.0 * (qw * c1[i] + c2[i]))
    }

    /// Maps a point from the child frame into the parent frame.
    pub fn apply(&self, p: [f64; 3]) -> [f64; 3] {
        let r = self.rotate(p);
        std::array::from_fn(|i| r[i] + self.translation[i])
    }

    /// `self * other`: with self = T_a<-b and other = T_b<-c, gives T_a<-c.
    pub fn compose(&self, other: &Transform) -> Transform {
        let t = self.apply(other.translation);
        Transform {
            translation: t,
            rotation: qnormalise(qmul(self.rotation, other.rotation)),
        }
    }

    /// The inverse: T_b<-a from T_a<-b.
    pub fn inverse(&self) -> Transform {
        let [x, y, z, w] = self.rotation;
        let inv = Transform {
            translation: [0.0; 3],
            rotation: [-x, -y, -z, w],
        };
        let t = inv.rotate(self.translation);
        Transform {
            translation: [-t[0], -t[1], -t[2]],
            rotation: inv.rotation,
        }
    }

    /// Interpolates between two poses: linear in position, slerp in rotation.
    pub fn interpolate(&self, other: &Transform, t: f64) -> Transform {
        Transform {
            translation: std::array::from_fn(|i| {
                self.translation[i] + t * (other.translation[i] - self.translation[i])
            }),
            rotation: slerp(self.rotation, other.rotation, t),
        }
    }

    /// A rotation of `angle` radians about a unit `axis`, with translation.
    pub fn from_axis_angle(translation: [f64; 3], axis: [f64; 3], angle: f64) -> Transform {
        let (s, c) = (angle / 2.0).sin_cos();
        Transform {
            translation,
            rotation: qnormalise([axis[0] * s, axis[1] * s, axis[2] * s, c]),
        }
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
    pub base_to_cascade: Transform,
    /// T_base<-lidar.
    pub base_to_lidar: Transform,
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
            base_to_cascade: Transform::parse(
                &p(calib_paths::BASE_TO_CASCADE),
                texts.base_to_cascade,
            )?,
            base_to_lidar: Transform::parse(&p(calib_paths::BASE_TO_LIDAR), texts.base_to_lidar)?,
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
            base_to_cascade: Transform::IDENTITY,
            base_to_lidar: Transform::IDENTITY,
            antenna: AntennaConfig::mmwcas(),
            waveform: WaveformConfig::mmwcas(),
        }
    }
}

/// Parses a stamp in seconds ("1608581024.123456789") to nanoseconds,
/// exactly for plain decimals.
pub fn parse_stamp_ns(s: &str) -> Option<u64> {
    let s = s.trim();
    if let Some((int, frac)) = s.split_once('.')
        && !int.is_empty()
        && int.bytes().all(|b| b.is_ascii_digit())
        && frac.bytes().all(|b| b.is_ascii_digit())
    {
        let secs: u64 = int.parse().ok()?;
        let mut digits: String = frac.chars().take(9).collect();
        while digits.len() < 9 {
            digits.push('0');
        }
        let ns: u64 = digits.parse().ok()?;
        return secs.checked_mul(1_000_000_000)?.checked_add(ns);
    }
    let x: f64 = s.parse().ok()?;
    (x.is_finite() && x >= 0.0).then(|| (x * 1e9).round() as u64)
}

/// Formats nanoseconds as seconds with 9 decimals.
pub fn format_stamp(ns: u64) -> String {
    format!("{}.{:09}", ns / 1_000_000_000, ns % 1_000_000_000)
}

/// Reads a timestamps file: one stamp (seconds) per non-empty line, in ns.
pub fn read_stamps(path: &Path) -> Result<Vec<u64>, FormatError> {
    parse_stamps(path, &read_text(path, "one timestamp (seconds) per line")?)
}

/// Parses the text of a timestamps file (`path` names it in errors).
pub fn parse_stamps(path: &Path, text: &str) -> Result<Vec<u64>, FormatError> {
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let ns = parse_stamp_ns(line).ok_or_else(|| FormatError::Parse {
            path: path.to_path_buf(),
            line: i + 1,
            message: format!("`{}` is not a timestamp in seconds", line.trim()),
        })?;
        out.push(ns);
    }
    Ok(out)
}

/// Reads rows of `n` finite numbers, one per non-empty line.
pub fn read_rows(path: &Path, n: usize, what: &str) -> Result<Vec<Vec<f64>>, FormatError> {
    let text = read_text(path, what)?;
    Ok(parse_rows(path, &text, n, what)?
        .into_iter()
        .map(|(_, row)| row)
        .collect())
}

/// Parses rows of `n` finite numbers, one per non-empty line, each with its
/// 1-based line number.
pub fn parse_rows(
    path: &Path,
    text: &str,
    n: usize,
    what: &str,
) -> Result<Vec<(usize, Vec<f64>)>, FormatError> {
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let words: Vec<&str> = line.split_whitespace().collect();
        if words.is_empty() {
            continue;
        }
        if words.len() != n {
            return Err(FormatError::Parse {
                path: path.to_path_buf(),
                line: i + 1,
                message: format!("expected {n} numbers \"{what}\", found {}", words.len()),
            });
        }
        out.push((i + 1, parse_floats(path, i + 1, &words)?));
    }
    Ok(out)
}

/// Parses the text of a ground-truth poses file: "x y z qx qy qz qw" lines
/// (T_world<-base), every value finite and every quaternion of unit norm
/// (within [`QUATERNION_NORM_TOLERANCE`]).
pub fn parse_poses(path: &Path, text: &str) -> Result<Vec<Transform>, FormatError> {
    parse_rows(path, text, 7, "x y z qx qy qz qw")?
        .into_iter()
        .map(|(line, r)| {
            Ok(Transform {
                translation: [r[0], r[1], r[2]],
                rotation: unit_quaternion(path, line, [r[3], r[4], r[5], r[6]])?,
            })
        })
        .collect()
}

/// Parses the text of an IMU data file: "ax ay az gx gy gz" lines, finite.
pub fn parse_imu(path: &Path, text: &str) -> Result<Vec<[f64; 6]>, FormatError> {
    Ok(parse_rows(path, text, 6, "ax ay az gx gy gz")?
        .into_iter()
        .map(|(_, r)| std::array::from_fn(|i| r[i]))
        .collect())
}

/// Decodes the bytes of a heatmap file of `cfg`'s size (f32 LE), refusing a
/// wrong length or a non-finite value: the entry point for reading (or
/// fuzzing) a heatmap from memory.
pub fn parse_heatmap(
    cfg: &HeatmapConfig,
    path: &Path,
    bytes: &[u8],
) -> Result<Vec<f32>, FormatError> {
    if bytes.len() as u64 != cfg.heatmap_bytes() {
        return Err(FormatError::WrongSize {
            path: path.to_path_buf(),
            actual: bytes.len() as u64,
            expected: cfg.size_words(),
        });
    }
    let values: Vec<f32> = bytes
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect();
    match first_non_finite(&values) {
        Some(index) => Err(FormatError::NotFinite {
            path: path.to_path_buf(),
            index,
        }),
        None => Ok(values),
    }
}

/// Decodes the bytes of a LiDAR scan (rows of f32 LE x y z intensity),
/// refusing a length that is not whole rows or a non-finite value.
pub fn parse_lidar(path: &Path, bytes: &[u8]) -> Result<Vec<[f32; 4]>, FormatError> {
    if !bytes.len().is_multiple_of(16) {
        return Err(lidar_size_error(path, bytes.len() as u64));
    }
    let values: Vec<f32> = bytes
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect();
    check_points(path, &values)?;
    Ok(values
        .chunks_exact(4)
        .map(|p| [p[0], p[1], p[2], p[3]])
        .collect())
}

fn lidar_size_error(path: &Path, len: u64) -> FormatError {
    FormatError::WrongSize {
        path: path.to_path_buf(),
        actual: len,
        expected: "a multiple of 16 = rows of 4 f32 (x y z intensity)".into(),
    }
}

/// Refuses a scan (x y z intensity rows) holding a NaN or an infinity.
fn check_points(path: &Path, values: &[f32]) -> Result<(), FormatError> {
    match first_non_finite(values) {
        Some(i) => Err(FormatError::NotFinitePoint {
            path: path.to_path_buf(),
            point: i / 4,
            column: ["x", "y", "z", "intensity"][i % 4],
        }),
        None => Ok(()),
    }
}

/// Paths inside a sequence folder.
pub mod seq_paths {
    /// Heatmap files.
    pub const HEATMAP_DIR: &str = "cascade/heatmaps/data";
    /// Heatmap stamps.
    pub const HEATMAP_STAMPS: &str = "cascade/heatmaps/timestamps.txt";
    /// Raw ADC frames.
    pub const ADC_DIR: &str = "cascade/adc_samples/data";
    /// Raw ADC stamps.
    pub const ADC_STAMPS: &str = "cascade/adc_samples/timestamps.txt";
    /// LiDAR scans.
    pub const LIDAR_DIR: &str = "lidar/pointclouds";
    /// LiDAR stamps.
    pub const LIDAR_STAMPS: &str = "lidar/timestamps.txt";
    /// Ground-truth poses.
    pub const GT_POSES: &str = "groundtruth/groundtruth_poses.txt";
    /// Ground-truth stamps.
    pub const GT_STAMPS: &str = "groundtruth/timestamps.txt";
    /// IMU samples.
    pub const IMU_DATA: &str = "imu/imu_data.txt";
    /// IMU stamps.
    pub const IMU_STAMPS: &str = "imu/timestamps.txt";
}

/// `heatmap_N.bin`.
pub fn heatmap_name(n: usize) -> String {
    format!("heatmap_{n}.bin")
}

/// `lidar_pointcloud_N.bin`.
pub fn lidar_name(n: usize) -> String {
    format!("lidar_pointcloud_{n}.bin")
}

/// `frame_N.bin`.
pub fn adc_name(n: usize) -> String {
    format!("frame_{n}.bin")
}

/// Counts `prefix{0..}suffix` files in `dir`, requiring them to be numbered
/// 0..n without gaps.
pub fn count_numbered(dir: &Path, prefix: &str, suffix: &str) -> Result<usize, FormatError> {
    if !dir.is_dir() {
        return Err(FormatError::Missing {
            path: dir.to_path_buf(),
            what: format!("a folder of {prefix}N{suffix} files"),
        });
    }
    let mut numbers = Vec::new();
    for entry in fs::read_dir(dir).map_err(io_err(dir))? {
        let name = entry.map_err(io_err(dir))?.file_name();
        let name = name.to_string_lossy();
        if let Some(n) = name
            .strip_prefix(prefix)
            .and_then(|r| r.strip_suffix(suffix))
            .and_then(|n| n.parse::<usize>().ok())
        {
            numbers.push(n);
        }
    }
    numbers.sort_unstable();
    for (i, n) in numbers.iter().enumerate() {
        if *n != i {
            return Err(FormatError::Missing {
                path: dir.join(format!("{prefix}{i}{suffix}")),
                what: format!("files numbered 0..{} without gaps", numbers.len()),
            });
        }
    }
    Ok(numbers.len())
}

/// Writes a sequence folder in the ColoRadar layout.
///
/// Stamps are nanoseconds; they are written as seconds with 9 decimals.
pub struct SequenceWriter {
    dir: PathBuf,
    heatmap_len: usize,
    adc_len: usize,
    heatmaps: usize,
    lidars: usize,
    adcs: usize,
    heat_stamps: BufWriter<File>,
    lidar_stamps: BufWriter<File>,
    gt_stamps: BufWriter<File>,
    gt_poses: BufWriter<File>,
    imu_stamps: BufWriter<File>,
    imu_data: BufWriter<File>,
    adc_stamps: Option<BufWriter<File>>,
}

fn create(path: PathBuf) -> io::Result<BufWriter<File>> {
    Ok(BufWriter::new(File::create(path)?))
}

impl SequenceWriter {
    /// Creates the folders of a sequence with MMWCAS sizes (32 x 128 x 128
    /// heatmaps, 12 x 16 x 16 x 256 ADC frames).
    pub fn create(seq_dir: &Path) -> io::Result<SequenceWriter> {
        let c = Calibration::mmwcas_default();
        Self::create_with(seq_dir, &c.heatmap, &c.waveform)
    }

    /// Creates the folders of a sequence with the given sizes.
    pub fn create_with(
        seq_dir: &Path,
        heatmap: &HeatmapConfig,
        waveform: &WaveformConfig,
    ) -> io::Result<SequenceWriter> {
        use seq_paths::*;
        for d in [HEATMAP_DIR, LIDAR_DIR, "groundtruth", "imu"] {
            fs::create_dir_all(seq_dir.join(d))?;
        }
        Ok(SequenceWriter {
            dir: seq_dir.to_path_buf(),
            heatmap_len: heatmap.heatmap_len(),
            adc_len: waveform.adc_len(),
            heatmaps: 0,
            lidars: 0,
            adcs: 0,
            heat_stamps: create(seq_dir.join(HEATMAP_STAMPS))?,
            lidar_stamps: create(seq_dir.join(LIDAR_STAMPS))?,
            gt_stamps: create(seq_dir.join(GT_STAMPS))?,
            gt_poses: create(seq_dir.join(GT_POSES))?,
            imu_stamps: create(seq_dir.join(IMU_STAMPS))?,
            imu_data: create(seq_dir.join(IMU_DATA))?,
            adc_stamps: None,
        })
    }

    /// The sequence folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Appends heatmap `N` (f32 [elev][azim][range][2]).
    pub fn write_heatmap(&mut self, stamp_ns: u64, heat: &[f32]) -> io::Result<()> {
        if heat.len() != self.heatmap_len {
            return Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                format!(
                    "heatmap has {} values, expected {}",
                    heat.len(),
                    self.heatmap_len
                ),
            ));
        }
        let path = self
            .dir
            .join(seq_paths::HEATMAP_DIR)
            .join(heatmap_name(self.heatmaps));
        write_le(&path, bytemuck::cast_slice(heat))?;
        writeln!(self.heat_stamps, "{}", format_stamp(stamp_ns))?;
        self.heatmaps += 1;
        Ok(())
    }

    /// Appends LiDAR scan `N` (rows x y z intensity, LiDAR frame).
    pub fn write_lidar(&mut self, stamp_ns: u64, points: &[[f32; 4]]) -> io::Result<()> {
        let path = self
            .dir
            .join(seq_paths::LIDAR_DIR)
            .join(lidar_name(self.lidars));
        write_le(&path, bytemuck::cast_slice(points))?;
        writeln!(self.lidar_stamps, "{}", format_stamp(stamp_ns))?;
        self.lidars += 1;
        Ok(())
    }

    /// Appends a ground-truth pose (base in world).
    pub fn write_pose(&mut self, stamp_ns: u64, pose: &Transform) -> io::Result<()> {
        writeln!(
            self.gt_poses,
            "{} {}",
            join(&pose.translation),
            join(&pose.rotation)
        )?;
        writeln!(self.gt_stamps, "{}", format_stamp(stamp_ns))
    }

    /// Appends an IMU sample (m/s^2, rad/s).
    pub fn write_imu(&mut self, stamp_ns: u64, accel: [f64; 3], gyro: [f64; 3]) -> io::Result<()> {
        writeln!(self.imu_data, "{} {}", join(&accel), join(&gyro))?;
        writeln!(self.imu_stamps, "{}", format_stamp(stamp_ns))
    }

    /// Appends raw ADC frame `N` (i16 [tx][rx][chirp][sample][I/Q]).
    pub fn write_adc(&mut self, stamp_ns: u64, adc: &[i16]) -> io::Result<()> {
        if adc.len() != self.adc_len {
            return Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                format!(
                    "ADC frame has {} values, expected {}",
                    adc.len(),
                    self.adc_len
                ),
            ));
        }
        if self.adc_stamps.is_none() {
            fs::create_dir_all(self.dir.join(seq_paths::ADC_DIR))?;
            self.adc_stamps = Some(create(self.dir.join(seq_paths::ADC_STAMPS))?);
        }
        let path = self.dir.join(seq_paths::ADC_DIR).join(adc_name(self.adcs));
        write_le(&path, bytemuck::cast_slice(adc))?;
        if let Some(s) = self.adc_stamps.as_mut() {
            writeln!(s, "{}", format_stamp(stamp_ns))?;
        }
        self.adcs += 1;
        Ok(())
    }

    /// Flushes every file.
    pub fn finish(mut self) -> io::Result<()> {
        self.heat_stamps.flush()?;
        self.lidar_stamps.flush()?;
        self.gt_stamps.flush()?;
        self.gt_poses.flush()?;
        self.imu_stamps.flush()?;
        self.imu_data.flush()?;
        if let Some(s) = self.adc_stamps.as_mut() {
            s.flush()?;
        }
        Ok(())
    }
}

/// Writes bytes that are already little-endian on this (little-endian) host.
fn write_le(path: &Path, bytes: &[u8]) -> io::Result<()> {
    #[cfg(target_endian = "big")]
    compile_error!("the ColoRadar writer assumes a little-endian host");
    fs::write(path, bytes)
}

/// Index of the first NaN or infinity. Branch-free per block (so it
/// vectorises); only a bad block is searched element by element.
pub fn first_non_finite(values: &[f32]) -> Option<usize> {
    const BLOCK: usize = 1024;
    for (b, block) in values.chunks(BLOCK).enumerate() {
        let bad = block.iter().fold(0u32, |acc, x| {
            acc | u32::from(x.to_bits() & 0x7f80_0000 == 0x7f80_0000)
        });
        if bad != 0 {
            return block
                .iter()
                .position(|x| !x.is_finite())
                .map(|i| b * BLOCK + i);
        }
    }
    None
}

/// A validated sequence folder: every stamp, pose and IMU sample in memory,
/// the binary files checked for size (their contents are read per frame).
#[derive(Clone, Debug)]
pub struct Sequence {
    /// The sequence folder.
    pub dir: PathBuf,
    /// Its calibration.
    pub calib: Calibration,
    /// Stamp of each heatmap, ns.
    pub radar_stamps: Vec<u64>,
    /// Stamp of each LiDAR scan, ns.
    pub lidar_stamps: Vec<u64>,
    /// Points in each LiDAR scan.
    pub lidar_points: Vec<usize>,
    /// Ground-truth stamps, ns.
    pub gt_stamps: Vec<u64>,
    /// Ground-truth poses T_world<-base.
    pub gt_poses: Vec<Transform>,
    /// IMU stamps, ns.
    pub imu_stamps: Vec<u64>,
    /// IMU samples: ax ay az gx gy gz.
    pub imu: Vec<[f64; 6]>,
    /// Stamps of the raw ADC frames (empty when the sequence has none).
    pub adc_stamps: Vec<u64>,
}

fn file_len(path: &Path) -> Result<u64, FormatError> {
    fs::metadata(path).map(|m| m.len()).map_err(io_err(path))
}

fn check_counts(
    data: PathBuf,
    data_count: usize,
    stamps: PathBuf,
    stamp_count: usize,
) -> Result<(), FormatError> {
    if data_count != stamp_count {
        return Err(FormatError::CountMismatch {
            data,
            data_count,
            stamps,
            stamp_count,
        });
    }
    Ok(())
}

fn check_ascending(path: &Path, stamps: &[u64]) -> Result<(), FormatError> {
    if let Some(i) = stamps.windows(2).position(|w| w[1] < w[0]) {
        return Err(FormatError::Parse {
            path: path.to_path_buf(),
            line: i + 2,
            message: "timestamps must not decrease".into(),
        });
    }
    Ok(())
}

/// Index of the stamp nearest to `t` in an ascending list.
pub fn nearest(stamps: &[u64], t: u64) -> Option<usize> {
    if stamps.is_empty() {
        return None;
    }
    let i = stamps.partition_point(|&s| s < t);
    if i == 0 {
        return Some(0);
    }
    if i == stamps.len() {
        return Some(i - 1);
    }
    Some(if t - stamps[i - 1] <= stamps[i] - t {
        i - 1
    } else {
        i
    })
}

/// Interpolates poses at `t` (linear position, slerp rotation); clamps to the
/// first/last pose outside the recorded span.
pub fn interpolate_pose(stamps: &[u64], poses: &[Transform], t: u64) -> Option<Transform> {
    if stamps.is_empty() || stamps.len() != poses.len() {
        return None;
    }
    let i = stamps.partition_point(|&s| s <= t);
    if i == 0 {
        return Some(poses[0]);
    }
    if i == stamps.len() {
        return Some(poses[i - 1]);
    }
    let (t0, t1) = (stamps[i - 1], stamps[i]);
    let f = if t1 == t0 {
        0.0
    } else {
        (t - t0) as f64 / (t1 - t0) as f64
    };
    Some(poses[i - 1].interpolate(&poses[i], f))
}

impl Sequence {
    /// Opens and validates `seq_dir`; calibration from `calib_dir`, or
    /// `<seq_dir>/../calib` when `None`.
    pub fn open(seq_dir: &Path, calib_dir: Option<&Path>) -> Result<Sequence, FormatError> {
        use seq_paths::*;
        if !seq_dir.is_dir() {
            return Err(FormatError::Missing {
                path: seq_dir.to_path_buf(),
                what: "a ColoRadar sequence folder (cascade/, lidar/, groundtruth/, imu/)".into(),
            });
        }
        let calib_dir = match calib_dir {
            Some(c) => c.to_path_buf(),
            None => seq_dir.join("..").join("calib"),
        };
        let calib = Calibration::load(&calib_dir)?;
        let p = |rel: &str| seq_dir.join(rel);

        // Heatmaps.
        let heat_dir = p(HEATMAP_DIR);
        let n = count_numbered(&heat_dir, "heatmap_", ".bin")?;
        let radar_stamps = read_stamps(&p(HEATMAP_STAMPS))?;
        check_ascending(&p(HEATMAP_STAMPS), &radar_stamps)?;
        check_counts(heat_dir.clone(), n, p(HEATMAP_STAMPS), radar_stamps.len())?;
        let want = calib.heatmap.heatmap_bytes();
        for i in 0..n {
            let f = heat_dir.join(heatmap_name(i));
            let len = file_len(&f)?;
            if len != want {
                return Err(FormatError::WrongSize {
                    path: f,
                    actual: len,
                    expected: calib.heatmap.size_words(),
                });
            }
        }

        // LiDAR.
        let lidar_dir = p(LIDAR_DIR);
        let nl = count_numbered(&lidar_dir, "lidar_pointcloud_", ".bin")?;
        let lidar_stamps = read_stamps(&p(LIDAR_STAMPS))?;
        check_ascending(&p(LIDAR_STAMPS), &lidar_stamps)?;
        check_counts(lidar_dir.clone(), nl, p(LIDAR_STAMPS), lidar_stamps.len())?;
        let mut lidar_points = Vec::with_capacity(nl);
        for i in 0..nl {
            let f = lidar_dir.join(lidar_name(i));
            let len = file_len(&f)?;
            if len % 16 != 0 {
                return Err(lidar_size_error(&f, len));
            }
            lidar_points.push((len / 16) as usize);
        }

        // Ground truth.
        let gt_stamps = read_stamps(&p(GT_STAMPS))?;
        check_ascending(&p(GT_STAMPS), &gt_stamps)?;
        let gt_poses = parse_poses(
            &p(GT_POSES),
            &read_text(&p(GT_POSES), "\"x y z qx qy qz qw\" lines")?,
        )?;
        check_counts(p(GT_POSES), gt_poses.len(), p(GT_STAMPS), gt_stamps.len())?;
        if gt_poses.is_empty() {
            return Err(FormatError::Parse {
                path: p(GT_POSES),
                line: 0,
                message: "no poses, expected at least one \"x y z qx qy qz qw\" line".into(),
            });
        }

        // IMU.
        let imu_stamps = read_stamps(&p(IMU_STAMPS))?;
        check_ascending(&p(IMU_STAMPS), &imu_stamps)?;
        let imu = parse_imu(
            &p(IMU_DATA),
            &read_text(&p(IMU_DATA), "\"ax ay az gx gy gz\" lines")?,
        )?;
        check_counts(p(IMU_DATA), imu.len(), p(IMU_STAMPS), imu_stamps.len())?;
        if imu.is_empty() {
            return Err(FormatError::Parse {
                path: p(IMU_DATA),
                line: 0,
                message: "no IMU samples, expected at least one \"ax ay az gx gy gz\" line".into(),
            });
        }

        // Raw ADC, optional.
        let adc_dir = p(ADC_DIR);
        let adc_stamps = if adc_dir.is_dir() {
            let na = count_numbered(&adc_dir, "frame_", ".bin")?;
            let stamps = read_stamps(&p(ADC_STAMPS))?;
            check_counts(adc_dir.clone(), na, p(ADC_STAMPS), stamps.len())?;
            let want = calib.waveform.adc_len() as u64 * 2;
            for i in 0..na {
                let f = adc_dir.join(adc_name(i));
                let len = file_len(&f)?;
                if len != want {
                    let w = &calib.waveform;
                    return Err(FormatError::WrongSize {
                        path: f,
                        actual: len,
                        expected: format!(
                            "{want} = {} x {} x {} x {} x 2 i16",
                            w.num_tx, w.num_rx, w.num_chirps_per_frame, w.num_adc_samples_per_chirp
                        ),
                    });
                }
            }
            stamps
        } else {
            Vec::new()
        };

        Ok(Sequence {
            dir: seq_dir.to_path_buf(),
            calib,
            radar_stamps,
            lidar_stamps,
            lidar_points,
            gt_stamps,
            gt_poses,
            imu_stamps,
            imu,
            adc_stamps,
        })
    }

    /// Number of radar frames.
    pub fn frames(&self) -> usize {
        self.radar_stamps.len()
    }

    /// Path of heatmap `n`.
    pub fn heatmap_path(&self, n: usize) -> PathBuf {
        self.dir.join(seq_paths::HEATMAP_DIR).join(heatmap_name(n))
    }

    /// Path of LiDAR scan `n`.
    pub fn lidar_path(&self, n: usize) -> PathBuf {
        self.dir.join(seq_paths::LIDAR_DIR).join(lidar_name(n))
    }

    /// Path of raw ADC frame `n`.
    pub fn adc_path(&self, n: usize) -> PathBuf {
        self.dir.join(seq_paths::ADC_DIR).join(adc_name(n))
    }

    /// Reads elevation rows `elev` of heatmap `n` straight into `out` (one
    /// seek and one `read_exact`, no intermediate buffer), then checks that
    /// every value is finite.
    pub fn read_heatmap_into(
        &self,
        n: usize,
        elev: std::ops::Range<usize>,
        out: &mut [f32],
    ) -> Result<(), FormatError> {
        use std::io::{Read, Seek, SeekFrom};
        let h = &self.calib.heatmap;
        let slab = h.num_azimuth_bins * h.num_range_bins * 2;
        let path = self.heatmap_path(n);
        assert!(elev.end <= h.num_elevation_bins && out.len() == elev.len() * slab);
        let mut f = File::open(&path).map_err(io_err(&path))?;
        f.seek(SeekFrom::Start((elev.start * slab * 4) as u64))
            .map_err(io_err(&path))?;
        f.read_exact(bytemuck::cast_slice_mut(out))
            .map_err(|e| match e.kind() {
                io::ErrorKind::UnexpectedEof => FormatError::WrongSize {
                    path: path.clone(),
                    actual: file_len(&path).unwrap_or(0),
                    expected: h.size_words(),
                },
                _ => FormatError::Io {
                    path: path.clone(),
                    error: e,
                },
            })?;
        #[cfg(target_endian = "big")]
        compile_error!("the ColoRadar reader assumes a little-endian host");
        if let Some(i) = first_non_finite(out) {
            return Err(FormatError::NotFinite {
                path,
                index: elev.start * slab + i,
            });
        }
        Ok(())
    }

    /// Reads a whole heatmap into a new vector.
    pub fn read_heatmap(&self, n: usize) -> Result<Vec<f32>, FormatError> {
        let mut v = vec![0f32; self.calib.heatmap.heatmap_len()];
        self.read_heatmap_into(n, 0..self.calib.heatmap.num_elevation_bins, &mut v)?;
        Ok(v)
    }

    /// Reads LiDAR scan `n` (LiDAR frame) into `out`, which must hold
    /// `lidar_points[n] * 4` values; a NaN or infinite value is refused,
    /// naming the file and the point.
    pub fn read_lidar_into(&self, n: usize, out: &mut [f32]) -> Result<(), FormatError> {
        use std::io::Read;
        let path = self.lidar_path(n);
        let mut f = File::open(&path).map_err(io_err(&path))?;
        f.read_exact(bytemuck::cast_slice_mut(out))
            .map_err(|e| FormatError::Io {
                path: path.clone(),
                error: e,
            })?;
        check_points(&path, out)
    }

    /// Reads LiDAR scan `n` (LiDAR frame).
    pub fn read_lidar(&self, n: usize) -> Result<Vec<[f32; 4]>, FormatError> {
        let mut v = vec![[0f32; 4]; self.lidar_points[n]];
        self.read_lidar_into(n, bytemuck::cast_slice_mut(&mut v))?;
        Ok(v)
    }

    /// Reads raw ADC frame `n` into `out`.
    pub fn read_adc_into(&self, n: usize, out: &mut [i16]) -> Result<(), FormatError> {
        use std::io::Read;
        let path = self.adc_path(n);
        let mut f = File::open(&path).map_err(io_err(&path))?;
        f.read_exact(bytemuck::cast_slice_mut(out))
            .map_err(|e| FormatError::Io {
                path: path.clone(),
                error: e,
            })
    }

    /// Ground-truth T_world<-base at `t` (interpolated).
    pub fn base_pose_at(&self, t: u64) -> Transform {
        interpolate_pose(&self.gt_stamps, &self.gt_poses, t).unwrap_or(Transform::IDENTITY)
    }

    /// T_world<-cascade at `t`.
    pub fn cascade_pose_at(&self, t: u64) -> Transform {
        self.base_pose_at(t).compose(&self.calib.base_to_cascade)
    }

    /// T_cascade<-lidar = T_base<-cascade^-1 * T_base<-lidar.
    pub fn cascade_from_lidar(&self) -> Transform {
        self.calib
            .base_to_cascade
            .inverse()
            .compose(&self.calib.base_to_lidar)
    }
}
