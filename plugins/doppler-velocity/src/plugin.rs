//! The `doppler-velocity` and `doppler-velocity-imu` plugins.
//!
//! Inputs `radar` (radar volume: its Doppler channel) and `depth` (a depth
//! image on the same angle grid: CFAR, the learned net or `lidar-depth`);
//! `doppler-velocity-imu` adds `imu` (its `gyro`, rad/s, body frame) for the
//! lever-arm term of the body-frame velocity. The graph language has no
//! optional inputs, hence two registered names over one implementation.
//! Outputs: `velocity`, the radar-frame estimate (the radar message's frame
//! id), and `body`, the same estimate moved to the body frame through
//! `extrinsics` (T_body<-radar; default identity, so `body` then equals
//! `velocity` up to the gyro term), frame id "body".

use crate::body_frame::Extrinsics;
use crate::convention::DopplerConvention;
use crate::estimator::{EstimatorConfig, VelocityEstimator};
use crate::measurement::{Measurement, extract};
use crate::sampling::frame_seed;
use radarflow_core::kinds::{DepthImage, RadarVolume, Velocity};
use radarflow_core::prelude::*;

/// The plugin; `IMU` says whether it has the `imu` input.
pub struct DopplerVelocityNode<const IMU: bool> {
    estimator: VelocityEstimator,
    convention: DopplerConvention,
    extrinsics: Extrinsics,
    seed: u64,
    measurements: Vec<Measurement>,
}

/// `doppler-velocity`: radar + depth image.
pub type DopplerVelocity = DopplerVelocityNode<false>;
/// `doppler-velocity-imu`: radar + depth image + IMU gyro.
pub type DopplerVelocityImu = DopplerVelocityNode<true>;

fn imu_schema() -> PortSchema {
    PortSchema::tensors(vec![
        TensorSchema::new("accel", DType::F64, Shape::fixed(&[3])),
        TensorSchema::new("gyro", DType::F64, Shape::fixed(&[3])),
    ])
}

fn write(
    outputs: &mut Outputs,
    port: &str,
    header: MessageHeader,
    v: &Velocity,
) -> Result<(), PluginError> {
    let mut msg = outputs.lend(port)?;
    *msg.header_mut() = header;
    msg.tensor_mut::<f64>("velocity")?
        .data_mut()
        .copy_from_slice(&v.velocity);
    msg.tensor_mut::<f64>("covariance")?
        .data_mut()
        .copy_from_slice(v.covariance.as_flattened());
    msg.tensor_mut::<u32>("quality")?
        .data_mut()
        .copy_from_slice(&[v.inliers, v.quality as u32]);
    outputs.send(port, msg)
}

fn config_from(params: &Params) -> Result<EstimatorConfig, PluginError> {
    let err = |e: crate::estimator::ConfigError| PluginError::new(e.to_string());
    Ok(EstimatorConfig {
        mode: params.str("mode")?.parse().map_err(err)?,
        v_resolution: params.f64("v_resolution")?,
        lsq_covariance: params.str("lsq_covariance")?.parse().map_err(err)?,
        inlier_threshold: params.f64("inlier_threshold")?,
        iterations: params.usize("iterations")?,
        zero_velocity_threshold: params.f64("zero_velocity_threshold")?,
        max_condition: params.f64("max_condition")?,
        min_points: params.usize("min_points")?,
    })
}

impl<const IMU: bool> DopplerVelocityNode<IMU> {
    /// The node, every param checked: the one function both
    /// `output_schemas` (`radarflow check`) and `new` (`run`) call.
    fn from_params(params: &Params) -> Result<Self, PluginError> {
        let estimator = VelocityEstimator::new(config_from(params)?)
            .map_err(|e| PluginError::new(e.to_string()))?;
        let convention =
            DopplerConvention::new(params.f64("doppler_sign")?, params.f64("doppler_scale")?)
                .map_err(|e| PluginError::new(e.to_string()))?;
        let extrinsics = Extrinsics::from_values(&params.f64_list("extrinsics")?)
            .map_err(|e| PluginError::new(e.to_string()))?;
        Ok(DopplerVelocityNode {
            estimator,
            convention,
            extrinsics,
            seed: params.int("seed")? as u64,
            measurements: Vec::new(),
        })
    }
}

impl<const IMU: bool> Plugin for DopplerVelocityNode<IMU> {
    fn descriptor() -> PluginDescriptor {
        let d = EstimatorConfig::default();
        let f = |x: f64| ParamValue::Float(x);
        let mut desc = PluginDescriptor::new(
            if IMU { "doppler-velocity-imu" } else { "doppler-velocity" },
            if IMU {
                "Radar and body-frame velocity from Doppler at a depth image, gyro lever arm (thesis 6.2)."
            } else {
                "Radar and body-frame velocity from Doppler at a depth image (thesis 6.2)."
            },
        )
        .version(env!("CARGO_PKG_VERSION"))
        .doc(
            "Indexes the radar volume's Doppler channel at each valid depth pixel (nearest range bin) and \
             fits the sensor velocity: `lsq` (thesis eq. 6.2, covariance from the Doppler quantisation \
             v_resolution/sqrt(12)) or `robust` (zero-velocity test, 3-point RANSAC with a seeded sampler, \
             inlier threshold, condition check cond(H^T H) < max_condition, LSQ refit, covariance \
             (e^T e)(H^T H)^-1/(n-3)). Doppler convention: range_rate = doppler_sign * doppler_scale * stored, \
             range rate = -u . v for a static target (negative approaching), the simulator's convention. \
             Degenerate input gives a flagged estimate (velocity 0, variance 1e6), never NaN. \
             `body` = R v_radar - omega x t with `extrinsics` T_body<-radar and, on doppler-velocity-imu, \
             the gyro.",
        )
        .param(
            ParamSpec::optional("mode", ParamKind::String, ParamValue::String("robust".into()), "estimator")
                .with_choices(&["lsq", "robust"]),
        )
        .param(ParamSpec::optional("v_resolution", ParamKind::Float, f(d.v_resolution), "Doppler bin width, m/s"))
        .param(
            ParamSpec::optional(
                "lsq_covariance",
                ParamKind::String,
                ParamValue::String("quantisation".into()),
                "lsq covariance: sigma_q^2 (H^T H)^-1, or eq. 6.3 as printed (n times that)",
            )
            .with_choices(&["quantisation", "thesis"]),
        )
        .param(ParamSpec::optional("inlier_threshold", ParamKind::Float, f(d.inlier_threshold), "RANSAC inlier |residual|, m/s"))
        .param(ParamSpec::optional("iterations", ParamKind::Int, ParamValue::Int(d.iterations as i64), "RANSAC hypotheses").with_range(1.0, 1e6))
        .param(ParamSpec::optional("seed", ParamKind::Int, ParamValue::Int(0), "RANSAC seed (mixed with the frame sequence)").with_range(0.0, 9e15))
        .param(ParamSpec::optional("zero_velocity_threshold", ParamKind::Float, f(d.zero_velocity_threshold), "75th percentile |Doppler| below which the sensor stands still, m/s"))
        .param(ParamSpec::optional("max_condition", ParamKind::Float, f(d.max_condition), "largest cond(H^T H)"))
        .param(ParamSpec::optional("min_points", ParamKind::Int, ParamValue::Int(d.min_points as i64), "fewest measurements / inliers").with_range(4.0, 1e9))
        .param(ParamSpec::optional("doppler_sign", ParamKind::Float, f(1.0), "+1: stored Doppler is the range rate (negative approaching); -1: the opposite"))
        .param(ParamSpec::optional("doppler_scale", ParamKind::Float, f(1.0), "stored Doppler units to m/s (1e-3 for mm/s)"))
        .param(ParamSpec::optional(
            "extrinsics",
            ParamKind::FloatList,
            ParamValue::List([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0].map(ParamValue::Float).to_vec()),
            "T_body<-radar [tx, ty, tz, qx, qy, qz, qw] for the `body` output",
        ))
        .input(PortSpec::new("radar", RadarVolume::schema(None, None, None), "volume with the Doppler channel"))
        .input(PortSpec::new("depth", DepthImage::schema(None, None), "depth image on the volume's angle grid"));
        if IMU {
            desc = desc.input(PortSpec::new(
                "imu",
                imu_schema(),
                "IMU sample: `gyro` rad/s, body frame",
            ));
        }
        desc.output(PortSpec::new(
            "velocity",
            Velocity::schema(),
            "radar-frame velocity",
        ))
        .output(PortSpec::new(
            "body",
            Velocity::schema(),
            "body-frame velocity",
        ))
    }

    fn output_schemas(params: &Params, _inputs: &PortSchemas) -> Result<PortSchemas, String> {
        // The checks `new` runs, so `radarflow check` refuses what `run` would.
        Self::from_params(params).map_err(|e| e.message().to_string())?;
        Ok(Self::descriptor().declared_outputs())
    }

    fn new(params: &Params, _ctx: &NodeContext) -> Result<Self, PluginError> {
        Self::from_params(params)
    }

    fn process(&mut self, inputs: &Inputs, outputs: &mut Outputs) -> Result<Flow, PluginError> {
        let radar = inputs.require("radar")?;
        let volume = RadarVolume::view(radar)?;
        let depth = DepthImage::view(inputs.require("depth")?)?;
        extract(&volume, &depth, self.convention, &mut self.measurements)
            .map_err(|e| PluginError::new(e.to_string()))?;
        let header = *radar.header();
        let v = self
            .estimator
            .estimate(&self.measurements, frame_seed(self.seed, header.sequence));
        let omega = if IMU {
            let g = inputs.require("imu")?.tensor::<f64>("gyro")?;
            match g.data() {
                &[x, y, z] if x.is_finite() && y.is_finite() && z.is_finite() => [x, y, z],
                other => {
                    return Err(PluginError::new(format!(
                        "imu gyro must be 3 finite values, found {other:?}"
                    )));
                }
            }
        } else {
            [0.0; 3]
        };
        write(outputs, "velocity", header, &v)?;
        let body_header = MessageHeader {
            frame_id: FrameId::new("body").unwrap_or_default(),
            ..header
        };
        write(
            outputs,
            "body",
            body_header,
            &self.extrinsics.to_body(&v, omega),
        )?;
        Ok(Flow::Continue)
    }
}
