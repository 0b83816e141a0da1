//! `point-cloud`: points with intensity.

use crate::inconsistent;
use radarflow_core::message::{
    DType, Dim, Message, MessageError, MessageHeader, OutputMessage, PortSchema, Shape,
    TensorSchema,
};
use radarflow_core::plugin::{Outputs, PluginError, PortId};

/// Kind name of point clouds.
pub const POINT_CLOUD: &str = "point-cloud";

/// A typed view of a `point-cloud` message: rows of x, y, z, intensity.
#[derive(Clone, Copy, Debug)]
pub struct PointCloud<'a> {
    points: &'a [f32],
}

impl<'a> PointCloud<'a> {
    /// A point-cloud message of `points` (x, y, z, intensity), for tests and
    /// tools.
    pub fn message(header: MessageHeader, points: &[[f32; 4]]) -> Message {
        crate::built(&Self::schema(None), &[&[points.len(), 4]], header, |o| {
            o.tensor_mut::<f32>("points")?
                .data_mut()
                .copy_from_slice(points.as_flattened());
            Ok(())
        })
    }

    /// The schema of a cloud of at most `max_points` points (`None`: any
    /// number, for inputs).
    pub fn schema(max_points: Option<usize>) -> PortSchema {
        let n = max_points.map_or(Dim::Any, Dim::UpTo);
        PortSchema::of_kind(
            POINT_CLOUD,
            vec![TensorSchema::new(
                "points",
                DType::F32,
                Shape(vec![n, Dim::Fixed(4)]),
            )],
        )
    }

    /// Lends an output message of `n` points on `port` with `header` set; the
    /// producer fills tensor `points` (`[n, 4]`: x, y, z, intensity) and
    /// sends it.
    pub fn lend(
        outputs: &mut Outputs<'_>,
        port: impl PortId,
        header: MessageHeader,
        n: usize,
    ) -> Result<OutputMessage, PluginError> {
        let mut out = outputs.lend_shaped(port, &[&[n, 4]])?;
        *out.header_mut() = header;
        Ok(out)
    }

    /// Views `msg` as a point cloud.
    pub fn view(msg: &'a Message) -> Result<PointCloud<'a>, MessageError> {
        let t = msg.tensor::<f32>("points")?;
        if t.shape().len() != 2 || t.shape()[1] != 4 {
            return Err(inconsistent(
                POINT_CLOUD,
                format!("points {:?} is not [n, 4]", t.shape()),
            ));
        }
        Ok(PointCloud { points: t.data() })
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.points.len() / 4
    }

    /// Whether the cloud is empty.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Point `i` as [x, y, z, intensity].
    pub fn point(&self, i: usize) -> [f32; 4] {
        let p = &self.points[i * 4..i * 4 + 4];
        [p[0], p[1], p[2], p[3]]
    }

    /// All points.
    pub fn iter(&self) -> impl Iterator<Item = [f32; 4]> + '_ {
        self.points
            .chunks_exact(4)
            .map(|p| [p[0], p[1], p[2], p[3]])
    }
}
