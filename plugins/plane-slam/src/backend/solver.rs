//! Our small solver interface: the SLAM back end calls a [`GraphSolver`],
//! so the optimiser behind it can be swapped (our Levenberg-Marquardt, or
//! factrs' behind the `factrs` feature) without touching the front end.

use crate::backend::factor::{Values, VarKey};
use crate::backend::factor_graph::FactorGraph;
use serde::Serialize;

/// What one solve did.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct SolveReport {
    /// Outer iterations (accepted or final rejected steps).
    pub iterations: usize,
    /// Graph error before.
    pub initial_error: f64,
    /// Graph error after.
    pub final_error: f64,
    /// Wall time, seconds.
    pub seconds: f64,
}

/// Why a solve failed.
#[derive(Clone, Debug, PartialEq)]
pub enum SolveError {
    /// There is nothing to solve.
    EmptyGraph,
    /// A variable has no factor (the problem is singular).
    Unconstrained(VarKey),
    /// Factor `0` refers to a variable that does not exist.
    DanglingFactor(usize),
    /// The error became NaN or infinite.
    NotFinite,
    /// Factor `0` has a number of sigmas other than its residual dimension.
    SigmaCount(usize),
    /// The graph has more variables than the optimiser can index.
    TooManyVariables,
}

impl std::fmt::Display for SolveError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::EmptyGraph => f.write_str("the factor graph has no factors"),
            Self::Unconstrained(k) => write!(f, "variable {k:?} has no factor"),
            Self::DanglingFactor(i) => write!(f, "factor {i} refers to a missing variable"),
            Self::NotFinite => f.write_str("the graph error is not finite"),
            Self::SigmaCount(i) => write!(f, "factor {i} has the wrong number of sigmas"),
            Self::TooManyVariables => f.write_str("too many variables for the optimiser"),
        }
    }
}

impl std::error::Error for SolveError {}

/// A nonlinear least-squares optimiser over a [`FactorGraph`].
pub trait GraphSolver {
    /// Improves `values` in place.
    fn solve(
        &mut self,
        graph: &FactorGraph,
        values: &mut Values,
    ) -> Result<SolveReport, SolveError>;
}
