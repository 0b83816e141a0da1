//! `depth-image`: a cylindrical depth image with a validity mask.

use crate::{dims, inconsistent};
use radarflow_core::message::{DType, Message, MessageError, PortSchema, TensorSchema};

/// Kind name of depth images.
pub const DEPTH_IMAGE: &str = "depth-image";

/// A typed view of a `depth-image` message: range per (elevation, azimuth)
/// direction, and whether that pixel holds a measurement. Both CFAR and the
/// learned depth net produce this kind, so a graph swaps one for the other by
/// changing `plugin =` alone.
#[derive(Clone, Copy, Debug)]
pub struct DepthImage<'a> {
    depth: &'a [f32],
    valid: &'a [u8],
    azimuth: &'a [f32],
    elevation: &'a [f32],
}

impl<'a> DepthImage<'a> {
    /// (elevation, azimuth) bins of a depth-image schema, each where the
    /// schema fixes it (from the angle tables).
    pub fn dims_of(schema: Option<&PortSchema>) -> (Option<usize>, Option<usize>) {
        (
            crate::table_len(schema, "elevation"),
            crate::table_len(schema, "azimuth"),
        )
    }

    /// The schema of a depth image; `None` axes are wildcards.
    pub fn schema(elev: Option<usize>, azim: Option<usize>) -> PortSchema {
        PortSchema::of_kind(
            DEPTH_IMAGE,
            vec![
                TensorSchema::new("depth", DType::F32, dims(&[elev, azim])),
                TensorSchema::new("valid", DType::U8, dims(&[elev, azim])),
                TensorSchema::new("azimuth", DType::F32, dims(&[azim])),
                TensorSchema::new("elevation", DType::F32, dims(&[elev])),
            ],
        )
    }

    /// Lends a depth-image message of `elevation.len() x azimuth.len()` pixels on `port`, with
    /// `header` and the bin tables written: the producer fills `depth` and `valid`, then sends
    /// it. Every depth stage (CFAR, LiDAR projection, the learned net, the classifier) starts its
    /// output this way, so they agree on the layout by construction.
    pub fn lend(
        outputs: &mut radarflow_core::plugin::Outputs<'_>,
        port: impl radarflow_core::plugin::PortId,
        header: radarflow_core::message::MessageHeader,
        azimuth: &[f32],
        elevation: &[f32],
    ) -> Result<radarflow_core::message::OutputMessage, radarflow_core::plugin::PluginError> {
        let (ne, na) = (elevation.len(), azimuth.len());
        let mut out = outputs.lend_shaped(port, &[&[ne, na], &[ne, na], &[na], &[ne]])?;
        *out.header_mut() = header;
        out.tensor_mut::<f32>("azimuth")?
            .data_mut()
            .copy_from_slice(azimuth);
        out.tensor_mut::<f32>("elevation")?
            .data_mut()
            .copy_from_slice(elevation);
        Ok(out)
    }

    /// A depth-image message from its parts (row-major `[elev][azim]`), for
    /// tests and tools; panics when the lengths disagree.
    pub fn message(
        header: radarflow_core::message::MessageHeader,
        azimuth: &[f32],
        elevation: &[f32],
        depth: &[f32],
        valid: &[u8],
    ) -> Message {
        let (ne, na) = (elevation.len(), azimuth.len());
        assert!(
            depth.len() == ne * na && valid.len() == ne * na,
            "a {ne} x {na} depth image needs {} depths and flags",
            ne * na
        );
        let layout = std::sync::Arc::new(
            radarflow_core::message::MessageLayout::for_schema(&Self::schema(Some(ne), Some(na)))
                .expect("a fixed schema lays out"),
        );
        let mut out = radarflow_core::message::OutputMessage::new(
            header,
            layout.clone(),
            radarflow_core::message::Storage::Pooled(
                radarflow_core::message::PooledBuffer::unpooled(layout.total_bytes()),
            ),
        );
        let f32s: [(&str, &[f32]); 3] = [
            ("depth", depth),
            ("azimuth", azimuth),
            ("elevation", elevation),
        ];
        for (name, values) in f32s {
            out.tensor_mut::<f32>(name)
                .expect("declared")
                .data_mut()
                .copy_from_slice(values);
        }
        out.tensor_mut::<u8>("valid")
            .expect("declared")
            .data_mut()
            .copy_from_slice(valid);
        out.freeze()
    }

    /// Sends a depth image with the bins of this one (a filter's output):
    /// lends it on `port` with `header`, writes the bin tables, `depth` and
    /// `valid` (row-major `[elev][azim]`, as long as this image), sends it.
    pub fn send_like(
        &self,
        outputs: &mut radarflow_core::plugin::Outputs<'_>,
        port: impl radarflow_core::plugin::PortId,
        header: radarflow_core::message::MessageHeader,
        depth: &[f32],
        valid: &[u8],
    ) -> Result<(), radarflow_core::plugin::PluginError> {
        let n = self.depth.len();
        if depth.len() != n || valid.len() != n {
            return Err(radarflow_core::plugin::PluginError::new(format!(
                "output `{}`: {} depths and {} flags for a {n}-pixel depth image",
                port.port_name(),
                depth.len(),
                valid.len()
            )));
        }
        let mut out = Self::lend(outputs, &port, header, self.azimuth, self.elevation)?;
        out.tensor_mut::<f32>("depth")?
            .data_mut()
            .copy_from_slice(depth);
        out.tensor_mut::<u8>("valid")?
            .data_mut()
            .copy_from_slice(valid);
        outputs.send(port, out)
    }

    /// Views `msg` as a depth image, checking that its tensors agree.
    pub fn view(msg: &'a Message) -> Result<DepthImage<'a>, MessageError> {
        let depth = msg.tensor::<f32>("depth")?;
        let valid = msg.tensor::<u8>("valid")?;
        let azimuth = msg.tensor::<f32>("azimuth")?.data();
        let elevation = msg.tensor::<f32>("elevation")?.data();
        let want = [elevation.len(), azimuth.len()];
        if depth.shape() != want || valid.shape() != want {
            return Err(inconsistent(
                DEPTH_IMAGE,
                format!(
                    "depth {:?} / valid {:?} do not match {want:?}",
                    depth.shape(),
                    valid.shape()
                ),
            ));
        }
        Ok(DepthImage {
            depth: depth.data(),
            valid: valid.data(),
            azimuth,
            elevation,
        })
    }

    /// (elevation, azimuth) pixel counts.
    pub fn dims(&self) -> (usize, usize) {
        (self.elevation.len(), self.azimuth.len())
    }

    /// Depth at a pixel if it is valid, metres.
    pub fn at(&self, e: usize, a: usize) -> Option<f32> {
        let i = e * self.azimuth.len() + a;
        (self.valid[i] != 0).then_some(self.depth[i])
    }

    /// All depths, row-major `[elev][azim]` (invalid pixels hold any value).
    pub fn depth(&self) -> &'a [f32] {
        self.depth
    }

    /// Validity mask, non-zero where valid.
    pub fn valid(&self) -> &'a [u8] {
        self.valid
    }

    /// Azimuth of each column, radians.
    pub fn azimuth(&self) -> &'a [f32] {
        self.azimuth
    }

    /// Elevation of each row, radians.
    pub fn elevation(&self) -> &'a [f32] {
        self.elevation
    }

    /// Valid pixels as sensor-frame points (x forward, y left, z up).
    pub fn points(&self) -> impl Iterator<Item = [f32; 3]> + '_ {
        let (ne, na) = self.dims();
        (0..ne)
            .flat_map(move |e| (0..na).map(move |a| (e, a)))
            .filter_map(move |(e, a)| {
                let r = self.at(e, a)?;
                let (el, az) = (self.elevation[e], self.azimuth[a]);
                Some([
                    r * el.cos() * az.cos(),
                    r * el.cos() * az.sin(),
                    r * el.sin(),
                ])
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use radarflow_core::message::{
        MessageHeader, MessageLayout, OutputMessage, PooledBuffer, Storage,
    };
    use std::f32::consts::FRAC_PI_2;
    use std::sync::Arc;

    #[test]
    fn valid_pixels_unproject_to_points() {
        let schema = DepthImage::schema(Some(1), Some(2));
        let layout = Arc::new(MessageLayout::for_schema(&schema).unwrap());
        let mut out = OutputMessage::new(
            MessageHeader::default(),
            layout.clone(),
            Storage::Pooled(PooledBuffer::unpooled(layout.total_bytes())),
        );
        out.tensor_mut::<f32>("depth")
            .unwrap()
            .data_mut()
            .copy_from_slice(&[2.0, 3.0]);
        out.tensor_mut::<u8>("valid")
            .unwrap()
            .data_mut()
            .copy_from_slice(&[0, 1]);
        out.tensor_mut::<f32>("azimuth")
            .unwrap()
            .data_mut()
            .copy_from_slice(&[0.0, FRAC_PI_2]);
        let msg = out.freeze();
        let d = DepthImage::view(&msg).unwrap();
        assert_eq!((d.at(0, 0), d.at(0, 1)), (None, Some(3.0)));
        let pts: Vec<[f32; 3]> = d.points().collect();
        assert_eq!(pts.len(), 1);
        assert!(pts[0][0].abs() < 1e-6 && (pts[0][1] - 3.0).abs() < 1e-6 && pts[0][2] == 0.0);
    }
}
