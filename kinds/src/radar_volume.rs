//! `radar-volume`: one frame of the cascade radar's heat volume.

use crate::{dims, inconsistent};
use radarflow_core::message::{DType, Message, MessageError, PortSchema, TensorSchema, TensorView};

/// Kind name of radar volumes.
pub const RADAR_VOLUME: &str = "radar-volume";

/// A typed view of a `radar-volume` message.
///
/// The heat tensor keeps ColoRadar's on-disk order, `[elev][azim][range][2]`
/// with channel 0 the intensity and channel 1 the Doppler velocity, so a
/// reader can fill the lent buffer with one file read. Bin centres travel in
/// the message (`azimuth`, `elevation` in radians, `range` in metres): they
/// come from the sensor's calibration and are never recomputed downstream.
#[derive(Clone, Copy, Debug)]
pub struct RadarVolume<'a> {
    heat: TensorView<'a, f32>,
    azimuth: &'a [f32],
    elevation: &'a [f32],
    range: &'a [f32],
}

impl<'a> RadarVolume<'a> {
    /// A radar-volume message of `heat` (`[elev][azim][range][2]`) over the
    /// given bin tables, for tests and tools; panics when the lengths disagree.
    pub fn message(
        header: radarflow_core::message::MessageHeader,
        heat: &[f32],
        azimuth: &[f32],
        elevation: &[f32],
        range: &[f32],
    ) -> Message {
        let (ne, na, nr) = (elevation.len(), azimuth.len(), range.len());
        assert_eq!(
            heat.len(),
            ne * na * nr * 2,
            "heat of a {ne} x {na} x {nr} volume"
        );
        let schema = Self::schema(None, None, None);
        crate::built(
            &schema,
            &[&[ne, na, nr, 2], &[na], &[ne], &[nr]],
            header,
            |o| {
                o.tensor_mut::<f32>("heat")?
                    .data_mut()
                    .copy_from_slice(heat);
                o.tensor_mut::<f32>("azimuth")?
                    .data_mut()
                    .copy_from_slice(azimuth);
                o.tensor_mut::<f32>("elevation")?
                    .data_mut()
                    .copy_from_slice(elevation);
                o.tensor_mut::<f32>("range")?
                    .data_mut()
                    .copy_from_slice(range);
                Ok(())
            },
        )
    }

    /// (elevation, azimuth, range) bins of a radar-volume schema, each where
    /// the schema fixes it (from the bin tables), for a stage that sizes its
    /// outputs from its input's schema.
    pub fn dims_of(schema: Option<&PortSchema>) -> (Option<usize>, Option<usize>, Option<usize>) {
        (
            crate::table_len(schema, "elevation"),
            crate::table_len(schema, "azimuth"),
            crate::table_len(schema, "range"),
        )
    }

    /// The schema of a volume; `None` axes are wildcards (for inputs).
    pub fn schema(elev: Option<usize>, azim: Option<usize>, range: Option<usize>) -> PortSchema {
        PortSchema::of_kind(
            RADAR_VOLUME,
            vec![
                TensorSchema::new("heat", DType::F32, dims(&[elev, azim, range, Some(2)])),
                TensorSchema::new("azimuth", DType::F32, dims(&[azim])),
                TensorSchema::new("elevation", DType::F32, dims(&[elev])),
                TensorSchema::new("range", DType::F32, dims(&[range])),
            ],
        )
    }

    /// Views `msg` as a radar volume, checking that its tensors agree.
    pub fn view(msg: &'a Message) -> Result<RadarVolume<'a>, MessageError> {
        let heat = msg.tensor::<f32>("heat")?;
        let azimuth = msg.tensor::<f32>("azimuth")?.data();
        let elevation = msg.tensor::<f32>("elevation")?.data();
        let range = msg.tensor::<f32>("range")?.data();
        let s = heat.shape();
        if s.len() != 4
            || s[3] != 2
            || s[0] != elevation.len()
            || s[1] != azimuth.len()
            || s[2] != range.len()
        {
            return Err(inconsistent(
                RADAR_VOLUME,
                format!(
                    "heat {s:?} does not match {} elevation, {} azimuth, {} range bins",
                    elevation.len(),
                    azimuth.len(),
                    range.len()
                ),
            ));
        }
        Ok(RadarVolume {
            heat,
            azimuth,
            elevation,
            range,
        })
    }

    /// (elevation, azimuth, range) bin counts.
    pub fn dims(&self) -> (usize, usize, usize) {
        (self.elevation.len(), self.azimuth.len(), self.range.len())
    }

    fn index(&self, e: usize, a: usize, r: usize) -> usize {
        let (ne, na, nr) = self.dims();
        assert!(
            e < ne && a < na && r < nr,
            "bin ({e}, {a}, {r}) outside {:?}",
            self.dims()
        );
        ((e * na + a) * nr + r) * 2
    }

    /// Intensity at a bin.
    pub fn intensity(&self, e: usize, a: usize, r: usize) -> f32 {
        self.heat.data()[self.index(e, a, r)]
    }

    /// Doppler velocity at a bin, m/s.
    pub fn doppler(&self, e: usize, a: usize, r: usize) -> f32 {
        self.heat.data()[self.index(e, a, r) + 1]
    }

    /// The interleaved heat data, `[elev][azim][range][2]`.
    pub fn heat(&self) -> &'a [f32] {
        self.heat.data()
    }

    /// Azimuth bin centres, radians.
    pub fn azimuth(&self) -> &'a [f32] {
        self.azimuth
    }

    /// Elevation bin centres, radians.
    pub fn elevation(&self) -> &'a [f32] {
        self.elevation
    }

    /// Range bin centres, metres.
    pub fn range(&self) -> &'a [f32] {
        self.range
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use radarflow_core::message::{
        MessageHeader, MessageLayout, OutputMessage, PooledBuffer, Storage,
    };
    use std::sync::Arc;

    #[test]
    fn a_volume_reads_back_by_bin() {
        let schema = RadarVolume::schema(Some(2), Some(3), Some(4));
        let layout = Arc::new(MessageLayout::for_schema(&schema).unwrap());
        let mut out = OutputMessage::new(
            MessageHeader::default(),
            layout.clone(),
            Storage::Pooled(PooledBuffer::unpooled(layout.total_bytes())),
        );
        let (e, a, r) = (1, 2, 3);
        let idx = ((e * 3 + a) * 4 + r) * 2;
        out.tensor_mut::<f32>("heat").unwrap().data_mut()[idx] = 5.0;
        out.tensor_mut::<f32>("heat").unwrap().data_mut()[idx + 1] = -0.5;
        out.tensor_mut::<f32>("range")
            .unwrap()
            .data_mut()
            .copy_from_slice(&[0.06, 0.12, 0.18, 0.24]);
        let msg = out.freeze();
        let v = RadarVolume::view(&msg).unwrap();
        assert_eq!(v.dims(), (2, 3, 4));
        assert_eq!(v.intensity(1, 2, 3), 5.0);
        assert_eq!(v.doppler(1, 2, 3), -0.5);
        assert_eq!(v.range()[3], 0.24);
        let input = RadarVolume::schema(None, Some(3), None);
        assert!(input.check_accepts(&schema).is_ok());
        assert!(
            RadarVolume::schema(None, Some(128), None)
                .check_accepts(&schema)
                .is_err()
        );
    }

    #[test]
    fn a_shape_mismatch_is_reported_as_one() {
        // heat laid out for 3 azimuth bins, the azimuth table holding 5.
        let mut schema = RadarVolume::schema(Some(2), Some(3), Some(4));
        let tensors = schema.tensors.as_mut().unwrap();
        let az = tensors.iter_mut().find(|t| t.name == "azimuth").unwrap();
        az.shape = radarflow_core::message::Shape::fixed(&[5]);
        let layout = Arc::new(MessageLayout::for_schema(&schema).unwrap());
        let msg = OutputMessage::new(
            MessageHeader::default(),
            layout.clone(),
            Storage::Pooled(PooledBuffer::unpooled(layout.total_bytes())),
        )
        .freeze();
        let e = RadarVolume::view(&msg).err().unwrap();
        assert_eq!(
            e.to_string(),
            "inconsistent radar-volume message: heat [2, 3, 4, 2] does not match 2 elevation, \
             5 azimuth, 4 range bins"
        );
    }
}
