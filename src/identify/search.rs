//! A derivative-free search (de, pso, abc, gsa) inside `identify`: the box around the start
//! values, the measurement frame registered at every evaluation (Khanesar et al. eq. 8-11), the
//! optional Levenberg-Marquardt polish, and the progress bar.

use crate::error::{Error, Result};
use crate::kinematics::Frame;
use crate::measure::RegisteredPoints;
use crate::solve::metaheuristic::{
    run_in_unit_cube, Bounds, MeanBlockNorm, Objective, PolishRecord, SearchRecord,
};
use crate::solve::{self, Problem};

/// A progress bar with the best cost, on standard error and only when it is a terminal.
pub struct Progress {
    bar: Option<indicatif::ProgressBar>,
}

impl Progress {
    /// A bar of `iterations` steps labelled `name`; hidden unless stderr is a terminal.
    pub fn new(name: &str, iterations: usize) -> Progress {
        use std::io::IsTerminal;
        if crate::io::diag::quiet() || !std::io::stderr().is_terminal() {
            return Progress { bar: None };
        }
        let bar = indicatif::ProgressBar::new(iterations as u64);
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{prefix} [{bar:30}] {pos}/{len} iterations, best cost {msg} ({elapsed})",
            )
            .expect("template")
            .progress_chars("=> "),
        );
        bar.set_prefix(name.to_string());
        Progress { bar: Some(bar) }
    }
    /// Report an iteration.
    pub fn update(&self, iteration: usize, best: f64) {
        if let Some(b) = &self.bar {
            b.set_position(iteration as u64);
            b.set_message(format!("{best:.6}"));
        }
    }
    /// Remove the bar.
    pub fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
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
    train: &super::run::Measurements,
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
    let points = match train {
        super::run::Measurements::Points(p) if base_pos.len() == 6 => Some(p),
        _ => None,
    };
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
    let bar = Progress::new(kind.name(), iterations);
    let out = run_in_unit_cube(solver, &cost, &bounds, m.seed, &mut |i, best| {
        bar.update(i, units.len_out(best))
    });
    bar.finish();
    // The full parameter vector: searched values, and the base from the registration.
    let mut x = vec![0.0; set.len()];
    for (k, &i) in searched.iter().enumerate() {
        x[i] = out.x[k];
    }
    if let Some(r) = &registered {
        let t = r.transform(&out.x);
        let e = |n: &str| {
            let p = set
                .params
                .iter()
                .find(|p| p.name == n)
                .expect("base parameter");
            chain0.elements[p.element].value
        };
        let b0 = Frame::from_pose(
            [e("base.x"), e("base.y"), e("base.z")],
            [e("base.rx"), e("base.ry"), e("base.rz")],
        );
        let pose = t.compose(&b0).to_pose();
        for &i in &base_pos {
            let p = &set.params[i];
            let slot = match p.name.as_str() {
                "base.x" => 0,
                "base.y" => 1,
                "base.z" => 2,
                "base.rx" => 3,
                "base.ry" => 4,
                _ => 5,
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
        }
    };
    Ok((solution, record))
}
