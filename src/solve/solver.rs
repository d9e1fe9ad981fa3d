//! The solvers `identify` can use, and what every one of them returns.
//!
//! Every solver works on a [`Problem`] (any measurement kind) from a start `x0` and returns a
//! [`Solution`]: the parameters, whether and why it stopped, and the normal equations at the
//! answer (from which the standard deviations and the condition number are computed).
//!
//! Every solver implements [`Solver`]: it solves, and it describes its own convergence criteria
//! and settings for the report ([`Solver::convergence`]), so no caller writes a solver's text.
//! While it runs it may tell an [`Observer`] how far it is (the command line draws a progress
//! bar from that; the library draws nothing). To add a solver, add a variant to [`SolverKind`],
//! implement [`Solver`] for its settings, and map the variant to it where `identify` chooses its
//! solver (`identify::search::solver_for`).

use super::lm::Damping;
use super::{linear, lm, Normal, Problem};
use crate::error::Result;
use serde::Serialize;
use std::sync::Arc;

/// One solver over the one problem definition: Levenberg-Marquardt ([`lm::LmOptions`]), the
/// linear step and ridge ([`linear::LinearOptions`]), the derivative-free searches inside
/// `identify`, and Zhong and Lewis's plane models with the joint plane fit
/// (`measure::planes::solvers`) all implement it.
///
/// `P` names the problems a solver reads ([`Problems`]): any [`Problem`] ([`AnyProblem`], the
/// default), or a problem type of its own when the solver needs more than residuals and
/// Jacobians (the plane models rebuild their linear models from a touch problem's chain, planes
/// and touches). `S` is what it returns: a [`Solution`] (the default), or a type that holds one
/// and what the solver rebuilt beside it ([`Solved`]).
pub trait Solver<P: Problems = AnyProblem, S: Solved = Solution> {
    /// Which solver this is (the report's `solver`).
    fn kind(&self) -> SolverKind;
    /// Minimise the sum of squares of `problem` from `x0`.
    fn solve(&self, problem: &P::Of<'_>, x0: &[f64]) -> Result<S>;
    /// The convergence criteria in force, in words, for the report.
    fn criteria(&self) -> String;
    /// The report's record of how `solved` converged: the criterion that stopped it, the
    /// criteria in force and the solver's settings that shape it.
    fn convergence(&self, solved: &S) -> Convergence {
        let stop = solved.solution().stop;
        Convergence {
            stop,
            reason: stop.describe().to_string(),
            criteria: self.criteria(),
            damping: None,
            ridge: None,
        }
    }
}

/// The problems a [`Solver`] reads: `Of<'p>` is the problem type, borrowing for `'p`.
pub trait Problems {
    /// The problem type.
    type Of<'p>: ?Sized;
}

/// Any [`Problem`]: what the least-squares solvers and the searches read.
#[derive(Debug, Clone, Copy)]
pub struct AnyProblem;

impl Problems for AnyProblem {
    type Of<'p> = dyn Problem + 'p;
}

/// What a [`Solver`] returns: a [`Solution`], possibly with what the solver rebuilt beside it.
pub trait Solved {
    /// The solution.
    fn solution(&self) -> &Solution;
}

impl Solved for Solution {
    fn solution(&self) -> &Solution {
        self
    }
}

/// The convergence criteria in force and the one that stopped the solver.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Convergence {
    /// Which criterion stopped the solver.
    pub stop: Stop,
    /// The same in words.
    pub reason: String,
    /// The criteria, in words.
    pub criteria: String,
    /// Damping law (lm).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub damping: Option<Damping>,
    /// Ridge coefficient (linear).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ridge: Option<f64>,
}

impl Solver for lm::LmOptions {
    fn kind(&self) -> SolverKind {
        SolverKind::Lm
    }
    fn solve(&self, problem: &dyn Problem, x0: &[f64]) -> Result<Solution> {
        lm::solve(problem, x0, self)
    }
    fn criteria(&self) -> String {
        format!(
            "converged when an accepted step lowers the sum of squares by less than {:e} of it, or the column-scaled step is below {:e} of the scaled parameters, or every Jacobian column's cosine with the residuals is below {:e}, or (point and pose residuals) the Gauss-Newton step would change the residuals by no more than their rounding ({} units in the last place of the largest measured coordinate); at most {} iterations",
            self.ftol, self.xtol, self.gtol, lm::ROUNDING_ULPS, self.max_iterations
        )
    }
    fn convergence(&self, solved: &Solution) -> Convergence {
        let stop = solved.stop;
        Convergence {
            stop,
            reason: stop.describe().to_string(),
            criteria: self.criteria(),
            damping: Some(self.damping),
            ridge: None,
        }
    }
}

impl Solver for linear::LinearOptions {
    fn kind(&self) -> SolverKind {
        SolverKind::Linear
    }
    fn solve(&self, problem: &dyn Problem, x0: &[f64]) -> Result<Solution> {
        linear::solve(problem, x0, self)
    }
    fn criteria(&self) -> String {
        "one linearised least-squares step from the start model (Zhong and Lewis eq. 4; eq. 17 with a ridge); no iteration".to_string()
    }
    fn convergence(&self, solved: &Solution) -> Convergence {
        let stop = solved.stop;
        Convergence {
            stop,
            reason: stop.describe().to_string(),
            criteria: self.criteria(),
            damping: None,
            ridge: self.ridge,
        }
    }
}

/// What a running solver tells whoever watches it. The command line feeds a progress bar from
/// it; the library never draws one.
pub trait Observer: Send + Sync {
    /// Solver `name` finished iteration `iteration` of `total`; the best cost so far is `best`
    /// (in the robot file's length unit).
    fn iteration(&self, name: &str, iteration: usize, total: usize, best: f64);
    /// Solver `name` is done.
    fn finish(&self, name: &str);
}

/// An [`Observer`] that ignores everything (the default).
pub struct Silent;

impl Observer for Silent {
    fn iteration(&self, _: &str, _: usize, _: usize, _: f64) {}
    fn finish(&self, _: &str) {}
}

/// An [`Observer`] a configuration can carry and clone.
#[derive(Clone)]
pub struct SharedObserver(pub Arc<dyn Observer>);

impl Default for SharedObserver {
    fn default() -> Self {
        SharedObserver(Arc::new(Silent))
    }
}

impl std::fmt::Debug for SharedObserver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("SharedObserver")
    }
}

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
    /// Whether it fits error-model terms with the chain (lm, linear) or only the geometric
    /// parameters (the searches).
    pub fn fits_terms(self) -> bool {
        !self.is_metaheuristic()
    }
    /// The solver that fits a fuller parameter set to compare the chosen one with: itself, or lm
    /// for a search (a derivative-free search of the full set would be slow, and is not what is
    /// being compared).
    pub fn for_comparison(self) -> SolverKind {
        if self.is_metaheuristic() {
            SolverKind::Lm
        } else {
            self
        }
    }
    /// What to try when a fit of this solver ended worse than its start model (the end of the
    /// warning).
    pub fn worse_advice(self) -> &'static str {
        if self.is_metaheuristic() {
            "; use --solver lm, or --polish, or more --iterations / a larger --population"
        } else {
            "; check the log for outliers and the parameter set"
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
    /// Who watches the solver run (a progress bar on the command line).
    pub observer: SharedObserver,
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
    /// The Gauss-Newton step would change the residuals by no more than their floating-point
    /// rounding ([`lm::rounding_floor`]): no step can lower the sum of squares further.
    Rounding,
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
            Stop::Rounding => {
                "the remaining step is at the floating-point rounding floor of the residuals"
            }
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
    /// What a derivative-free search did (de, pso, abc, gsa), for the report.
    pub search: Option<super::metaheuristic::SearchRecord>,
}

impl Solution {
    /// Whether the solver converged.
    pub fn converged(&self) -> bool {
        self.stop.converged()
    }
}

/// Run the least-squares solver `kind` (lm or linear) on `problem` from `x0`; the searches
/// (de, pso, abc, gsa) need the parameters' units and run through `identify::search`.
pub fn solve(
    kind: SolverKind,
    problem: &dyn Problem,
    x0: &[f64],
    opts: &SolverOptions,
) -> Result<Solution> {
    match kind {
        SolverKind::Lm => opts.lm.solve(problem, x0),
        SolverKind::Linear => opts.linear.solve(problem, x0),
        SolverKind::De | SolverKind::Pso | SolverKind::Abc | SolverKind::Gsa => {
            Err(crate::error::Error::Failed(format!(
                "--solver {} searches a box whose sides depend on each parameter's unit; it runs through pipeline::identify (metaheuristic::identify_search)",
                kind.name()
            )))
        }
    }
}
