//! Moving objects: people walking along the route and doors swinging beside
//! it, so that a Doppler ego-motion estimator meets targets that are not
//! static (issue 7).
//!
//! A mover is a set of rectangles ([`Patch`]es) with a rigid motion; at time
//! `t` the movers' patches are appended to the static scene's
//! ([`MovingScene`]), so the radar and the LiDAR see them (they occlude and
//! reflect like any surface), and every patch knows the velocity of its
//! points. The radar gives a scatterer on a mover the range rate
//! `-u . (v_sensor - v_object)` (both in the radar frame).
//!
//! Mover `i` (of `count`, deterministic, no randomness):
//! - `i % 3 != 2`: a **person**, a 0.3 x 0.45 x 1.75 m box (four sides and
//!   the top, drywall-like reflectivity) walking along the rig's route in
//!   the rig's direction at `0.5 + 0.15 i` m/s, starting `2.5 + 1.5 i` m
//!   ahead of the rig's start, `0.45` m left of the route for even `i`,
//!   right for odd `i`. The rig (1.2 m/s after its 2 s ramp) overtakes
//!   them, so they are ahead in view for the first seconds.
//! - `i % 3 == 2`: a **door**, a 0.8 x 2.0 m wooden panel hinged 0.95 m
//!   beside the route (alternating sides) `4 + 2 i` m along it, swinging
//!   from flat along the route to 70 deg into it and back every 3 s,
//!   `theta(t) = 35 deg (1 - cos(2 pi t / 3 s))` (tip speed up to 1 m/s).

use crate::math::{V3, add, cross, scale, sub};
use crate::scene::{Material, Patch, Scene};
use crate::trajectory::Route;
use std::f64::consts::PI;

/// Rigid motion of a patch: a point `p` moves at `linear + angular x (p - origin)`
/// (world frame, m/s).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RigidMotion {
    /// Reference point, world frame.
    pub origin: V3,
    /// Velocity of the reference point, m/s.
    pub linear: V3,
    /// Angular velocity, rad/s.
    pub angular: V3,
}

impl RigidMotion {
    /// Velocity of the point `p`, m/s.
    pub fn velocity_at(&self, p: V3) -> V3 {
        add(self.linear, cross(self.angular, sub(p, self.origin)))
    }
}

/// What a mover is.
#[derive(Clone, Debug, PartialEq)]
enum MoverKind {
    /// A person: arc length at t = 0, speed, lateral offset (left positive).
    Walker {
        start: f64,
        speed: f64,
        lateral: f64,
    },
    /// A door: hinge (floor point), heading of the closed panel, which side
    /// of the route it stands on (+1 left), opening amplitude, period.
    Door {
        hinge: V3,
        heading: f64,
        side: f64,
        amplitude: f64,
        period: f64,
    },
}

/// Person box: depth along the walking direction, width, height, m.
const PERSON: (f64, f64, f64) = (0.3, 0.45, 1.75);
/// Door panel width and height, m.
const DOOR: (f64, f64) = (0.8, 2.0);

/// The moving objects of a sequence.
#[derive(Clone, Debug)]
pub struct Movers {
    route: Route,
    movers: Vec<MoverKind>,
}

/// The static scene with the movers' patches at one instant.
#[derive(Clone, Debug)]
pub struct MovingScene {
    /// Static patches first, then the movers'.
    pub scene: Scene,
    /// Patches of the static scene (the first ones in `scene.patches`).
    pub static_patches: usize,
    /// Motion of each mover patch (index - `static_patches`).
    pub motions: Vec<RigidMotion>,
}

impl MovingScene {
    /// World-frame velocity of point `p` on patch `patch` (zero on static ones).
    pub fn velocity_at(&self, patch: usize, p: V3) -> V3 {
        match patch.checked_sub(self.static_patches) {
            Some(i) => self.motions[i].velocity_at(p),
            None => [0.0; 3],
        }
    }
}

fn box_faces(center: V3, heading: f64, (depth, width, height): (f64, f64, f64)) -> Vec<Patch> {
    let (s, c) = heading.sin_cos();
    let (f, l) = ([c, s, 0.0], [-s, c, 0.0]);
    let (hd, hw) = (depth / 2.0, width / 2.0);
    let up = [0.0, 0.0, height];
    let corner = |a: f64, b: f64| add(center, add(scale(f, a), scale(l, b)));
    let m = Material::Drywall;
    vec![
        Patch::new(corner(hd, -hw), scale(l, width), up, m, false),
        Patch::new(corner(-hd, -hw), scale(l, width), up, m, false),
        Patch::new(corner(-hd, hw), scale(f, depth), up, m, false),
        Patch::new(corner(-hd, -hw), scale(f, depth), up, m, false),
        Patch::new(
            add(corner(-hd, -hw), up),
            scale(f, depth),
            scale(l, width),
            m,
            false,
        ),
    ]
}

impl Movers {
    /// `count` movers along `route` (see the module docs); none for 0.
    pub fn new(route: &Route, count: usize) -> Movers {
        let movers = (0..count)
            .map(|i| {
                let side = if i % 2 == 0 { 1.0 } else { -1.0 };
                if i % 3 == 2 {
                    let s = 4.0 + 2.0 * i as f64;
                    let (p, h) = route.at(s);
                    let n = [-h.sin(), h.cos(), 0.0];
                    MoverKind::Door {
                        hinge: add([p[0], p[1], 0.0], scale(n, 0.95 * side)),
                        heading: h,
                        side,
                        amplitude: 70f64.to_radians(),
                        period: 3.0,
                    }
                } else {
                    MoverKind::Walker {
                        start: 2.5 + 1.5 * i as f64,
                        speed: 0.5 + 0.15 * i as f64,
                        lateral: 0.45 * side,
                    }
                }
            })
            .collect();
        Movers {
            route: route.clone(),
            movers,
        }
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.movers.is_empty()
    }

    /// Number of movers.
    pub fn len(&self) -> usize {
        self.movers.len()
    }

    fn walker_at(&self, start: f64, speed: f64, lateral: f64, t: f64) -> (V3, f64) {
        let (p, h) = self.route.at(start + speed * t);
        let n = [-h.sin(), h.cos(), 0.0];
        (add([p[0], p[1], 0.0], scale(n, lateral)), h)
    }

    /// Patches and motions of every mover at time `t`.
    pub fn patches_at(&self, t: f64) -> Vec<(Patch, RigidMotion)> {
        let mut out = Vec::new();
        for m in &self.movers {
            match *m {
                MoverKind::Walker {
                    start,
                    speed,
                    lateral,
                } => {
                    let (c, h) = self.walker_at(start, speed, lateral, t);
                    let dt = 1e-3;
                    let (c0, h0) = self.walker_at(start, speed, lateral, t - dt);
                    let (c1, h1) = self.walker_at(start, speed, lateral, t + dt);
                    let dh = (h1 - h0 + PI).rem_euclid(2.0 * PI) - PI;
                    let motion = RigidMotion {
                        origin: c,
                        linear: scale(sub(c1, c0), 0.5 / dt),
                        angular: [0.0, 0.0, dh / (2.0 * dt)],
                    };
                    for p in box_faces(c, h, PERSON) {
                        out.push((p, motion));
                    }
                }
                MoverKind::Door {
                    hinge,
                    heading,
                    side,
                    amplitude,
                    period,
                } => {
                    let w = 2.0 * PI / period;
                    let theta = amplitude / 2.0 * (1.0 - (w * t).cos());
                    let theta_rate = amplitude / 2.0 * w * (w * t).sin();
                    // Opening turns the panel from the route direction toward the route.
                    let phi = heading - side * theta;
                    let u = [DOOR.0 * phi.cos(), DOOR.0 * phi.sin(), 0.0];
                    let panel = Patch::new(hinge, u, [0.0, 0.0, DOOR.1], Material::Wood, false);
                    out.push((
                        panel,
                        RigidMotion {
                            origin: hinge,
                            linear: [0.0; 3],
                            angular: [0.0, 0.0, -side * theta_rate],
                        },
                    ));
                }
            }
        }
        out
    }

    /// The static `scene` with the movers at time `t`.
    pub fn scene_at(&self, scene: &Scene, t: f64) -> MovingScene {
        let mut s = scene.clone();
        let static_patches = s.patches.len();
        let mut motions = Vec::new();
        for (p, m) in self.patches_at(t) {
            s.patches.push(p);
            motions.push(m);
        }
        MovingScene {
            scene: s,
            static_patches,
            motions,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::SceneKind;

    fn route() -> Route {
        let s = Scene::generate(SceneKind::Hallway, 1);
        Route::new(&s.route, s.turn_radius)
    }

    #[test]
    fn walkers_move_along_the_route_and_doors_turn_about_their_hinge() {
        let m = Movers::new(&route(), 3);
        assert_eq!(m.len(), 3);
        let a = m.patches_at(1.0);
        assert_eq!(a.len(), 5 + 5 + 1, "two people and a door");
        // A walker's points all move at its walking speed (0.5 m/s, straight leg).
        let (p, motion) = &a[0];
        let v = motion.velocity_at(p.origin);
        let speed = (v[0] * v[0] + v[1] * v[1]).sqrt();
        assert!((speed - 0.5).abs() < 1e-3, "{v:?}");
        // The position advances accordingly.
        let b = m.patches_at(1.2);
        let d = sub(b[0].0.origin, a[0].0.origin);
        assert!(((d[0] * d[0] + d[1] * d[1]).sqrt() - 0.1).abs() < 1e-3);
        // The door's hinge edge stands still, its tip moves.
        let (door, dm) = &a[10];
        assert_eq!(dm.velocity_at(door.origin), [0.0; 3]);
        let tip = dm.velocity_at(add(door.origin, door.u));
        let want = 0.8 * 35f64.to_radians() * (2.0 * PI / 3.0) * (2.0 * PI / 3.0).sin();
        assert!(((tip[0] * tip[0] + tip[1] * tip[1]).sqrt() - want).abs() < 1e-9);
        // Numerically: the tip moves as the panel turns.
        let next = m.patches_at(1.0 + 1e-5);
        let moved = sub(
            add(next[10].0.origin, next[10].0.u),
            add(door.origin, door.u),
        );
        for k in 0..3 {
            assert!(
                (moved[k] / 1e-5 - tip[k]).abs() < 1e-3,
                "{moved:?} vs {tip:?}"
            );
        }
    }

    #[test]
    fn the_radar_gives_a_moving_surface_the_relative_range_rate() {
        use crate::math::{Stream, rng_for};
        use crate::radar::{RadarModel, RadarSim};
        use radarflow_kinds::Pose;
        use radarflow_kinds::coloradar::Calibration;
        // Two walls 4 m ahead: the left one static, the right one (patch 1)
        // coming toward the radar at 1 m/s; the radar moves forward at 0.5 m/s.
        let wall = |y0: f64| {
            Patch::new(
                [4.0, y0, -2.0],
                [0.0, 0.0, 4.0],
                [0.0, 2.0, 0.0],
                Material::Concrete,
                false,
            )
        };
        let scene = Scene {
            kind: SceneKind::Lab,
            seed: 0,
            patches: vec![wall(0.0), wall(-2.0)],
            route: vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]],
            turn_radius: 0.5,
            flight_height: 1.0,
            ceiling: 3.0,
        };
        let radar = RadarSim::new(&Calibration::mmwcas_default(), RadarModel::noiseless()).unwrap();
        let pose = Pose {
            translation: [0.0; 3],
            rotation: [0.0, 0.0, 0.0, 1.0],
        };
        let v_sensor = [0.5, 0.0, 0.0];
        let v_wall = [-1.0, 0.0, 0.0];
        let echoes = radar.echoes_with_motion(
            &scene,
            &pose,
            v_sensor,
            &mut rng_for(0, Stream::Radar, 0),
            &|patch, _| if patch == 1 { v_wall } else { [0.0; 3] },
        );
        let (mut moving, mut still) = (0, 0);
        for e in &echoes {
            let u = e.dir_rx;
            let rel = if u[1] < 0.0 {
                sub(v_sensor, v_wall)
            } else {
                v_sensor
            };
            let want = -crate::math::dot(u, rel);
            for t in &e.taps {
                assert!((t.radial_velocity - want).abs() < 1e-12);
            }
            if u[1] < 0.0 { moving += 1 } else { still += 1 }
        }
        assert!(moving > 100 && still > 100, "{moving} / {still}");
    }

    #[test]
    fn the_lidar_sees_the_people() {
        use crate::simulator::{SimOptions, Simulator};
        let opts = |movers| SimOptions {
            movers,
            ..SimOptions::default()
        };
        let plain = Simulator::new(SceneKind::Hallway, 2, &opts(0)).unwrap();
        let busy = Simulator::new(SceneKind::Hallway, 2, &opts(1)).unwrap();
        // At t = 0.1 s the person is about 2.4 m ahead of the LiDAR, 0.45 m
        // to the left: returns nearer than 3 m within 20 deg of forward.
        let near_ahead = |scan: Vec<[f32; 4]>| {
            scan.iter()
                .filter(|p| {
                    let r = (p[0] * p[0] + p[1] * p[1]).sqrt();
                    p[0] > 0.0 && r < 3.0 && p[1].atan2(p[0]).abs() < 0.35 && p[2].abs() < 0.5
                })
                .count()
        };
        let (a, b) = (
            near_ahead(plain.lidar_scan(0.1, 0)),
            near_ahead(busy.lidar_scan(0.1, 0)),
        );
        assert!(b > a + 50, "without movers {a}, with {b}");
    }

    #[test]
    fn the_moving_scene_appends_mover_patches_after_the_static_ones() {
        let scene = Scene::generate(SceneKind::Hallway, 1);
        let m = Movers::new(&route(), 2);
        let ms = m.scene_at(&scene, 0.5);
        assert_eq!(ms.static_patches, scene.patches.len());
        assert_eq!(ms.scene.patches.len(), scene.patches.len() + 10);
        assert_eq!(ms.velocity_at(0, [1.0, 0.0, 0.0]), [0.0; 3]);
        let v = ms.velocity_at(ms.static_patches, [0.0; 3]);
        assert!(v.iter().any(|&x| x != 0.0));
        assert!(Movers::new(&route(), 0).is_empty());
    }
}
