//! `noisy-odometry`: odometry made from ground-truth poses with configurable
//! drift and noise (thesis section 6.3.3 simulated its odometry the same
//! way), the motion prior of `plane-slam`.
//!
//! Plugging in real odometry: any node whose output port has the `pose`
//! kind (T_odom<-body, one message per radar frame, same sequence numbers as
//! the depth images) can replace this one in a graph: wheel, visual or
//! radar-inertial odometry. `plane-slam` only uses relative motion between
//! frames, so the odometry frame's origin does not matter.

#![warn(missing_docs)]

pub mod drift_model;
pub mod gaussian;

use drift_model::{DriftParams, DriftingOdometry};
use radarflow_core::prelude::*;
use radarflow_kinds::{Pose, pose_isometry};

/// The `noisy-odometry` plugin.
pub struct NoisyOdometry {
    odometry: DriftingOdometry,
}

/// Params of `noisy-odometry`; the defaults are [`DriftParams::default`]'s.
#[derive(Params)]
pub struct NoisyOdometryParams {
    /// seed of the noise
    #[param(default = 0, range = 0..=9e15)]
    seed: u64,
    /// translation scale error, m per m
    #[param(default = DriftParams::default().scale_bias, range = -1e3..=1e3)]
    scale_bias: f64,
    /// initial heading drift, rad per m travelled
    #[param(default = DriftParams::default().yaw_bias_per_metre, range = -1e3..=1e3)]
    yaw_bias_per_metre: f64,
    /// rotation scale error, rad per rad
    #[param(default = DriftParams::default().rotation_scale_bias, range = -1e3..=1e3)]
    rotation_scale_bias: f64,
    /// heading-bias random walk, rad/m per sqrt(m)
    #[param(default = DriftParams::default().bias_random_walk, range = -1e3..=1e3, check = non_negative)]
    bias_random_walk: f64,
    /// white translation noise per step and axis, m
    #[param(default = DriftParams::default().translation_noise, range = -1e3..=1e3, check = non_negative)]
    translation_noise: f64,
    /// white rotation noise per step and axis, rad
    #[param(default = DriftParams::default().rotation_noise, range = -1e3..=1e3, check = non_negative)]
    rotation_noise: f64,
}

/// A noise level: a standard deviation, so not negative.
fn non_negative(v: &f64) -> Result<(), String> {
    if *v < 0.0 {
        return Err("must be >= 0".into());
    }
    Ok(())
}

/// Ports of `noisy-odometry`.
#[derive(Ports)]
pub struct NoisyOdometryPorts {
    /// ground-truth T_world<-body
    #[input(schema = Pose::schema())]
    truth: Port,
    /// odometry T_odom<-body (starts at the first true pose)
    #[output(schema = Pose::schema())]
    pose: Port,
}
const IO: NoisyOdometryPorts = NoisyOdometryPorts::PORTS;

impl Stage for NoisyOdometry {
    const NAME: &'static str = "noisy-odometry";
    const SUMMARY: &'static str =
        "Odometry from ground-truth poses with configurable drift and noise (seeded).";
    const DOC: &'static str = "Per input pose: the true relative motion since the previous pose, translation scaled \
             by (1 + scale_bias) plus white noise, rotation angle scaled by \
             (1 + rotation_scale_bias), an extra heading rotation of yaw_bias * distance (the \
             heading bias starts at yaw_bias_per_metre and random-walks with bias_random_walk \
             per sqrt(m)) and white rotation noise; then integrated from the first true pose. \
             Replace this node by any real odometry source with a `pose` output.";
    const VERSION: &'static str = env!("CARGO_PKG_VERSION");
    type Params = NoisyOdometryParams;
    type Ports = NoisyOdometryPorts;

    fn new(p: NoisyOdometryParams, _ctx: &NodeContext) -> Result<Self, PluginError> {
        Ok(NoisyOdometry {
            odometry: DriftingOdometry::new(DriftParams {
                scale_bias: p.scale_bias,
                yaw_bias_per_metre: p.yaw_bias_per_metre,
                rotation_scale_bias: p.rotation_scale_bias,
                bias_random_walk: p.bias_random_walk,
                translation_noise: p.translation_noise,
                rotation_noise: p.rotation_noise,
                seed: p.seed,
            }),
        })
    }

    fn process(&mut self, inputs: &Inputs, outputs: &mut Outputs) -> Result<Flow, PluginError> {
        let msg = inputs.require(IO.truth)?;
        let truth = pose_isometry::isometry_of(&Pose::read(msg)?)
            .map_err(|e| PluginError::new(format!("input `{}`: {e}", IO.truth.name())))?;
        let estimate = pose_isometry::pose_of(&self.odometry.step(truth));
        let mut out = outputs.lend(IO.pose)?;
        *out.header_mut() = *msg.header();
        out.tensor_mut::<f64>("pose")?
            .data_mut()
            .copy_from_slice(&estimate.to_array());
        outputs.send(IO.pose, out)?;
        Ok(Flow::Continue)
    }
}

/// Registers this crate's plugins (`NoisyOdometry`) in `registry`: what the
/// `radarflow` binary's `builtin_registry` calls for every plugin crate in its
/// `[dependencies]`.
pub fn register(registry: &mut radarflow_core::PluginRegistry) {
    registry.register::<NoisyOdometry>();
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_negative_noise_is_refused_by_check_and_by_new() {
        let p = Params::new().with("translation_noise", ParamValue::Float(-0.5));
        let e = <NoisyOdometry as Plugin>::output_schemas(&p, &PortSchemas::new()).unwrap_err();
        assert_eq!(e, "param `translation_noise` = -0.5: must be >= 0");
        let e = <NoisyOdometry as Plugin>::new(&p, &NodeContext::default())
            .err()
            .expect("refused");
        assert!(e.to_string().contains("must be >= 0"), "{e}");
        let ok = Params::new().with("translation_noise", ParamValue::Float(0.0));
        assert!(<NoisyOdometry as Plugin>::new(&ok, &NodeContext::default()).is_ok());
    }
}
