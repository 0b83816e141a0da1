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
use radarflow_core::kinds::{Pose, pose_isometry};
use radarflow_core::prelude::*;

/// The `noisy-odometry` plugin.
pub struct NoisyOdometry {
    odometry: DriftingOdometry,
}

/// The drift model's params, checked: the one function both
/// `output_schemas` (`radarflow check`) and `new` (`run`) call.
fn drift_params(params: &Params) -> Result<DriftParams, PluginError> {
    let noise = |name: &str| -> Result<f64, PluginError> {
        let v = params.f64(name)?;
        if v < 0.0 {
            return Err(PluginError::new(format!(
                "param `{name}` must be >= 0, found {v}"
            )));
        }
        Ok(v)
    };
    Ok(DriftParams {
        scale_bias: params.f64("scale_bias")?,
        yaw_bias_per_metre: params.f64("yaw_bias_per_metre")?,
        rotation_scale_bias: params.f64("rotation_scale_bias")?,
        bias_random_walk: noise("bias_random_walk")?,
        translation_noise: noise("translation_noise")?,
        rotation_noise: noise("rotation_noise")?,
        seed: params.int("seed")? as u64,
    })
}

fn float(name: &str, default: f64, doc: &str) -> ParamSpec {
    ParamSpec::optional(name, ParamKind::Float, ParamValue::Float(default), doc)
        .with_range(-1e3, 1e3)
}

impl Plugin for NoisyOdometry {
    fn descriptor() -> PluginDescriptor {
        let d = DriftParams::default();
        PluginDescriptor::new(
            "noisy-odometry",
            "Odometry from ground-truth poses with configurable drift and noise (seeded).",
        )
        .version(env!("CARGO_PKG_VERSION"))
        .doc(
            "Per input pose: the true relative motion since the previous pose, translation scaled \
             by (1 + scale_bias) plus white noise, rotation angle scaled by \
             (1 + rotation_scale_bias), an extra heading rotation of yaw_bias * distance (the \
             heading bias starts at yaw_bias_per_metre and random-walks with bias_random_walk \
             per sqrt(m)) and white rotation noise; then integrated from the first true pose. \
             Replace this node by any real odometry source with a `pose` output.",
        )
        .param(
            ParamSpec::optional(
                "seed",
                ParamKind::Int,
                ParamValue::Int(0),
                "seed of the noise",
            )
            .with_range(0.0, 9e15),
        )
        .param(float(
            "scale_bias",
            d.scale_bias,
            "translation scale error, m per m",
        ))
        .param(float(
            "yaw_bias_per_metre",
            d.yaw_bias_per_metre,
            "initial heading drift, rad per m travelled",
        ))
        .param(float(
            "rotation_scale_bias",
            d.rotation_scale_bias,
            "rotation scale error, rad per rad",
        ))
        .param(float(
            "bias_random_walk",
            d.bias_random_walk,
            "heading-bias random walk, rad/m per sqrt(m)",
        ))
        .param(float(
            "translation_noise",
            d.translation_noise,
            "white translation noise per step and axis, m",
        ))
        .param(float(
            "rotation_noise",
            d.rotation_noise,
            "white rotation noise per step and axis, rad",
        ))
        .input(PortSpec::new(
            "truth",
            Pose::schema(),
            "ground-truth T_world<-body",
        ))
        .output(PortSpec::new(
            "pose",
            Pose::schema(),
            "odometry T_odom<-body (starts at the first true pose)",
        ))
    }

    fn output_schemas(params: &Params, _inputs: &PortSchemas) -> Result<PortSchemas, String> {
        // The checks `new` runs, so `radarflow check` refuses what `run` would.
        drift_params(params).map_err(|e| e.message().to_string())?;
        Ok(Self::descriptor().declared_outputs())
    }

    fn new(params: &Params, _ctx: &NodeContext) -> Result<Self, PluginError> {
        Ok(NoisyOdometry {
            odometry: DriftingOdometry::new(drift_params(params)?),
        })
    }

    fn process(&mut self, inputs: &Inputs, outputs: &mut Outputs) -> Result<Flow, PluginError> {
        let msg = inputs.require("truth")?;
        let truth = pose_isometry::isometry_of(&Pose::read(msg)?)
            .map_err(|e| PluginError::new(format!("input `truth`: {e}")))?;
        let estimate = pose_isometry::pose_of(&self.odometry.step(truth));
        let mut out = outputs.lend("pose")?;
        *out.header_mut() = *msg.header();
        out.tensor_mut::<f64>("pose")?
            .data_mut()
            .copy_from_slice(&estimate.to_array());
        outputs.send("pose", out)?;
        Ok(Flow::Continue)
    }
}
