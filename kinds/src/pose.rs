//! [`Pose`], the one rigid transform of radarflow: `T_parent<-child` as a
//! translation and a unit quaternion in ColoRadar's order (x y z, then qx qy
//! qz qw). It is the `pose` message kind (`pose` f64 [7]), the ColoRadar
//! calibration transforms and ground truth (with their two-line text form in
//! [`crate::coloradar`]), and what the occupancy mapper places scans with.
//! Composition, inverse, interpolation ([`slerp`]) are done in f64.

use crate::inconsistent;
use radarflow_core::message::{
    DType, Message, MessageError, MessageHeader, PortSchema, Shape, TensorSchema,
};
use radarflow_core::plugin::{Outputs, PluginError, PortId};

/// Kind name of poses.
pub const POSE: &str = "pose";

/// A rigid transform: the child frame (`frame_id`) in its parent, as
/// translation and unit quaternion (ColoRadar's "x y z qx qy qz qw" order).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    /// Translation, metres.
    pub translation: [f64; 3],
    /// Rotation quaternion (x, y, z, w).
    pub rotation: [f64; 4],
}

fn qmul(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    let [ax, ay, az, aw] = a;
    let [bx, by, bz, bw] = b;
    [
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ]
}

pub(crate) fn qnormalise(q: [f64; 4]) -> [f64; 4] {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    if n == 0.0 {
        [0.0, 0.0, 0.0, 1.0]
    } else {
        [q[0] / n, q[1] / n, q[2] / n, q[3] / n]
    }
}

/// Spherical linear interpolation of unit quaternions (shortest arc).
pub fn slerp(a: [f64; 4], b: [f64; 4], t: f64) -> [f64; 4] {
    let mut dot = a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3];
    let mut b = b;
    if dot < 0.0 {
        dot = -dot;
        b = [-b[0], -b[1], -b[2], -b[3]];
    }
    if dot > 0.9995 {
        let q = std::array::from_fn(|i| a[i] + t * (b[i] - a[i]));
        return qnormalise(q);
    }
    let theta = dot.clamp(-1.0, 1.0).acos();
    let s = theta.sin();
    let wa = ((1.0 - t) * theta).sin() / s;
    let wb = (t * theta).sin() / s;
    qnormalise(std::array::from_fn(|i| wa * a[i] + wb * b[i]))
}

impl Pose {
    /// The identity.
    pub const IDENTITY: Pose = Pose {
        translation: [0.0; 3],
        rotation: [0.0, 0.0, 0.0, 1.0],
    };

    /// From `[x, y, z, qx, qy, qz, qw]` (the message order), normalising the
    /// quaternion; `None` for a zero or non-finite quaternion or a non-finite
    /// translation.
    pub fn from_array(a: [f64; 7]) -> Option<Pose> {
        let q = [a[3], a[4], a[5], a[6]];
        let n = q.iter().map(|x| x * x).sum::<f64>().sqrt();
        if !(n > 0.0 && n.is_finite()) || a[..3].iter().any(|x| !x.is_finite()) {
            return None;
        }
        Some(Pose {
            translation: [a[0], a[1], a[2]],
            rotation: q.map(|x| x / n),
        })
    }

    /// Rotates a vector.
    pub fn rotate(&self, v: [f64; 3]) -> [f64; 3] {
        let [qx, qy, qz, qw] = self.rotation;
        // v' = v + 2w (q x v) + 2 q x (q x v)
        let c1 = [
            qy * v[2] - qz * v[1],
            qz * v[0] - qx * v[2],
            qx * v[1] - qy * v[0],
        ];
        let c2 = [
            qy * c1[2] - qz * c1[1],
            qz * c1[0] - qx * c1[2],
            qx * c1[1] - qy * c1[0],
        ];
        std::array::from_fn(|i| v[i] + 2.0 * (qw * c1[i] + c2[i]))
    }

    /// Maps a point from the child frame into the parent frame.
    pub fn apply(&self, p: [f64; 3]) -> [f64; 3] {
        let r = self.rotate(p);
        std::array::from_fn(|i| r[i] + self.translation[i])
    }

    /// `self * other`: with self = T_a<-b and other = T_b<-c, gives T_a<-c.
    pub fn compose(&self, other: &Pose) -> Pose {
        let t = self.apply(other.translation);
        Pose {
            translation: t,
            rotation: qnormalise(qmul(self.rotation, other.rotation)),
        }
    }

    /// The inverse: T_b<-a from T_a<-b.
    pub fn inverse(&self) -> Pose {
        let [x, y, z, w] = self.rotation;
        let inv = Pose {
            translation: [0.0; 3],
            rotation: [-x, -y, -z, w],
        };
        let t = inv.rotate(self.translation);
        Pose {
            translation: [-t[0], -t[1], -t[2]],
            rotation: inv.rotation,
        }
    }

    /// Interpolates between two poses: linear in position, slerp in rotation.
    pub fn interpolate(&self, other: &Pose, t: f64) -> Pose {
        Pose {
            translation: std::array::from_fn(|i| {
                self.translation[i] + t * (other.translation[i] - self.translation[i])
            }),
            rotation: slerp(self.rotation, other.rotation, t),
        }
    }

    /// A rotation of `angle` radians about a unit `axis`, with translation.
    pub fn from_axis_angle(translation: [f64; 3], axis: [f64; 3], angle: f64) -> Pose {
        let (s, c) = (angle / 2.0).sin_cos();
        Pose {
            translation,
            rotation: qnormalise([axis[0] * s, axis[1] * s, axis[2] * s, c]),
        }
    }
}

impl Pose {
    /// The schema of a pose.
    pub fn schema() -> PortSchema {
        PortSchema::of_kind(
            POSE,
            vec![TensorSchema::new("pose", DType::F64, Shape::fixed(&[7]))],
        )
    }

    /// Reads a pose message.
    pub fn read(msg: &Message) -> Result<Pose, MessageError> {
        let p = msg.tensor::<f64>("pose")?.data();
        if p.len() != 7 {
            return Err(inconsistent(
                POSE,
                format!("pose has {} values, not 7", p.len()),
            ));
        }
        Ok(Pose {
            translation: [p[0], p[1], p[2]],
            rotation: [p[3], p[4], p[5], p[6]],
        })
    }

    /// Lends a message on `port`, fills it with this pose and `header` (whose
    /// `frame_id` names the child frame), and sends it.
    pub fn send(
        &self,
        outputs: &mut Outputs<'_>,
        port: impl PortId + Copy,
        header: MessageHeader,
    ) -> Result<(), PluginError> {
        let mut msg = outputs.lend(port)?;
        *msg.header_mut() = header;
        msg.tensor_mut::<f64>("pose")?
            .data_mut()
            .copy_from_slice(&self.to_array());
        outputs.send(port, msg)
    }

    /// A pose message of this pose, for tests and tools.
    pub fn message(&self, header: MessageHeader) -> Message {
        crate::built(&Self::schema(), &[&[7]], header, |o| {
            o.tensor_mut::<f64>("pose")?
                .data_mut()
                .copy_from_slice(&self.to_array());
            Ok(())
        })
    }

    /// The 7 values in message order.
    pub fn to_array(&self) -> [f64; 7] {
        let (t, q) = (self.translation, self.rotation);
        [t[0], t[1], t[2], q[0], q[1], q[2], q[3]]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotation_and_composition() {
        let s = std::f64::consts::FRAC_1_SQRT_2;
        // 90 degrees about z, then shifted by (1, 0, 0).
        let t = Pose::from_array([1.0, 0.0, 0.0, 0.0, 0.0, s, s]).unwrap();
        let p = t.apply([1.0, 0.0, 0.5]);
        assert!((p[0] - 1.0).abs() < 1e-12 && (p[1] - 1.0).abs() < 1e-12 && p[2] == 0.5);
        let tt = t.compose(&t);
        let q = tt.apply([1.0, 0.0, 0.0]);
        // Twice: 180 degrees about z and the shifts (1,0,0) + R(1,0,0) = (1,1,0).
        assert!((q[0] - 0.0).abs() < 1e-12 && (q[1] - 1.0).abs() < 1e-12);
        assert!(Pose::from_array([0.0; 7]).is_none());
        assert_eq!(Pose::IDENTITY.apply([1.0, 2.0, 3.0]), [1.0, 2.0, 3.0]);
    }
}
