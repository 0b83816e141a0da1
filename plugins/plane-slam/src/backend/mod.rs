//! The back end: the estimation problem and its solvers, with no knowledge
//! of depth images, submaps or planes' origins.
//!
//! - the variables' manifolds: [`lie`] (SO(3) / pose retraction) and
//!   [`plane`] (infinite planes on S^3);
//! - the [`factor`]s (residuals, analytic Jacobians), the robust kernels
//!   they are weighted by ([`robust_kernel`]) and the [`factor_graph`] of
//!   them;
//! - the solving: [`normal_equations`] assembled block by block, one damped
//!   trial step by dense Cholesky ([`damped_cholesky`]), our
//!   [`levenberg_marquardt`], all behind the [`solver`] interface, with
//!   factrs' optimiser behind the same interface (`factrs_solver`, cargo
//!   feature `factrs`).

pub mod damped_cholesky;
pub mod factor;
pub mod factor_graph;
#[cfg(feature = "factrs")]
pub mod factrs_solver;
pub mod levenberg_marquardt;
pub mod lie;
pub mod normal_equations;
pub mod plane;
pub mod robust_kernel;
pub mod solver;
