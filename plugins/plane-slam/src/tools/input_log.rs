//! A recording of what a SLAM node was fed, frame by frame: the stamp, the
//! odometry pose, the depth points and (for `plane-doppler-slam`) the
//! velocity sample. Replaying it through [`crate::plane_slam_system::PlaneSlam`]
//! gives the node's trajectory bit for bit, so SLAM parameters can be tuned
//! and SLAM changes compared in seconds, without running the radar
//! synthesis and the depth net again (the `input_replay` example).
//!
//! The file is little-endian binary: the magic `RFSLAMIN`, a format version
//! (u32), whether the node had a velocity input (u8, 1 for
//! `plane-doppler-slam`), then one record per frame:
//! stamp (f64 s), odometry (x y z qx qy qz qw, f64), a velocity flag (u8:
//! 0 none, 1 present) with, when present, the velocity (3 f64) and its
//! covariance (9 f64, row-major), then the point count (u32) and the points
//! (x y z, f32: the depth image's own precision).

use crate::frontend::doppler_integration::VelocitySample;
use nalgebra::{Isometry3, Matrix3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use std::io::{BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};

const MAGIC: &[u8; 8] = b"RFSLAMIN";
const VERSION: u32 = 1;

/// One frame of SLAM input.
#[derive(Clone, Debug, PartialEq)]
pub struct LoggedFrame {
    /// Stamp, s.
    pub stamp: f64,
    /// Odometry pose T_odom<-sensor.
    pub odometry: Isometry3<f64>,
    /// Depth points in the sensor frame, as the depth image held them.
    pub points: Vec<[f32; 3]>,
    /// The usable Doppler velocity of the frame, if the node has one.
    pub velocity: Option<VelocitySample>,
}

impl LoggedFrame {
    /// The points as the SLAM system takes them.
    pub fn points_f64(&self) -> Vec<Point3<f64>> {
        self.points
            .iter()
            .map(|p| Point3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2])))
            .collect()
    }
}

/// A whole log.
#[derive(Clone, Debug, PartialEq)]
pub struct InputLog {
    /// Whether the node took velocities (`plane-doppler-slam`): its frames
    /// go through [`crate::plane_slam_system::PlaneSlam::add_frame_with_velocity`],
    /// also those without a usable velocity.
    pub with_velocity: bool,
    /// The frames in arrival order.
    pub frames: Vec<LoggedFrame>,
}

/// Why a log could not be written or read.
#[derive(Debug)]
pub enum InputLogError {
    /// The file could not be created, written or opened.
    Io(PathBuf, std::io::Error),
    /// Not a SLAM input log (wrong magic).
    NotALog(PathBuf),
    /// A SLAM input log of another format version (the one found).
    Version(PathBuf, u32),
    /// Frame `frame` has more points than the format can count (2^32).
    TooManyPoints(PathBuf, usize),
    /// The file ends inside frame `frame` (0-based).
    Truncated(PathBuf, usize),
    /// Frame `frame` holds a value that is not a pose or velocity.
    Corrupt(PathBuf, usize, String),
}

impl std::fmt::Display for InputLogError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Io(p, e) => write!(f, "{}: {e}", p.display()),
            Self::NotALog(p) => write!(
                f,
                "{}: not a SLAM input log (no RFSLAMIN magic)",
                p.display()
            ),
            Self::Version(p, v) => write!(
                f,
                "{}: SLAM input log of format version {v}; this build reads version {VERSION}",
                p.display()
            ),
            Self::TooManyPoints(p, k) => {
                write!(f, "{}: frame {k} has 2^32 points or more", p.display())
            }
            Self::Truncated(p, k) => write!(f, "{}: file ends inside frame {k}", p.display()),
            Self::Corrupt(p, k, why) => write!(f, "{}: frame {k}: {why}", p.display()),
        }
    }
}

impl std::error::Error for InputLogError {}

/// Writes frames to a log as they arrive.
pub struct InputLogWriter {
    path: PathBuf,
    out: BufWriter<std::fs::File>,
    frames: usize,
}

impl InputLogWriter {
    /// Creates (truncates) the file and writes its header; `with_velocity`:
    /// the node takes velocities.
    pub fn create(path: &Path, with_velocity: bool) -> Result<InputLogWriter, InputLogError> {
        let io = |e| InputLogError::Io(path.to_path_buf(), e);
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(io)?;
        }
        let mut out = BufWriter::new(std::fs::File::create(path).map_err(io)?);
        out.write_all(MAGIC).map_err(io)?;
        out.write_all(&VERSION.to_le_bytes()).map_err(io)?;
        out.write_all(&[u8::from(with_velocity)]).map_err(io)?;
        Ok(InputLogWriter {
            path: path.to_path_buf(),
            out,
            frames: 0,
        })
    }

    /// Appends one frame.
    pub fn write(
        &mut self,
        stamp: f64,
        odometry: &Isometry3<f64>,
        points: impl ExactSizeIterator<Item = [f32; 3]>,
        velocity: Option<&VelocitySample>,
    ) -> Result<(), InputLogError> {
        let mut buf = Vec::with_capacity(8 * 32 + 12 * points.len());
        let t = odometry.translation.vector;
        let q = odometry.rotation.coords;
        for v in [stamp, t.x, t.y, t.z, q.x, q.y, q.z, q.w] {
            buf.extend_from_slice(&v.to_le_bytes());
        }
        match velocity {
            None => buf.push(0),
            Some(s) => {
                buf.push(1);
                for v in s.velocity.iter() {
                    buf.extend_from_slice(&v.to_le_bytes());
                }
                for r in 0..3 {
                    for c in 0..3 {
                        buf.extend_from_slice(&s.covariance[(r, c)].to_le_bytes());
                    }
                }
            }
        }
        let n = u32::try_from(points.len())
            .map_err(|_| InputLogError::Corrupt(self.path.clone(), 0, "over 2^32 points".into()))?;
        buf.extend_from_slice(&n.to_le_bytes());
        for p in points {
            for v in p {
                buf.extend_from_slice(&v.to_le_bytes());
            }
        }
        self.out
            .write_all(&buf)
            .map_err(|e| InputLogError::Io(self.path.clone(), e))?;
        self.frames += 1;
        Ok(())
    }

    /// Flushes what is buffered to the file.
    pub fn flush(&mut self) -> Result<(), InputLogError> {
        self.out
            .flush()
            .map_err(|e| InputLogError::Io(self.path.clone(), e))
    }
}

/// Reads a whole log. A path that is not a regular file (`/dev/zero`, a
/// FIFO) is refused before it is read: it could be read without end.
pub fn read_input_log(path: &Path) -> Result<InputLog, InputLogError> {
    let io = |e| InputLogError::Io(path.to_path_buf(), e);
    let meta = std::fs::metadata(path).map_err(io)?;
    if !meta.is_file() {
        return Err(io(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            "not a regular file, expected a SLAM input log",
        )));
    }
    read_input_log_from(std::fs::File::open(path).map_err(io)?, path)
}

/// Reads a whole log from `reader` (all of it, so only a finite source);
/// `path` names it in errors.
pub fn read_input_log_from(reader: impl Read, path: &Path) -> Result<InputLog, InputLogError> {
    let mut bytes = Vec::new();
    BufReader::new(reader)
        .read_to_end(&mut bytes)
        .map_err(|e| InputLogError::Io(path.to_path_buf(), e))?;
    parse_input_log(&bytes, path)
}

/// Parses the bytes of a log; `path` names it in errors. The entry point for
/// reading (or fuzzing) a log from memory: it allocates no more than the
/// bytes hold.
pub fn parse_input_log(bytes: &[u8], path: &Path) -> Result<InputLog, InputLogError> {
    if bytes.len() < 12 || &bytes[..8] != MAGIC {
        return Err(InputLogError::NotALog(path.to_path_buf()));
    }
    let version = u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]);
    if version != VERSION {
        return Err(InputLogError::Version(path.to_path_buf(), version));
    }
    if bytes.len() < 13 || bytes[12] > 1 {
        return Err(InputLogError::Corrupt(
            path.to_path_buf(),
            0,
            "the header's velocity flag is not 0 or 1".into(),
        ));
    }
    let with_velocity = bytes[12] == 1;
    let mut cur = Cursor { bytes, at: 13 };
    let mut frames = Vec::new();
    while cur.at < bytes.len() {
        let k = frames.len();
        let frame = read_frame(&mut cur)
            .ok_or_else(|| InputLogError::Truncated(path.to_path_buf(), k))?
            .map_err(|why| InputLogError::Corrupt(path.to_path_buf(), k, why))?;
        frames.push(frame);
    }
    Ok(InputLog {
        with_velocity,
        frames,
    })
}

struct Cursor<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl Cursor<'_> {
    fn take<const N: usize>(&mut self) -> Option<[u8; N]> {
        let b = self.bytes.get(self.at..self.at + N)?;
        self.at += N;
        b.try_into().ok()
    }
    fn f64(&mut self) -> Option<f64> {
        self.take().map(f64::from_le_bytes)
    }
}

/// `None`: the bytes ran out; `Some(Err)`: a value is not valid.
fn read_frame(c: &mut Cursor) -> Option<Result<LoggedFrame, String>> {
    let mut v = [0f64; 8];
    for x in &mut v {
        *x = c.f64()?;
    }
    let [stamp, x, y, z, qx, qy, qz, qw] = v;
    let velocity = match c.take::<1>()?[0] {
        0 => None,
        1 => {
            let mut w = [0f64; 12];
            for x in &mut w {
                *x = c.f64()?;
            }
            Some(VelocitySample::new(
                Vector3::new(w[0], w[1], w[2]),
                Matrix3::from_row_slice(&w[3..]),
            ))
        }
        f => return Some(Err(format!("velocity flag {f} (expected 0 or 1)"))),
    };
    let n = u32::from_le_bytes(c.take()?) as usize;
    let mut points = Vec::with_capacity(n.min((c.bytes.len() - c.at) / 12));
    for _ in 0..n {
        let p = [
            f32::from_le_bytes(c.take()?),
            f32::from_le_bytes(c.take()?),
            f32::from_le_bytes(c.take()?),
        ];
        points.push(p);
    }
    let velocity = match velocity.transpose() {
        Ok(v) => v,
        Err(e) => return Some(Err(e.to_string())),
    };
    let q = Quaternion::new(qw, qx, qy, qz);
    if !v.iter().all(|x| x.is_finite()) || (q.norm() - 1.0).abs() > 1e-6 {
        return Some(Err(
            "odometry is not a finite pose with a unit quaternion".into()
        ));
    }
    Some(Ok(LoggedFrame {
        stamp,
        // The stored unit quaternion as is (no renormalisation): a replay
        // sees exactly the pose the node saw.
        odometry: Isometry3::from_parts(
            Translation3::new(x, y, z),
            UnitQuaternion::new_unchecked(q),
        ),
        points,
        velocity,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frames() -> Vec<LoggedFrame> {
        let v = VelocitySample::new(
            Vector3::new(1.0, 0.1, -0.02),
            Matrix3::from_diagonal(&Vector3::new(0.01, 0.02, 0.09)),
        )
        .unwrap();
        (0..3)
            .map(|k| LoggedFrame {
                stamp: 0.2 * k as f64,
                odometry: Isometry3::new(
                    Vector3::new(k as f64, 0.5, 0.1),
                    Vector3::new(0.0, 0.0, 0.1 * k as f64),
                ),
                points: (0..k * 5)
                    .map(|i| [i as f32 * 0.1, 1.0 / (i as f32 + 1.0), -0.3])
                    .collect(),
                velocity: (k != 1).then_some(v),
            })
            .collect()
    }

    fn write(path: &Path, frames: &[LoggedFrame]) {
        let mut w = InputLogWriter::create(path, true).unwrap();
        for f in frames {
            w.write(
                f.stamp,
                &f.odometry,
                f.points.iter().copied(),
                f.velocity.as_ref(),
            )
            .unwrap();
        }
        w.flush().unwrap();
    }

    #[test]
    fn a_log_reads_back_exactly_what_was_written() {
        let dir = std::env::temp_dir().join(format!("rf_input_log_{}", std::process::id()));
        let path = dir.join("inputs.rfslam");
        let f = frames();
        write(&path, &f);
        let log = read_input_log(&path).unwrap();
        assert!(log.with_velocity);
        assert_eq!(log.frames, f);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn bytes_and_readers_parse_as_files_do_and_devices_are_refused() {
        let dir = std::env::temp_dir().join(format!("rf_input_log_mem_{}", std::process::id()));
        let path = dir.join("inputs.rfslam");
        let f = frames();
        write(&path, &f);
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(parse_input_log(&bytes, &path).unwrap().frames, f);
        let from_reader = read_input_log_from(bytes.as_slice(), &path).unwrap();
        assert_eq!(from_reader.frames, f);
        // A point count of 2^32 - 1 in 4 bytes: refused as cut, without reserving for it.
        let mut huge = bytes[..13].to_vec();
        huge.extend_from_slice(&[0u8; 64]);
        huge.push(0);
        huge.extend_from_slice(&u32::MAX.to_le_bytes());
        let e = parse_input_log(&huge, Path::new("mem")).unwrap_err();
        assert!(matches!(e, InputLogError::Truncated(_, 0)), "{e}");
        let e = read_input_log(Path::new("/dev/zero"))
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "/dev/zero: not a regular file, expected a SLAM input log"
        );
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn a_cut_log_names_the_frame_and_a_foreign_file_is_refused() {
        let dir = std::env::temp_dir().join(format!("rf_input_log_cut_{}", std::process::id()));
        let path = dir.join("inputs.rfslam");
        write(&path, &frames());
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() - 5]).unwrap();
        let e = read_input_log(&path).unwrap_err();
        assert!(matches!(e, InputLogError::Truncated(_, 2)), "{e}");
        assert!(e.to_string().contains("frame 2"), "{e}");
        std::fs::write(&path, b"# TUM trajectory\n0 0 0 0 0 0 0 1\n").unwrap();
        assert!(matches!(
            read_input_log(&path).unwrap_err(),
            InputLogError::NotALog(_)
        ));
        let mut future = bytes.clone();
        future[8] = 9;
        std::fs::write(&path, &future).unwrap();
        let e = read_input_log(&path).unwrap_err();
        assert!(e.to_string().contains("format version 9"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }
}
