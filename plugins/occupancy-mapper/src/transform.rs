//! Rigid transforms for placing sensor points in the world: translation plus
//! unit quaternion (x, y, z, w), composed and applied in f64.

/// A rigid transform `T_parent<-child`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rigid {
    /// Translation, metres.
    pub translation: [f64; 3],
    /// Unit rotation quaternion (x, y, z, w).
    pub rotation: [f64; 4],
}

impl Rigid {
    /// The identity.
    pub const IDENTITY: Rigid = Rigid {
        translation: [0.0; 3],
        rotation: [0.0, 0.0, 0.0, 1.0],
    };

    /// From `[x, y, z, qx, qy, qz, qw]`, normalising the quaternion; `None`
    /// for a zero or non-finite quaternion.
    pub fn from_array(a: [f64; 7]) -> Option<Rigid> {
        let q = [a[3], a[4], a[5], a[6]];
        let n = q.iter().map(|x| x * x).sum::<f64>().sqrt();
        if !(n > 0.0 && n.is_finite()) || a[..3].iter().any(|x| !x.is_finite()) {
            return None;
        }
        Some(Rigid {
            translation: [a[0], a[1], a[2]],
            rotation: q.map(|x| x / n),
        })
    }

    /// Rotates a vector.
    pub fn rotate(&self, v: [f64; 3]) -> [f64; 3] {
        let [x, y, z, w] = self.rotation;
        // v' = v + 2w (q x v) + 2 q x (q x v)
        let c = [
            y * v[2] - z * v[1],
            z * v[0] - x * v[2],
            x * v[1] - y * v[0],
        ];
        let cc = [
            y * c[2] - z * c[1],
            z * c[0] - x * c[2],
            x * c[1] - y * c[0],
        ];
        [0, 1, 2].map(|i| v[i] + 2.0 * (w * c[i] + cc[i]))
    }

    /// Applies the transform to a point.
    pub fn apply(&self, p: [f64; 3]) -> [f64; 3] {
        let r = self.rotate(p);
        [0, 1, 2].map(|i| r[i] + self.translation[i])
    }

    /// `self * other` (apply `other` first).
    pub fn compose(&self, other: &Rigid) -> Rigid {
        let [ax, ay, az, aw] = self.rotation;
        let [bx, by, bz, bw] = other.rotation;
        Rigid {
            translation: self.apply(other.translation),
            rotation: [
                aw * bx + ax * bw + ay * bz - az * by,
                aw * by - ax * bz + ay * bw + az * bx,
                aw * bz + ax * by - ay * bx + az * bw,
                aw * bw - ax * bx - ay * by - az * bz,
            ],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotation_and_composition() {
        let s = std::f64::consts::FRAC_1_SQRT_2;
        // 90 degrees about z, then shifted by (1, 0, 0).
        let t = Rigid::from_array([1.0, 0.0, 0.0, 0.0, 0.0, s, s]).unwrap();
        let p = t.apply([1.0, 0.0, 0.5]);
        assert!((p[0] - 1.0).abs() < 1e-12 && (p[1] - 1.0).abs() < 1e-12 && p[2] == 0.5);
        let tt = t.compose(&t);
        let q = tt.apply([1.0, 0.0, 0.0]);
        // Twice: 180 degrees about z and the shifts (1,0,0) + R(1,0,0) = (1,1,0).
        assert!((q[0] - 0.0).abs() < 1e-12 && (q[1] - 1.0).abs() < 1e-12);
        assert!(Rigid::from_array([0.0; 7]).is_none());
        assert_eq!(Rigid::IDENTITY.apply([1.0, 2.0, 3.0]), [1.0, 2.0, 3.0]);
    }
}
