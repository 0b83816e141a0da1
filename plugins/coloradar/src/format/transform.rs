//! [`Transform`]: a rigid transform T_parent<-child, translation and unit
//! quaternion (ColoRadar's order, qx qy qz qw), with its two-line file form,
//! composition, inverse and interpolation ([`slerp`]); and the check that a
//! stored quaternion is of unit norm ([`QUATERNION_NORM_TOLERANCE`]).
//!
//! ```text
//! <root>/calib/transforms/base_to_cascade.txt  "tx ty tz" then "qx qy qz qw" (T_base<-cascade)
//! <root>/calib/transforms/base_to_lidar.txt    same form (T_base<-lidar)
//! ```

use super::error::FormatError;
use super::text::{join, parse_floats};
use std::path::Path;

/// A rigid transform T_parent<-child: translation and unit quaternion
/// (x, y, z, w), ColoRadar's order.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Transform {
    /// Translation, metres.
    pub translation: [f64; 3],
    /// Rotation, quaternion qx qy qz qw.
    pub rotation: [f64; 4],
}

fn qmul(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    let [ax, ay, az, aw] = a;
    let [bx, by, bz, bw] = b;
    [
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ]
}

fn qnormalise(q: [f64; 4]) -> [f64; 4] {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    if n == 0.0 {
        [0.0, 0.0, 0.0, 1.0]
    } else {
        [q[0] / n, q[1] / n, q[2] / n, q[3] / n]
    }
}

/// How far from 1 the norm of a stored quaternion may be (rounding in the
/// file); anything further, a zero quaternion above all, is refused rather
/// than silently normalised (a zero quaternion would become the identity).
pub const QUATERNION_NORM_TOLERANCE: f64 = 1e-2;

/// Checks that `q` (qx qy qz qw, line `line` of `path`) is a unit quaternion
/// within [`QUATERNION_NORM_TOLERANCE`], and returns it normalised.
pub(super) fn unit_quaternion(
    path: &Path,
    line: usize,
    q: [f64; 4],
) -> Result<[f64; 4], FormatError> {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    if (n - 1.0).abs() > QUATERNION_NORM_TOLERANCE || !n.is_finite() {
        return Err(FormatError::Parse {
            path: path.to_path_buf(),
            line,
            message: format!(
                "quaternion `{}` has norm {n}, expected a unit quaternion qx qy qz qw (norm 1 within {QUATERNION_NORM_TOLERANCE})",
                join(&q)
            ),
        });
    }
    Ok(qnormalise(q))
}

/// Spherical linear interpolation of unit quaternions (shortest arc).
pub fn slerp(a: [f64; 4], b: [f64; 4], t: f64) -> [f64; 4] {
    let mut dot = a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3];
    let mut b = b;
    if dot < 0.0 {
        dot = -dot;
        b = [-b[0], -b[1], -b[2], -b[3]];
    }
    if dot > 0.9995 {
        let q = std::array::from_fn(|i| a[i] + t * (b[i] - a[i]));
        return qnormalise(q);
    }
    let theta = dot.clamp(-1.0, 1.0).acos();
    let s = theta.sin();
    let wa = ((1.0 - t) * theta).sin() / s;
    let wb = (t * theta).sin() / s;
    qnormalise(std::array::from_fn(|i| wa * a[i] + wb * b[i]))
}

impl Transform {
    /// The identity.
    pub const IDENTITY: Transform = Transform {
        translation: [0.0; 3],
        rotation: [0.0, 0.0, 0.0, 1.0],
    };

    /// Parses the two-line form: "tx ty tz", then "qx qy qz qw".
    pub fn parse(path: &Path, text: &str) -> Result<Transform, FormatError> {
        let lines: Vec<(usize, Vec<&str>)> = text
            .lines()
            .enumerate()
            .map(|(i, l)| (i + 1, l.split_whitespace().collect::<Vec<_>>()))
            .filter(|(_, w)| !w.is_empty())
            .collect();
        let get = |k: usize, n: usize, what: &str| -> Result<Vec<f64>, FormatError> {
            let Some((line, words)) = lines.get(k) else {
                return Err(FormatError::Parse {
                    path: path.to_path_buf(),
                    line: 0,
                    message: format!("expected line {} \"{what}\"", k + 1),
                });
            };
            if words.len() != n {
                return Err(FormatError::Parse {
                    path: path.to_path_buf(),
                    line: *line,
                    message: format!("expected {n} numbers \"{what}\", found {}", words.len()),
                });
            }
            parse_floats(path, *line, words)
        };
        let t = get(0, 3, "tx ty tz")?;
        let q = get(1, 4, "qx qy qz qw")?;
        let q_line = lines.get(1).map_or(0, |(line, _)| *line);
        Ok(Transform {
            translation: [t[0], t[1], t[2]],
            rotation: unit_quaternion(path, q_line, [q[0], q[1], q[2], q[3]])?,
        })
    }

    /// The file's text.
    pub fn to_text(&self) -> String {
        format!("{}\n{}\n", join(&self.translation), join(&self.rotation))
    }

    /// Rotates a vector.
    pub fn rotate(&self, v: [f64; 3]) -> [f64; 3] {
        let [qx, qy, qz, qw] = self.rotation;
        // v' = v + 2w (q x v) + 2 q x (q x v)
        let c1 = [
            qy * v[2] - qz * v[1],
            qz * v[0] - qx * v[2],
            qx * v[1] - qy * v[0],
        ];
        let c2 = [
            qy * c1[2] - qz * c1[1],
            qz * c1[0] - qx * c1[2],
            qx * c1[1] - qy * c1[0],
        ];
        std::array::from_fn(|i| v[i] + 2.0 * (qw * c1[i] + c2[i]))
    }

    /// Maps a point from the child frame into the parent frame.
    pub fn apply(&self, p: [f64; 3]) -> [f64; 3] {
        let r = self.rotate(p);
        std::array::from_fn(|i| r[i] + self.translation[i])
    }

    /// `self * other`: with self = T_a<-b and other = T_b<-c, gives T_a<-c.
    pub fn compose(&self, other: &Transform) -> Transform {
        let t = self.apply(other.translation);
        Transform {
            translation: t,
            rotation: qnormalise(qmul(self.rotation, other.rotation)),
        }
    }

    /// The inverse: T_b<-a from T_a<-b.
    pub fn inverse(&self) -> Transform {
        let [x, y, z, w] = self.rotation;
        let inv = Transform {
            translation: [0.0; 3],
            rotation: [-x, -y, -z, w],
        };
        let t = inv.rotate(self.translation);
        Transform {
            translation: [-t[0], -t[1], -t[2]],
            rotation: inv.rotation,
        }
    }

    /// Interpolates between two poses: linear in position, slerp in rotation.
    pub fn interpolate(&self, other: &Transform, t: f64) -> Transform {
        Transform {
            translation: std::array::from_fn(|i| {
                self.translation[i] + t * (other.translation[i] - self.translation[i])
            }),
            rotation: slerp(self.rotation, other.rotation, t),
        }
    }

    /// A rotation of `angle` radians about a unit `axis`, with translation.
    pub fn from_axis_angle(translation: [f64; 3], axis: [f64; 3], angle: f64) -> Transform {
        let (s, c) = (angle / 2.0).sin_cos();
        Transform {
            translation,
            rotation: qnormalise([axis[0] * s, axis[1] * s, axis[2] * s, c]),
        }
    }
}
