//! One simulated sequence: scene, rig, trajectory and sensors, sampled at
//! the sensors' own stamps. Shared by the file writer ([`crate::writer`])
//! and the `sim` plugin ([`crate::plugin`]), so both give the same frames.
//!
//! Clocks: radar frame k at `t = 0.1 + 0.2 k` s (5 Hz), LiDAR scan j at
//! `0.05 + 0.1 j` (10 Hz), ground truth and IMU sample i at `0.01 i` (100 Hz),
//! all offset by [`EPOCH_NS`] (a plausible Unix time) in the stamps.
//!
//! Rig: the ColoRadar calibration of `Calibration::mmwcas_default()` with the
//! sensors mounted as on a small quadrotor: the cascade 8 cm ahead of and 5
//! cm below the base origin, facing forward; the LiDAR 10 cm above it, turned
//! by 2 deg in yaw (so the LiDAR-to-radar transform is not trivial).

use crate::lidar::LidarModel;
use crate::math::{Stream, V3, rng_for, scale, sub};
use crate::movers::Movers;
use crate::radar::{RadarModel, RadarSim};
use crate::scene::{Scene, SceneKind};
use crate::trajectory::{ImuModel, Trajectory, TrajectoryParams};
use radarflow_kinds::Pose;
use radarflow_kinds::coloradar::Calibration;
use std::ops::Range;

/// Stamp of simulated time 0, ns (2020-09-13).
pub const EPOCH_NS: u64 = 1_600_000_000_000_000_000;
/// Radar frame period, s.
pub const RADAR_PERIOD: f64 = 0.2;
/// LiDAR scan period, s.
pub const LIDAR_PERIOD: f64 = 0.1;
/// Ground-truth and IMU period, s.
pub const IMU_PERIOD: f64 = 0.01;

/// Everything that can be tuned.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SimOptions {
    /// Radar model.
    pub radar: RadarModel,
    /// LiDAR model.
    pub lidar: LidarModel,
    /// Motion.
    pub trajectory: TrajectoryParams,
    /// IMU noise.
    pub imu: ImuModel,
    /// Worker threads (0: all cores).
    pub threads: usize,
    /// Moving objects (people, doors; default 0), see [`crate::movers`].
    pub movers: usize,
}

/// The calibration of the simulated rig (see the module docs).
pub fn rig_calibration() -> Calibration {
    let mut c = Calibration::mmwcas_default();
    c.base_to_cascade = Pose {
        translation: [0.08, 0.0, -0.05],
        rotation: [0.0, 0.0, 0.0, 1.0],
    };
    c.base_to_lidar = Pose::from_axis_angle([0.0, 0.0, 0.10], [0.0, 0.0, 1.0], 2f64.to_radians());
    c
}

/// Nanosecond stamp of simulated time `t` (s).
pub fn stamp_ns(t: f64) -> u64 {
    EPOCH_NS + (t * 1e9).round() as u64
}

/// One sequence's world and sensors.
pub struct Simulator {
    /// Scene kind.
    pub kind: SceneKind,
    /// Seed of scene, motion and noise.
    pub seed: u64,
    /// The scene.
    pub scene: Scene,
    /// The rig's motion.
    pub trajectory: Trajectory,
    /// Rig calibration (what `calib/` holds).
    pub calib: Calibration,
    /// The radar.
    pub radar: RadarSim,
    /// The LiDAR.
    pub lidar: LidarModel,
    /// Moving objects (none by default).
    pub movers: Movers,
}

impl Simulator {
    /// Builds scene `kind` from `seed` with `options`.
    pub fn new(kind: SceneKind, seed: u64, options: &SimOptions) -> Result<Simulator, String> {
        let scene = Scene::generate(kind, seed);
        let trajectory = Trajectory::with(
            &scene,
            seed,
            options.trajectory.clone(),
            options.imu.clone(),
        );
        let calib = rig_calibration();
        let radar = RadarSim::new(&calib, options.radar.clone())?;
        let movers = Movers::new(trajectory.route(), options.movers);
        Ok(Simulator {
            kind,
            seed,
            scene,
            trajectory,
            calib,
            radar,
            lidar: options.lidar.clone(),
            movers,
        })
    }

    /// Sequence folder name, `<scene>_seed<S>`.
    pub fn sequence_name(&self) -> String {
        format!("{}_seed{}", self.kind, self.seed)
    }

    /// Time of radar frame `k`, s.
    pub fn radar_time(k: u64) -> f64 {
        0.1 + RADAR_PERIOD * k as f64
    }

    /// Time of LiDAR scan `j`, s.
    pub fn lidar_time(j: u64) -> f64 {
        0.05 + LIDAR_PERIOD * j as f64
    }

    /// T_world<-cascade at `t`.
    pub fn cascade_pose(&self, t: f64) -> Pose {
        self.trajectory.pose(t).compose(&self.calib.base_to_cascade)
    }

    /// T_world<-lidar at `t`.
    pub fn lidar_pose(&self, t: f64) -> Pose {
        self.trajectory.pose(t).compose(&self.calib.base_to_lidar)
    }

    /// T_cascade<-lidar.
    pub fn cascade_from_lidar(&self) -> Pose {
        self.calib
            .base_to_cascade
            .inverse()
            .compose(&self.calib.base_to_lidar)
    }

    /// Ground-truth velocity of the cascade's origin in the cascade frame at
    /// `t`, m/s (lever arm included): what Doppler ego-motion estimation
    /// should recover.
    pub fn cascade_velocity(&self, t: f64) -> V3 {
        let h = 1e-4;
        let p = |t: f64| self.cascade_pose(t).translation;
        let v_world = scale(sub(p(t + h), p(t - h)), 0.5 / h);
        self.cascade_pose(t).inverse().rotate(v_world)
    }

    /// Radar frame `k` (elevation bins `elev`) into `out`
    /// (`[elev.len()][128][128][2]`).
    pub fn radar_frame(&self, k: u64, elev: Range<usize>, threads: usize, out: &mut [f32]) {
        let t = Self::radar_time(k);
        let pose = self.cascade_pose(t);
        let v = self.cascade_velocity(t);
        if self.movers.is_empty() {
            self.radar
                .frame(&self.scene, &pose, v, self.seed, k, elev, threads, out);
        } else {
            let ms = self.movers.scene_at(&self.scene, t);
            self.radar.frame_with_motion(
                &ms.scene,
                &pose,
                v,
                self.seed,
                k,
                elev,
                threads,
                out,
                &|patch, p| ms.velocity_at(patch, p),
            );
        }
    }

    /// LiDAR scan at time `t` in the LiDAR frame; `index` picks the noise
    /// stream.
    pub fn lidar_scan(&self, t: f64, index: u64) -> Vec<[f32; 4]> {
        let mut rng = rng_for(self.seed, Stream::Lidar, index);
        if self.movers.is_empty() {
            self.lidar.scan(&self.scene, &self.lidar_pose(t), &mut rng)
        } else {
            let ms = self.movers.scene_at(&self.scene, t);
            self.lidar.scan(&ms.scene, &self.lidar_pose(t), &mut rng)
        }
    }

    /// IMU sample `i` (at `i * IMU_PERIOD`): specific force and angular rate
    /// in the base frame.
    pub fn imu_sample(&self, i: u64) -> (V3, V3) {
        self.trajectory.imu(i as f64 * IMU_PERIOD, i)
    }
}
