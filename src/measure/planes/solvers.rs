//! The solvers of probe touches, each a [`Solver`] over the touch problem [`PlaneProblem`]:
//! Levenberg-Marquardt on the joint model of robot and plane parameters ([`JointLm`], wrapped by
//! the robust loss), and Zhong and Lewis's iterated linear models ([`PlanesLinear`], over
//! [`super::linear`]), which eliminate the plane parameters and fit the unknown ones to the
//! calibrated robot's touches afterwards. Both return a [`PlaneSolution`]: the solution and the
//! plane model it is expressed in. [`solver_for`] is the one place a [`SolverKind`] becomes a touch
//! solver; `identify` calls only the trait.

use super::linear::{self, PlanesLinearOptions};
use super::problem::{PlaneModel, PlaneProblem};
use super::Planes;
use crate::error::{Error, Result};
use crate::solve::lm::LmOptions;
use crate::solve::normal_equations;
use crate::solve::robust::{self, RobustFit, RobustOptions};
use crate::solve::solver::{Convergence, Problems, Solution, Solved, Solver, SolverKind};

/// The problems a touch solver reads: [`PlaneProblem`].
#[derive(Debug, Clone, Copy)]
pub struct TouchProblem;

impl Problems for TouchProblem {
    type Of<'p> = PlaneProblem<'p>;
}

/// What a touch solver returns: the solution (robot parameters, then plane parameters of
/// `model`), the plane model those plane parameters belong to, and what a robust fit did.
#[derive(Debug, Clone)]
pub struct PlaneSolution {
    /// The solution.
    pub solution: Solution,
    /// The plane model of the solution's plane parameters: the problem's (the joint fit), or the
    /// one rebuilt from the calibrated robot's touches (the linear models).
    pub model: PlaneModel,
    /// What a robust fit did (the joint fit with a loss other than least squares).
    pub robust: Option<RobustFit>,
    /// Equations the solver fitted: the linear model's rows (the linear models), or the touch
    /// residuals (the joint fit).
    pub equations: usize,
}

impl Solved for PlaneSolution {
    fn solution(&self) -> &Solution {
        &self.solution
    }
}

/// Levenberg-Marquardt on the joint model of robot and plane parameters (one residual
/// `normal . p - offset` per touch), by iteratively reweighted least squares when the loss is
/// robust ([`robust::solve_with`]).
#[derive(Debug, Clone, Copy)]
pub struct JointLm {
    /// The Levenberg-Marquardt settings.
    pub lm: LmOptions,
    /// The loss and its scale.
    pub robust: RobustOptions,
}

impl Solver<TouchProblem, PlaneSolution> for JointLm {
    fn kind(&self) -> SolverKind {
        SolverKind::Lm
    }
    fn solve(&self, problem: &PlaneProblem<'_>, x0: &[f64]) -> Result<PlaneSolution> {
        let (solution, robust) =
            robust::solve_with(problem, x0, problem.data.len(), &self.robust, &|p, x| {
                self.lm.solve(p, x)
            })?;
        Ok(PlaneSolution {
            solution,
            model: problem.model.clone(),
            robust,
            equations: problem.data.len(),
        })
    }
    fn criteria(&self) -> String {
        format!(
            "joint model of robot and plane parameters (residual normal . p - offset per touch); {}",
            Solver::criteria(&self.lm)
        )
    }
    fn convergence(&self, solved: &PlaneSolution) -> Convergence {
        Convergence {
            criteria: <Self as Solver<TouchProblem, PlaneSolution>>::criteria(self),
            ..Solver::convergence(&self.lm, &solved.solution)
        }
    }
}

/// Zhong and Lewis's iterated linear models of the touches ([`linear::solve`]) with the planes
/// they were read from, from which the unknown plane parameters are fitted to the calibrated
/// robot's touches after the robot is solved.
#[derive(Debug, Clone, Copy)]
pub struct PlanesLinear<'a> {
    /// The plane file.
    pub planes: &'a Planes,
    /// The ridge of eq. 17 and the update limit.
    pub opts: PlanesLinearOptions,
}

impl Solver<TouchProblem, PlaneSolution> for PlanesLinear<'_> {
    fn kind(&self) -> SolverKind {
        SolverKind::Linear
    }
    /// The linear models linearise about the start robot: the robot part of `x0` must be zero
    /// (its plane part is not used; the plane parameters are eliminated).
    fn solve(&self, problem: &PlaneProblem<'_>, x0: &[f64]) -> Result<PlaneSolution> {
        let ne = problem.elements.len();
        if x0[..ne].iter().any(|v| *v != 0.0) {
            return Err(Error::Failed(
                "the linear plane models start from the start robot: its parameter errors are all 0"
                    .into(),
            ));
        }
        let res = linear::solve(
            problem.chain,
            &problem.elements,
            problem.gauge.as_deref(),
            problem.model,
            problem.data,
            &self.opts,
        )?;
        let calibrated = problem.chain.perturbed(&problem.elements, &res.x);
        // The unknown plane quantities, fitted to the calibrated robot's touches.
        let model = PlaneModel::new(self.planes, problem.data, &calibrated);
        let mut x = res.x.clone();
        x.extend_from_slice(&model.start);
        let at = PlaneProblem {
            chain: problem.chain,
            elements: problem.elements.clone(),
            model: &model,
            data: problem.data,
            gauge: problem.gauge.clone(),
        };
        let normal = normal_equations(&at, &x);
        Ok(PlaneSolution {
            solution: Solution {
                x,
                stop: res.stop(),
                iterations: res.iterations,
                ssr_start: None,
                normal,
                search: None,
            },
            model,
            robust: None,
            equations: res.rows,
        })
    }
    fn criteria(&self) -> String {
        linear::criteria(None, &self.opts)
    }
    fn convergence(&self, solved: &PlaneSolution) -> Convergence {
        let stop = solved.solution.stop;
        Convergence {
            stop,
            reason: stop.describe().to_string(),
            criteria: linear::criteria(Some(solved.equations), &self.opts),
            damping: None,
            ridge: Some(self.opts.ridge),
        }
    }
}

/// The touch solver of `kind`: [`JointLm`] with the settings `lm` and the loss of `robust`, or
/// [`PlanesLinear`] with the planes `planes` and the settings `linear`. The searches (de, pso, abc,
/// gsa) are refused: they search point and pose logs. The one place a solver name becomes a touch
/// solver.
pub fn solver_for<'a>(
    kind: SolverKind,
    lm: LmOptions,
    linear: PlanesLinearOptions,
    robust: RobustOptions,
    planes: &'a Planes,
) -> Result<Box<dyn Solver<TouchProblem, PlaneSolution> + 'a>> {
    match kind {
        SolverKind::Lm => Ok(Box::new(JointLm { lm, robust })),
        SolverKind::Linear => Ok(Box::new(PlanesLinear {
            planes,
            opts: linear,
        })),
        SolverKind::De | SolverKind::Pso | SolverKind::Abc | SolverKind::Gsa => {
            Err(Error::Usage(format!(
                "--solver {} searches point and pose logs; a touch log with --planes is identified by lm or linear",
                kind.name()
            )))
        }
    }
}
