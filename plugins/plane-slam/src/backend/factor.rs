//! The factors of plane SLAM with their residuals and analytic Jacobians
//! (tangent spaces: [`crate::backend::lie`] for poses, [`crate::backend::plane`] for planes).
//!
//! - [`FactorKind::PosePrior`]: fixes the gauge, `r = [R0^T (t - t0); Log(R0^T R)]`.
//! - [`FactorKind::Odometry`]: between-factor on consecutive poses,
//!   `r = [Rz^T (Ri^T (tj - ti) - tz); Log(Rz^T Ri^T Rj)]`.
//! - [`FactorKind::PlaneObservation`]: the relative plane factor (eq.
//!   6.10-6.11): the plane is stored in its base pose `b`; seen from pose
//!   `c` it predicts `pi_c = (T_b^-1 T_c)^T pi_b` (eq. 6.9 with
//!   `T_cb^-T = T_bc^T`) and `r = Log(q(pi_c)^-1 q(measured))` on S^3.
//! - [`FactorKind::Perpendicular`] / [`FactorKind::Parallel`]: structural
//!   constraints (eq. 6.12-6.13) on the normals of two planes in their base
//!   poses, `m = R1^T R2 n2`: `r = n1 . m` or `r = n1 x m`.
//! - [`FactorKind::DopplerTranslation`]: the translation between two poses
//!   measured by integrating the radar's Doppler ego velocity over the
//!   frames between them, in the earlier pose's frame:
//!   `r = L^T (Ri^T (tj - ti) - d)` with `L L^T` the information matrix
//!   (the residual is whitened by the factor itself; its sigmas are 1).

use crate::backend::lie::{right_jacobian_inverse, skew, so3_log};
use crate::backend::plane::{Plane, right_matrix, s3_log, s3_log_with_jacobian};
use crate::backend::robust_kernel::RobustKernel;
use nalgebra::{
    DMatrix, DVector, Isometry3, Matrix3, Matrix3x4, Matrix4, Matrix4x3, SMatrix, SVector, Vector3,
    Vector4,
};
use serde::{Deserialize, Serialize};

/// A variable of the graph.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum VarKey {
    /// Pose number `i` (6 tangent dimensions).
    Pose(usize),
    /// Plane number `j` (3 tangent dimensions).
    Plane(usize),
}

impl VarKey {
    /// Tangent dimension.
    pub fn dim(&self) -> usize {
        match self {
            VarKey::Pose(_) => 6,
            VarKey::Plane(_) => 3,
        }
    }
}

/// The current estimate of every variable.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Values {
    /// Poses T_world<-keyframe.
    pub poses: Vec<Isometry3<f64>>,
    /// Planes, each in its base pose's frame.
    pub planes: Vec<Plane>,
}

/// What a factor measures.
#[derive(Clone, Debug, PartialEq)]
pub enum FactorKind {
    /// A prior on one pose.
    PosePrior {
        /// The pose.
        pose: usize,
        /// Its prior value.
        prior: Isometry3<f64>,
    },
    /// Relative motion from `from` to `to`, T_from<-to.
    Odometry {
        /// Earlier pose.
        from: usize,
        /// Later pose.
        to: usize,
        /// Measured T_from<-to.
        measured: Isometry3<f64>,
    },
    /// Plane `plane` (stored in pose `base`) measured from pose `pose`.
    PlaneObservation {
        /// The plane's base pose.
        base: usize,
        /// The observing pose (may equal `base`).
        pose: usize,
        /// The plane.
        plane: usize,
        /// The measurement, in the observing pose's frame.
        measured: Plane,
    },
    /// The normals of two planes are perpendicular.
    Perpendicular {
        /// First plane and its base pose.
        a: (usize, usize),
        /// Second plane and its base pose.
        b: (usize, usize),
    },
    /// The normals of two planes are parallel (or anti-parallel).
    Parallel {
        /// First plane and its base pose.
        a: (usize, usize),
        /// Second plane and its base pose.
        b: (usize, usize),
    },
    /// Translation from pose `from` to pose `to`, in `from`'s frame, from
    /// the integrated Doppler velocity (no rotation part: the velocity says
    /// nothing about it).
    DopplerTranslation {
        /// Earlier pose.
        from: usize,
        /// Later pose.
        to: usize,
        /// Measured `R_from^T (t_to - t_from)`, m.
        measured: Vector3<f64>,
        /// Square-root information `W` (3x3, `W^T W = Sigma^-1`): the
        /// residual is `W (R_from^T (t_to - t_from) - measured)`, so a full
        /// covariance fits the solver's per-component sigmas (all 1).
        sqrt_information: Matrix3<f64>,
    },
}

/// A factor: measurement, per-component standard deviations, robust kernel.
#[derive(Clone, Debug, PartialEq)]
pub struct Factor {
    /// What it measures.
    pub kind: FactorKind,
    /// Standard deviation of each residual component.
    pub sigmas: Vec<f64>,
    /// Robust kernel on the whitened residual norm.
    pub kernel: RobustKernel,
}

/// Most residual rows of any factor kind (pose prior and odometry: 6).
pub const MAX_RESIDUAL_ROWS: usize = 6;

/// Most distinct variables of any factor kind (a structural factor: two
/// planes and their two base poses).
pub const MAX_FACTOR_VARIABLES: usize = 4;

/// A whitened Jacobian block in fixed storage: the factor's residual rows
/// fill the first rows, the variable's tangent coordinates the first
/// `key.dim()` columns, the rest is zero (column-major, stride 6).
pub type JacobianBlock = SMatrix<f64, MAX_RESIDUAL_ROWS, 6>;

/// A factor linearised at the current values in fixed-size storage (no
/// heap allocation, so the solver can linearise every factor of every
/// iteration into one reused buffer): whitened residual and whitened
/// Jacobian blocks, one per distinct variable.
#[derive(Clone, Copy, Debug)]
pub struct FixedLinearized {
    rows: usize,
    residual: SVector<f64, MAX_RESIDUAL_ROWS>,
    count: usize,
    keys: [VarKey; MAX_FACTOR_VARIABLES],
    blocks: [JacobianBlock; MAX_FACTOR_VARIABLES],
}

impl Default for FixedLinearized {
    fn default() -> Self {
        FixedLinearized {
            rows: 0,
            residual: SVector::zeros(),
            count: 0,
            keys: [VarKey::Pose(0); MAX_FACTOR_VARIABLES],
            blocks: [JacobianBlock::zeros(); MAX_FACTOR_VARIABLES],
        }
    }
}

impl FixedLinearized {
    /// Number of residual rows.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// The whitened residual (`rows` entries).
    pub fn residual(&self) -> &[f64] {
        &self.residual.as_slice()[..self.rows]
    }

    /// The variables and their whitened Jacobian blocks (valid in the first
    /// `rows` rows and `key.dim()` columns).
    pub fn blocks(&self) -> impl Iterator<Item = (VarKey, &JacobianBlock)> {
        self.keys[..self.count]
            .iter()
            .copied()
            .zip(&self.blocks[..self.count])
    }

    /// Starts an evaluation with `rows` residual rows and no blocks.
    fn reset(&mut self, rows: usize) {
        self.rows = rows;
        self.count = 0;
    }

    /// Adds `block` (top-left aligned) to the block of `key`, creating it
    /// (zero elsewhere) when `key` is new.
    fn add_block<const R: usize, const C: usize>(
        &mut self,
        key: VarKey,
        block: &SMatrix<f64, R, C>,
    ) {
        let i = match self.keys[..self.count].iter().position(|k| *k == key) {
            Some(i) => i,
            None => {
                let i = self.count;
                self.count += 1;
                self.keys[i] = key;
                self.blocks[i] = JacobianBlock::zeros();
                i
            }
        };
        let mut dest = self.blocks[i].fixed_view_mut::<R, C>(0, 0);
        dest += block;
    }

    /// The same factor in heap-allocated storage ([`Linearized`]).
    pub fn to_dynamic(&self) -> Linearized {
        Linearized {
            residual: DVector::from_column_slice(self.residual()),
            blocks: self
                .blocks()
                .map(|(k, b)| (k, b.view((0, 0), (self.rows, k.dim())).into_owned()))
                .collect(),
        }
    }
}

/// A factor linearised at the current values: whitened residual and
/// whitened Jacobian blocks, one per distinct variable (heap storage; the
/// solver uses [`FixedLinearized`], this is for tests and tools).
#[derive(Clone, Debug)]
pub struct Linearized {
    /// Whitened residual.
    pub residual: DVector<f64>,
    /// Whitened Jacobian block of each variable.
    pub blocks: Vec<(VarKey, DMatrix<f64>)>,
}

/// Jacobian of the normalised plane direction `pi / |pi|` in `pi`.
fn normalise_jacobian(pi: &Vector4<f64>) -> Matrix4<f64> {
    let n = pi.norm();
    let u = pi / n;
    (Matrix4::identity() - u * u.transpose()) / n
}

/// The sign-aligned error quaternion `conj(p) * m` of a predicted plane
/// direction `p = pred / |pred|` against a measurement `m`, as the matrix
/// `A` with `conj(p) * m = A p`, and `p`.
fn plane_error_quaternion(pred: &Vector4<f64>, measured: &Plane) -> (Matrix4<f64>, Vector4<f64>) {
    let p = pred.normalize();
    let m = if p.dot(measured.coords()) < 0.0 {
        -measured.coords()
    } else {
        *measured.coords()
    };
    // conj(p) * m = right_matrix(m) * conj(p) = right_matrix(m) * C * p.
    let c = Matrix4::from_diagonal(&Vector4::new(-1.0, -1.0, -1.0, 1.0));
    (right_matrix(&m) * c, p)
}

/// Residual of a predicted (not necessarily unit) plane against a
/// measurement, with its Jacobian in the predicted 4-vector.
fn plane_error(pred: &Vector4<f64>, measured: &Plane) -> (Vector3<f64>, Matrix3x4<f64>) {
    let (a, p) = plane_error_quaternion(pred, measured);
    let (r, dlog) = s3_log_with_jacobian(&(a * p));
    (r, dlog * a * normalise_jacobian(pred))
}

/// [`plane_error`]'s residual alone (no Jacobian work, same value).
fn plane_residual(pred: &Vector4<f64>, measured: &Plane) -> Vector3<f64> {
    let (a, p) = plane_error_quaternion(pred, measured);
    s3_log(&(a * p))
}

/// Unit normal of a plane.
fn unit_normal(plane: &Plane) -> Vector3<f64> {
    let v = plane.coords().fixed_rows::<3>(0).into_owned();
    v / v.norm()
}

/// Unit normal of a plane and its Jacobian in the plane's tangent step.
fn normal_with_jacobian(plane: &Plane) -> (Vector3<f64>, Matrix3<f64>) {
    let v = plane.coords().fixed_rows::<3>(0).into_owned();
    let nv = v.norm();
    let n = v / nv;
    let dn_dv = (Matrix3::identity() - n * n.transpose()) / nv;
    let dpi: Matrix4x3<f64> = plane.retract_jacobian();
    (n, dn_dv * dpi.fixed_rows::<3>(0))
}

/// A residual in fixed storage: the first `rows` entries are valid.
type FixedResidual = SVector<f64, MAX_RESIDUAL_ROWS>;

fn stacked(rt: &Vector3<f64>, rr: &Vector3<f64>) -> FixedResidual {
    FixedResidual::new(rt.x, rt.y, rt.z, rr.x, rr.y, rr.z)
}

fn padded(r: &Vector3<f64>) -> FixedResidual {
    FixedResidual::new(r.x, r.y, r.z, 0.0, 0.0, 0.0)
}

/// A pose Jacobian block `[d/d rho | d/d phi]` from its two 3-column halves.
fn pose_block<const R: usize>(
    d_rho: &SMatrix<f64, R, 3>,
    d_phi: &SMatrix<f64, R, 3>,
) -> SMatrix<f64, R, 6> {
    let mut j = SMatrix::<f64, R, 6>::zeros();
    j.fixed_view_mut::<R, 3>(0, 0).copy_from(d_rho);
    j.fixed_view_mut::<R, 3>(0, 3).copy_from(d_phi);
    j
}

impl Factor {
    /// Number of residual components.
    pub fn dim(&self) -> usize {
        match self.kind {
            FactorKind::PosePrior { .. } | FactorKind::Odometry { .. } => 6,
            FactorKind::PlaneObservation { .. }
            | FactorKind::Parallel { .. }
            | FactorKind::DopplerTranslation { .. } => 3,
            FactorKind::Perpendicular { .. } => 1,
        }
    }

    /// The variables it touches (distinct).
    pub fn keys(&self) -> Vec<VarKey> {
        let mut k = match self.kind {
            FactorKind::PosePrior { pose, .. } => vec![VarKey::Pose(pose)],
            FactorKind::Odometry { from, to, .. }
            | FactorKind::DopplerTranslation { from, to, .. } => {
                vec![VarKey::Pose(from), VarKey::Pose(to)]
            }
            FactorKind::PlaneObservation {
                base, pose, plane, ..
            } => vec![VarKey::Pose(base), VarKey::Pose(pose), VarKey::Plane(plane)],
            // Two planes in one base pose: the factor is binary on the
            // planes (the pose cancels out of R1^T R2).
            FactorKind::Perpendicular { a, b } | FactorKind::Parallel { a, b } if a.1 == b.1 => {
                vec![VarKey::Plane(a.0), VarKey::Plane(b.0)]
            }
            FactorKind::Perpendicular { a, b } | FactorKind::Parallel { a, b } => vec![
                VarKey::Plane(a.0),
                VarKey::Pose(a.1),
                VarKey::Plane(b.0),
                VarKey::Pose(b.1),
            ],
        };
        if let FactorKind::PlaneObservation { base, pose, .. } = self.kind
            && base == pose
        {
            // Seen from its own base pose, the plane factor is unary.
            k.drain(..2);
        }
        k.sort();
        k.dedup();
        k
    }

    /// Unwhitened residual (first [`Self::dim`] entries) and, with `jac`,
    /// its Jacobian blocks written into `jac` (one per distinct variable).
    fn evaluate(&self, v: &Values, mut jac: Option<&mut FixedLinearized>) -> FixedResidual {
        if let Some(j) = jac.as_deref_mut() {
            j.reset(self.dim());
        }
        match &self.kind {
            FactorKind::PosePrior { pose, prior } => {
                let t = &v.poses[*pose];
                let r0t = prior.rotation.inverse();
                let rt = r0t * (t.translation.vector - prior.translation.vector);
                let rr = so3_log(&(r0t * t.rotation));
                if let Some(jac) = jac {
                    let d_rho = (r0t * t.rotation).to_rotation_matrix().into_inner();
                    let mut j = SMatrix::<f64, 6, 6>::zeros();
                    j.fixed_view_mut::<3, 3>(0, 0).copy_from(&d_rho);
                    j.fixed_view_mut::<3, 3>(3, 3)
                        .copy_from(&right_jacobian_inverse(&rr));
                    jac.add_block(VarKey::Pose(*pose), &j);
                }
                stacked(&rt, &rr)
            }
            FactorKind::Odometry { from, to, measured } => {
                let (ti, tj) = (&v.poses[*from], &v.poses[*to]);
                let rz_t = measured
                    .rotation
                    .inverse()
                    .to_rotation_matrix()
                    .into_inner();
                let ri = ti.rotation.to_rotation_matrix().into_inner();
                let rj = tj.rotation.to_rotation_matrix().into_inner();
                let delta = tj.translation.vector - ti.translation.vector;
                let local = ri.transpose() * delta;
                let rt = rz_t * (local - measured.translation.vector);
                let rr =
                    so3_log(&(measured.rotation.inverse() * ti.rotation.inverse() * tj.rotation));
                if let Some(jac) = jac {
                    let jr = right_jacobian_inverse(&rr);
                    let mut j_from = SMatrix::<f64, 6, 6>::zeros();
                    j_from.fixed_view_mut::<3, 3>(0, 0).copy_from(&(-rz_t));
                    j_from
                        .fixed_view_mut::<3, 3>(0, 3)
                        .copy_from(&(rz_t * skew(&local)));
                    j_from
                        .fixed_view_mut::<3, 3>(3, 3)
                        .copy_from(&(-jr * rj.transpose() * ri));
                    let mut j_to = SMatrix::<f64, 6, 6>::zeros();
                    j_to.fixed_view_mut::<3, 3>(0, 0)
                        .copy_from(&(rz_t * ri.transpose() * rj));
                    j_to.fixed_view_mut::<3, 3>(3, 3).copy_from(&jr);
                    jac.add_block(VarKey::Pose(*from), &j_from);
                    jac.add_block(VarKey::Pose(*to), &j_to);
                }
                stacked(&rt, &rr)
            }
            FactorKind::DopplerTranslation {
                from,
                to,
                measured,
                sqrt_information: w,
            } => {
                let (ti, tj) = (&v.poses[*from], &v.poses[*to]);
                let ri = ti.rotation.to_rotation_matrix().into_inner();
                let rj = tj.rotation.to_rotation_matrix().into_inner();
                let local = ri.transpose() * (tj.translation.vector - ti.translation.vector);
                if let Some(jac) = jac {
                    // t' = t + R rho, R' = R Exp(phi): d local = -rho_i +
                    // skew(local) phi_i + Ri^T Rj rho_j.
                    jac.add_block(VarKey::Pose(*from), &pose_block(&(-w), &(w * skew(&local))));
                    jac.add_block(
                        VarKey::Pose(*to),
                        &pose_block(&(w * ri.transpose() * rj), &Matrix3::zeros()),
                    );
                }
                padded(&(w * (local - measured)))
            }
            FactorKind::PlaneObservation {
                base,
                pose,
                plane,
                measured,
            } => {
                let pi = &v.planes[*plane];
                let pib = *pi.coords();
                if base == pose {
                    let Some(jac) = jac else {
                        return padded(&plane_residual(&pib, measured));
                    };
                    let (r, de) = plane_error(&pib, measured);
                    jac.add_block(VarKey::Plane(*plane), &(de * pi.retract_jacobian()));
                    return padded(&r);
                }
                let t_bc = v.poses[*base].inverse() * v.poses[*pose];
                let r_bc = t_bc.rotation.to_rotation_matrix().into_inner();
                // M = T_bc^T = [[R^T, 0], [t^T, 1]].
                let mut m = Matrix4::zeros();
                m.fixed_view_mut::<3, 3>(0, 0).copy_from(&r_bc.transpose());
                m.fixed_view_mut::<1, 3>(3, 0)
                    .copy_from(&t_bc.translation.vector.transpose());
                m[(3, 3)] = 1.0;
                let pred = m * pib;
                let Some(jac) = jac else {
                    return padded(&plane_residual(&pred, measured));
                };
                let (r, de) = plane_error(&pred, measured);
                let nc = pred.fixed_rows::<3>(0).into_owned();
                let nb = pib.fixed_rows::<3>(0).into_owned();
                // Observing pose, T_bc Exp(xi): pred' = Exp(xi)^T pred.
                let mut dc = SMatrix::<f64, 4, 6>::zeros();
                dc.fixed_view_mut::<1, 3>(3, 0).copy_from(&nc.transpose());
                dc.fixed_view_mut::<3, 3>(0, 3).copy_from(&skew(&nc));
                // Base pose, Exp(-xi) T_bc: pred' = M Exp(-xi)^T pi_b.
                let mut db_inner = SMatrix::<f64, 4, 6>::zeros();
                db_inner
                    .fixed_view_mut::<1, 3>(3, 0)
                    .copy_from(&(-nb.transpose()));
                db_inner
                    .fixed_view_mut::<3, 3>(0, 3)
                    .copy_from(&(-skew(&nb)));
                let db = m * db_inner;
                let dpi = m * pi.retract_jacobian();
                jac.add_block(VarKey::Pose(*base), &(de * db));
                jac.add_block(VarKey::Pose(*pose), &(de * dc));
                jac.add_block(VarKey::Plane(*plane), &(de * dpi));
                padded(&r)
            }
            FactorKind::Perpendicular { a, b } | FactorKind::Parallel { a, b } => {
                let perpendicular = matches!(self.kind, FactorKind::Perpendicular { .. });
                let same_base = a.1 == b.1;
                // m = R1^T R2 n2; with one base pose R1^T R2 = I and the
                // factor does not depend on the pose (its pose Jacobians,
                // skew(m) - R12 skew(n2), cancel).
                let r12 = if same_base {
                    Matrix3::identity()
                } else {
                    let r1 = v.poses[a.1].rotation.to_rotation_matrix().into_inner();
                    let r2 = v.poses[b.1].rotation.to_rotation_matrix().into_inner();
                    r1.transpose() * r2
                };
                let structural_residual = |n1: &Vector3<f64>, m: &Vector3<f64>| {
                    if perpendicular {
                        Vector3::new(n1.dot(m), 0.0, 0.0)
                    } else {
                        n1.cross(m)
                    }
                };
                let Some(jac) = jac else {
                    let n1 = unit_normal(&v.planes[a.0]);
                    let n2 = unit_normal(&v.planes[b.0]);
                    let m = if same_base { n2 } else { r12 * n2 };
                    return padded(&structural_residual(&n1, &m));
                };
                let (n1, dn1) = normal_with_jacobian(&v.planes[a.0]);
                let (n2, dn2) = normal_with_jacobian(&v.planes[b.0]);
                let m = if same_base { n2 } else { r12 * n2 };
                // The perpendicular residual is one row: row 0 of these
                // 3-row derivatives, the other rows zero.
                let (dr_dn1, dr_dm) = if perpendicular {
                    let mut dr_dn1 = Matrix3::zeros();
                    dr_dn1.set_row(0, &m.transpose());
                    let mut dr_dm = Matrix3::zeros();
                    dr_dm.set_row(0, &n1.transpose());
                    (dr_dn1, dr_dm)
                } else {
                    (-skew(&m), skew(&n1))
                };
                jac.add_block(VarKey::Plane(a.0), &(dr_dn1 * dn1));
                let dm_ddelta2 = if same_base { dn2 } else { r12 * dn2 };
                jac.add_block(VarKey::Plane(b.0), &(dr_dm * dm_ddelta2));
                if !same_base {
                    let dm_dphi1 = skew(&m);
                    let dm_dphi2 = -r12 * skew(&n2);
                    let zero = Matrix3::zeros();
                    jac.add_block(VarKey::Pose(a.1), &pose_block(&zero, &(dr_dm * dm_dphi1)));
                    jac.add_block(VarKey::Pose(b.1), &pose_block(&zero, &(dr_dm * dm_dphi2)));
                }
                padded(&structural_residual(&n1, &m))
            }
        }
    }

    /// The whitened residual in fixed storage (first [`Self::dim`] entries;
    /// no allocation).
    fn whitened_residual_fixed(&self, v: &Values) -> FixedResidual {
        let mut r = self.evaluate(v, None);
        for (x, s) in r.iter_mut().zip(&self.sigmas) {
            *x /= s;
        }
        r
    }

    /// The whitened residual only.
    pub fn whitened_residual(&self, v: &Values) -> DVector<f64> {
        let r = self.whitened_residual_fixed(v);
        DVector::from_column_slice(&r.as_slice()[..self.dim()])
    }

    /// Robust loss at `v` (the factor's share of the graph error).
    pub fn error(&self, v: &Values) -> f64 {
        // Entries past `dim` are zero: the norm of all six is the norm of
        // the residual.
        self.kernel.loss(self.whitened_residual_fixed(v).norm())
    }

    /// Whitened residual and Jacobian blocks at `v` (no robust weight),
    /// written into `out` (no allocation).
    pub fn linearize_into(&self, v: &Values, out: &mut FixedLinearized) {
        let r = self.evaluate(v, Some(out));
        out.residual = r;
        for (i, s) in self.sigmas.iter().enumerate().take(out.rows) {
            out.residual[i] /= s;
            for j in out.blocks[..out.count].iter_mut() {
                j.row_mut(i).scale_mut(1.0 / s);
            }
        }
    }

    /// Whitened residual and Jacobian blocks at `v` (no robust weight), in
    /// heap storage.
    pub fn linearize(&self, v: &Values) -> Linearized {
        let mut out = FixedLinearized::default();
        self.linearize_into(v, &mut out);
        out.to_dynamic()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::lie::retract_pose;
    use nalgebra::{Point3, Translation3, UnitQuaternion, Vector6};

    fn pose(t: [f64; 3], r: [f64; 3]) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(t[0], t[1], t[2]),
            UnitQuaternion::from_scaled_axis(Vector3::new(r[0], r[1], r[2])),
        )
    }

    fn values() -> Values {
        Values {
            poses: vec![
                pose([0.2, -0.1, 0.3], [0.1, 0.05, 0.4]),
                pose([1.5, 0.4, 0.2], [-0.05, 0.1, 0.9]),
                pose([2.4, 1.1, 0.1], [0.02, -0.08, 1.3]),
            ],
            planes: vec![
                Plane::from_normal_distance(&Vector3::new(0.1, 0.98, 0.05), 1.4).unwrap(),
                Plane::from_normal_distance(&Vector3::new(0.97, -0.1, 0.1), -2.5).unwrap(),
                Plane::from_normal_distance(&Vector3::new(0.05, 0.02, 1.0), 0.6).unwrap(),
            ],
        }
    }

    fn moved(v: &Values, key: VarKey, k: usize, h: f64) -> Values {
        let mut out = v.clone();
        match key {
            VarKey::Pose(i) => {
                let mut xi = Vector6::zeros();
                xi[k] = h;
                out.poses[i] = retract_pose(&v.poses[i], &xi);
            }
            VarKey::Plane(j) => {
                let mut d = Vector3::zeros();
                d[k] = h;
                out.planes[j] = v.planes[j].retract(&d);
            }
        }
        out
    }

    fn check_jacobians(f: &Factor, v: &Values) {
        let lin = f.linearize(v);
        assert_eq!(
            lin.blocks
                .iter()
                .map(|(k, _)| *k)
                .collect::<std::collections::BTreeSet<_>>(),
            f.keys().into_iter().collect(),
            "{:?}",
            f.kind
        );
        let h = 1e-6;
        for (key, j) in &lin.blocks {
            for k in 0..key.dim() {
                let plus = f.whitened_residual(&moved(v, *key, k, h));
                let minus = f.whitened_residual(&moved(v, *key, k, -h));
                let col = (plus - minus) / (2.0 * h);
                let err = (&col - j.column(k)).norm();
                assert!(
                    err < 1e-5 * (1.0 + col.norm()),
                    "{:?} {key:?} column {k}: numeric {col} analytic {}",
                    f.kind,
                    j.column(k)
                );
            }
        }
    }

    fn factor(kind: FactorKind, dim: usize) -> Factor {
        Factor {
            kind,
            sigmas: (0..dim).map(|i| 0.1 + 0.05 * i as f64).collect(),
            kernel: RobustKernel::None,
        }
    }

    #[test]
    fn plane_factor_jacobians_match_finite_differences() {
        let v = values();
        let measured = Plane::from_normal_distance(&Vector3::new(0.2, 0.95, -0.1), 1.1).unwrap();
        // Relative (ternary), with the measurement's sign flipped too, and
        // the unary case (observed from its base pose).
        for (base, pose, m) in [
            (0, 2, measured),
            (1, 0, measured.canonical()),
            (1, 1, measured),
        ] {
            let m = if base == 1 {
                Plane::from_coords(&-m.coords()).unwrap()
            } else {
                m
            };
            let f = factor(
                FactorKind::PlaneObservation {
                    base,
                    pose,
                    plane: 0,
                    measured: m,
                },
                3,
            );
            check_jacobians(&f, &v);
        }
    }

    #[test]
    fn structural_factor_jacobians_match_finite_differences() {
        let v = values();
        for (a, b) in [((0, 0), (1, 2)), ((0, 1), (2, 1)), ((2, 0), (1, 2))] {
            check_jacobians(&factor(FactorKind::Perpendicular { a, b }, 1), &v);
            check_jacobians(&factor(FactorKind::Parallel { a, b }, 3), &v);
        }
    }

    #[test]
    fn pose_factor_jacobians_match_finite_differences() {
        let v = values();
        let measured = pose([1.1, 0.3, -0.1], [0.05, 0.02, 0.45]);
        check_jacobians(
            &factor(
                FactorKind::Odometry {
                    from: 0,
                    to: 1,
                    measured,
                },
                6,
            ),
            &v,
        );
        check_jacobians(
            &factor(
                FactorKind::PosePrior {
                    pose: 2,
                    prior: pose([2.0, 1.0, 0.0], [0.0, 0.0, 1.2]),
                },
                6,
            ),
            &v,
        );
    }

    #[test]
    fn doppler_translation_jacobians_match_finite_differences() {
        let v = values();
        // A full (correlated) square-root information, as from a rotated
        // covariance.
        let w = Matrix3::new(8.0, 1.5, -0.7, 0.0, 5.0, 2.0, 0.0, 0.0, 12.0);
        for (from, to) in [(0, 1), (2, 0), (1, 2)] {
            let f = Factor {
                kind: FactorKind::DopplerTranslation {
                    from,
                    to,
                    measured: Vector3::new(1.2, 0.4, -0.1),
                    sqrt_information: w,
                },
                sigmas: vec![1.0; 3],
                kernel: RobustKernel::None,
            };
            check_jacobians(&f, &v);
        }
    }

    #[test]
    fn a_doppler_translation_is_exact_for_the_true_motion_and_ignores_rotation_of_the_later_pose() {
        let mut v = values();
        let local = v.poses[0].inverse() * Point3::from(v.poses[1].translation.vector);
        let f = Factor {
            kind: FactorKind::DopplerTranslation {
                from: 0,
                to: 1,
                measured: local.coords,
                sqrt_information: Matrix3::identity() * 10.0,
            },
            sigmas: vec![1.0; 3],
            kernel: RobustKernel::None,
        };
        assert!(f.whitened_residual(&v).norm() < 1e-12);
        v.poses[1].rotation = UnitQuaternion::from_scaled_axis(Vector3::new(0.3, -0.2, 1.0));
        assert!(f.whitened_residual(&v).norm() < 1e-12);
        v.poses[1].translation.vector.x += 0.1;
        assert!(f.whitened_residual(&v).norm() > 0.5);
    }

    #[test]
    fn the_error_only_residual_equals_the_linearized_residual() {
        let v = values();
        let measured = Plane::from_normal_distance(&Vector3::new(0.2, 0.95, -0.1), 1.1).unwrap();
        let kinds = [
            (
                FactorKind::PlaneObservation {
                    base: 0,
                    pose: 2,
                    plane: 1,
                    measured,
                },
                3,
            ),
            (
                FactorKind::PlaneObservation {
                    base: 1,
                    pose: 1,
                    plane: 0,
                    measured,
                },
                3,
            ),
            (
                FactorKind::Perpendicular {
                    a: (0, 0),
                    b: (1, 2),
                },
                1,
            ),
            (
                FactorKind::Parallel {
                    a: (0, 1),
                    b: (2, 1),
                },
                3,
            ),
            (
                FactorKind::Odometry {
                    from: 0,
                    to: 1,
                    measured: pose([1.1, 0.3, -0.1], [0.05, 0.02, 0.45]),
                },
                6,
            ),
        ];
        for (kind, dim) in kinds {
            let f = factor(kind, dim);
            let lin = f.linearize(&v);
            assert_eq!(f.whitened_residual(&v), lin.residual, "{:?}", f.kind);
            assert_eq!(lin.residual.len(), dim);
        }
    }

    #[test]
    fn structural_factors_in_one_base_pose_do_not_depend_on_it() {
        let mut v = values();
        let f = factor(
            FactorKind::Perpendicular {
                a: (0, 1),
                b: (2, 1),
            },
            1,
        );
        assert_eq!(f.keys(), vec![VarKey::Plane(0), VarKey::Plane(2)]);
        let before = f.whitened_residual(&v);
        assert!(before.norm() > 1e-3);
        v.poses[1].rotation = UnitQuaternion::from_scaled_axis(Vector3::new(0.4, -0.3, 2.0));
        assert!((f.whitened_residual(&v) - before).norm() < 1e-15);
    }

    #[test]
    fn a_relative_plane_observation_is_exact_for_the_true_plane() {
        let v = values();
        let world = v.planes[0].transformed(&v.poses[0]);
        let seen = world.transformed(&v.poses[2].inverse());
        let f = factor(
            FactorKind::PlaneObservation {
                base: 0,
                pose: 2,
                plane: 0,
                measured: seen,
            },
            3,
        );
        assert!(f.whitened_residual(&v).norm() < 1e-12);
    }
}
