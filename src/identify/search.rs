//! The solver `identify` runs ([`solver_for`]), and the derivative-free search (de, pso, abc,
//! gsa) as a [`Solver`] ([`Search`]): the box around the start values, the measurement frame
//! registered at every evaluation (Khanesar et al. eq. 8-11), the optional Levenberg-Marquardt
//! polish. Progress goes to the configuration's [`crate::solve::solver::Observer`].

use crate::error::{Error, Result};
use crate::kinematics::{Chain, Frame};
use crate::measure::Measurements;
use crate::measure::RegisteredPoints;
use crate::params::ParamSet;
use crate::solve::metaheuristic::{
    run_in_unit_cube, Bounds, MeanBlockNorm, Objective, PolishRecord, SearchRecord,
};
use crate::solve::solver::{Solution, Solver, SolverKind, SolverOptions};
use crate::solve::{self, Problem};
use crate::units::Units;

/// The solver of `kind` with the settings `opts`: lm and linear as they are, a search (de, pso,
/// abc, gsa) of the parameters `set` of the chain `chain0` on the training measurements `train`.
/// The one place a solver name becomes a solver.
pub fn solver_for<'a>(
    kind: SolverKind,
    chain0: &'a Chain,
    set: &'a ParamSet,
    train: &'a Measurements,
    opts: &'a SolverOptions,
    units: Units,
) -> Box<dyn Solver + 'a> {
    match kind {
        SolverKind::Lm => Box::new(opts.lm),
        SolverKind::Linear => Box::new(opts.linear),
        SolverKind::De | SolverKind::Pso | SolverKind::Abc | SolverKind::Gsa => Box::new(Search {
            kind,
            chain0,
            set,
            train,
            opts,
            units,
        }),
    }
}

/// A derivative-free search inside `identify` ([`identify_search`]) as a [`Solver`].
pub struct Search<'a> {
    /// de, pso, abc or gsa.
    pub kind: SolverKind,
    /// The start chain the searched values are offsets from.
    pub chain0: &'a Chain,
    /// The searched parameters.
    pub set: &'a ParamSet,
    /// The training measurements (points are registered at every evaluation).
    pub train: &'a Measurements,
    /// The settings (box, seed, polish, the minimisers' own).
    pub opts: &'a SolverOptions,
    /// The robot file's units (box widths, the record).
    pub units: Units,
}

impl Solver for Search<'_> {
    fn kind(&self) -> SolverKind {
        self.kind
    }
    fn solve(&self, problem: &dyn Problem, x0: &[f64]) -> Result<Solution> {
        if x0.iter().any(|v| *v != 0.0) {
            return Err(Error::Failed(format!(
                "--solver {} searches around the start model: its start values are all 0",
                self.kind.name()
            )));
        }
        let (mut s, r) = identify_search(
            self.kind,
            self.chain0,
            self.set,
            self.train,
            problem,
            self.opts,
            self.units,
        )?;
        s.search = Some(r);
        Ok(s)
    }
    fn criteria(&self) -> String {
        let lm_opts = &self.opts.lm;
        format!(
            "derivative-free search of the mean 3D error (Khanesar et al. eq. 11) for a fixed number of iterations, no convergence test{}",
            if self.opts.meta.polish {
                format!("; then Levenberg-Marquardt: converged when an accepted step lowers the sum of squares by less than {:e} of it, or the scaled step is below {:e}, or every column's cosine with the residuals is below {:e}", lm_opts.ftol, lm_opts.xtol, lm_opts.gtol)
            } else {
                String::new()
            }
        )
    }
}

/// Wrap an angle difference into `(-pi, pi]`.
fn wrap(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    let w = a - t * (a / t).round();
    if w <= -std::f64::consts::PI {
        w + t
    } else {
        w
    }
}

/// Run a derivative-free solver inside `identify`: search the parameters `set` of `problem`
/// (offsets from `chain0`, every start value 0) in the box of `opts.meta`, then, with
/// `opts.meta.polish`, refine with Levenberg-Marquardt.
///
/// For point data whose six base parameters are all free (the measurement frame is unknown),
/// the base is not searched: every evaluation registers the model onto the measurements
/// ([`RegisteredPoints`], Khanesar et al. eq. 8-11), and the base of the answer is that
/// registration. Otherwise every free parameter is searched on the cost [`MeanBlockNorm`] of
/// `problem`.
pub fn identify_search(
    kind: solve::solver::SolverKind,
    chain0: &crate::kinematics::Chain,
    set: &crate::params::ParamSet,
    train: &Measurements,
    problem: &dyn Problem,
    opts: &solve::solver::SolverOptions,
    units: crate::units::Units,
) -> Result<(solve::solver::Solution, SearchRecord)> {
    use crate::robot::ParamGroup;
    use crate::units::Quantity;
    let m = &opts.meta;
    let solver = m
        .minimizer(kind)
        .ok_or_else(|| Error::Failed(format!("{} is not a search solver", kind.name())))?;
    let base_pos: Vec<usize> = (0..set.len())
        .filter(|&i| set.params[i].group == ParamGroup::Base)
        .collect();
    let points = train.registrable_points().filter(|_| base_pos.len() == 6);
    let searched: Vec<usize> = match points {
        Some(_) => (0..set.len()).filter(|i| !base_pos.contains(i)).collect(),
        None => (0..set.len()).collect(),
    };
    let names: Vec<String> = searched
        .iter()
        .map(|&i| set.params[i].name.clone())
        .collect();
    let half: Vec<f64> = searched
        .iter()
        .map(|&i| match set.params[i].quantity {
            Quantity::Length => m.length,
            Quantity::Angle => m.angle,
        })
        .collect();
    let bounds = Bounds::around(&vec![0.0; searched.len()], &half, &names)?;
    let elements: Vec<usize> = searched.iter().map(|&i| set.params[i].element).collect();
    let registered = points.map(|p| RegisteredPoints::new(chain0, elements.clone(), p));
    let cost_problem: &dyn Problem = match &registered {
        Some(r) => r,
        None => problem,
    };
    let cost = MeanBlockNorm {
        problem: cost_problem,
    };
    let iterations = match kind {
        solve::solver::SolverKind::De => m.de.iterations,
        solve::solver::SolverKind::Pso => m.pso.iterations,
        solve::solver::SolverKind::Abc => m.abc.iterations,
        _ => m.gsa.iterations,
    };
    let observer = &opts.observer.0;
    let out = run_in_unit_cube(solver, &cost, &bounds, m.seed, &mut |i, best| {
        observer.iteration(kind.name(), i, iterations, units.len_out(best))
    });
    observer.finish(kind.name());
    // The full parameter vector: searched values, and the base from the registration.
    let mut x = vec![0.0; set.len()];
    for (k, &i) in searched.iter().enumerate() {
        x[i] = out.x[k];
    }
    if let Some(r) = &registered {
        let t = r.transform(&out.x);
        let e = |slot: usize| {
            let p = set
                .params
                .iter()
                .find(|p| p.id == crate::robot::ParamId::Base(slot))
                .expect("base parameter");
            chain0.elements[p.element].value
        };
        let b0 = Frame::from_pose([e(0), e(1), e(2)], [e(3), e(4), e(5)]);
        let pose = t.compose(&b0).to_pose();
        for &i in &base_pos {
            let p = &set.params[i];
            let crate::robot::ParamId::Base(slot) = p.id else {
                continue;
            };
            let d = pose[slot] - chain0.elements[p.element].value;
            x[i] = if slot >= 3 { wrap(d) } else { d };
        }
    }
    let on_bound: Vec<String> = (0..searched.len())
        .filter(|&k| {
            let u = (out.x[k] - bounds.lo[k]) / (bounds.hi[k] - bounds.lo[k]);
            !(1e-4..=1.0 - 1e-4).contains(&u)
        })
        .map(|k| names[k].clone())
        .collect();
    let zero = vec![0.0; set.len()];
    let ssr_start = solve::sum_of_squares(problem, &zero);
    let mut record = SearchRecord {
        settings: m.settings(kind).into_iter().collect(),
        bounds: [
            units.len_out(m.length),
            units.to_file(Quantity::Angle, m.angle),
        ],
        seed: m.seed,
        registered: registered.is_some(),
        cost: units.len_out(out.cost),
        cost_start: units.len_out(cost.cost(&vec![0.0; searched.len()])),
        evaluations: out.evaluations,
        iterations: out.iterations,
        history: out.history.iter().map(|c| units.len_out(*c)).collect(),
        on_bound,
        polish: None,
    };
    let solution = if m.polish {
        let mut s = solve::lm::solve(problem, &x, &opts.lm)?;
        s.ssr_start = Some(ssr_start);
        record.polish = Some(PolishRecord {
            cost: units.len_out(MeanBlockNorm { problem }.cost(&s.x)),
            iterations: s.iterations,
        });
        s
    } else {
        solve::solver::Solution {
            normal: solve::normal_equations(problem, &x),
            x,
            stop: solve::solver::Stop::Budget,
            iterations: out.iterations,
            ssr_start: Some(ssr_start),
            search: None,
        }
    };
    Ok((solution, record))
}
