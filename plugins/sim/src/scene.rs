//! Procedural indoor scenes: planar patches with materials, and ray casting.
//!
//! World frame: x along the main axis of the scene, y left, z up, floor at
//! z = 0. A scene is a list of rectangles ([`Patch`]), each with a
//! [`Material`] that sets how it reflects 77 GHz radar and 865 nm LiDAR light,
//! and a closed `route` (waypoints in the floor plane) that the sensor rig
//! follows through free space (see [`crate::trajectory`]).
//!
//! - `hallway`: a long concrete corridor (28-40 m x 2.0-2.6 m) between two
//!   lobbies where the rig turns, recessed doors (some open onto small
//!   rooms), side openings into side corridors, pillars and metal cabinets
//!   on the walls.
//! - `lab`: one room (10-14 m x 7-10 m) with tables on metal legs in the
//!   middle, metal shelves along the walls, pillars, a door and glass windows.
//! - `office`: a drywall corridor with rooms on both sides, some behind glass
//!   partitions with metal mullions, others behind doors (open or closed),
//!   desks and cabinets in the rooms, lobbies at both ends.

use crate::math::{Rand, Stream, V3, add, cross, dot, norm, normalize, rng_for, scale, sub};
use std::fmt;
use std::str::FromStr;

/// Which procedural scene to build.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum SceneKind {
    /// Long corridor with doors, side openings and pillars.
    Hallway,
    /// A room with tables, shelves and pillars.
    Lab,
    /// Rooms along a corridor, glass partitions.
    Office,
}

impl SceneKind {
    /// Every kind, in the order of the CLI's choices.
    pub const ALL: [SceneKind; 3] = [SceneKind::Hallway, SceneKind::Lab, SceneKind::Office];

    /// The name used on the command line and in sequence folder names.
    pub fn name(self) -> &'static str {
        match self {
            SceneKind::Hallway => "hallway",
            SceneKind::Lab => "lab",
            SceneKind::Office => "office",
        }
    }
}

impl fmt::Display for SceneKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for SceneKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        SceneKind::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| format!("unknown scene `{s}` (expected hallway, lab or office)"))
    }
}

/// Surface materials.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Material {
    /// Structural walls, pillars, floors.
    Concrete,
    /// Partition walls, ceilings.
    Drywall,
    /// Shelves, cabinets, fire doors, table legs, mullions.
    Metal,
    /// Windows and partitions: mostly transmits.
    Glass,
    /// Doors, table tops, desks.
    Wood,
}

/// How a material reflects radar and LiDAR.
///
/// Radar backscatter per unit area at incidence angle theta (from the
/// surface normal) is `diffuse * cos^2(theta)` (a Lambertian lobe) plus a
/// specular lobe from the Kirchhoff geometric-optics model of a rough
/// surface, `fresnel^2 * exp(-tan^2(theta) / (2 s^2)) / (2 s^2 cos^4(theta))`
/// with `s = roughness` (rms slope): strong near normal incidence, negligible
/// at grazing angles.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MaterialProps {
    /// Diffuse backscatter coefficient at normal incidence.
    pub diffuse: f64,
    /// Fresnel amplitude reflection coefficient at 77 GHz (also the loss of a
    /// mirror bounce in multipath).
    pub fresnel: f64,
    /// RMS surface slope, radians: the width of the specular lobe.
    pub roughness: f64,
    /// One-way power transmission at 77 GHz (0: opaque).
    pub transmission: f64,
    /// LiDAR reflectivity, 0..1.
    pub lidar_reflectivity: f64,
    /// Whether LiDAR light passes through (glass).
    pub lidar_transparent: bool,
}

impl Material {
    /// The material's documented properties.
    pub fn props(self) -> MaterialProps {
        let p = |diffuse, fresnel, roughness, transmission, lidar, transparent| MaterialProps {
            diffuse,
            fresnel,
            roughness,
            transmission,
            lidar_reflectivity: lidar,
            lidar_transparent: transparent,
        };
        match self {
            Material::Concrete => p(0.10, 0.45, 0.12, 0.0, 0.35, false),
            Material::Drywall => p(0.05, 0.35, 0.08, 0.0, 0.70, false),
            Material::Metal => p(0.20, 0.98, 0.05, 0.0, 0.50, false),
            Material::Glass => p(0.005, 0.30, 0.02, 0.70, 0.05, true),
            Material::Wood => p(0.06, 0.30, 0.10, 0.0, 0.45, false),
        }
    }

    /// Radar backscatter coefficient (per unit area) at an incidence angle
    /// whose cosine is `cos_inc` (see [`MaterialProps`]).
    pub fn backscatter(self, cos_inc: f64) -> f64 {
        let m = self.props();
        let c = cos_inc.abs().clamp(1e-6, 1.0);
        let c2 = c * c;
        let tan2 = (1.0 - c2) / c2;
        let s2 = m.roughness * m.roughness;
        let spec = m.fresnel * m.fresnel * (-tan2 / (2.0 * s2)).exp() / (2.0 * s2 * c2 * c2);
        m.diffuse * c2 + spec
    }
}

/// A rectangle `origin + a u + b v`, a, b in [0, 1], with a material.
#[derive(Clone, Debug, PartialEq)]
pub struct Patch {
    /// One corner.
    pub origin: V3,
    /// First edge.
    pub u: V3,
    /// Second edge (perpendicular to `u`).
    pub v: V3,
    /// Unit normal `u x v`.
    pub normal: V3,
    /// What it is made of.
    pub material: Material,
    /// Whether it is large and flat enough to act as a multipath mirror.
    pub mirror: bool,
    d: f64,
    uu_inv: f64,
    vv_inv: f64,
}

impl Patch {
    /// A rectangle from a corner and two perpendicular edges.
    pub fn new(origin: V3, u: V3, v: V3, material: Material, mirror: bool) -> Patch {
        let normal = normalize(cross(u, v));
        Patch {
            origin,
            u,
            v,
            normal,
            material,
            mirror,
            d: dot(normal, origin),
            uu_inv: 1.0 / dot(u, u),
            vv_inv: 1.0 / dot(v, v),
        }
    }

    /// Area, m^2.
    pub fn area(&self) -> f64 {
        norm(cross(self.u, self.v))
    }

    /// Signed distance of `p` from the patch's plane (positive on the side
    /// of `normal`).
    pub fn plane_distance(&self, p: V3) -> f64 {
        dot(self.normal, p) - self.d
    }

    /// Whether `p` (on or near the plane) projects inside the rectangle.
    pub fn contains(&self, p: V3) -> bool {
        let q = sub(p, self.origin);
        let a = dot(q, self.u) * self.uu_inv;
        let b = dot(q, self.v) * self.vv_inv;
        (0.0..=1.0).contains(&a) && (0.0..=1.0).contains(&b)
    }

    /// Ray parameter of the hit of `o + t dir` in (1e-6, t_max), if any.
    #[inline]
    pub fn intersect(&self, o: V3, dir: V3, t_max: f64) -> Option<f64> {
        let den = dot(self.normal, dir);
        if den.abs() < 1e-12 {
            return None;
        }
        let t = (self.d - dot(self.normal, o)) / den;
        if t <= 1e-6 || t >= t_max {
            return None;
        }
        let q = sub(add(o, scale(dir, t)), self.origin);
        let a = dot(q, self.u) * self.uu_inv;
        if !(0.0..=1.0).contains(&a) {
            return None;
        }
        let b = dot(q, self.v) * self.vv_inv;
        (0.0..=1.0).contains(&b).then_some(t)
    }

    /// Distance from `p` to the rectangle.
    pub fn distance(&self, p: V3) -> f64 {
        let q = sub(p, self.origin);
        let a = (dot(q, self.u) * self.uu_inv).clamp(0.0, 1.0);
        let b = (dot(q, self.v) * self.vv_inv).clamp(0.0, 1.0);
        let c = add(self.origin, add(scale(self.u, a), scale(self.v, b)));
        norm(sub(p, c))
    }
}

/// The first surface a ray meets.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Distance along the (unit) ray.
    pub t: f64,
    /// Hit point, world frame.
    pub point: V3,
    /// Unit normal of the surface, facing the ray's origin.
    pub normal: V3,
    /// Index into [`Scene::patches`].
    pub patch: usize,
}

/// A procedural indoor scene.
#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    /// What was generated.
    pub kind: SceneKind,
    /// From which seed.
    pub seed: u64,
    /// Every surface, floor and ceiling included.
    pub patches: Vec<Patch>,
    /// Closed loop of waypoints (x, y) through free space; the rig flies it
    /// with rounded corners of `turn_radius`.
    pub route: Vec<[f64; 2]>,
    /// Corner radius of the route, m.
    pub turn_radius: f64,
    /// Flight height of the rig's base above the floor, m.
    pub flight_height: f64,
    /// Ceiling height, m.
    pub ceiling: f64,
}

/// Patch list under construction.
struct Builder {
    patches: Vec<Patch>,
    h: f64,
}

/// An opening in a wall: along-wall span [a, b], from `bottom` to `top`.
#[derive(Clone, Copy)]
struct Opening {
    a: f64,
    b: f64,
    bottom: f64,
    top: f64,
}

impl Builder {
    fn rect(&mut self, origin: V3, u: V3, v: V3, m: Material, mirror: bool) {
        if norm(u) > 1e-6 && norm(v) > 1e-6 {
            self.patches.push(Patch::new(origin, u, v, m, mirror));
        }
    }

    /// A full-height wall from `p0` to `p1` (floor points) with openings at
    /// along-wall distances from `p0`.
    fn wall(&mut self, p0: [f64; 2], p1: [f64; 2], m: Material, openings: &[Opening]) {
        let (dx, dy) = (p1[0] - p0[0], p1[1] - p0[1]);
        let len = (dx * dx + dy * dy).sqrt();
        let dir = [dx / len, dy / len, 0.0];
        let at = |s: f64, z: f64| [p0[0] + dir[0] * s, p0[1] + dir[1] * s, z];
        let mut ops: Vec<Opening> = openings.to_vec();
        ops.sort_by(|x, y| x.a.total_cmp(&y.a));
        let mut s = 0.0;
        let h = self.h;
        for o in ops.iter().chain(std::iter::once(&Opening {
            a: len,
            b: len,
            bottom: 0.0,
            top: h,
        })) {
            let (a, b) = (o.a.clamp(s, len), o.b.clamp(s, len));
            if a > s {
                let w = a - s;
                self.rect(at(s, 0.0), scale(dir, w), [0.0, 0.0, h], m, w >= 3.0);
            }
            if b > a {
                if o.bottom > 0.0 {
                    self.rect(
                        at(a, 0.0),
                        scale(dir, b - a),
                        [0.0, 0.0, o.bottom],
                        m,
                        false,
                    );
                }
                if o.top < h {
                    self.rect(
                        at(a, o.top),
                        scale(dir, b - a),
                        [0.0, 0.0, h - o.top],
                        m,
                        false,
                    );
                }
            }
            s = s.max(b);
        }
    }

    /// An axis-aligned box; `bottom`: also its underside.
    fn cuboid(&mut self, lo: V3, hi: V3, m: Material, bottom: bool) {
        let [dx, dy, dz] = sub(hi, lo);
        let (x, y, z) = ([dx, 0.0, 0.0], [0.0, dy, 0.0], [0.0, 0.0, dz]);
        self.rect(lo, x, z, m, false); // y = lo
        self.rect([lo[0], hi[1], lo[2]], z, x, m, false); // y = hi
        self.rect(lo, z, y, m, false); // x = lo
        self.rect([hi[0], lo[1], lo[2]], y, z, m, false); // x = hi
        self.rect([lo[0], lo[1], hi[2]], x, y, m, false); // top
        if bottom {
            self.rect(lo, y, x, m, false);
        }
    }

    /// A table: a wooden top on four metal legs.
    fn table(&mut self, lo: [f64; 2], hi: [f64; 2], height: f64) {
        let t = 0.04;
        self.cuboid(
            [lo[0], lo[1], height - t],
            [hi[0], hi[1], height],
            Material::Wood,
            true,
        );
        let l = 0.05;
        for (x, y) in [
            (lo[0], lo[1]),
            (hi[0] - l, lo[1]),
            (lo[0], hi[1] - l),
            (hi[0] - l, hi[1] - l),
        ] {
            let lo3 = [x, y, 0.0];
            let hi3 = [x + l, y + l, height - t];
            let [dx, dy, dz] = sub(hi3, lo3);
            let (ex, ey, ez) = ([dx, 0.0, 0.0], [0.0, dy, 0.0], [0.0, 0.0, dz]);
            self.rect(lo3, ex, ez, Material::Metal, false);
            self.rect([lo3[0], hi3[1], 0.0], ez, ex, Material::Metal, false);
            self.rect(lo3, ez, ey, Material::Metal, false);
            self.rect([hi3[0], lo3[1], 0.0], ey, ez, Material::Metal, false);
        }
    }

    /// Floor and ceiling over the bounding box of everything so far.
    fn floor_and_ceiling(&mut self, floor: Material, ceiling: Material) {
        let (mut lo, mut hi) = ([f64::MAX; 2], [f64::MIN; 2]);
        for p in &self.patches {
            for c in [p.origin, add(p.origin, p.u), add(p.origin, p.v)] {
                for i in 0..2 {
                    lo[i] = lo[i].min(c[i]);
                    hi[i] = hi[i].max(c[i]);
                }
            }
        }
        let (x, y) = ([hi[0] - lo[0], 0.0, 0.0], [0.0, hi[1] - lo[1], 0.0]);
        self.rect([lo[0], lo[1], 0.0], x, y, floor, true);
        self.rect([lo[0], lo[1], self.h], y, x, ceiling, true);
    }
}

/// Splits [lo, hi] into openings of random widths and gaps; `make` picks
/// each opening's kind and width.
fn place_along(
    r: &mut Rand,
    lo: f64,
    hi: f64,
    gap: (f64, f64),
    mut make: impl FnMut(&mut Rand) -> f64,
) -> Vec<(f64, f64)> {
    let mut out = Vec::new();
    let mut x = lo + r.range(gap.0, gap.1) * 0.5;
    loop {
        let w = make(r);
        if x + w > hi {
            break;
        }
        out.push((x, x + w));
        x += w + r.range(gap.0, gap.1);
    }
    out
}

fn free_of(spans: &[(f64, f64)], a: f64, b: f64, margin: f64) -> bool {
    spans
        .iter()
        .all(|&(x0, x1)| b + margin <= x0 || a - margin >= x1)
}

/// Lobby at one end of a corridor along x: the corridor of half-width `hw`
/// meets, at `x0`, a room of depth `depth` (towards `sign`) and half-width
/// `hb`.
fn lobby(b: &mut Builder, x0: f64, sign: f64, depth: f64, hw: f64, hb: f64, m: Material) {
    let x1 = x0 + sign * depth;
    b.wall([x1, -hb], [x1, hb], m, &[]);
    b.wall([x0, -hb], [x1, -hb], m, &[]);
    b.wall([x0, hb], [x1, hb], m, &[]);
    b.wall([x0, hw], [x0, hb], m, &[]);
    b.wall([x0, -hb], [x0, -hw], m, &[]);
}

/// The corridor loop: down the right half, turn in the far lobby, back along
/// the left half, turn in the near lobby.
fn corridor_route(len: f64, depth: f64, hb: f64, lane: f64) -> Vec<[f64; 2]> {
    let turn_x = depth - 1.4;
    let turn_y = hb - 1.1;
    vec![
        [0.5, -lane],
        [len - 0.5, -lane],
        [len + turn_x, -turn_y],
        [len + turn_x, turn_y],
        [len - 0.5, lane],
        [0.5, lane],
        [-turn_x, turn_y],
        [-turn_x, -turn_y],
    ]
}

impl Scene {
    /// Builds the scene `kind` from `seed`; the same pair always gives the
    /// same scene.
    pub fn generate(kind: SceneKind, seed: u64) -> Scene {
        let mut r = rng_for(seed, Stream::Scene, kind as u64);
        match kind {
            SceneKind::Hallway => hallway(&mut r, seed),
            SceneKind::Lab => lab(&mut r, seed),
            SceneKind::Office => office(&mut r, seed),
        }
    }

    /// The first surface hit by the ray `o + t dir` (unit `dir`) with
    /// `t < t_max`, skipping patches for which `see_through` is true.
    pub fn cast(
        &self,
        o: V3,
        dir: V3,
        t_max: f64,
        see_through: impl Fn(&Patch) -> bool,
    ) -> Option<Hit> {
        let mut best: Option<(f64, usize)> = None;
        let mut t_best = t_max;
        for (i, p) in self.patches.iter().enumerate() {
            if let Some(t) = p.intersect(o, dir, t_best)
                && !see_through(p)
            {
                t_best = t;
                best = Some((t, i));
            }
        }
        best.map(|(t, i)| {
            let n = self.patches[i].normal;
            Hit {
                t,
                point: add(o, scale(dir, t)),
                normal: if dot(n, dir) > 0.0 { scale(n, -1.0) } else { n },
                patch: i,
            }
        })
    }

    /// Distance from `p` to the nearest surface.
    pub fn clearance(&self, p: V3) -> f64 {
        self.patches
            .iter()
            .map(|q| q.distance(p))
            .fold(f64::INFINITY, f64::min)
    }
}

fn hallway(r: &mut Rand, seed: u64) -> Scene {
    let len = r.range(28.0, 40.0);
    let w = r.range(2.0, 2.6);
    let h = r.range(2.8, 3.2);
    let hw = w / 2.0;
    let (depth, hb) = (r.range(4.0, 5.0), r.range(2.4, 3.0));
    let mut b = Builder {
        patches: Vec::new(),
        h,
    };
    for side in [-1.0f64, 1.0] {
        // Doors and side openings along this wall.
        let mut kinds = Vec::new();
        let spans = place_along(r, 1.5, len - 1.5, (2.5, 7.0), |r| {
            let door = r.chance(0.7);
            kinds.push(door);
            if door {
                r.range(0.9, 1.0)
            } else {
                r.range(1.6, 2.4)
            }
        });
        let mut openings = Vec::new();
        for (&(a, e), &door) in spans.iter().zip(&kinds) {
            let y = side * hw;
            if door {
                openings.push(Opening {
                    a,
                    b: e,
                    bottom: 0.0,
                    top: 2.1,
                });
                let rec = 0.15;
                let yb = side * (hw + rec);
                // Jambs of the recess.
                b.rect(
                    [a, y, 0.0],
                    [0.0, yb - y, 0.0],
                    [0.0, 0.0, 2.1],
                    Material::Concrete,
                    false,
                );
                b.rect(
                    [e, y, 0.0],
                    [0.0, yb - y, 0.0],
                    [0.0, 0.0, 2.1],
                    Material::Concrete,
                    false,
                );
                b.rect(
                    [a, y, 2.1],
                    [e - a, 0.0, 0.0],
                    [0.0, yb - y, 0.0],
                    Material::Concrete,
                    false,
                );
                if r.chance(0.75) {
                    let leaf = if r.chance(0.3) {
                        Material::Metal
                    } else {
                        Material::Wood
                    };
                    b.rect(
                        [a, yb, 0.0],
                        [e - a, 0.0, 0.0],
                        [0.0, 0.0, 2.1],
                        leaf,
                        false,
                    );
                } else {
                    // An open door onto a small room.
                    let (x0, x1) = (a - r.range(0.5, 1.5), e + r.range(0.5, 1.5));
                    let yr = side * (hw + rec + r.range(2.5, 4.0));
                    b.wall([x0, yb], [a, yb], Material::Drywall, &[]);
                    b.wall([e, yb], [x1, yb], Material::Drywall, &[]);
                    b.wall([x0, yb], [x0, yr], Material::Drywall, &[]);
                    b.wall([x1, yb], [x1, yr], Material::Drywall, &[]);
                    b.wall([x0, yr], [x1, yr], Material::Concrete, &[]);
                    let (dx0, dx1) = (x0 + 0.2, (x0 + 1.6).min(x1 - 0.2));
                    let (dy0, dy1) = (yr - side * 0.2, yr - side * 0.9);
                    b.cuboid(
                        [dx0, dy0.min(dy1), 0.0],
                        [dx1, dy0.max(dy1), 0.75],
                        Material::Wood,
                        false,
                    );
                }
            } else {
                // A side corridor.
                openings.push(Opening {
                    a,
                    b: e,
                    bottom: 0.0,
                    top: h,
                });
                let yd = side * (hw + r.range(3.0, 6.0));
                b.wall([a, y], [a, yd], Material::Concrete, &[]);
                b.wall([e, y], [e, yd], Material::Concrete, &[]);
                b.wall([a, yd], [e, yd], Material::Concrete, &[]);
            }
        }
        b.wall(
            [0.0, side * hw],
            [len, side * hw],
            Material::Concrete,
            &openings,
        );
        // Pillars and cabinets on the wall between openings.
        let mut x = r.range(1.0, 4.0);
        while x < len - 1.0 {
            let s = r.range(0.35, 0.5);
            if free_of(&spans, x - s / 2.0, x + s / 2.0, 0.3) {
                let p = r.range(0.2, 0.3);
                let (y0, y1) = (side * (hw - p), side * (hw - p + s));
                b.cuboid(
                    [x - s / 2.0, y0.min(y1), 0.0],
                    [x + s / 2.0, y0.max(y1), h],
                    Material::Concrete,
                    false,
                );
            }
            let c = x + r.range(1.5, 3.0);
            if c < len - 1.0 && free_of(&spans, c - 0.3, c + 0.3, 0.3) && r.chance(0.5) {
                let z0 = r.range(0.9, 1.3);
                let (y0, y1) = (side * (hw - 0.15), side * hw);
                b.cuboid(
                    [c - 0.3, y0.min(y1), z0],
                    [c + 0.3, y0.max(y1), z0 + 0.8],
                    Material::Metal,
                    true,
                );
            }
            x += r.range(5.0, 8.0);
        }
    }
    lobby(&mut b, 0.0, -1.0, depth, hw, hb, Material::Concrete);
    lobby(&mut b, len, 1.0, depth, hw, hb, Material::Concrete);
    b.floor_and_ceiling(Material::Concrete, Material::Concrete);
    Scene {
        kind: SceneKind::Hallway,
        seed,
        patches: b.patches,
        route: corridor_route(len, depth, hb, 0.35),
        turn_radius: 0.8,
        flight_height: r.range(1.1, 1.5),
        ceiling: h,
    }
}

/// Floor points of a shelf's front and back edge at distance s along a wall.
type AlongWall = dyn Fn(f64, f64) -> ([f64; 2], [f64; 2]);

fn lab(r: &mut Rand, seed: u64) -> Scene {
    let (lx, ly) = (r.range(10.0, 14.0), r.range(7.0, 10.0));
    let h = r.range(3.0, 3.5);
    let m = 1.6; // route inset from the walls
    let mut b = Builder {
        patches: Vec::new(),
        h,
    };
    let wall_m = if r.chance(0.5) {
        Material::Concrete
    } else {
        Material::Drywall
    };
    // Door on the y = 0 wall, windows on the y = ly wall.
    let door_a = r.range(1.0, lx - 2.0);
    let mut windows = Vec::new();
    let mut x = r.range(0.8, 1.5);
    while x + 1.2 < lx - 0.5 {
        windows.push(Opening {
            a: x,
            b: x + 1.2,
            bottom: 1.0,
            top: 2.3,
        });
        b.rect(
            [x, ly, 1.0],
            [1.2, 0.0, 0.0],
            [0.0, 0.0, 1.3],
            Material::Glass,
            false,
        );
        x += r.range(1.8, 2.6);
    }
    b.wall(
        [0.0, 0.0],
        [lx, 0.0],
        wall_m,
        &[Opening {
            a: door_a,
            b: door_a + 1.0,
            bottom: 0.0,
            top: 2.1,
        }],
    );
    b.rect(
        [door_a, -0.05, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 0.0, 2.1],
        Material::Wood,
        false,
    );
    b.wall([0.0, ly], [lx, ly], Material::Concrete, &windows);
    b.wall([0.0, 0.0], [0.0, ly], wall_m, &[]);
    b.wall([lx, 0.0], [lx, ly], wall_m, &[]);
    // Shelves along the walls, outside the route.
    for wall in 0..4 {
        let (length, along): (f64, Box<AlongWall>) = match wall {
            0 => (lx, Box::new(|s, d| ([s, 0.05], [s, 0.05 + d]))),
            1 => (
                lx,
                Box::new(move |s, d| ([s, ly - 0.05 - d], [s, ly - 0.05])),
            ),
            2 => (ly, Box::new(|s, d| ([0.05, s], [0.05 + d, s]))),
            _ => (
                ly,
                Box::new(move |s, d| ([lx - 0.05 - d, s], [lx - 0.05, s])),
            ),
        };
        let mut s = r.range(0.3, 1.5);
        while s < length - 1.2 {
            let len = r.range(1.0, 2.0).min(length - 0.3 - s);
            let depth = r.range(0.4, 0.5);
            let near_door = wall == 0 && s < door_a + 1.3 && s + len > door_a - 0.3;
            if !near_door && r.chance(0.6) {
                let (p0, p1) = along(s, depth);
                let (q0, q1) = along(s + len, depth);
                let pts = [p0, p1, q0, q1];
                let lo = [
                    pts.iter().map(|p| p[0]).fold(f64::MAX, f64::min),
                    pts.iter().map(|p| p[1]).fold(f64::MAX, f64::min),
                    0.0,
                ];
                let hi = [
                    pts.iter().map(|p| p[0]).fold(f64::MIN, f64::max),
                    pts.iter().map(|p| p[1]).fold(f64::MIN, f64::max),
                    r.range(1.8, 2.2),
                ];
                // Wall shelves are open boxes: only what faces the room matters.
                b.cuboid(lo, hi, Material::Metal, false);
            }
            s += len + r.range(0.3, 1.5);
        }
    }
    // Tables and pillars inside the route.
    let (x0, x1, y0, y1) = (m + 0.8, lx - m - 0.8, m + 0.8, ly - m - 0.8);
    let mut placed: Vec<[f64; 4]> = Vec::new();
    for _ in 0..40 {
        if placed.len() >= 6 {
            break;
        }
        let pillar = placed.len() < 2 && r.chance(0.5);
        let (w, d) = if pillar {
            let s = r.range(0.4, 0.6);
            (s, s)
        } else if r.chance(0.5) {
            (r.range(1.2, 1.8), r.range(0.7, 0.9))
        } else {
            (r.range(0.7, 0.9), r.range(1.2, 1.8))
        };
        if x1 - x0 < w || y1 - y0 < d {
            continue;
        }
        let (px, py) = (r.range(x0, x1 - w), r.range(y0, y1 - d));
        let rect = [px, py, px + w, py + d];
        let clear = placed.iter().all(|q| {
            rect[2] + 0.6 < q[0]
                || rect[0] > q[2] + 0.6
                || rect[3] + 0.6 < q[1]
                || rect[1] > q[3] + 0.6
        });
        if !clear {
            continue;
        }
        placed.push(rect);
        if pillar {
            b.cuboid(
                [px, py, 0.0],
                [px + w, py + d, h],
                Material::Concrete,
                false,
            );
        } else {
            b.table([px, py], [px + w, py + d], r.range(0.72, 0.78));
        }
    }
    b.floor_and_ceiling(Material::Concrete, Material::Drywall);
    Scene {
        kind: SceneKind::Lab,
        seed,
        patches: b.patches,
        route: vec![[m, m], [lx - m, m], [lx - m, ly - m], [m, ly - m]],
        turn_radius: 1.0,
        flight_height: r.range(1.1, 1.5),
        ceiling: h,
    }
}

fn office(r: &mut Rand, seed: u64) -> Scene {
    let len = r.range(22.0, 32.0);
    let w = r.range(1.9, 2.3);
    let h = r.range(2.7, 3.0);
    let hw = w / 2.0;
    let (depth, hb) = (r.range(4.0, 5.0), r.range(2.4, 3.0));
    let mut b = Builder {
        patches: Vec::new(),
        h,
    };
    for side in [-1.0f64, 1.0] {
        let room_d = r.range(3.0, 4.5);
        let y = side * hw;
        let yb = side * (hw + room_d);
        let mut x = 0.0;
        let mut bounds = vec![0.0];
        while x < len {
            let wr = r.range(3.0, 5.0);
            x = (x + wr).min(len);
            if len - x < 2.0 {
                x = len;
            }
            bounds.push(x);
        }
        for pair in bounds.windows(2) {
            let (a, e) = (pair[0], pair[1]);
            if r.chance(0.4) {
                // Glass partition with metal mullions.
                b.rect(
                    [a, y, 0.0],
                    [e - a, 0.0, 0.0],
                    [0.0, 0.0, h],
                    Material::Glass,
                    false,
                );
                let n = ((e - a) / 1.2).ceil() as usize;
                for k in 0..=n {
                    let xm = (a + (e - a) * k as f64 / n as f64).clamp(a, e - 0.05);
                    let (y0, y1) = (y, y + side * 0.05);
                    b.cuboid(
                        [xm, y0.min(y1), 0.0],
                        [xm + 0.05, y0.max(y1), h],
                        Material::Metal,
                        false,
                    );
                }
            } else {
                let da = r.range(a + 0.3, (e - 1.3).max(a + 0.3));
                b.wall(
                    [a, y],
                    [e, y],
                    Material::Drywall,
                    &[Opening {
                        a: da - a,
                        b: da - a + 0.95,
                        bottom: 0.0,
                        top: 2.1,
                    }],
                );
                if r.chance(0.3) {
                    b.rect(
                        [da, y + side * 0.04, 0.0],
                        [0.95, 0.0, 0.0],
                        [0.0, 0.0, 2.1],
                        Material::Wood,
                        false,
                    );
                }
            }
            // Cross wall, desks and a cabinet inside the room.
            if e < len {
                b.wall([e, y], [e, yb], Material::Drywall, &[]);
            }
            for k in 0..r.int(1, 2) {
                let dx = a + 0.4 + k as f64 * 1.8;
                if dx + 1.4 > e - 0.3 {
                    break;
                }
                let (y0, y1) = (yb - side * 0.3, yb - side * 1.0);
                b.cuboid(
                    [dx, y0.min(y1), 0.0],
                    [dx + 1.4, y0.max(y1), 0.75],
                    Material::Wood,
                    false,
                );
            }
            if r.chance(0.5) && e - a > 1.5 {
                let cx = e - 0.8;
                let (y0, y1) = (yb - side * 0.1, yb - side * 0.6);
                b.cuboid(
                    [cx, y0.min(y1), 0.0],
                    [cx + 0.5, y0.max(y1), 1.2],
                    Material::Metal,
                    false,
                );
            }
        }
        b.wall([0.0, y], [0.0, yb], Material::Drywall, &[]);
        b.wall([len, y], [len, yb], Material::Drywall, &[]);
        b.wall([0.0, yb], [len, yb], Material::Concrete, &[]);
    }
    lobby(&mut b, 0.0, -1.0, depth, hw, hb, Material::Drywall);
    lobby(&mut b, len, 1.0, depth, hw, hb, Material::Drywall);
    b.floor_and_ceiling(Material::Concrete, Material::Drywall);
    Scene {
        kind: SceneKind::Office,
        seed,
        patches: b.patches,
        route: corridor_route(len, depth, hb, 0.3),
        turn_radius: 0.8,
        flight_height: r.range(1.1, 1.5),
        ceiling: h,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_scene_other_seed_other_scene() {
        for kind in SceneKind::ALL {
            let a = Scene::generate(kind, 7);
            assert_eq!(a, Scene::generate(kind, 7));
            assert_ne!(a.patches, Scene::generate(kind, 8).patches);
            assert!(a.patches.len() > 20, "{kind}: {} patches", a.patches.len());
            let mats: std::collections::HashSet<_> = a.patches.iter().map(|p| p.material).collect();
            assert!(mats.len() >= 3, "{kind}: {mats:?}");
        }
        assert_eq!("lab".parse::<SceneKind>(), Ok(SceneKind::Lab));
        assert!("cave".parse::<SceneKind>().is_err());
    }

    #[test]
    fn rays_hit_the_floor_and_walls_where_expected() {
        let s = Scene::generate(SceneKind::Hallway, 1);
        let o = [5.0, 0.0, 1.2];
        let down = s.cast(o, [0.0, 0.0, -1.0], 100.0, |_| false).unwrap();
        assert!((down.t - 1.2).abs() < 1e-9);
        assert_eq!(down.normal, [0.0, 0.0, 1.0]);
        let up = s.cast(o, [0.0, 0.0, 1.0], 100.0, |_| false).unwrap();
        assert!((up.t - (s.ceiling - 1.2)).abs() < 1e-9);
        // Sideways: a wall, pillar, door recess or side corridor within 8 m.
        let side = s.cast(o, [0.0, 1.0, 0.0], 100.0, |_| false).unwrap();
        assert!(side.t > 0.5 && side.t < 8.0, "{}", side.t);
        assert!(s.clearance(o) > 0.3);
    }

    #[test]
    fn backscatter_is_strongest_at_normal_incidence() {
        for m in [Material::Concrete, Material::Metal, Material::Wood] {
            let n = m.backscatter(1.0);
            let oblique = m.backscatter(30f64.to_radians().cos());
            let grazing = m.backscatter(80f64.to_radians().cos());
            assert!(n > 5.0 * oblique && oblique > grazing, "{m:?}");
        }
        assert!(Material::Glass.props().transmission > 0.5);
    }
}
