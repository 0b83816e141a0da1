//! Integration of the radar's per-frame Doppler ego velocity into the
//! translation between two keyframes, the measurement of a
//! [`crate::backend::factor::FactorKind::DopplerTranslation`] factor.
//!
//! Each frame brings its sensor-frame velocity `v_f` with covariance
//! `S_f` (the `doppler-velocity` estimate) and the odometry's orientation
//! `R_f`. Over the frames `a..=b` between two keyframes the displacement is
//! the trapezoid rule on the rotated velocities,
//! `d = sum_f w_f R_a^T R_f v_f` with `w_f` half of each adjacent frame
//! interval, expressed in the first keyframe's frame. Its covariance is
//! `sum_f w_f^2 R_a^T R_f S_f R_f^T R_a` (frames independent) plus a term
//! for the odometry's relative heading error, which turns the displacement
//! sideways: `(0.5 sigma_h L^2)^2 (I - u u^T)` for a path of length `L`
//! along `u` and a heading error of `sigma_h` rad per metre. Scale errors of
//! the odometry do not enter: only its orientation is used, which is what
//! lets this factor remove the odometry's drift along a featureless hallway.

use nalgebra::{Matrix3, UnitQuaternion, Vector3};

/// One frame's velocity estimate, sensor frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VelocitySample {
    /// Velocity of the sensor, m/s, in its own frame.
    pub velocity: Vector3<f64>,
    /// Its 3x3 covariance, (m/s)^2.
    pub covariance: Matrix3<f64>,
}

/// Why a velocity sample was refused.
#[derive(Clone, Debug, PartialEq)]
pub enum VelocitySampleError {
    /// A value is NaN or infinite.
    NotFinite,
    /// The covariance is not symmetric positive semi-definite (to 1e-9).
    NotACovariance,
}

impl std::fmt::Display for VelocitySampleError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::NotFinite => f.write_str("velocity or covariance is not finite"),
            Self::NotACovariance => {
                f.write_str("velocity covariance is not symmetric positive semi-definite")
            }
        }
    }
}

impl std::error::Error for VelocitySampleError {}

impl VelocitySample {
    /// A checked sample: finite values, a symmetric positive semi-definite
    /// covariance.
    pub fn new(
        velocity: Vector3<f64>,
        covariance: Matrix3<f64>,
    ) -> Result<VelocitySample, VelocitySampleError> {
        if !(velocity.iter().all(|x| x.is_finite()) && covariance.iter().all(|x| x.is_finite())) {
            return Err(VelocitySampleError::NotFinite);
        }
        let scale = covariance.abs().max().max(1e-12);
        if (covariance - covariance.transpose()).abs().max() > 1e-9 * scale {
            return Err(VelocitySampleError::NotACovariance);
        }
        let eig = covariance.symmetric_eigenvalues();
        if eig.min() < -1e-9 * scale {
            return Err(VelocitySampleError::NotACovariance);
        }
        Ok(VelocitySample {
            velocity,
            covariance,
        })
    }
}

/// Why a frame could not be integrated.
#[derive(Clone, Debug, PartialEq)]
pub enum IntegrationError {
    /// The frame's stamp is not after the previous frame's (seconds).
    StampNotIncreasing {
        /// The previous frame's stamp.
        previous: f64,
        /// This frame's stamp.
        stamp: f64,
    },
}

impl std::fmt::Display for IntegrationError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::StampNotIncreasing { previous, stamp } => write!(
                f,
                "frame stamp {stamp} s is not after the previous frame's {previous} s"
            ),
        }
    }
}

impl std::error::Error for IntegrationError {}

/// The translation between two keyframes from the integrated velocities.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IntegratedTranslation {
    /// Displacement from the first to the last frame, in the first frame's
    /// (odometry) orientation, m.
    pub displacement: Vector3<f64>,
    /// Its covariance, m^2.
    pub covariance: Matrix3<f64>,
    /// Frames that contributed.
    pub frames: usize,
}

/// Tuning of the integration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IntegrationParams {
    /// Multiplies every per-frame covariance (1: trust the estimator).
    pub covariance_scale: f64,
    /// Relative heading error of the orientation source, rad per metre.
    pub heading_sigma: f64,
    /// Standard deviation added on every axis of the result, m (keeps the
    /// information finite when the sensor stands still).
    pub floor_sigma: f64,
    /// Multiplies every velocity (and its standard deviations): a Doppler
    /// speed scale calibrated on sequences with ground truth (1: none).
    pub velocity_scale: f64,
    /// Standard deviation added to each *sensor-frame* axis of every frame's
    /// velocity, m/s: what the estimator's covariance misses, such as the bias
    /// of the vertical component of a radar with a narrow elevation aperture.
    pub sensor_sigma_floor: [f64; 3],
}

impl Default for IntegrationParams {
    fn default() -> Self {
        IntegrationParams {
            covariance_scale: 1.0,
            heading_sigma: 0.02,
            floor_sigma: 0.005,
            velocity_scale: 1.0,
            sensor_sigma_floor: [0.0; 3],
        }
    }
}

/// A frame whose trapezoid weight is not complete yet (the next frame's
/// interval adds its half).
#[derive(Clone, Copy, Debug)]
struct OpenFrame {
    stamp: f64,
    rotation: UnitQuaternion<f64>,
    sample: Option<VelocitySample>,
    weight: f64,
}

/// Accumulates frames between keyframes; [`DopplerIntegrator::take`] at a
/// keyframe returns the translation since the previous one.
#[derive(Clone, Debug)]
pub struct DopplerIntegrator {
    params: IntegrationParams,
    /// Orientation of the interval's first frame (the previous keyframe).
    start: Option<UnitQuaternion<f64>>,
    open: Option<OpenFrame>,
    /// Sum so far, odometry (world) orientation.
    displacement: Vector3<f64>,
    covariance: Matrix3<f64>,
    frames: usize,
    /// A frame of the interval had no usable velocity.
    broken: bool,
}

impl DopplerIntegrator {
    /// An empty integrator.
    pub fn new(params: IntegrationParams) -> DopplerIntegrator {
        DopplerIntegrator {
            params,
            start: None,
            open: None,
            displacement: Vector3::zeros(),
            covariance: Matrix3::zeros(),
            frames: 0,
            broken: false,
        }
    }

    /// Folds a frame with a complete weight into the sums.
    fn close(&mut self, frame: &OpenFrame) {
        match frame.sample {
            Some(s) => {
                let r = frame.rotation.to_rotation_matrix().into_inner();
                let k = self.params.velocity_scale;
                let floor = Matrix3::from_diagonal(&Vector3::from(
                    self.params.sensor_sigma_floor.map(|x| x * x),
                ));
                let cov = self.params.covariance_scale * k * k * s.covariance + floor;
                self.displacement += frame.weight * (r * (k * s.velocity));
                self.covariance += frame.weight * frame.weight * (r * cov * r.transpose());
                self.frames += 1;
            }
            None if frame.weight > 0.0 => self.broken = true,
            None => {}
        }
    }

    /// Adds the next frame: its stamp (s), the odometry orientation
    /// R_odom<-sensor, and its velocity (`None`: no usable estimate; the
    /// intervals next to it then give no factor).
    pub fn add(
        &mut self,
        stamp: f64,
        rotation: UnitQuaternion<f64>,
        sample: Option<VelocitySample>,
    ) -> Result<(), IntegrationError> {
        if let Some(prev) = self.open {
            let dt = stamp - prev.stamp;
            if !(dt > 0.0 && dt.is_finite()) {
                return Err(IntegrationError::StampNotIncreasing {
                    previous: prev.stamp,
                    stamp,
                });
            }
            let done = OpenFrame {
                weight: prev.weight + 0.5 * dt,
                ..prev
            };
            self.close(&done);
            self.open = Some(OpenFrame {
                stamp,
                rotation,
                sample,
                weight: 0.5 * dt,
            });
        } else {
            self.start = Some(rotation);
            self.open = Some(OpenFrame {
                stamp,
                rotation,
                sample,
                weight: 0.0,
            });
        }
        Ok(())
    }

    /// Ends the interval at the last added frame (a keyframe) and starts the
    /// next one there. `None` when fewer than two frames were added since
    /// the previous keyframe, a frame lacked a velocity, or the covariance
    /// is degenerate.
    pub fn take(&mut self) -> Option<IntegratedTranslation> {
        let open = self.open?;
        self.close(&open);
        let start = self.start.replace(open.rotation)?;
        let result = (!self.broken && self.frames >= 2).then(|| {
            let r0 = start.to_rotation_matrix().into_inner();
            let d = r0.transpose() * self.displacement;
            let mut cov = r0.transpose() * self.covariance * r0;
            let length = d.norm();
            if length > 1e-9 {
                let u = d / length;
                let lateral = 0.5 * self.params.heading_sigma * length * length;
                cov += lateral * lateral * (Matrix3::identity() - u * u.transpose());
            }
            cov += self.params.floor_sigma.powi(2) * Matrix3::identity();
            IntegratedTranslation {
                displacement: d,
                covariance: cov,
                frames: self.frames,
            }
        });
        self.open = Some(OpenFrame {
            weight: 0.0,
            ..open
        });
        self.displacement = Vector3::zeros();
        self.covariance = Matrix3::zeros();
        self.frames = 0;
        self.broken = false;
        result
    }
}

impl IntegratedTranslation {
    /// The square-root information `W` with `W^T W = covariance^-1` (the
    /// transposed Cholesky factor of the information); `None` when the
    /// covariance is not positive definite.
    pub fn sqrt_information(&self) -> Option<Matrix3<f64>> {
        let info = self.covariance.try_inverse()?;
        let info = 0.5 * (info + info.transpose());
        Some(info.cholesky()?.l().transpose())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(v: [f64; 3], sigma: f64) -> Option<VelocitySample> {
        Some(
            VelocitySample::new(
                Vector3::new(v[0], v[1], v[2]),
                Matrix3::identity() * sigma * sigma,
            )
            .unwrap(),
        )
    }

    fn no_heading_error() -> IntegrationParams {
        IntegrationParams {
            heading_sigma: 0.0,
            floor_sigma: 0.0,
            ..IntegrationParams::default()
        }
    }

    #[test]
    fn a_constant_velocity_integrates_to_velocity_times_time_in_the_first_frame() {
        let mut it = DopplerIntegrator::new(no_heading_error());
        // The sensor is yawed 90 deg in the odometry frame and flies along
        // its own x at 1 m/s: world +y. Expressed in the first frame: +x.
        let yaw = UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2);
        for k in 0..5 {
            it.add(0.2 * k as f64, yaw, sample([1.0, 0.0, 0.0], 0.1))
                .unwrap();
        }
        let t = it.take().unwrap();
        assert!((t.displacement - Vector3::new(0.8, 0.0, 0.0)).norm() < 1e-12);
        assert_eq!(t.frames, 5);
        // Trapezoid weights 0.1, 0.2, 0.2, 0.2, 0.1: variance 0.01 * 0.14.
        assert!((t.covariance[(0, 0)] - 0.01 * 0.14).abs() < 1e-12);
        // The next interval starts at the keyframe: its half weight is
        // counted there again.
        it.add(1.0, yaw, sample([2.0, 0.0, 0.0], 0.1)).unwrap();
        let t2 = it.take().unwrap();
        assert!((t2.displacement.x - 0.5 * 0.2 * (1.0 + 2.0)).abs() < 1e-12);
    }

    #[test]
    fn the_speed_scale_and_the_sensor_axis_floor_apply_per_frame() {
        // Yawed 90 deg: the sensor's y is the world's -x, its z stays vertical.
        let yaw = UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2);
        let mut it = DopplerIntegrator::new(IntegrationParams {
            velocity_scale: 1.5,
            sensor_sigma_floor: [0.0, 0.0, 0.3],
            ..no_heading_error()
        });
        for k in 0..3 {
            it.add(0.5 * k as f64, yaw, sample([1.0, 0.0, 0.2], 0.1))
                .unwrap();
        }
        let t = it.take().unwrap();
        // 1 s at 1.5 x (1, 0, 0.2) m/s, in the first frame (same yaw).
        assert!((t.displacement - Vector3::new(1.5, 0.0, 0.3)).norm() < 1e-12);
        // Weights 0.25, 0.5, 0.25 (sum of squares 0.375): x and y get the
        // scaled estimator variance, z also the floor's 0.09.
        let scaled = 1.5f64 * 1.5 * 0.01 * 0.375;
        assert!((t.covariance[(0, 0)] - scaled).abs() < 1e-12);
        assert!((t.covariance[(1, 1)] - scaled).abs() < 1e-12);
        assert!((t.covariance[(2, 2)] - (scaled + 0.09 * 0.375)).abs() < 1e-12);
    }

    #[test]
    fn a_turning_sensor_is_integrated_with_each_frames_orientation() {
        let mut it = DopplerIntegrator::new(no_heading_error());
        // Two frames 1 s apart, the second yawed 90 deg: half of the
        // second's body-x velocity lands on the first frame's y.
        it.add(
            0.0,
            UnitQuaternion::identity(),
            sample([1.0, 0.0, 0.0], 0.1),
        )
        .unwrap();
        let yaw = UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2);
        it.add(1.0, yaw, sample([1.0, 0.0, 0.0], 0.1)).unwrap();
        let t = it.take().unwrap();
        assert!((t.displacement - Vector3::new(0.5, 0.5, 0.0)).norm() < 1e-12);
    }

    #[test]
    fn a_missing_velocity_drops_the_interval_and_heading_error_widens_it_sideways() {
        let mut it = DopplerIntegrator::new(IntegrationParams {
            heading_sigma: 0.02,
            floor_sigma: 0.0,
            ..IntegrationParams::default()
        });
        let id = UnitQuaternion::identity();
        it.add(0.0, id, sample([1.0, 0.0, 0.0], 0.05)).unwrap();
        it.add(0.5, id, None).unwrap();
        it.add(1.0, id, sample([1.0, 0.0, 0.0], 0.05)).unwrap();
        assert_eq!(it.take(), None);
        it.add(1.5, id, sample([2.0, 0.0, 0.0], 0.05)).unwrap();
        it.add(2.0, id, sample([2.0, 0.0, 0.0], 0.05)).unwrap();
        let t = it.take().unwrap();
        assert!((t.displacement.x - 1.75).abs() < 1e-12);
        let lateral = 0.5 * 0.02 * 1.75 * 1.75;
        assert!((t.covariance[(1, 1)] - t.covariance[(0, 0)] - lateral * lateral).abs() < 1e-12);
        let w = t.sqrt_information().unwrap();
        assert!((w.transpose() * w * t.covariance - Matrix3::identity()).norm() < 1e-9);
        assert_eq!(
            it.add(1.0, id, None),
            Err(IntegrationError::StampNotIncreasing {
                previous: 2.0,
                stamp: 1.0
            })
        );
    }

    #[test]
    fn bad_samples_are_refused() {
        let v = Vector3::new(1.0, 0.0, 0.0);
        assert_eq!(
            VelocitySample::new(v, Matrix3::identity() * f64::NAN),
            Err(VelocitySampleError::NotFinite)
        );
        assert_eq!(
            VelocitySample::new(v, -Matrix3::identity()),
            Err(VelocitySampleError::NotACovariance)
        );
        let mut skewed = Matrix3::identity();
        skewed[(0, 1)] = 0.5;
        assert_eq!(
            VelocitySample::new(v, skewed),
            Err(VelocitySampleError::NotACovariance)
        );
    }
}
