//! The weights file: a safetensors file holding every parameter and
//! batch-norm statistic of the U-Net (`unet.*`) and the classifier head
//! (`classifier.*`), and beside them the metadata tensors a model needs to be
//! used as it was trained:
//!
//! - `meta.norm` f32 [2]: the input normalisation (mean, std of ln(1 + x));
//! - `meta.std_threshold` f32 [1]: the per-ray standard-deviation baseline's
//!   threshold, fitted on the training set (see [`crate::std_baseline`]);
//! - `meta.range` f32 [R]: the range bin centres the model was trained on.

use crate::error::WeightsError;
use crate::normalisation::InputNorm;
use candle_core::{Device, Tensor};
use std::collections::HashMap;
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// Name of the normalisation tensor.
pub const NORM: &str = "meta.norm";
/// Name of the std-baseline threshold tensor.
pub const STD_THRESHOLD: &str = "meta.std_threshold";
/// Name of the training range-bin-centre tensor.
pub const RANGE: &str = "meta.range";

/// The weights shipped in the crate (`weights/depth_net.safetensors`),
/// compiled into the binary so a graph runs the learned model with no file
/// to find.
pub static BUILTIN: &[u8] = include_bytes!("../weights/depth_net.safetensors");

/// Where a model's weights come from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum WeightsSource {
    /// The shipped weights, compiled in ([`BUILTIN`]).
    Builtin,
    /// A safetensors file.
    File(PathBuf),
}

impl WeightsSource {
    /// The param value `builtin` selects the shipped weights; anything else is
    /// a path, resolved against the graph's folder by `resolve`.
    pub fn from_param(value: &str, resolve: impl FnOnce(&str) -> PathBuf) -> WeightsSource {
        if value == "builtin" {
            WeightsSource::Builtin
        } else {
            WeightsSource::File(resolve(value))
        }
    }

    /// How error messages name the source.
    pub fn describe(&self) -> String {
        match self {
            WeightsSource::Builtin => "built-in weights".to_string(),
            WeightsSource::File(p) => p.display().to_string(),
        }
    }

    /// Checks the source without reading its tensors: a regular file of at
    /// most [`MAX_FILE_BYTES`] whose safetensors header is sane, declares
    /// tensors filling the file exactly, and holds every tensor of the
    /// network with its shape. What a graph check runs; [`Self::read`] runs
    /// it too, before reading the data.
    pub fn check(&self) -> Result<(), WeightsError> {
        match self {
            WeightsSource::Builtin => check_layout(BUILTIN, BUILTIN.len() as u64, &self.describe()),
            WeightsSource::File(p) => open_checked(p).map(|_| ()),
        }
    }

    /// Reads every tensor of the source, after [`Self::check`]: at most the
    /// file's real size is ever allocated.
    pub fn read(&self) -> Result<HashMap<String, Tensor>, WeightsError> {
        match self {
            WeightsSource::Builtin => weights_from_bytes(BUILTIN, &self.describe()),
            WeightsSource::File(p) => {
                let (mut file, len) = open_checked(p)?;
                let io = |error| WeightsError::Io {
                    path: p.clone(),
                    error,
                };
                file.seek(SeekFrom::Start(0)).map_err(io)?;
                let mut bytes = Vec::with_capacity(len as usize);
                // One byte more than the file had: a file that grew since is noticed, not followed.
                file.take(len + 1).read_to_end(&mut bytes).map_err(io)?;
                if bytes.len() as u64 != len {
                    return Err(WeightsError::Layout {
                        source: self.describe(),
                        message: format!(
                            "the file changed while it was read ({len} bytes, then {})",
                            bytes.len()
                        ),
                    });
                }
                weights_from_bytes(&bytes, &self.describe())
            }
        }
    }
}

/// Largest safetensors header accepted, bytes (the shipped weights' is 6 kB).
pub const MAX_HEADER_BYTES: u64 = 1 << 20;

/// Largest weights file accepted, bytes: the network's tensors take 1.2 MB, a
/// training checkpoint with the optimiser's moments about three times that.
pub const MAX_FILE_BYTES: u64 = 64 << 20;

/// The length prefix of a safetensors file.
const LEN_BYTES: u64 = 8;

fn file_kind(t: std::fs::FileType) -> &'static str {
    use std::os::unix::fs::FileTypeExt;
    if t.is_dir() {
        "a directory"
    } else if t.is_char_device() {
        "a character device"
    } else if t.is_block_device() {
        "a block device"
    } else if t.is_fifo() {
        "a FIFO"
    } else if t.is_socket() {
        "a socket"
    } else {
        "not a file"
    }
}

/// Opens `path` and checks it (see [`WeightsSource::check`]) reading only its
/// header; returns the open file and its length.
fn open_checked(path: &Path) -> Result<(File, u64), WeightsError> {
    let io = |error| WeightsError::Io {
        path: path.to_path_buf(),
        error,
    };
    // Refused before opening: opening a device or a FIFO can block or have effects.
    let meta = std::fs::metadata(path).map_err(io)?;
    if !meta.is_file() {
        return Err(WeightsError::NotAFile {
            path: path.to_path_buf(),
            kind: file_kind(meta.file_type()),
        });
    }
    let mut file = File::open(path).map_err(io)?;
    // The file opened may not be the one looked at: look again.
    let meta = file.metadata().map_err(io)?;
    if !meta.is_file() {
        return Err(WeightsError::NotAFile {
            path: path.to_path_buf(),
            kind: file_kind(meta.file_type()),
        });
    }
    let len = meta.len();
    let source = path.display().to_string();
    check_file_len(len, &source)?;
    let mut prefix = [0u8; LEN_BYTES as usize];
    file.read_exact(&mut prefix).map_err(io)?;
    let n = header_len(&prefix, len, &source)?;
    let mut header = vec![0u8; n as usize];
    file.read_exact(&mut header).map_err(io)?;
    check_header(&header, len - LEN_BYTES - n, &source)?;
    Ok((file, len))
}

fn check_file_len(len: u64, source: &str) -> Result<(), WeightsError> {
    if len > MAX_FILE_BYTES {
        return Err(WeightsError::TooLarge {
            source: source.to_string(),
            what: "file",
            size: len,
            max: MAX_FILE_BYTES,
        });
    }
    if len < LEN_BYTES {
        return Err(WeightsError::Layout {
            source: source.to_string(),
            message: format!("{len} bytes, shorter than the 8-byte header length"),
        });
    }
    Ok(())
}

/// The header length the 8-byte prefix declares, checked against the cap
/// and the file's length.
fn header_len(prefix: &[u8; 8], file_len: u64, source: &str) -> Result<u64, WeightsError> {
    let n = u64::from_le_bytes(*prefix);
    if n > MAX_HEADER_BYTES {
        return Err(WeightsError::TooLarge {
            source: source.to_string(),
            what: "header",
            size: n,
            max: MAX_HEADER_BYTES,
        });
    }
    if n > file_len - LEN_BYTES {
        return Err(WeightsError::Layout {
            source: source.to_string(),
            message: format!(
                "the header length says {n} bytes but only {} follow it",
                file_len - LEN_BYTES
            ),
        });
    }
    Ok(n)
}

/// Checks a safetensors header (the JSON after the length prefix) whose data
/// part has `data_len` bytes: the declared tensors (contiguous, each of its
/// shape's size) fill the data part exactly, and every tensor the network
/// needs is there with its shape (extra tensors, such as a checkpoint's
/// optimiser state, are allowed).
pub fn check_header(header: &[u8], data_len: u64, source: &str) -> Result<(), WeightsError> {
    let layout = |message: String| WeightsError::Layout {
        source: source.to_string(),
        message,
    };
    let meta: safetensors::tensor::Metadata =
        serde_json::from_slice(header).map_err(|e| layout(format!("header: {e}")))?;
    let declared = meta.data_len() as u64;
    if declared != data_len {
        return Err(layout(format!(
            "the header declares {declared} bytes of tensors but the file holds {data_len}"
        )));
    }
    let tensors = meta.tensors();
    for (name, shape) in expected_shapes()? {
        let Some(info) = tensors.get(name.as_str()) else {
            return Err(WeightsError::Tensor {
                source: source.to_string(),
                message: format!("no tensor `{name}`"),
            });
        };
        let ok = if name == RANGE {
            info.shape.len() == 1 && info.shape[0] > 0
        } else {
            info.shape == *shape
        };
        if !ok {
            let want = if name == RANGE {
                "[R], one range bin centre per bin".to_string()
            } else {
                format!("{shape:?}")
            };
            return Err(WeightsError::Tensor {
                source: source.to_string(),
                message: format!("`{name}` has shape {:?}, expected {want}", info.shape),
            });
        }
    }
    Ok(())
}

/// Checks a whole weights file held in memory (prefix, header, data) as
/// [`WeightsSource::check`] checks a file.
pub fn check_layout(bytes: &[u8], len: u64, source: &str) -> Result<(), WeightsError> {
    check_file_len(len, source)?;
    let Some(prefix) = bytes.first_chunk::<8>() else {
        return Err(WeightsError::Layout {
            source: source.to_string(),
            message: "shorter than the 8-byte header length".into(),
        });
    };
    let n = header_len(prefix, len, source)?;
    let header = bytes
        .get(LEN_BYTES as usize..(LEN_BYTES + n) as usize)
        .ok_or_else(|| WeightsError::Layout {
            source: source.to_string(),
            message: "the header is cut short".into(),
        })?;
    check_header(header, len - LEN_BYTES - n, source)
}

/// Parses a weights file from its bytes after checking it as
/// [`WeightsSource::check`] does: the entry point for loading (or fuzzing)
/// weights from memory. `source` names the bytes in errors.
pub fn weights_from_bytes(
    bytes: &[u8],
    source: &str,
) -> Result<HashMap<String, Tensor>, WeightsError> {
    check_layout(bytes, bytes.len() as u64, source)?;
    candle_core::safetensors::load_buffer(bytes, &Device::Cpu).map_err(|error| {
        WeightsError::Format {
            source: source.to_string(),
            error,
        }
    })
}

/// Every tensor of the network with its shape, as the shipped weights hold
/// them (the architecture is fixed, so any weights file must match).
fn expected_shapes() -> Result<&'static [(String, Vec<usize>)], WeightsError> {
    /// Tensor names with their shapes, sorted by name.
    type Shapes = Vec<(String, Vec<usize>)>;
    static SHAPES: OnceLock<Result<Shapes, String>> = OnceLock::new();
    let shapes = SHAPES.get_or_init(|| {
        let n = BUILTIN
            .first_chunk::<8>()
            .map(|p| u64::from_le_bytes(*p) as usize)
            .ok_or("the built-in weights are empty")?;
        let header = BUILTIN.get(8..8 + n).ok_or("the built-in header is cut")?;
        let meta: safetensors::tensor::Metadata =
            serde_json::from_slice(header).map_err(|e| e.to_string())?;
        let mut v: Vec<(String, Vec<usize>)> = meta
            .tensors()
            .into_iter()
            .map(|(name, info)| (name, info.shape.clone()))
            .collect();
        v.sort();
        Ok(v)
    });
    shapes
        .as_ref()
        .map(Vec::as_slice)
        .map_err(|message| WeightsError::Tensor {
            source: "built-in weights".into(),
            message: message.clone(),
        })
}

/// The metadata of a weights file.
#[derive(Clone, Debug, PartialEq)]
pub struct Metadata {
    /// Input normalisation.
    pub norm: InputNorm,
    /// Threshold of the std baseline (in range where std < threshold), m.
    pub std_threshold: f32,
    /// Range bin centres of the training data, m.
    pub range: Vec<f32>,
}

fn meta_vec(
    map: &HashMap<String, Tensor>,
    name: &str,
    source: &str,
) -> Result<Vec<f32>, WeightsError> {
    let bad = |message: String| WeightsError::Tensor {
        source: source.to_string(),
        message,
    };
    let t = map
        .get(name)
        .ok_or_else(|| bad(format!("no tensor `{name}`")))?;
    t.flatten_all()
        .and_then(|t| t.to_dtype(candle_core::DType::F32))
        .and_then(|t| t.to_vec1::<f32>())
        .map_err(|e| bad(format!("`{name}`: {e}")))
}

impl Metadata {
    /// Reads the metadata tensors out of a weights file's tensors.
    pub fn from_tensors(
        map: &HashMap<String, Tensor>,
        source: &str,
    ) -> Result<Metadata, WeightsError> {
        let bad = |message: String| WeightsError::Tensor {
            source: source.to_string(),
            message,
        };
        let norm = meta_vec(map, NORM, source)?;
        let [mean, std] = norm[..] else {
            return Err(bad(format!("`{NORM}` needs 2 values, has {}", norm.len())));
        };
        if !(std > 0.0 && std.is_finite() && mean.is_finite()) {
            return Err(bad(format!(
                "`{NORM}` = [{mean}, {std}] is not a usable normalisation"
            )));
        }
        let std_threshold = meta_vec(map, STD_THRESHOLD, source)?;
        let [std_threshold] = std_threshold[..] else {
            return Err(bad(format!("`{STD_THRESHOLD}` needs 1 value")));
        };
        Ok(Metadata {
            norm: InputNorm { mean, std },
            std_threshold,
            range: meta_vec(map, RANGE, source)?,
        })
    }

    /// The metadata as tensors, to save beside the parameters.
    pub fn to_tensors(&self) -> candle_core::Result<Vec<(String, Tensor)>> {
        let dev = Device::Cpu;
        Ok(vec![
            (
                NORM.to_string(),
                Tensor::new(&[self.norm.mean, self.norm.std], &dev)?,
            ),
            (
                STD_THRESHOLD.to_string(),
                Tensor::new(&[self.std_threshold], &dev)?,
            ),
            (RANGE.to_string(), Tensor::new(self.range.as_slice(), &dev)?),
        ])
    }
}

/// Writes `tensors` to `path` as safetensors, through a temporary file
/// renamed into place (an interrupted save never leaves half a file).
pub fn save(path: &Path, tensors: &HashMap<String, Tensor>) -> Result<(), WeightsError> {
    let tmp = path.with_extension("safetensors.partial");
    candle_core::safetensors::save(tensors, &tmp).map_err(|error| WeightsError::Format {
        source: tmp.display().to_string(),
        error,
    })?;
    std::fs::rename(&tmp, path).map_err(|error| WeightsError::Io {
        path: path.to_path_buf(),
        error,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn file(p: &Path) -> WeightsSource {
        WeightsSource::File(p.to_path_buf())
    }

    /// The shipped tensors with `edit` applied, saved to `dir/name`.
    fn edited(dir: &Path, name: &str, edit: impl FnOnce(&mut HashMap<String, Tensor>)) -> PathBuf {
        let mut t = WeightsSource::Builtin.read().unwrap();
        edit(&mut t);
        let p = dir.join(name);
        save(&p, &t).unwrap();
        p
    }

    #[test]
    fn dev_zero_and_a_directory_are_refused_before_reading() {
        let e = file(Path::new("/dev/zero")).read().unwrap_err().to_string();
        assert_eq!(
            e,
            "/dev/zero: a character device, not a regular file; expected a safetensors weights file"
        );
        let dir = tempfile::tempdir().unwrap();
        let e = file(dir.path()).check().unwrap_err().to_string();
        assert!(e.contains("a directory, not a regular file"), "{e}");
        let e = file(&dir.path().join("none.safetensors"))
            .check()
            .unwrap_err()
            .to_string();
        assert!(e.contains("none.safetensors: No such file"), "{e}");
    }

    #[test]
    fn a_sparse_3_gb_file_is_refused_by_its_size_without_being_read() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("big.safetensors");
        let f = File::create(&p).unwrap();
        f.set_len(3 << 30).unwrap();
        let t0 = std::time::Instant::now();
        let e = file(&p).read().unwrap_err().to_string();
        assert!(
            e.ends_with(
                "big.safetensors: file of 3221225472 bytes, expected at most 67108864 bytes (a depth-net weights file)"
            ),
            "{e}"
        );
        assert!(t0.elapsed().as_secs_f64() < 1.0, "{:?}", t0.elapsed());
        // Within the cap, but a header length of zeros' worth: the header is empty JSON.
        f.set_len(1 << 20).unwrap();
        let e = file(&p).read().unwrap_err().to_string();
        assert!(
            e.contains("not a depth-net safetensors file: header:"),
            "{e}"
        );
    }

    #[test]
    fn header_lengths_and_declared_sizes_are_checked_against_the_file() {
        let huge = [u64::MAX.to_le_bytes().as_slice(), b"{}"].concat();
        let e = weights_from_bytes(&huge, "mem").unwrap_err().to_string();
        assert!(
            e.starts_with("mem: header of 18446744073709551615 bytes, expected at most 1048576"),
            "{e}"
        );
        let long = [100u64.to_le_bytes().as_slice(), b"{}"].concat();
        let e = weights_from_bytes(&long, "mem").unwrap_err().to_string();
        assert!(
            e.contains("the header length says 100 bytes but only 2 follow it"),
            "{e}"
        );
        let e = weights_from_bytes(b"abc", "mem").unwrap_err().to_string();
        assert!(
            e.contains("3 bytes, shorter than the 8-byte header length"),
            "{e}"
        );
        // The shipped file cut by 4 bytes, and with 4 bytes more.
        let n = BUILTIN.len() as u64;
        let e = weights_from_bytes(&BUILTIN[..BUILTIN.len() - 4], "mem")
            .unwrap_err()
            .to_string();
        let data = n - 8 - u64::from_le_bytes(*BUILTIN.first_chunk::<8>().unwrap());
        assert!(
            e.contains(&format!(
                "the header declares {data} bytes of tensors but the file holds {}",
                data - 4
            )),
            "{e}"
        );
        let longer = [BUILTIN, &[0u8; 4]].concat();
        assert!(weights_from_bytes(&longer, "mem").is_err());
        // The shipped bytes are what the built-in source reads.
        let a = weights_from_bytes(BUILTIN, "mem").unwrap();
        assert_eq!(a.len(), WeightsSource::Builtin.read().unwrap().len());
        WeightsSource::Builtin.check().unwrap();
    }

    #[test]
    fn tensors_must_have_the_networks_shapes_extra_ones_are_allowed() {
        let dir = tempfile::tempdir().unwrap();
        let wrong = edited(dir.path(), "wrong.safetensors", |t| {
            let z = Tensor::zeros(9, candle_core::DType::F32, &Device::Cpu).unwrap();
            t.insert("classifier.block0.bn.bias".into(), z);
        });
        let e = file(&wrong).check().unwrap_err().to_string();
        assert!(
            e.ends_with(
                "wrong.safetensors: `classifier.block0.bn.bias` has shape [9], expected [8]"
            ),
            "{e}"
        );
        let missing = edited(dir.path(), "missing.safetensors", |t| {
            t.remove("classifier.block0.bn.bias");
        });
        let e = file(&missing).read().unwrap_err().to_string();
        assert!(e.ends_with("no tensor `classifier.block0.bn.bias`"), "{e}");
        let extra = edited(dir.path(), "extra.safetensors", |t| {
            let z = Tensor::zeros((3, 5), candle_core::DType::F32, &Device::Cpu).unwrap();
            t.insert("adam.m.extra".into(), z);
        });
        let t = file(&extra).read().unwrap();
        assert_eq!(t["adam.m.extra"].dims(), [3, 5]);
        crate::network::DepthNet::from_bytes(&std::fs::read(&extra).unwrap(), "extra").unwrap();
    }
}
