//! The `range-probability` kind: the probability volume P of one frame,
//! `prob` f32 `[range, elev, azim]` (sums to 1 along range), with the bin
//! centres it is over, so the `range-classifier` stage needs nothing else.

use crate::{dims, inconsistent};
use radarflow_core::message::{
    DType, Message, MessageError, MessageHeader, OutputMessage, PortSchema, TensorSchema,
};
use radarflow_core::plugin::{Outputs, PluginError, PortId};

/// Kind name of the probability volume port.
pub const RANGE_PROBABILITY: &str = "range-probability";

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
    /// A range-probability message of `prob` (`[range][elev][azim]`) over the
    /// given bin tables, for tests and tools; panics when the lengths disagree.
    pub fn message(
        header: MessageHeader,
        prob: &[f32],
        range: &[f32],
        azimuth: &[f32],
        elevation: &[f32],
    ) -> Message {
        let (nr, na, ne) = (range.len(), azimuth.len(), elevation.len());
        assert_eq!(
            prob.len(),
            nr * ne * na,
            "prob over {nr} x {ne} x {na} bins"
        );
        let schema = Self::schema(None, None, None);
        crate::built(
            &schema,
            &[&[nr, ne, na], &[nr], &[na], &[ne]],
            header,
            |o| {
                o.tensor_mut::<f32>("prob")?
                    .data_mut()
                    .copy_from_slice(prob);
                o.tensor_mut::<f32>("range")?
                    .data_mut()
                    .copy_from_slice(range);
                o.tensor_mut::<f32>("azimuth")?
                    .data_mut()
                    .copy_from_slice(azimuth);
                o.tensor_mut::<f32>("elevation")?
                    .data_mut()
                    .copy_from_slice(elevation);
                Ok(())
            },
        )
    }

    /// (range, elevation, azimuth) bins of a range-probability schema, each
    /// where the schema fixes it (from the bin tables).
    pub fn dims_of(schema: Option<&PortSchema>) -> (Option<usize>, Option<usize>, Option<usize>) {
        (
            crate::table_len(schema, "range"),
            crate::table_len(schema, "elevation"),
            crate::table_len(schema, "azimuth"),
        )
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

    /// Lends an output message over the given bin tables on `port`, with
    /// `header` and the tables written; the producer fills `prob`
    /// (`[range, elev, azim]`) and sends it.
    pub fn lend(
        outputs: &mut Outputs<'_>,
        port: impl PortId,
        header: MessageHeader,
        range: &[f32],
        azimuth: &[f32],
        elevation: &[f32],
    ) -> Result<OutputMessage, PluginError> {
        let (nr, na, ne) = (range.len(), azimuth.len(), elevation.len());
        let mut out = outputs.lend_shaped(port, &[&[nr, ne, na], &[nr], &[na], &[ne]])?;
        *out.header_mut() = header;
        out.tensor_mut::<f32>("range")?
            .data_mut()
            .copy_from_slice(range);
        out.tensor_mut::<f32>("azimuth")?
            .data_mut()
            .copy_from_slice(azimuth);
        out.tensor_mut::<f32>("elevation")?
            .data_mut()
            .copy_from_slice(elevation);
        Ok(out)
    }

    /// Views `msg`, checking that `prob` matches the bin tables.
    pub fn view(msg: &'a Message) -> Result<ProbabilityVolume<'a>, MessageError> {
        let prob = msg.tensor::<f32>("prob")?;
        let v = ProbabilityVolume {
            prob: prob.data(),
            range: msg.tensor::<f32>("range")?.data(),
            azimuth: msg.tensor::<f32>("azimuth")?.data(),
            elevation: msg.tensor::<f32>("elevation")?.data(),
        };
        let want = [v.range.len(), v.elevation.len(), v.azimuth.len()];
        if prob.shape() != want {
            return Err(inconsistent(
                RANGE_PROBABILITY,
                format!(
                    "prob {:?} does not match the bin tables {want:?}",
                    prob.shape()
                ),
            ));
        }
        Ok(v)
    }

    /// (range, elevation, azimuth) bins.
    pub fn dims(&self) -> (usize, usize, usize) {
        (self.range.len(), self.elevation.len(), self.azimuth.len())
    }
}
