//! The `range-probability` port: the probability volume P of one frame,
//! `prob` f32 `[range, elev, azim]` (sums to 1 along range), with the bin
//! centres it is over, so the `range-classifier` stage needs nothing else.

use radarflow_core::message::{DType, Dim, Message, PortSchema, Shape, TensorSchema};
use radarflow_core::prelude::*;

/// Kind name of the probability volume port.
pub const RANGE_PROBABILITY: &str = "range-probability";

fn dims(d: &[Option<usize>]) -> Shape {
    Shape(d.iter().map(|x| x.map_or(Dim::Any, Dim::Fixed)).collect())
}

/// The schema; `None` axes are wildcards.
pub fn schema(range: Option<usize>, elev: Option<usize>, azim: Option<usize>) -> PortSchema {
    PortSchema::of_kind(
        RANGE_PROBABILITY,
        vec![
            TensorSchema::new("prob", DType::F32, dims(&[range, elev, azim])),
            TensorSchema::new("range", DType::F32, dims(&[range])),
            TensorSchema::new("azimuth", DType::F32, dims(&[azim])),
            TensorSchema::new("elevation", DType::F32, dims(&[elev])),
        ],
    )
}

/// A typed view of a `range-probability` message.
pub struct ProbabilityVolume<'a> {
    /// P, `[range][elev][azim]`.
    pub prob: &'a [f32],
    /// Range bin centres, metres.
    pub range: &'a [f32],
    /// Azimuth bin centres, radians.
    pub azimuth: &'a [f32],
    /// Elevation bin centres, radians.
    pub elevation: &'a [f32],
}

impl<'a> ProbabilityVolume<'a> {
    /// Views `msg`, checking that `prob` matches the bin tables.
    pub fn view(msg: &'a Message) -> Result<ProbabilityVolume<'a>, PluginError> {
        let prob = msg.tensor::<f32>("prob")?;
        let v = ProbabilityVolume {
            prob: prob.data(),
            range: msg.tensor::<f32>("range")?.data(),
            azimuth: msg.tensor::<f32>("azimuth")?.data(),
            elevation: msg.tensor::<f32>("elevation")?.data(),
        };
        let want = [v.range.len(), v.elevation.len(), v.azimuth.len()];
        if prob.shape() != want {
            return Err(PluginError::new(format!(
                "{RANGE_PROBABILITY}: prob {:?} does not match the bin tables {want:?}",
                prob.shape()
            )));
        }
        Ok(v)
    }

    /// (range, elevation, azimuth) bins.
    pub fn dims(&self) -> (usize, usize, usize) {
        (self.range.len(), self.elevation.len(), self.azimuth.len())
    }
}
