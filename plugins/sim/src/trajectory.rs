//! Quadrotor-like motion of the sensor rig through a scene, and its IMU.
//!
//! The rig's base frame (x forward, y left, z up) flies the scene's closed
//! route (straight legs joined by circular arcs) at a constant cruise speed
//! (default 1.2 m/s, the speed of the thesis' sequences) after a smooth start
//! from rest, at the scene's flight height. On top: a smooth 6-DoF wiggle
//! (sums of three sinusoids per axis, a few cm and a few degrees) and the
//! tilt a quadrotor needs to accelerate (pitch forward into acceleration,
//! roll into turns). Poses exist at any time, so every sensor is sampled at
//! its own stamps.
//!
//! The IMU (at the base origin, base axes) measures the specific force
//! `R^T (a - g)` with `g = (0, 0, -9.80665)` (so at rest it reads +9.81 on z)
//! and the body angular rate, plus a constant bias per sequence and white
//! noise per sample.

use crate::math::{Rand, Stream, V3, add, norm, rng_for, scale, sub};
use crate::scene::Scene;
use radarflow_kinds::Pose;
use std::f64::consts::TAU;

/// Standard gravity, m/s^2.
pub const GRAVITY: f64 = 9.80665;

#[derive(Clone, Debug)]
enum Piece {
    Line {
        p0: [f64; 2],
        dir: [f64; 2],
        len: f64,
    },
    Arc {
        center: [f64; 2],
        radius: f64,
        h0: f64,
        sweep: f64,
        side: f64,
    },
}

impl Piece {
    fn len(&self) -> f64 {
        match self {
            Piece::Line { len, .. } => *len,
            Piece::Arc { radius, sweep, .. } => radius * sweep.abs(),
        }
    }

    /// Position and heading at distance `s` along the piece.
    fn at(&self, s: f64) -> ([f64; 2], f64) {
        match self {
            Piece::Line { p0, dir, .. } => (
                [p0[0] + dir[0] * s, p0[1] + dir[1] * s],
                dir[1].atan2(dir[0]),
            ),
            Piece::Arc {
                center,
                radius,
                h0,
                sweep,
                side,
            } => {
                let f = s / self.len();
                let h = h0 + sweep * f;
                let nl = [-h.sin(), h.cos()];
                (
                    [
                        center[0] - side * radius * nl[0],
                        center[1] - side * radius * nl[1],
                    ],
                    h,
                )
            }
        }
    }
}

/// A closed route of straight legs joined by circular arcs, by arc length.
#[derive(Clone, Debug)]
pub struct Route {
    pieces: Vec<Piece>,
    starts: Vec<f64>,
    length: f64,
}

impl Route {
    /// The loop through `waypoints` with corners rounded to `radius` (less
    /// where the legs are short).
    pub fn new(waypoints: &[[f64; 2]], radius: f64) -> Route {
        let n = waypoints.len();
        assert!(n >= 3, "a route needs three waypoints");
        let unit = |a: [f64; 2], b: [f64; 2]| {
            let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
            let l = (dx * dx + dy * dy).sqrt();
            ([dx / l, dy / l], l)
        };
        // Tangent points (A: arc start, B: arc end) and arcs per corner.
        let mut corners = Vec::new();
        for i in 0..n {
            let (prev, p, next) = (
                waypoints[(i + n - 1) % n],
                waypoints[i],
                waypoints[(i + 1) % n],
            );
            let (din, lin) = unit(prev, p);
            let (dout, lout) = unit(p, next);
            let turn =
                (din[0] * dout[1] - din[1] * dout[0]).atan2(din[0] * dout[0] + din[1] * dout[1]);
            let half = (turn.abs() / 2.0).tan();
            let r = if half < 1e-9 {
                0.0
            } else {
                radius.min(0.45 * lin.min(lout) / half)
            };
            let tl = r * half;
            let a = [p[0] - din[0] * tl, p[1] - din[1] * tl];
            let b = [p[0] + dout[0] * tl, p[1] + dout[1] * tl];
            let side = turn.signum();
            let center = [a[0] - din[1] * r * side, a[1] + din[0] * r * side];
            corners.push((a, b, r, din[1].atan2(din[0]), turn, side, center));
        }
        let mut pieces = Vec::new();
        for i in 0..n {
            let b_prev = corners[(i + n - 1) % n].1;
            let (a, _, r, h0, turn, side, center) = corners[i];
            let (dir, len) = unit(b_prev, a);
            pieces.push(Piece::Line {
                p0: b_prev,
                dir,
                len,
            });
            if r > 0.0 {
                pieces.push(Piece::Arc {
                    center,
                    radius: r,
                    h0,
                    sweep: turn,
                    side,
                });
            }
        }
        let mut starts = Vec::new();
        let mut length = 0.0;
        for p in &pieces {
            starts.push(length);
            length += p.len();
        }
        Route {
            pieces,
            starts,
            length,
        }
    }

    /// Length of one loop, m.
    pub fn length(&self) -> f64 {
        self.length
    }

    /// Position (x, y) and heading (rad) at arc length `s` (wraps around).
    pub fn at(&self, s: f64) -> ([f64; 2], f64) {
        let s = s.rem_euclid(self.length);
        let i = self.starts.partition_point(|&x| x <= s).saturating_sub(1);
        self.pieces[i].at(s - self.starts[i])
    }
}

/// How the rig moves.
#[derive(Clone, Debug, PartialEq)]
pub struct TrajectoryParams {
    /// Cruise speed along the route, m/s (default 1.2).
    pub speed: f64,
    /// Time to reach cruise speed from rest, s (default 2).
    pub ramp_time: f64,
    /// Peak lateral and vertical wiggle, m (default 0.04).
    pub wiggle_position: f64,
    /// Peak roll, pitch and yaw wiggle, degrees (default 3).
    pub wiggle_angle_deg: f64,
    /// Tilt into acceleration like a quadrotor (default true).
    pub tilt: bool,
}

impl Default for TrajectoryParams {
    fn default() -> Self {
        TrajectoryParams {
            speed: 1.2,
            ramp_time: 2.0,
            wiggle_position: 0.04,
            wiggle_angle_deg: 3.0,
            tilt: true,
        }
    }
}

impl TrajectoryParams {
    /// Standing still, level, without wiggle (for tests).
    pub fn at_rest() -> Self {
        TrajectoryParams {
            speed: 0.0,
            wiggle_position: 0.0,
            wiggle_angle_deg: 0.0,
            ..TrajectoryParams::default()
        }
    }
}

/// IMU noise: a bias per sequence and white noise per sample.
#[derive(Clone, Debug, PartialEq)]
pub struct ImuModel {
    /// Accelerometer white noise per sample, m/s^2 (default 0.02).
    pub accel_noise: f64,
    /// Gyro white noise per sample, rad/s (default 0.0017).
    pub gyro_noise: f64,
    /// Spread of the accelerometer bias, m/s^2 (default 0.03).
    pub accel_bias: f64,
    /// Spread of the gyro bias, rad/s (default 0.002).
    pub gyro_bias: f64,
}

impl Default for ImuModel {
    fn default() -> Self {
        ImuModel {
            accel_noise: 0.02,
            gyro_noise: 0.0017,
            accel_bias: 0.03,
            gyro_bias: 0.002,
        }
    }
}

impl ImuModel {
    /// No noise, no bias.
    pub fn ideal() -> Self {
        ImuModel {
            accel_noise: 0.0,
            gyro_noise: 0.0,
            accel_bias: 0.0,
            gyro_bias: 0.0,
        }
    }
}

type Wiggle = [(f64, f64, f64); 3];

fn wiggle(r: &mut Rand, amp: f64) -> Wiggle {
    std::array::from_fn(|i| {
        let a = amp * [0.5, 0.3, 0.2][i];
        (a, r.range(0.1, 1.2), r.range(0.0, TAU))
    })
}

fn eval(w: &Wiggle, t: f64) -> f64 {
    w.iter().map(|(a, f, p)| a * (TAU * f * t + p).sin()).sum()
}

/// The rig's motion through one scene.
#[derive(Clone, Debug)]
pub struct Trajectory {
    route: Route,
    params: TrajectoryParams,
    height: f64,
    /// lateral, vertical, roll, pitch, yaw
    wiggles: [Wiggle; 5],
    seed: u64,
    imu_bias: ([f64; 3], [f64; 3]),
    imu: ImuModel,
}

fn rot(axis: [f64; 3], angle: f64) -> Pose {
    Pose::from_axis_angle([0.0; 3], axis, angle)
}

impl Trajectory {
    /// The default motion through `scene` for `seed`.
    pub fn new(scene: &Scene, seed: u64) -> Trajectory {
        Self::with(
            scene,
            seed,
            TrajectoryParams::default(),
            ImuModel::default(),
        )
    }

    /// Motion and IMU with explicit parameters.
    pub fn with(scene: &Scene, seed: u64, params: TrajectoryParams, imu: ImuModel) -> Trajectory {
        let mut r = rng_for(seed, Stream::Trajectory, 0);
        let (p, a) = (params.wiggle_position, params.wiggle_angle_deg.to_radians());
        let wiggles = [
            wiggle(&mut r, p),
            wiggle(&mut r, p),
            wiggle(&mut r, a),
            wiggle(&mut r, a),
            wiggle(&mut r, a),
        ];
        let mut b = rng_for(seed, Stream::ImuBias, 0);
        let mut v3 = |s: f64| [b.normal() * s, b.normal() * s, b.normal() * s];
        let imu_bias = (v3(imu.accel_bias), v3(imu.gyro_bias));
        Trajectory {
            route: Route::new(&scene.route, scene.turn_radius),
            params,
            height: scene.flight_height,
            wiggles,
            seed,
            imu_bias,
            imu,
        }
    }

    /// The route flown.
    pub fn route(&self) -> &Route {
        &self.route
    }

    /// Distance flown along the route by time `t`.
    pub fn arc_length(&self, t: f64) -> f64 {
        let (v, tr) = (self.params.speed, self.params.ramp_time);
        let t = t.max(0.0);
        if tr <= 0.0 {
            return v * t;
        }
        if t < tr {
            let x = t / tr;
            v * tr * (x * x * x - x * x * x * x / 2.0)
        } else {
            v * tr / 2.0 + v * (t - tr)
        }
    }

    /// Base position in the world at `t`.
    pub fn position(&self, t: f64) -> V3 {
        let (p, h) = self.route.at(self.arc_length(t));
        let lat = eval(&self.wiggles[0], t);
        let up = eval(&self.wiggles[1], t);
        [p[0] - h.sin() * lat, p[1] + h.cos() * lat, self.height + up]
    }

    /// Base velocity in the world at `t`, m/s.
    pub fn velocity(&self, t: f64) -> V3 {
        let h = 1e-4;
        scale(sub(self.position(t + h), self.position(t - h)), 0.5 / h)
    }

    /// Base acceleration in the world at `t`, m/s^2.
    pub fn acceleration(&self, t: f64) -> V3 {
        let h = 2e-3;
        let (a, b, c) = (self.position(t - h), self.position(t), self.position(t + h));
        scale(add(sub(a, scale(b, 2.0)), c), 1.0 / (h * h))
    }

    /// Heading of the route at `t`.
    fn heading(&self, t: f64) -> f64 {
        self.route.at(self.arc_length(t)).1
    }

    /// T_world<-base at `t`.
    pub fn pose(&self, t: f64) -> Pose {
        let yaw = self.heading(t) + eval(&self.wiggles[4], t);
        let (mut roll, mut pitch) = (eval(&self.wiggles[2], t), eval(&self.wiggles[3], t));
        if self.params.tilt && self.params.speed > 0.0 {
            // Tilt from the acceleration smoothed over +-0.3 s, in the heading frame.
            let tau = 0.3;
            let a = scale(
                sub(self.velocity(t + tau), self.velocity(t - tau)),
                0.5 / tau,
            );
            let h = self.heading(t);
            let fwd = a[0] * h.cos() + a[1] * h.sin();
            let left = -a[0] * h.sin() + a[1] * h.cos();
            pitch += (fwd / GRAVITY).atan();
            roll -= (left / GRAVITY).atan();
        }
        let q = rot([0.0, 0.0, 1.0], yaw)
            .compose(&rot([0.0, 1.0, 0.0], pitch))
            .compose(&rot([1.0, 0.0, 0.0], roll));
        Pose {
            translation: self.position(t),
            rotation: q.rotation,
        }
    }

    /// Body-frame angular velocity at `t`, rad/s.
    pub fn angular_velocity(&self, t: f64) -> V3 {
        let h = 1e-3;
        let rel = self
            .pose(t - h)
            .inverse()
            .compose(&self.pose(t + h))
            .rotation;
        let s = if rel[3] < 0.0 { -1.0 } else { 1.0 };
        let v = [rel[0] * s, rel[1] * s, rel[2] * s];
        let sin_half = norm(v);
        if sin_half < 1e-15 {
            return [0.0; 3];
        }
        let angle = 2.0 * sin_half.atan2(rel[3] * s);
        scale(v, angle / sin_half / (2.0 * h))
    }

    /// Noise-free IMU reading at `t`: (specific force m/s^2, angular rate
    /// rad/s), both in the base frame.
    pub fn imu_ideal(&self, t: f64) -> (V3, V3) {
        let pose = self.pose(t);
        let a = self.acceleration(t);
        let f_world = [a[0], a[1], a[2] + GRAVITY];
        let f_body = pose.inverse().rotate(f_world);
        (f_body, self.angular_velocity(t))
    }

    /// IMU sample number `index` at `t`: the ideal reading plus the
    /// sequence's biases and this sample's white noise.
    pub fn imu(&self, t: f64, index: u64) -> (V3, V3) {
        let (f, w) = self.imu_ideal(t);
        let mut r = rng_for(self.seed, Stream::Imu, index);
        let (ba, bg) = self.imu_bias;
        let (na, ng) = (self.imu.accel_noise, self.imu.gyro_noise);
        let f = std::array::from_fn(|i| f[i] + ba[i] + na * r.normal());
        let w = std::array::from_fn(|i| w[i] + bg[i] + ng * r.normal());
        (f, w)
    }
}

/// Yaw (rad) of a rotation quaternion, for tests and plots.
pub fn yaw_of(q: [f64; 4]) -> f64 {
    let [x, y, z, w] = q;
    (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::SceneKind;
    use std::f64::consts::PI;

    #[test]
    fn cruises_at_about_1_2_m_s_through_free_space() {
        for kind in SceneKind::ALL {
            let scene = Scene::generate(kind, 3);
            let tr = Trajectory::new(&scene, 3);
            let mut speeds = Vec::new();
            for k in 0..1200 {
                let t = k as f64 * 0.1;
                let p = tr.position(t);
                let c = scene.clearance(p);
                assert!(
                    c > 0.25,
                    "{kind}: t = {t}: {p:?} is {c:.2} m from a surface"
                );
                assert!(p[2] > 0.5 && p[2] < scene.ceiling - 0.5);
                if t > 3.0 {
                    speeds.push(norm(tr.velocity(t)));
                }
            }
            let mean = speeds.iter().sum::<f64>() / speeds.len() as f64;
            assert!((mean - 1.2).abs() < 0.05, "{kind}: mean speed {mean}");
            assert!(speeds.iter().all(|&v| v > 1.0 && v < 1.45), "{kind}");
        }
    }

    #[test]
    fn wiggles_by_centimetres_and_degrees() {
        let scene = Scene::generate(SceneKind::Hallway, 1);
        let tr = Trajectory::new(&scene, 1);
        let flat = Trajectory::with(
            &scene,
            1,
            TrajectoryParams {
                wiggle_position: 0.0,
                wiggle_angle_deg: 0.0,
                ..Default::default()
            },
            ImuModel::ideal(),
        );
        let mut max_d: f64 = 0.0;
        let mut max_a: f64 = 0.0;
        for k in 0..600 {
            let t = k as f64 * 0.1;
            max_d = max_d.max(norm(sub(tr.position(t), flat.position(t))));
            let rel = flat.pose(t).inverse().compose(&tr.pose(t)).rotation;
            max_a = max_a.max(2.0 * rel[3].abs().min(1.0).acos());
        }
        assert!(max_d > 0.01 && max_d < 0.08, "{max_d}");
        assert!(
            max_a.to_degrees() > 1.0 && max_a.to_degrees() < 8.0,
            "{}",
            max_a.to_degrees()
        );
    }

    #[test]
    fn imu_at_rest_measures_plus_g_on_z() {
        let scene = Scene::generate(SceneKind::Lab, 2);
        let tr = Trajectory::with(&scene, 2, TrajectoryParams::at_rest(), ImuModel::ideal());
        let (f, w) = tr.imu_ideal(5.0);
        assert!(
            (f[2] - GRAVITY).abs() < 1e-6 && f[0].abs() < 1e-6 && f[1].abs() < 1e-6,
            "{f:?}"
        );
        assert!(norm(w) < 1e-9);
        // With noise: the mean over many samples is still +g on z.
        let noisy = Trajectory::with(&scene, 2, TrajectoryParams::at_rest(), ImuModel::default());
        let n = 2000;
        let mean_z = (0..n)
            .map(|i| noisy.imu(i as f64 * 0.01, i).0[2])
            .sum::<f64>()
            / n as f64;
        assert!((mean_z - GRAVITY).abs() < 0.15, "{mean_z}");
    }

    #[test]
    fn imu_matches_the_motion() {
        // Specific force integrates back to the velocity change (gravity removed).
        let scene = Scene::generate(SceneKind::Office, 5);
        let tr = Trajectory::with(&scene, 5, TrajectoryParams::default(), ImuModel::ideal());
        let (t0, t1, dt) = (10.0, 14.0, 0.005);
        let mut v = tr.velocity(t0);
        let mut t = t0;
        while t < t1 - 1e-9 {
            let tm = t + dt / 2.0;
            let (f, _) = tr.imu_ideal(tm);
            let fw = tr.pose(tm).rotate(f);
            v = add(v, scale([fw[0], fw[1], fw[2] - GRAVITY], dt));
            t += dt;
        }
        let err = norm(sub(v, tr.velocity(t1)));
        assert!(err < 0.02, "{err}");
        // Gyro yaw rate integrates to the heading change.
        let mut yaw = 0.0;
        let mut t = t0;
        while t < t1 - 1e-9 {
            let tm = t + dt / 2.0;
            let w = tr.pose(tm).rotate(tr.imu_ideal(tm).1);
            yaw += w[2] * dt;
            t += dt;
        }
        let d = (yaw_of(tr.pose(t1).rotation) - yaw_of(tr.pose(t0).rotation) - yaw + PI)
            .rem_euclid(TAU)
            - PI;
        assert!(d.abs() < 0.01, "{d}");
    }
}
