//! Our factor graph solved by [factrs](https://crates.io/crates/factrs)
//! (CMU RPL: Lie-group variables, residuals differentiated by forward-mode
//! dual numbers, Levenberg-Marquardt over faer's sparse Cholesky), behind
//! our [`GraphSolver`] trait, so the two optimisers can be compared on the
//! same exported graphs (cargo feature `factrs`).
//!
//! Mapping:
//! - poses are factrs `SE3` (retraction `T Exp(xi)` with SE(3)'s own
//!   exponential; ours moves `t + R rho`, equal to first order);
//! - planes are factrs `SO3`: a unit quaternion is exactly a point of S^3
//!   and factrs retracts it by `q * exp(xi)`, `exp(xi) = (sin(|xi|/2)
//!   xi/|xi|, cos(|xi|/2))`, which is our `pi * Exp(delta)` with
//!   `xi = 2 delta` (the same curve, the tangent scaled by two);
//! - each factor kind is a residual written once, generic over the dual
//!   number type, with the same formula as [`crate::backend::factor`] (so the graph
//!   errors agree); sigmas become a diagonal `GaussianNoise`, kernels
//!   factrs' `Huber` / `Cauchy` (same losses as ours).
//!
//! Differences that remain: factrs' LM starts at `lambda = 1e-10` (fixed in
//! the crate; ours 1e-5), accepts a step only when the gain ratio exceeds
//! 1e-3, and stops with `FailedToStep` when `lambda` passes 1e5; then the
//! last accepted values are kept (read through an observer).

use crate::backend::factor::{FactorKind, Values};
use crate::backend::factor_graph::FactorGraph;
use crate::backend::plane::Plane;
use crate::backend::robust_kernel::RobustKernel;
use crate::backend::solver::{GraphSolver, SolveError, SolveReport};
use factrs::containers::{FactorBuilder, Graph, Values as FactrsValues};
use factrs::linalg::{ForwardProp, Numeric, VectorX};
use factrs::noise::GaussianNoise;
use factrs::optimizers::{
    BaseOptParams, LevenMarquardt, LevenParams, OptError, OptObserver, Optimizer,
};
use factrs::residuals::{Residual1, Residual2, Residual3, Residual4};
use factrs::robust::{Cauchy, Huber, L2};
use factrs::variables::{MatrixLieGroup, SE3, SO3, Variable};
use nalgebra::{
    Const, Isometry3, Matrix3, Quaternion, SVector, Translation3, UnitQuaternion, Vector3, Vector4,
};
use std::cell::RefCell;
use std::rc::Rc;
use std::time::Instant;

/// factrs' typed keys: `X(i)` is pose `i`, `P(j)` plane `j`.
mod symbols {
    #![allow(missing_docs)]
    use factrs::assign_symbols;
    use factrs::variables::{SE3, SO3};
    assign_symbols!(X: SE3; P: SO3);
}
use symbols::{P, X};

/// Settings of the factrs Levenberg-Marquardt (the ones factrs exposes).
#[derive(Clone, Debug, PartialEq)]
pub struct FactrsLevenbergMarquardt {
    /// Most outer iterations.
    pub max_iterations: usize,
    /// Stop when the error falls by less than this fraction.
    pub relative_tolerance: f64,
    /// Stop when the error falls by less than this.
    pub absolute_tolerance: f64,
}

impl Default for FactrsLevenbergMarquardt {
    fn default() -> Self {
        FactrsLevenbergMarquardt {
            max_iterations: 50,
            relative_tolerance: 1e-6,
            absolute_tolerance: 1e-10,
        }
    }
}

fn se3_of(pose: &Isometry3<f64>) -> SE3 {
    let q = pose.rotation.quaternion();
    SE3::from_rot_trans(SO3::from_xyzw(q.i, q.j, q.k, q.w), pose.translation.vector)
}

fn isometry_of(pose: &SE3) -> Isometry3<f64> {
    let r = pose.rot();
    let q = UnitQuaternion::from_quaternion(Quaternion::new(r.w(), r.x(), r.y(), r.z()));
    Isometry3::from_parts(Translation3::from(pose.xyz().into_owned()), q)
}

fn s3_of(plane: &Plane) -> SO3 {
    let c = plane.coords();
    SO3::from_xyzw(c[0], c[1], c[2], c[3])
}

fn vec3<T: Numeric>(v: &VectorX<T>) -> Vector3<T> {
    Vector3::new(v[0], v[1], v[2])
}

fn stack6<T: Numeric>(a: &Vector3<T>, b: &Vector3<T>) -> VectorX<T> {
    VectorX::from_vec(vec![a[0], a[1], a[2], b[0], b[1], b[2]])
}

/// `Log(conj(p) * m)` on S^3 with `p = pred / |pred|` and the sign of `m`
/// aligned to `p` (the formula of [`crate::backend::factor`]'s plane factor).
fn plane_error<T: Numeric>(pred: &Vector4<T>, measured: &Vector4<f64>) -> VectorX<T> {
    let p = pred / pred.norm();
    let m0 = measured.map(T::from);
    let m = if p.dot(&m0) < T::from(0.0) { -m0 } else { m0 };
    // conj(p) = (-p.xyz, p.w); quaternion product, (x, y, z, w) order.
    let (x0, y0, z0, w0) = (-p[0], -p[1], -p[2], p[3]);
    let (x1, y1, z1, w1) = (m[0], m[1], m[2], m[3]);
    let v = Vector3::new(
        w0 * x1 + x0 * w1 + y0 * z1 - z0 * y1,
        w0 * y1 - x0 * z1 + y0 * w1 + z0 * x1,
        w0 * z1 + x0 * y1 - y0 * x1 + z0 * w1,
    );
    let w = w0 * w1 - x0 * x1 - y0 * y1 - z0 * z1;
    let s2 = v.norm_squared();
    let k = if s2 < T::from(1e-18) {
        T::from(1.0) / w
    } else {
        let s = s2.sqrt();
        s.atan2(w) / s
    };
    VectorX::from_vec(vec![k * v[0], k * v[1], k * v[2]])
}

/// The plane `plane` (in pose `base`'s frame) seen from pose `pose`:
/// `(T_b^-1 T_c)^T pi_b`.
fn predicted_plane<T: Numeric>(base: &SE3<T>, pose: &SE3<T>, plane: &SO3<T>) -> Vector4<T> {
    let rb_inv = base.rot().inverse();
    let r_bc = rb_inv.compose(pose.rot());
    let t_bc = rb_inv.apply((pose.xyz() - base.xyz()).as_view());
    let nb = Vector3::new(plane.x(), plane.y(), plane.z());
    let nc = r_bc.inverse().apply(nb.as_view());
    Vector4::new(nc[0], nc[1], nc[2], t_bc.dot(&nb) + plane.w())
}

fn unit_normal<T: Numeric>(plane: &SO3<T>) -> Vector3<T> {
    Vector3::new(plane.x(), plane.y(), plane.z()).normalize()
}

/// Prior on one pose.
#[derive(Clone, Debug)]
struct PosePriorResidual {
    prior: SE3,
}

#[factrs::mark]
impl Residual1 for PosePriorResidual {
    type Differ = ForwardProp<Const<6>>;
    type V1 = SE3;
    type DimIn = Const<6>;
    type DimOut = Const<6>;

    fn residual1<T: Numeric>(&self, v: SE3<T>) -> VectorX<T> {
        let prior = self.prior.cast::<T>();
        let r0t = prior.rot().inverse();
        let rt = r0t.apply((v.xyz() - prior.xyz()).as_view());
        let rr = vec3(&r0t.compose(v.rot()).log());
        stack6(&rt, &rr)
    }
}

/// Odometry between two poses.
#[derive(Clone, Debug)]
struct OdometryResidual {
    measured: SE3,
}

#[factrs::mark]
impl Residual2 for OdometryResidual {
    type Differ = ForwardProp<Const<12>>;
    type V1 = SE3;
    type V2 = SE3;
    type DimIn = Const<12>;
    type DimOut = Const<6>;

    fn residual2<T: Numeric>(&self, from: SE3<T>, to: SE3<T>) -> VectorX<T> {
        let z = self.measured.cast::<T>();
        let ri_inv = from.rot().inverse();
        let local = ri_inv.apply((to.xyz() - from.xyz()).as_view());
        let rz_inv = z.rot().inverse();
        let rt = rz_inv.apply((local - z.xyz()).as_view());
        let rr = vec3(&rz_inv.compose(&ri_inv).compose(to.rot()).log());
        stack6(&rt, &rr)
    }
}

/// Translation between two poses in the earlier pose's frame from the
/// integrated Doppler velocity, whitened by its square-root information:
/// `W (R_from^T (t_to - t_from) - d)` (its noise model is then unit).
#[derive(Clone, Debug)]
struct DopplerTranslationResidual {
    measured: Vector3<f64>,
    sqrt_information: Matrix3<f64>,
}

#[factrs::mark]
impl Residual2 for DopplerTranslationResidual {
    type Differ = ForwardProp<Const<12>>;
    type V1 = SE3;
    type V2 = SE3;
    type DimIn = Const<12>;
    type DimOut = Const<3>;

    fn residual2<T: Numeric>(&self, from: SE3<T>, to: SE3<T>) -> VectorX<T> {
        let local = from
            .rot()
            .inverse()
            .apply((to.xyz() - from.xyz()).as_view());
        let w = self.sqrt_information.map(T::from);
        let r = w * (local - self.measured.map(T::from));
        VectorX::from_vec(vec![r[0], r[1], r[2]])
    }
}

/// A plane seen from its own base pose (unary on the plane).
#[derive(Clone, Debug)]
struct PlaneInBaseResidual {
    measured: Vector4<f64>,
}

#[factrs::mark]
impl Residual1 for PlaneInBaseResidual {
    type Differ = ForwardProp<Const<3>>;
    type V1 = SO3;
    type DimIn = Const<3>;
    type DimOut = Const<3>;

    fn residual1<T: Numeric>(&self, plane: SO3<T>) -> VectorX<T> {
        let pi = Vector4::new(plane.x(), plane.y(), plane.z(), plane.w());
        plane_error(&pi, &self.measured)
    }
}

/// The relative plane factor: base pose, observing pose, plane.
#[derive(Clone, Debug)]
struct RelativePlaneResidual {
    measured: Vector4<f64>,
}

#[factrs::mark]
impl Residual3 for RelativePlaneResidual {
    type Differ = ForwardProp<Const<15>>;
    type V1 = SE3;
    type V2 = SE3;
    type V3 = SO3;
    type DimIn = Const<15>;
    type DimOut = Const<3>;

    fn residual3<T: Numeric>(&self, base: SE3<T>, pose: SE3<T>, plane: SO3<T>) -> VectorX<T> {
        plane_error(&predicted_plane(&base, &pose, &plane), &self.measured)
    }
}

/// `n1 . m` (perpendicular) or `n1 x m` (parallel), `m = R1^T R2 n2`.
fn structural<T: Numeric>(
    parallel: bool,
    n1: &Vector3<T>,
    r12: Option<&SO3<T>>,
    n2: &Vector3<T>,
) -> VectorX<T> {
    let m = match r12 {
        Some(r) => r.apply(n2.as_view()),
        None => *n2,
    };
    if parallel {
        let c = n1.cross(&m);
        VectorX::from_vec(vec![c[0], c[1], c[2]])
    } else {
        VectorX::from_vec(vec![n1.dot(&m)])
    }
}

macro_rules! structural_residuals {
    ($four:ident, $two:ident, $parallel:expr, $dim:literal, $what:literal) => {
        #[doc = concat!("The normals of two planes in different base poses are ", $what, ".")]
        #[derive(Clone, Debug)]
        struct $four;

        #[factrs::mark]
        impl Residual4 for $four {
            type Differ = ForwardProp<Const<18>>;
            type V1 = SO3;
            type V2 = SE3;
            type V3 = SO3;
            type V4 = SE3;
            type DimIn = Const<18>;
            type DimOut = Const<$dim>;

            fn residual4<T: Numeric>(
                &self,
                a: SO3<T>,
                pose_a: SE3<T>,
                b: SO3<T>,
                pose_b: SE3<T>,
            ) -> VectorX<T> {
                let r12 = pose_a.rot().inverse().compose(pose_b.rot());
                structural($parallel, &unit_normal(&a), Some(&r12), &unit_normal(&b))
            }
        }

        #[doc = concat!("The normals of two planes in one base pose are ", $what, ".")]
        #[derive(Clone, Debug)]
        struct $two;

        #[factrs::mark]
        impl Residual2 for $two {
            type Differ = ForwardProp<Const<6>>;
            type V1 = SO3;
            type V2 = SO3;
            type DimIn = Const<6>;
            type DimOut = Const<$dim>;

            fn residual2<T: Numeric>(&self, a: SO3<T>, b: SO3<T>) -> VectorX<T> {
                structural($parallel, &unit_normal(&a), None, &unit_normal(&b))
            }
        }
    };
}

structural_residuals!(
    PerpendicularResidual,
    PerpendicularSameBaseResidual,
    false,
    1,
    "perpendicular"
);
structural_residuals!(
    ParallelResidual,
    ParallelSameBaseResidual,
    true,
    3,
    "parallel"
);

/// Why a graph cannot be handed to factrs.
#[derive(Clone, Debug, PartialEq)]
pub enum FactrsGraphError {
    /// Factor `index` has `found` sigmas where its residual has `expected`.
    SigmaCount {
        /// The factor.
        index: usize,
        /// Its residual dimension.
        expected: usize,
        /// The sigmas given.
        found: usize,
    },
    /// More variables of one kind than factrs' 32-bit symbol indices hold.
    TooManyVariables,
}

impl std::fmt::Display for FactrsGraphError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::SigmaCount {
                index,
                expected,
                found,
            } => write!(f, "factor {index} has {found} sigmas, expected {expected}"),
            Self::TooManyVariables => f.write_str("more than 2^32 variables of one kind"),
        }
    }
}

impl std::error::Error for FactrsGraphError {}

fn finish<const D: usize>(
    builder: FactorBuilder<D>,
    sigmas: &[f64],
    kernel: RobustKernel,
) -> factrs::containers::Factor
where
    GaussianNoise<D>: factrs::noise::NoiseModel<Dim = Const<D>>,
    factrs::noise::UnitNoise<D>: factrs::noise::NoiseModel,
{
    let noise =
        GaussianNoise::<D>::from_vec_sigma(SVector::<f64, D>::from_column_slice(sigmas).as_view());
    let builder = builder.noise(noise);
    match kernel {
        RobustKernel::None => builder.robust(L2),
        RobustKernel::Huber(k) => builder.robust(Huber::new(k)),
        RobustKernel::Cauchy(k) => builder.robust(Cauchy::new(k)),
    }
    .build()
}

fn symbol_index(i: usize) -> Result<u32, FactrsGraphError> {
    u32::try_from(i).map_err(|_| FactrsGraphError::TooManyVariables)
}

/// Our graph as a factrs graph (the same residuals, sigmas and kernels).
pub fn factrs_graph(graph: &FactorGraph) -> Result<Graph, FactrsGraphError> {
    let mut out = Graph::new();
    for (index, f) in graph.factors.iter().enumerate() {
        if f.sigmas.len() != f.dim() {
            return Err(FactrsGraphError::SigmaCount {
                index,
                expected: f.dim(),
                found: f.sigmas.len(),
            });
        }
        let x = |i: usize| symbol_index(i).map(X);
        let p = |j: usize| symbol_index(j).map(P);
        let (s, k) = (f.sigmas.as_slice(), f.kernel);
        let factor = match &f.kind {
            FactorKind::PosePrior { pose, prior } => finish(
                FactorBuilder::new1(
                    PosePriorResidual {
                        prior: se3_of(prior),
                    },
                    x(*pose)?,
                ),
                s,
                k,
            ),
            FactorKind::Odometry { from, to, measured } => finish(
                FactorBuilder::new2(
                    OdometryResidual {
                        measured: se3_of(measured),
                    },
                    x(*from)?,
                    x(*to)?,
                ),
                s,
                k,
            ),
            FactorKind::DopplerTranslation {
                from,
                to,
                measured,
                sqrt_information,
            } => finish(
                FactorBuilder::new2(
                    DopplerTranslationResidual {
                        measured: *measured,
                        sqrt_information: *sqrt_information,
                    },
                    x(*from)?,
                    x(*to)?,
                ),
                s,
                k,
            ),
            FactorKind::PlaneObservation {
                base,
                pose,
                plane,
                measured,
            } if base == pose => finish(
                FactorBuilder::new1(
                    PlaneInBaseResidual {
                        measured: *measured.coords(),
                    },
                    p(*plane)?,
                ),
                s,
                k,
            ),
            FactorKind::PlaneObservation {
                base,
                pose,
                plane,
                measured,
            } => finish(
                FactorBuilder::new3(
                    RelativePlaneResidual {
                        measured: *measured.coords(),
                    },
                    x(*base)?,
                    x(*pose)?,
                    p(*plane)?,
                ),
                s,
                k,
            ),
            FactorKind::Perpendicular { a, b } if a.1 == b.1 => finish(
                FactorBuilder::new2(PerpendicularSameBaseResidual, p(a.0)?, p(b.0)?),
                s,
                k,
            ),
            FactorKind::Perpendicular { a, b } => finish(
                FactorBuilder::new4(PerpendicularResidual, p(a.0)?, x(a.1)?, p(b.0)?, x(b.1)?),
                s,
                k,
            ),
            FactorKind::Parallel { a, b } if a.1 == b.1 => finish(
                FactorBuilder::new2(ParallelSameBaseResidual, p(a.0)?, p(b.0)?),
                s,
                k,
            ),
            FactorKind::Parallel { a, b } => finish(
                FactorBuilder::new4(ParallelResidual, p(a.0)?, x(a.1)?, p(b.0)?, x(b.1)?),
                s,
                k,
            ),
        };
        out.add_factor(factor);
    }
    Ok(out)
}

/// Our values as factrs values.
pub fn factrs_values(values: &Values) -> Result<FactrsValues, FactrsGraphError> {
    let mut out = FactrsValues::new();
    for (i, pose) in values.poses.iter().enumerate() {
        out.insert(X(symbol_index(i)?), se3_of(pose));
    }
    for (j, plane) in values.planes.iter().enumerate() {
        out.insert(P(symbol_index(j)?), s3_of(plane));
    }
    Ok(out)
}

/// Copies factrs values back into ours (variables missing there are kept).
fn read_back(from: &FactrsValues, into: &mut Values) -> Result<(), FactrsGraphError> {
    for i in 0..into.poses.len() {
        if let Some(p) = from.get(X(symbol_index(i)?)) {
            into.poses[i] = isometry_of(p);
        }
    }
    for j in 0..into.planes.len() {
        if let Some(q) = from.get(P(symbol_index(j)?)) {
            let c = Vector4::new(q.x(), q.y(), q.z(), q.w());
            if let Ok(plane) = Plane::from_coords(&c) {
                into.planes[j] = plane;
            }
        }
    }
    Ok(())
}

/// Counts factrs' steps and keeps the latest accepted values (factrs
/// returns none when it stops with `FailedToStep`).
#[derive(Clone, Default)]
struct StepRecorder {
    last: Rc<RefCell<Option<(usize, FactrsValues)>>>,
}

impl OptObserver for StepRecorder {
    fn on_step(&self, values: &FactrsValues, time: i64) {
        let step = usize::try_from(time).unwrap_or(0);
        *self.last.borrow_mut() = Some((step, values.clone()));
    }
}

impl GraphSolver for FactrsLevenbergMarquardt {
    fn solve(
        &mut self,
        graph: &FactorGraph,
        values: &mut Values,
    ) -> Result<SolveReport, SolveError> {
        let start = Instant::now();
        if graph.factors.is_empty() {
            return Err(SolveError::EmptyGraph);
        }
        if let Some(i) = graph.dangling(values) {
            return Err(SolveError::DanglingFactor(i));
        }
        // factrs panics on a variable without factors: refuse it first.
        if let Some(k) = graph.unconstrained(values) {
            return Err(SolveError::Unconstrained(k));
        }
        let initial_error = graph.error(values);
        if !initial_error.is_finite() {
            return Err(SolveError::NotFinite);
        }
        let to_solve_error = |e: FactrsGraphError| match e {
            FactrsGraphError::SigmaCount { index, .. } => SolveError::SigmaCount(index),
            FactrsGraphError::TooManyVariables => SolveError::TooManyVariables,
        };
        let fgraph = factrs_graph(graph).map_err(to_solve_error)?;
        let fvalues = factrs_values(values).map_err(to_solve_error)?;
        let params = LevenParams {
            base: BaseOptParams {
                max_iterations: self.max_iterations,
                error_tol_relative: self.relative_tolerance,
                error_tol_absolute: self.absolute_tolerance,
                error_tol: 0.0,
            },
            ..LevenParams::default()
        };
        let mut optimizer = LevenMarquardt::new(params, fgraph);
        let recorder = StepRecorder::default();
        optimizer.add_observer(recorder.clone());
        let solved = match optimizer.optimize(fvalues) {
            Ok(v) | Err(OptError::MaxIterations(v)) => Some(v),
            Err(OptError::FailedToStep) | Err(OptError::InvalidSystem) => None,
        };
        let last = recorder.last.borrow_mut().take();
        let iterations = last.as_ref().map_or(0, |(i, _)| *i);
        match (solved, last) {
            (Some(v), _) | (None, Some((_, v))) => {
                read_back(&v, values).map_err(to_solve_error)?;
            }
            (None, None) => {}
        }
        let final_error = graph.error(values);
        if !final_error.is_finite() {
            return Err(SolveError::NotFinite);
        }
        Ok(SolveReport {
            iterations,
            initial_error,
            final_error,
            seconds: start.elapsed().as_secs_f64(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::factor::Factor;
    use crate::backend::levenberg_marquardt::LevenbergMarquardt;
    use nalgebra::UnitQuaternion;

    fn pose(x: f64, yaw: f64) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(x, 0.1 * x, 0.8),
            UnitQuaternion::from_scaled_axis(Vector3::new(0.01, 0.0, yaw)),
        )
    }

    /// A corridor seen from four poses, drifted start: factrs and ours must
    /// agree on the start error (same residuals) and reach the same minimum.
    #[test]
    fn factrs_and_ours_agree_on_error_and_minimum() {
        let truth: Vec<_> = (0..4).map(|k| pose(k as f64, 0.05 * k as f64)).collect();
        let world = [
            Plane::from_normal_distance(&Vector3::y(), -1.0).unwrap(),
            Plane::from_normal_distance(&-Vector3::y(), -1.0).unwrap(),
            Plane::from_normal_distance(&Vector3::z(), 0.0).unwrap(),
        ];
        let mut graph = FactorGraph::default();
        let huber = RobustKernel::Huber(1.345);
        graph.add(Factor {
            kind: FactorKind::PosePrior {
                pose: 0,
                prior: truth[0],
            },
            sigmas: vec![1e-3; 6],
            kernel: RobustKernel::None,
        });
        for i in 1..truth.len() {
            graph.add(Factor {
                kind: FactorKind::Odometry {
                    from: i - 1,
                    to: i,
                    measured: truth[i - 1].inverse() * truth[i] * pose(0.05, 0.02),
                },
                sigmas: vec![0.1; 6],
                kernel: huber,
            });
        }
        for (j, w) in world.iter().enumerate() {
            for (i, t) in truth.iter().enumerate() {
                graph.add(Factor {
                    kind: FactorKind::PlaneObservation {
                        base: 0,
                        pose: i,
                        plane: j,
                        measured: w.transformed(&t.inverse()),
                    },
                    sigmas: vec![0.01; 3],
                    kernel: huber,
                });
            }
        }
        // Doppler translations between every other pose, true motion, a
        // correlated square-root information.
        let w = Matrix3::new(20.0, 3.0, 0.0, 0.0, 15.0, -2.0, 0.0, 0.0, 30.0);
        for i in 2..truth.len() {
            let d = truth[i - 2].inverse() * nalgebra::Point3::from(truth[i].translation.vector);
            graph.add(Factor {
                kind: FactorKind::DopplerTranslation {
                    from: i - 2,
                    to: i,
                    measured: d.coords,
                    sqrt_information: w,
                },
                sigmas: vec![1.0; 3],
                kernel: huber,
            });
        }
        for (kind, dim) in [
            (
                FactorKind::Parallel {
                    a: (0, 0),
                    b: (1, 0),
                },
                3,
            ),
            (
                FactorKind::Perpendicular {
                    a: (0, 0),
                    b: (2, 0),
                },
                1,
            ),
        ] {
            graph.add(Factor {
                kind,
                sigmas: vec![0.02; dim],
                kernel: huber,
            });
        }
        let start = Values {
            poses: truth.iter().map(|t| t * pose(0.1, 0.03)).collect(),
            planes: world
                .iter()
                .map(|w| {
                    w.transformed(&truth[0].inverse())
                        .retract(&Vector3::new(0.02, 0.0, -0.01))
                })
                .collect(),
        };
        let fgraph = factrs_graph(&graph).unwrap();
        let fvalues = factrs_values(&start).unwrap();
        let ours = graph.error(&start);
        assert!(ours > 1.0);
        assert!((fgraph.error(&fvalues) - ours).abs() < 1e-9 * ours);

        let mut a = start.clone();
        let ra = LevenbergMarquardt::default().solve(&graph, &mut a).unwrap();
        let mut b = start.clone();
        let rb = FactrsLevenbergMarquardt::default()
            .solve(&graph, &mut b)
            .unwrap();
        assert!(rb.iterations > 0);
        assert!(rb.final_error < 0.1 * rb.initial_error, "{rb:?}");
        assert!(
            (ra.final_error - rb.final_error).abs() < 1e-4 * ra.final_error,
            "ours {ra:?} factrs {rb:?}"
        );
    }
}
