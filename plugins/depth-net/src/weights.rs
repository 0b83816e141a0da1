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
use std::path::{Path, PathBuf};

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

    /// Reads every tensor of the source.
    pub fn read(&self) -> Result<HashMap<String, Tensor>, WeightsError> {
        let bytes: std::borrow::Cow<[u8]> = match self {
            WeightsSource::Builtin => BUILTIN.into(),
            WeightsSource::File(p) => std::fs::read(p)
                .map_err(|error| WeightsError::Io {
                    path: p.clone(),
                    error,
                })?
                .into(),
        };
        candle_core::safetensors::load_buffer(&bytes, &Device::Cpu).map_err(|error| {
            WeightsError::Format {
                source: self.describe(),
                error,
            }
        })
    }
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
