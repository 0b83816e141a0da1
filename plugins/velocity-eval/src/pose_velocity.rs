//! `pose-velocity`: ground-truth velocity from a stream of poses, for
//! sources that have poses but no velocity (the ColoRadar replay).
//!
//! For poses `T_world<-sensor` at stamps `t_k`, the velocity of the sensor's
//! origin in its own frame is the central difference rotated into the frame
//! at `k`: `v_k = R_k^T (p_{k+1} - p_{k-1}) / (t_{k+1} - t_{k-1})`; the first
//! frame uses the forward difference. Frame `k` is published when pose `k + 1`
//! arrives (header of pose `k`, frame id the sensor's), so the last pose of a
//! stream gets no velocity. At 5 Hz and 1.2 m/s the central difference is
//! within about 1% of the true speed on a 1 m turn radius.

use radarflow_core::prelude::*;
use radarflow_kinds::{Pose, Velocity};

/// One received pose with its stamp and header.
#[derive(Clone, Copy, Debug)]
struct Stamped {
    pose: Pose,
    header: MessageHeader,
}

/// The plugin.
pub struct PoseVelocity {
    prev: Option<Stamped>,
    cur: Option<Stamped>,
}

/// `R^T v` for the unit quaternion `q` (x, y, z, w), normalised here.
pub fn rotate_inverse(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    let (x, y, z, w) = (-q[0] / n, -q[1] / n, -q[2] / n, q[3] / n);
    // v' = v + 2w (q x v) + 2 q x (q x v)
    let c1 = [
        y * v[2] - z * v[1],
        z * v[0] - x * v[2],
        x * v[1] - y * v[0],
    ];
    let c2 = [
        y * c1[2] - z * c1[1],
        z * c1[0] - x * c1[2],
        x * c1[1] - y * c1[0],
    ];
    std::array::from_fn(|i| v[i] + 2.0 * (w * c1[i] + c2[i]))
}

/// The velocity at `at` from the poses `a` before and `b` after it.
fn difference(a: &Stamped, b: &Stamped, at: &Stamped) -> Result<[f64; 3], PluginError> {
    let dt = b.header.stamp_ns as f64 * 1e-9 - a.header.stamp_ns as f64 * 1e-9;
    if dt <= 0.0 || !dt.is_finite() {
        return Err(PluginError::new(format!(
            "pose stamps must increase: {} then {} ns",
            a.header.stamp_ns, b.header.stamp_ns
        )));
    }
    let (pa, pb) = (a.pose.translation, b.pose.translation);
    let world = [
        (pb[0] - pa[0]) / dt,
        (pb[1] - pa[1]) / dt,
        (pb[2] - pa[2]) / dt,
    ];
    let q = at.pose.rotation;
    if q.iter().any(|x| !x.is_finite()) || q.iter().all(|&x| x == 0.0) {
        return Err(PluginError::new(format!(
            "pose {} has no rotation",
            at.header.sequence
        )));
    }
    Ok(rotate_inverse(q, world))
}

/// Ports of `pose-velocity`.
#[derive(Ports)]
pub struct PoseVelocityPorts {
    /// T_world<-sensor
    #[input(schema = Pose::schema())]
    pose: Port,
    /// velocity in the sensor frame
    #[output(schema = Velocity::schema())]
    velocity: Port,
}
const IO: PoseVelocityPorts = PoseVelocityPorts::PORTS;

impl Stage for PoseVelocity {
    const NAME: &'static str = "pose-velocity";
    const SUMMARY: &'static str =
        "Sensor-frame velocity from consecutive poses (central difference).";
    const DOC: &'static str = "Input `pose` (T_world<-sensor, e.g. the coloradar source's). Output `velocity`: the sensor's \
                 velocity in its own frame, R_k^T (p_{k+1} - p_{k-1}) / (t_{k+1} - t_{k-1}) (forward difference \
                 on the first frame), published when the next pose arrives with the header of pose k; the \
                 last pose gets none. Covariance zero, quality Good.";
    const VERSION: &'static str = env!("CARGO_PKG_VERSION");
    type Params = ();
    type Ports = PoseVelocityPorts;

    fn new(_params: (), _ctx: &NodeContext) -> Result<Self, PluginError> {
        Ok(PoseVelocity {
            prev: None,
            cur: None,
        })
    }

    fn process(&mut self, inputs: &Inputs, outputs: &mut Outputs) -> Result<Flow, PluginError> {
        let msg = inputs.require(IO.pose)?;
        let next = Stamped {
            pose: Pose::read(msg)?,
            header: *msg.header(),
        };
        if let Some(cur) = self.cur {
            let before = self.prev.unwrap_or(cur);
            let v = difference(&before, &next, &cur)?;
            let mut out = outputs.lend(IO.velocity)?;
            *out.header_mut() = cur.header;
            out.tensor_mut::<f64>("velocity")?
                .data_mut()
                .copy_from_slice(&v);
            out.tensor_mut::<f64>("covariance")?.data_mut().fill(0.0);
            out.tensor_mut::<u32>("quality")?
                .data_mut()
                .copy_from_slice(&[0, 0]);
            outputs.send(IO.velocity, out)?;
        }
        self.prev = self.cur;
        self.cur = Some(next);
        Ok(Flow::Continue)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inverse_rotation_undoes_a_yaw() {
        // 90 deg about z: the world's x is the sensor's -y.
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let v = rotate_inverse([0.0, 0.0, h, h], [1.0, 0.0, 0.0]);
        assert!(v[0].abs() < 1e-12 && (v[1] + 1.0).abs() < 1e-12 && v[2].abs() < 1e-12);
    }

    #[test]
    fn central_differences_of_a_straight_flight_give_its_velocity() {
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let at = |k: u64| Stamped {
            // Flying along world y at 1.2 m/s, nose along world y.
            pose: Pose {
                translation: [0.0, 1.2 * 0.2 * k as f64, 1.0],
                rotation: [0.0, 0.0, h, h],
            },
            header: MessageHeader {
                sequence: k,
                stamp_ns: 200_000_000 * k,
                ..MessageHeader::default()
            },
        };
        let v = difference(&at(0), &at(2), &at(1)).unwrap();
        assert!(
            (v[0] - 1.2).abs() < 1e-9 && v[1].abs() < 1e-9 && v[2].abs() < 1e-12,
            "{v:?}"
        );
        assert!(difference(&at(2), &at(2), &at(2)).is_err());
    }
}
