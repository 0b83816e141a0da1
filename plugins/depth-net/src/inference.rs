//! One frame through the model, from the radar volume's raw heat to plain
//! vectors the plugins copy into their lent buffers.

use crate::classifier::RANGE_BINS;
use crate::network::DepthNet;
use crate::unet::SIZE_MULTIPLE;
use crate::volume::network_input;
use candle_core::{Device, Result, Tensor};

/// The model's outputs for one frame.
#[derive(Default)]
pub struct FrameInference {
    /// P, `[range][elev][azim]`.
    pub prob: Vec<f32>,
    /// Soft-argmax depth, `[elev][azim]`, metres.
    pub depth: Vec<f32>,
    /// P(in range) from the classifier head, `[elev][azim]`.
    pub in_range: Vec<f32>,
}

/// Why a volume cannot go through the network.
pub fn check_dims((ne, na, nr): (usize, usize, usize)) -> std::result::Result<(), String> {
    if nr != RANGE_BINS {
        return Err(format!(
            "the network needs {RANGE_BINS} range bins (its classifier head collapses exactly that many), got {nr}"
        ));
    }
    if !ne.is_multiple_of(SIZE_MULTIPLE) || !na.is_multiple_of(SIZE_MULTIPLE) || ne == 0 || na == 0
    {
        return Err(format!(
            "elevation and azimuth bins must be positive multiples of {SIZE_MULTIPLE} (three stride-2 levels), got {ne} x {na}"
        ));
    }
    Ok(())
}

/// Runs the model (evaluation mode) on `heat` (`[elev][azim][range][2]`,
/// dims `(ne, na, nr)`) over range bin centres `range`; `scratch` keeps the
/// input buffer between frames.
pub fn infer_frame(
    net: &DepthNet,
    heat: &[f32],
    dims: (usize, usize, usize),
    range: &[f32],
    scratch: &mut Vec<f32>,
    out: &mut FrameInference,
) -> Result<()> {
    let (ne, na, nr) = dims;
    network_input(heat, dims, 0..na, &net.meta.norm, scratch);
    let x = Tensor::from_slice(scratch, (1, 1, nr, ne, na), &Device::Cpu)?;
    let range = Tensor::from_slice(range, nr, &Device::Cpu)?;
    let o = net.forward_t(&x, &range, false)?;
    out.prob = o.prob.flatten_all()?.to_vec1()?;
    out.depth = o.depth.flatten_all()?.to_vec1()?;
    out.in_range = DepthNet::in_range_probability(&o.class_logits)?
        .flatten_all()?
        .to_vec1()?;
    Ok(())
}

/// P(in range) `[elev][azim]` from a probability volume `[range][elev][azim]`.
pub fn classify(
    net: &DepthNet,
    prob: &[f32],
    (nr, ne, na): (usize, usize, usize),
) -> Result<Vec<f32>> {
    let p = Tensor::from_slice(prob, (1, 1, nr, ne, na), &Device::Cpu)?;
    DepthNet::in_range_probability(&net.classifier.forward_t(&p, false)?)?
        .flatten_all()?
        .to_vec1()
}
