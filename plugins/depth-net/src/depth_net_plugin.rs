//! `depth-net`: the learned depth stage. The radar volume's intensity goes
//! through the U-Net; the soft-argmax depth image leaves on `depth` (the
//! schema of `cfar` and `lidar-depth`) and P on `prob`. With `fuse = true`
//! the classifier head runs too and `valid` is its in-range mask
//! (P(in range) > `threshold`, out-of-range pixels hold `empty_depth`);
//! with `fuse = false` every pixel is valid, for a separate
//! `range-classifier` stage on `prob`.

use crate::inference::{FrameInference, check_dims, infer_frame};
use crate::network::DepthNet;
use crate::weights::WeightsSource;
use radarflow_core::prelude::*;
use radarflow_kinds::{DepthImage, ProbabilityVolume, RadarVolume};
use std::path::{Path, PathBuf};

/// The `depth-net` plugin.
pub struct DepthNetNode {
    net: DepthNet,
    fuse: bool,
    threshold: f32,
    empty: f32,
    scratch: Vec<f32>,
    mask: Vec<u8>,
    result: FrameInference,
}

/// The params every learned stage shares (`#[param(flatten)]` into each).
#[derive(Params)]
pub struct LearnedParams {
    /// safetensors weights file (relative to the graph file), or `builtin` for the shipped weights
    #[param(default = "builtin")]
    pub weights: String,
    /// in range where the classifier's P(in range) exceeds this (0.4 as the published eval)
    #[param(default = 0.4, range = 0.0..=1.0)]
    pub threshold: f64,
    /// depth written at out-of-range pixels, m
    #[param(default = 10.0)]
    pub empty_depth: f64,
}

/// The weights named by the `weights` param (`value`), checked (the
/// file's type and size, its safetensors header and the network's tensor
/// shapes; see [`WeightsSource::check`]) without reading the tensors. One
/// check for `output_schemas` (what `radarflow check` runs) and `new`.
///
/// `resolve` resolves a relative path against the graph's folder. It is
/// `None` in `output_schemas`, which is not told the folder: a relative path
/// is then left to `new` (`Ok(None)`); `builtin`, an empty value and
/// absolute paths are checked in full.
pub fn checked_weights(
    value: &str,
    resolve: Option<&dyn Fn(&str) -> PathBuf>,
) -> Result<Option<WeightsSource>, String> {
    if value.trim().is_empty() {
        return Err(
            "param `weights` is empty: expected a safetensors file (relative to the graph file) or `builtin`"
                .into(),
        );
    }
    let source = match resolve {
        Some(resolve) => WeightsSource::from_param(value, resolve),
        None if value == "builtin" || Path::new(value).is_absolute() => {
            WeightsSource::from_param(value, |p: &str| PathBuf::from(p))
        }
        None => return Ok(None),
    };
    source
        .check()
        .map_err(|e| format!("param `weights`: {e}"))?;
    Ok(Some(source))
}

/// Loads the weights named by the `weights` param, after [`checked_weights`].
pub fn load_net(weights: &str, ctx: &NodeContext) -> Result<DepthNet, PluginError> {
    let resolve = |p: &str| ctx.resolve_path(p);
    let source = checked_weights(weights, Some(&resolve))?
        .ok_or_else(|| PluginError::new("param `weights`: no path to check"))?;
    DepthNet::load(&source).map_err(|e| PluginError::new(format!("param `weights`: {e}")))
}

/// Params of `depth-net`.
#[derive(Params)]
pub struct DepthNetParams {
    #[param(flatten)]
    learned: LearnedParams,
    /// run the range classifier head here and put its mask into `valid`
    #[param(default = true)]
    fuse: bool,
}

/// Ports of `depth-net`.
#[derive(Ports)]
pub struct DepthNetPorts {
    /// heat volume
    #[input(schema = RadarVolume::schema(None, None, None))]
    radar: Port,
    /// learned depth image [elev, azim]
    #[output(schema = DepthImage::schema(None, None))]
    depth: Port,
    /// probability volume P [range, elev, azim]
    #[output(schema = ProbabilityVolume::schema(None, None, None))]
    prob: Port,
}
const IO: DepthNetPorts = DepthNetPorts::PORTS;

impl Stage for DepthNetNode {
    const NAME: &'static str = "depth-net";
    const SUMMARY: &'static str =
        "Learned radar depth: 3D U-Net, soft-argmax depth image and probability volume P.";
    const DOC: &'static str = "Input `radar` (radar-volume, 128 range bins, elevation and azimuth multiples of 8; the \
                      coloradar/sim default crop of 16 x 128 is what the shipped weights were trained on). \
                      Intensity normalised as stored in the weights, U-Net, softmax over range = P, \
                      depth = sum_r range(r) P(r) (thesis eq. 4.1). Outputs `depth` (depth-image, the schema \
                      of `cfar`) and `prob` (P, [range, elev, azim], with the bin tables). `fuse = true` runs \
                      the range classifier head too and sets `valid` to its in-range mask; `fuse = false` \
                      leaves every pixel valid (use a `range-classifier` stage on `prob`).";
    const VERSION: &'static str = env!("CARGO_PKG_VERSION");
    type Params = DepthNetParams;
    type Ports = DepthNetPorts;

    fn output_schemas(
        params: &DepthNetParams,
        inputs: &PortSchemas,
    ) -> Result<PortSchemas, String> {
        checked_weights(&params.learned.weights, None)?;
        let (e, a, r) = RadarVolume::dims_of(inputs.get(IO.radar.name()));
        if let (Some(e), Some(a), Some(r)) = (e, a, r) {
            check_dims((e, a, r))?;
        }
        Ok(schemas([
            (IO.depth, DepthImage::schema(e, a)),
            (IO.prob, ProbabilityVolume::schema(r, e, a)),
        ]))
    }

    fn new(params: DepthNetParams, ctx: &NodeContext) -> Result<Self, PluginError> {
        Ok(DepthNetNode {
            net: load_net(&params.learned.weights, ctx)?,
            fuse: params.fuse,
            threshold: params.learned.threshold as f32,
            empty: params.learned.empty_depth as f32,
            scratch: Vec::new(),
            mask: Vec::new(),
            result: FrameInference::default(),
        })
    }

    fn process(&mut self, inputs: &Inputs, outputs: &mut Outputs) -> Result<Flow, PluginError> {
        let radar = inputs.require(IO.radar)?;
        let vol = RadarVolume::view(radar)?;
        let (ne, na, nr) = vol.dims();
        check_dims((ne, na, nr)).map_err(PluginError::new)?;
        infer_frame(
            &self.net,
            vol.heat(),
            (ne, na, nr),
            vol.range(),
            &mut self.scratch,
            &mut self.result,
        )
        .map_err(|e| PluginError::new(format!("depth-net inference: {e}")))?;

        let mut out = DepthImage::lend(
            outputs,
            IO.depth,
            *radar.header(),
            vol.azimuth(),
            vol.elevation(),
        )?;
        self.mask.clear();
        self.mask.extend(
            self.result
                .in_range
                .iter()
                .map(|&p| u8::from(!self.fuse || p > self.threshold)),
        );
        out.tensor_mut::<u8>("valid")?
            .data_mut()
            .copy_from_slice(&self.mask);
        let mut depth = out.tensor_mut::<f32>("depth")?;
        for ((d, &x), &v) in depth
            .data_mut()
            .iter_mut()
            .zip(&self.result.depth)
            .zip(&self.mask)
        {
            *d = if v != 0 { x } else { self.empty };
        }
        outputs.send(IO.depth, out)?;

        let mut out = ProbabilityVolume::lend(
            outputs,
            IO.prob,
            *radar.header(),
            vol.range(),
            vol.azimuth(),
            vol.elevation(),
        )?;
        out.tensor_mut::<f32>("prob")?
            .data_mut()
            .copy_from_slice(&self.result.prob);
        outputs.send(IO.prob, out)?;
        Ok(Flow::Continue)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params(weights: &str) -> Params {
        Params::new().with("weights", ParamValue::String(weights.into()))
    }

    #[test]
    fn the_weights_param_is_checked_by_output_schemas_as_by_new() {
        let e = checked_weights("", None).unwrap_err();
        assert_eq!(
            e,
            "param `weights` is empty: expected a safetensors file (relative to the graph file) or `builtin`"
        );
        let e = <DepthNetNode as Plugin>::output_schemas(&params("/dev/zero"), &PortSchemas::new())
            .err()
            .unwrap();
        assert_eq!(
            e,
            "param `weights`: /dev/zero: a character device, not a regular file; expected a safetensors weights file"
        );
        let ctx = NodeContext {
            graph_dir: PathBuf::from("/dev"),
            ..NodeContext::default()
        };
        // `new` refuses the same value, resolved against the graph's folder, with the same words.
        let e = <DepthNetNode as Plugin>::new(
            &params("zero").with("fuse", ParamValue::Bool(true)),
            &ctx,
        )
        .err()
        .unwrap();
        assert!(e.to_string().starts_with(&e_of("/dev/zero")), "{e}");
        let e = <crate::RangeClassifierNode as Plugin>::output_schemas(
            &params("/nonexistent/w.safetensors"),
            &PortSchemas::new(),
        )
        .err()
        .unwrap();
        assert!(
            e.starts_with("param `weights`: /nonexistent/w.safetensors: No such file"),
            "{e}"
        );
        // Relative paths need the graph's folder, which output_schemas is not told.
        assert_eq!(checked_weights("w.safetensors", None), Ok(None));
        assert_eq!(
            checked_weights("builtin", None),
            Ok(Some(WeightsSource::Builtin))
        );
    }

    fn e_of(path: &str) -> String {
        format!("param `weights`: {path}: a character device")
    }
}
