//! The solvers `identify` can use, and what every one of them returns.
//!
//! Every solver works on a [`Problem`] (any measurement kind) from a start `x0` and returns a
//! [`Solution`]: the parameters, whether and why it stopped, and the normal equations at the
//! answer (from which the standard deviations and the condition number are computed). To add a
//! solver, add a variant to [`SolverKind`] and an arm to [`solve`].

use super::{linear, lm, Normal, Problem};
use crate::error::Result;
use serde::Serialize;

/// Which search `identify` runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum SolverKind {
    /// Levenberg-Marquardt with the analytic Jacobian ([`lm::solve`]).
    Lm,
    /// One linearised least-squares step, optionally regularised ([`linear::solve`]).
    Linear,
    /// Differential evolution ([`super::de`]).
    De,
    /// Particle swarm optimisation ([`super::pso`]).
    Pso,
    /// Artificial bee colony ([`super::abc`]).
    Abc,
    /// Gravitational search ([`super::gsa`]).
    Gsa,
}

impl SolverKind {
    /// The name used on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            SolverKind::Lm => "lm",
            SolverKind::Linear => "linear",
            SolverKind::De => "de",
            SolverKind::Pso => "pso",
            SolverKind::Abc => "abc",
            SolverKind::Gsa => "gsa",
        }
    }
    /// Whether this is a derivative-free search over a box ([`super::metaheuristic`]).
    pub fn is_metaheuristic(self) -> bool {
        matches!(
            self,
            SolverKind::De | SolverKind::Pso | SolverKind::Abc | SolverKind::Gsa
        )
    }
}

/// The settings of every solver; each reads its own part.
#[derive(Debug, Clone, Default)]
pub struct SolverOptions {
    /// Levenberg-Marquardt settings.
    pub lm: lm::LmOptions,
    /// One-step linear settings.
    pub linear: linear::LinearOptions,
    /// Derivative-free search settings (de, pso, abc, gsa).
    pub meta: super::metaheuristic::SearchOptions,
}

/// Why a solver stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Stop {
    /// The scaled gradient (cosine between the residual and every Jacobian column) fell below
    /// the gradient tolerance.
    Gradient,
    /// The scaled step fell below the step tolerance relative to the scaled parameters.
    Step,
    /// An accepted step reduced the sum of squares by less than the relative cost tolerance, or
    /// the Gauss-Newton step's predicted reduction is below half of it.
    Cost,
    /// The residuals are zero to rounding.
    ZeroResidual,
    /// One linearised step was taken, as the method prescribes.
    OneStep,
    /// The iteration limit was reached before any criterion held.
    MaxIterations,
    /// No step reduced the cost although the damping grew to its limit.
    Stalled,
    /// A derivative-free search ran all its iterations (it has no convergence test).
    Budget,
}

impl Stop {
    /// Whether this stop counts as convergence.
    pub fn converged(self) -> bool {
        !matches!(self, Stop::MaxIterations | Stop::Stalled)
    }
    /// A sentence for summaries.
    pub fn describe(self) -> &'static str {
        match self {
            Stop::Gradient => {
                "the gradient vanished (every Jacobian column is orthogonal to the residuals)"
            }
            Stop::Step => "the step became negligible relative to the parameters",
            Stop::Cost => "the sum of squares stopped decreasing",
            Stop::ZeroResidual => "the residuals are zero to rounding",
            Stop::OneStep => "one linearised least-squares step (by definition)",
            Stop::MaxIterations => "the iteration limit was reached before convergence",
            Stop::Stalled => {
                "no step reduced the sum of squares although the damping reached its limit"
            }
            Stop::Budget => "the derivative-free search ran all its iterations",
        }
    }
}

/// What a solver found.
#[derive(Debug, Clone)]
pub struct Solution {
    /// The parameters (offsets from the start chain, mm and rad).
    pub x: Vec<f64>,
    /// Why it stopped.
    pub stop: Stop,
    /// Iterations (normal-equation evaluations after the first).
    pub iterations: usize,
    /// Sum of squared residuals at the start, where the solver evaluated it (a warm-started
    /// Levenberg-Marquardt run never evaluates the whole problem there).
    pub ssr_start: Option<f64>,
    /// The normal equations at `x` (their `ssr` is the final sum of squares).
    pub normal: Normal,
}

impl Solution {
    /// Whether the solver converged.
    pub fn converged(&self) -> bool {
        self.stop.converged()
    }
}

/// Run the chosen solver on `problem` from `x0`.
pub fn solve(
    kind: SolverKind,
    problem: &dyn Problem,
    x0: &[f64],
    opts: &SolverOptions,
) -> Result<Solution> {
    match kind {
        SolverKind::Lm => lm::solve(problem, x0, &opts.lm),
        SolverKind::Linear => linear::solve(problem, x0, &opts.linear),
        SolverKind::De | SolverKind::Pso | SolverKind::Abc | SolverKind::Gsa => {
            Err(crate::error::Error::Failed(format!(
                "--solver {} searches a box whose sides depend on each parameter's unit; it runs through run::identify (metaheuristic::identify_search)",
                kind.name()
            )))
        }
    }
}
