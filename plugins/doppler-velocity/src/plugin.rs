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
use radarflow_core::prelude::*;
use radarflow_kinds::{DepthImage, Imu, RadarVolume, Velocity};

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

/// Params of `doppler-velocity` and `doppler-velocity-imu`; the estimator's
/// defaults are [`EstimatorConfig::default`]'s.
#[derive(Params)]
pub struct DopplerParams {
    /// estimator
    #[param(default = "robust", choices = ["lsq", "robust"])]
    mode: String,
    /// Doppler bin width, m/s
    #[param(default = EstimatorConfig::default().v_resolution, positive)]
    v_resolution: f64,
    /// lsq covariance: sigma_q^2 (H^T H)^-1, or eq. 6.3 as printed (n times that)
    #[param(default = "quantisation", choices = ["quantisation", "thesis"])]
    lsq_covariance: String,
    /// RANSAC inlier |residual|, m/s
    #[param(default = EstimatorConfig::default().inlier_threshold, positive)]
    inlier_threshold: f64,
    /// RANSAC hypotheses
    #[param(default = EstimatorConfig::default().iterations, range = 1..=1e6)]
    iterations: usize,
    /// RANSAC seed (mixed with the frame sequence)
    #[param(default = 0, range = 0..=9e15)]
    seed: u64,
    /// 75th percentile |Doppler| below which the sensor stands still, m/s
    #[param(default = EstimatorConfig::default().zero_velocity_threshold, positive)]
    zero_velocity_threshold: f64,
    /// largest cond(H^T H)
    #[param(default = EstimatorConfig::default().max_condition, positive)]
    max_condition: f64,
    /// fewest measurements / inliers
    #[param(default = EstimatorConfig::default().min_points, range = 4..=1e9)]
    min_points: usize,
    /// +1: stored Doppler is the range rate (negative approaching); -1: the opposite
    #[param(default = 1.0)]
    doppler_sign: f64,
    /// stored Doppler units to m/s (1e-3 for mm/s)
    #[param(default = 1.0, positive)]
    doppler_scale: f64,
    /// T_body<-radar [tx, ty, tz, qx, qy, qz, qw] for the `body` output
    #[param(default = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])]
    extrinsics: Vec<f64>,
}

/// Ports of `doppler-velocity`.
#[derive(Ports)]
pub struct DopplerPorts {
    /// volume with the Doppler channel
    #[input(schema = RadarVolume::schema(None, None, None))]
    radar: Port,
    /// depth image on the volume's angle grid
    #[input(schema = DepthImage::schema(None, None))]
    depth: Port,
    /// radar-frame velocity
    #[output(schema = Velocity::schema())]
    velocity: Port,
    /// body-frame velocity
    #[output(schema = Velocity::schema())]
    body: Port,
}

/// Ports of `doppler-velocity-imu`: those of `doppler-velocity` and `imu`
/// (the derive has no optional port, so the shared ones are declared again).
#[derive(Ports)]
pub struct DopplerImuPorts {
    /// volume with the Doppler channel
    #[input(schema = RadarVolume::schema(None, None, None))]
    radar: Port,
    /// depth image on the volume's angle grid
    #[input(schema = DepthImage::schema(None, None))]
    depth: Port,
    /// IMU sample: `gyro` rad/s, body frame
    #[input(schema = Imu::schema())]
    imu: Port,
    /// radar-frame velocity
    #[output(schema = Velocity::schema())]
    velocity: Port,
    /// body-frame velocity
    #[output(schema = Velocity::schema())]
    body: Port,
}

/// The handles `process` uses, from either port struct.
struct Handles {
    radar: Port,
    depth: Port,
    imu: Option<Port>,
    velocity: Port,
    body: Port,
}

const IO: Handles = {
    let p = DopplerPorts::PORTS;
    Handles {
        radar: p.radar,
        depth: p.depth,
        imu: None,
        velocity: p.velocity,
        body: p.body,
    }
};

const IO_IMU: Handles = {
    let p = DopplerImuPorts::PORTS;
    Handles {
        radar: p.radar,
        depth: p.depth,
        imu: Some(p.imu),
        velocity: p.velocity,
        body: p.body,
    }
};

fn config_from(p: &DopplerParams) -> Result<EstimatorConfig, PluginError> {
    let err = |e: crate::estimator::ConfigError| PluginError::new(e.to_string());
    Ok(EstimatorConfig {
        mode: p.mode.parse().map_err(err)?,
        v_resolution: p.v_resolution,
        lsq_covariance: p.lsq_covariance.parse().map_err(err)?,
        inlier_threshold: p.inlier_threshold,
        iterations: p.iterations,
        zero_velocity_threshold: p.zero_velocity_threshold,
        max_condition: p.max_condition,
        min_points: p.min_points,
    })
}

const DOC: &str = "Indexes the radar volume's Doppler channel at each valid depth pixel (nearest range bin) and \
             fits the sensor velocity: `lsq` (thesis eq. 6.2, covariance from the Doppler quantisation \
             v_resolution/sqrt(12)) or `robust` (zero-velocity test, 3-point RANSAC with a seeded sampler, \
             inlier threshold, condition check cond(H^T H) < max_condition, LSQ refit, covariance \
             (e^T e)(H^T H)^-1/(n-3)). Doppler convention: range_rate = doppler_sign * doppler_scale * stored, \
             range rate = -u . v for a static target (negative approaching), the simulator's convention. \
             Degenerate input gives a flagged estimate (velocity 0, variance 1e6), never NaN. \
             `body` = R v_radar - omega x t with `extrinsics` T_body<-radar and, on doppler-velocity-imu, \
             the gyro.";

impl<const IMU: bool> DopplerVelocityNode<IMU> {
    /// The node: the estimator, the Doppler convention and the extrinsics
    /// check their params together (`doppler_sign` +-1, a rotation in
    /// `extrinsics`); both `output_schemas` (`radarflow check`) and `new`
    /// (`run`) call it.
    fn build(p: &DopplerParams) -> Result<Self, PluginError> {
        let estimator =
            VelocityEstimator::new(config_from(p)?).map_err(|e| PluginError::new(e.to_string()))?;
        let convention = DopplerConvention::new(p.doppler_sign, p.doppler_scale)
            .map_err(|e| PluginError::new(e.to_string()))?;
        let extrinsics =
            Extrinsics::from_values(&p.extrinsics).map_err(|e| PluginError::new(e.to_string()))?;
        Ok(DopplerVelocityNode {
            estimator,
            convention,
            extrinsics,
            seed: p.seed,
            measurements: Vec::new(),
        })
    }

    fn declared_outputs(p: &DopplerParams) -> Result<PortSchemas, String>
    where
        Self: Plugin,
    {
        Self::build(p).map_err(|e| e.message().to_string())?;
        Ok(<Self as Plugin>::descriptor().declared_outputs())
    }

    fn run(
        &mut self,
        io: &Handles,
        inputs: &Inputs,
        outputs: &mut Outputs,
    ) -> Result<Flow, PluginError> {
        let radar = inputs.require(io.radar)?;
        let volume = RadarVolume::view(radar)?;
        let depth = DepthImage::view(inputs.require(io.depth)?)?;
        extract(&volume, &depth, self.convention, &mut self.measurements)
            .map_err(|e| PluginError::new(e.to_string()))?;
        let header = *radar.header();
        let v = self
            .estimator
            .estimate(&self.measurements, frame_seed(self.seed, header.sequence));
        let omega = match io.imu {
            Some(imu) => {
                let g = inputs.require(imu)?.tensor::<f64>("gyro")?;
                match g.data() {
                    &[x, y, z] if x.is_finite() && y.is_finite() && z.is_finite() => [x, y, z],
                    other => {
                        return Err(PluginError::new(format!(
                            "imu gyro must be 3 finite values, found {other:?}"
                        )));
                    }
                }
            }
            None => [0.0; 3],
        };
        v.send(outputs, io.velocity, header)?;
        let body_header = MessageHeader {
            frame_id: FrameId::new("body").unwrap_or_default(),
            ..header
        };
        (self.extrinsics.to_body(&v, omega)).send(outputs, io.body, body_header)?;
        Ok(Flow::Continue)
    }
}

impl Stage for DopplerVelocity {
    const NAME: &'static str = "doppler-velocity";
    const SUMMARY: &'static str =
        "Radar and body-frame velocity from Doppler at a depth image (thesis 6.2).";
    const DOC: &'static str = DOC;
    const VERSION: &'static str = env!("CARGO_PKG_VERSION");
    type Params = DopplerParams;
    type Ports = DopplerPorts;

    fn output_schemas(p: &DopplerParams, _: &PortSchemas) -> Result<PortSchemas, String> {
        Self::declared_outputs(p)
    }

    fn new(p: DopplerParams, _ctx: &NodeContext) -> Result<Self, PluginError> {
        Self::build(&p)
    }

    fn process(&mut self, inputs: &Inputs, outputs: &mut Outputs) -> Result<Flow, PluginError> {
        self.run(&IO, inputs, outputs)
    }
}

impl Stage for DopplerVelocityImu {
    const NAME: &'static str = "doppler-velocity-imu";
    const SUMMARY: &'static str =
        "Radar and body-frame velocity from Doppler at a depth image, gyro lever arm (thesis 6.2).";
    const DOC: &'static str = DOC;
    const VERSION: &'static str = env!("CARGO_PKG_VERSION");
    type Params = DopplerParams;
    type Ports = DopplerImuPorts;

    fn output_schemas(p: &DopplerParams, _: &PortSchemas) -> Result<PortSchemas, String> {
        Self::declared_outputs(p)
    }

    fn new(p: DopplerParams, _ctx: &NodeContext) -> Result<Self, PluginError> {
        Self::build(&p)
    }

    fn process(&mut self, inputs: &Inputs, outputs: &mut Outputs) -> Result<Flow, PluginError> {
        self.run(&IO_IMU, inputs, outputs)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn check_refuses_what_new_refuses() {
        let none = PortSchemas::new();
        let ctx = NodeContext::default();
        let p = Params::new().with("v_resolution", ParamValue::Float(0.0));
        let e = <DopplerVelocity as Plugin>::output_schemas(&p, &none).unwrap_err();
        assert_eq!(e, "param `v_resolution` = 0 must be greater than 0");
        assert!(<DopplerVelocityImu as Plugin>::new(&p, &ctx).is_err());
        // Checks of the library's own: the sign, the rotation.
        let p = Params::new().with("doppler_sign", ParamValue::Float(0.5));
        let e = <DopplerVelocityImu as Plugin>::output_schemas(&p, &none).unwrap_err();
        assert!(e.contains("doppler_sign must be +1 or -1"), "{e}");
        assert!(<DopplerVelocity as Plugin>::new(&p, &ctx).is_err());
        let zero = ParamValue::List(vec![ParamValue::Float(0.0); 7]);
        let p = Params::new().with("extrinsics", zero);
        assert!(<DopplerVelocity as Plugin>::output_schemas(&p, &none).is_err());
        assert!(<DopplerVelocity as Plugin>::new(&Params::new(), &ctx).is_ok());
        let d = <DopplerVelocityImu as Plugin>::descriptor();
        let ins: Vec<_> = d.inputs.iter().map(|p| p.name.as_str()).collect();
        assert_eq!(ins, ["radar", "depth", "imu"]);
    }
}
