//! Small geometric kinds: `velocity`, `plane-set` (the `pose` kind is [`crate::pose`]).

use crate::inconsistent;
use radarflow_core::message::{
    DType, Dim, Message, MessageError, MessageHeader, PortSchema, Shape, TensorSchema,
};
use radarflow_core::plugin::{Outputs, PluginError, PortId};

/// Kind name of velocities.
pub const VELOCITY: &str = "velocity";
/// Kind name of plane sets.
pub const PLANE_SET: &str = "plane-set";

/// How far a velocity estimate can be trusted.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u32)]
pub enum VelocityQuality {
    /// A regular estimate.
    Good = 0,
    /// Too few valid measurements.
    TooFewPoints = 1,
    /// The geometry does not constrain all axes (ill-conditioned).
    Degenerate = 2,
    /// The sensor was detected as standing still.
    ZeroVelocity = 3,
}

impl VelocityQuality {
    /// From the message's flag value.
    pub fn from_code(code: u32) -> Option<VelocityQuality> {
        [
            Self::Good,
            Self::TooFewPoints,
            Self::Degenerate,
            Self::ZeroVelocity,
        ]
        .into_iter()
        .find(|q| *q as u32 == code)
    }
}

/// A velocity estimate with covariance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Velocity {
    /// Velocity, m/s, in the message's frame.
    pub velocity: [f64; 3],
    /// 3x3 covariance, row-major, (m/s)^2.
    pub covariance: [[f64; 3]; 3],
    /// Measurements that agreed with the estimate.
    pub inliers: u32,
    /// Quality flag.
    pub quality: VelocityQuality,
}

impl Velocity {
    /// A velocity message of this estimate, for tests and tools.
    pub fn message(&self, header: MessageHeader) -> Message {
        crate::built(&Self::schema(), &[&[3], &[3, 3], &[2]], header, |o| {
            o.tensor_mut::<f64>("velocity")?
                .data_mut()
                .copy_from_slice(&self.velocity);
            o.tensor_mut::<f64>("covariance")?
                .data_mut()
                .copy_from_slice(self.covariance.as_flattened());
            o.tensor_mut::<u32>("quality")?
                .data_mut()
                .copy_from_slice(&[self.inliers, self.quality as u32]);
            Ok(())
        })
    }

    /// Lends a message on `port`, fills it with this estimate and `header`,
    /// and sends it.
    pub fn send(
        &self,
        outputs: &mut Outputs<'_>,
        port: impl PortId + Copy,
        header: MessageHeader,
    ) -> Result<(), PluginError> {
        let mut msg = outputs.lend(port)?;
        *msg.header_mut() = header;
        msg.tensor_mut::<f64>("velocity")?
            .data_mut()
            .copy_from_slice(&self.velocity);
        msg.tensor_mut::<f64>("covariance")?
            .data_mut()
            .copy_from_slice(self.covariance.as_flattened());
        msg.tensor_mut::<u32>("quality")?
            .data_mut()
            .copy_from_slice(&[self.inliers, self.quality as u32]);
        outputs.send(port, msg)
    }

    /// The schema of a velocity.
    pub fn schema() -> PortSchema {
        PortSchema::of_kind(
            VELOCITY,
            vec![
                TensorSchema::new("velocity", DType::F64, Shape::fixed(&[3])),
                TensorSchema::new("covariance", DType::F64, Shape::fixed(&[3, 3])),
                TensorSchema::new("quality", DType::U32, Shape::fixed(&[2])),
            ],
        )
    }

    /// Reads a velocity message.
    pub fn read(msg: &Message) -> Result<Velocity, MessageError> {
        let v = msg.tensor::<f64>("velocity")?.data();
        let c = msg.tensor::<f64>("covariance")?.data();
        let q = msg.tensor::<u32>("quality")?.data();
        if v.len() != 3 || c.len() != 9 || q.len() != 2 {
            return Err(inconsistent(
                VELOCITY,
                "tensor sizes are not 3, 3x3, 2".into(),
            ));
        }
        let quality = VelocityQuality::from_code(q[1])
            .ok_or_else(|| inconsistent(VELOCITY, format!("unknown quality flag {}", q[1])))?;
        Ok(Velocity {
            velocity: [v[0], v[1], v[2]],
            covariance: [[c[0], c[1], c[2]], [c[3], c[4], c[5]], [c[6], c[7], c[8]]],
            inliers: q[0],
            quality,
        })
    }
}

/// A set of infinite planes n.x + d = 0 with stable ids.
#[derive(Clone, Copy, Debug)]
pub struct PlaneSet<'a> {
    planes: &'a [f64],
    ids: &'a [u32],
}

impl<'a> PlaneSet<'a> {
    /// A plane-set message of `(id, [nx, ny, nz, d])` planes, for tests and
    /// tools.
    pub fn message(header: MessageHeader, planes: &[(u32, [f64; 4])]) -> Message {
        let n = planes.len();
        crate::built(&Self::schema(None), &[&[n, 4], &[n]], header, |o| {
            let mut p = o.tensor_mut::<f64>("planes")?;
            for (row, (_, plane)) in p.data_mut().chunks_exact_mut(4).zip(planes) {
                row.copy_from_slice(plane);
            }
            let mut ids = o.tensor_mut::<u32>("ids")?;
            for (slot, (id, _)) in ids.data_mut().iter_mut().zip(planes) {
                *slot = *id;
            }
            Ok(())
        })
    }

    /// The schema of a set of at most `max` planes (`None`: any, for inputs).
    pub fn schema(max: Option<usize>) -> PortSchema {
        let n = max.map_or(Dim::Any, Dim::UpTo);
        PortSchema::of_kind(
            PLANE_SET,
            vec![
                TensorSchema::new("planes", DType::F64, Shape(vec![n, Dim::Fixed(4)])),
                TensorSchema::new("ids", DType::U32, Shape(vec![n])),
            ],
        )
    }

    /// Views a plane-set message.
    pub fn view(msg: &'a Message) -> Result<PlaneSet<'a>, MessageError> {
        let planes = msg.tensor::<f64>("planes")?.data();
        let ids = msg.tensor::<u32>("ids")?.data();
        if planes.len() != ids.len() * 4 {
            return Err(inconsistent(
                PLANE_SET,
                format!("{} planes but {} ids", planes.len() / 4, ids.len()),
            ));
        }
        Ok(PlaneSet { planes, ids })
    }

    /// Number of planes.
    pub fn len(&self) -> usize {
        self.ids.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.ids.is_empty()
    }

    /// Plane `i`: its id and (nx, ny, nz, d).
    pub fn plane(&self, i: usize) -> (u32, [f64; 4]) {
        let p = &self.planes[i * 4..i * 4 + 4];
        (self.ids[i], [p[0], p[1], p[2], p[3]])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Pose;
    use radarflow_core::message::{
        MessageHeader, MessageLayout, OutputMessage, PooledBuffer, Storage,
    };
    use std::sync::Arc;

    fn message(
        schema: &PortSchema,
        shapes: Option<&[&[usize]]>,
        fill: impl FnOnce(&mut OutputMessage),
    ) -> Message {
        let layout = Arc::new(match shapes {
            Some(s) => MessageLayout::for_schema_with_shapes(schema, s).unwrap(),
            None => MessageLayout::for_schema(schema).unwrap(),
        });
        let mut out = OutputMessage::new(
            MessageHeader::default(),
            layout.clone(),
            Storage::Pooled(PooledBuffer::unpooled(layout.total_bytes())),
        );
        fill(&mut out);
        out.freeze()
    }

    #[test]
    fn pose_and_velocity_read_back() {
        let pose = Pose {
            translation: [1.0, 2.0, 3.0],
            rotation: [0.0, 0.0, 0.0, 1.0],
        };
        let m = message(&Pose::schema(), None, |o| {
            o.tensor_mut::<f64>("pose")
                .unwrap()
                .data_mut()
                .copy_from_slice(&pose.to_array())
        });
        assert_eq!(Pose::read(&m).unwrap(), pose);
        let m = message(&Velocity::schema(), None, |o| {
            o.tensor_mut::<f64>("velocity")
                .unwrap()
                .data_mut()
                .copy_from_slice(&[0.1, 1.2, 0.0]);
            o.tensor_mut::<f64>("covariance").unwrap().data_mut()[4] = 0.01;
            o.tensor_mut::<u32>("quality")
                .unwrap()
                .data_mut()
                .copy_from_slice(&[40, 2]);
        });
        let v = Velocity::read(&m).unwrap();
        assert_eq!(v.velocity, [0.1, 1.2, 0.0]);
        assert_eq!(v.covariance[1][1], 0.01);
        assert_eq!((v.inliers, v.quality), (40, VelocityQuality::Degenerate));
    }

    #[test]
    fn plane_sets_have_dynamic_length() {
        let schema = PlaneSet::schema(Some(16));
        let m = message(&schema, Some(&[&[2, 4], &[2]]), |o| {
            o.tensor_mut::<f64>("planes")
                .unwrap()
                .data_mut()
                .copy_from_slice(&[0., 0., 1., -2., 1., 0., 0., 3.]);
            o.tensor_mut::<u32>("ids")
                .unwrap()
                .data_mut()
                .copy_from_slice(&[7, 9]);
        });
        let p = PlaneSet::view(&m).unwrap();
        assert_eq!(p.len(), 2);
        assert_eq!(p.plane(1), (9, [1., 0., 0., 3.]));
        assert!(PlaneSet::schema(None).check_accepts(&schema).is_ok());
    }
}
