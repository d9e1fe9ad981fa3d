//! What the derivative-free solvers share: box bounds, the cost of Khanesar et al. eq. 11 over any
//! [`Problem`], the [`Minimizer`] trait, batch evaluation on all cores, their settings and the
//! record of a search. The robot-to-tracker registration of eq. 8 as a [`Problem`] is
//! `measure::RegisteredPoints`; the search inside `identify` is `identify::search` (both above
//! this module, which imports neither).
//!
//! Every solver searches the unit cube `[0, 1]^d` mapped affinely onto the bounds, so that their
//! settings (DE's F, PSO's velocities, ABC's steps, GSA's gravitational constant) do not depend on
//! the units or the widths of the box. They are seeded ([`rand_chacha::ChaCha8Rng`]) and generate
//! every random number in the main thread, in a fixed order; only cost evaluations run in
//! parallel, and a cost is a pure function of its argument, so the same seed gives the same
//! result on any number of cores.

use super::Problem;
use crate::error::{Error, Result};

/// A scalar cost to minimise.
pub trait Objective: Sync {
    /// Number of parameters.
    fn dim(&self) -> usize;
    /// The cost at `x`.
    fn cost(&self, x: &[f64]) -> f64;
}

/// The mean over residual blocks of each block's Euclidean norm: for point residuals after the
/// least-squares robot-to-tracker transform ([`crate::measure::RegisteredPoints`]) this is the mean 3D error of
/// Khanesar et al. eq. 10-11, `C = (1/N_m) sum_i er_i`. Works on any [`Problem`], so any parameter
/// set and measurement kind can be searched.
pub struct MeanBlockNorm<'a> {
    /// The problem whose residual blocks are measured.
    pub problem: &'a dyn Problem,
}

impl Objective for MeanBlockNorm<'_> {
    fn dim(&self) -> usize {
        self.problem.dim()
    }
    fn cost(&self, x: &[f64]) -> f64 {
        let n = self.problem.blocks();
        if n == 0 {
            return 0.0;
        }
        let mut sum = 0.0;
        self.problem.eval(x, 0..n, false, &mut |_, r, _| {
            sum += r.iter().map(|v| v * v).sum::<f64>().sqrt();
        });
        sum / n as f64
    }
}

/// A search box `lo <= x <= hi`.
#[derive(Debug, Clone, PartialEq)]
pub struct Bounds {
    /// Lower bounds.
    pub lo: Vec<f64>,
    /// Upper bounds.
    pub hi: Vec<f64>,
}

impl Bounds {
    /// The box `center +- half`. Every half-width must be positive and finite; `names` name the
    /// parameters in the error.
    pub fn around(center: &[f64], half: &[f64], names: &[String]) -> Result<Bounds> {
        for (i, h) in half.iter().enumerate() {
            if !(h.is_finite() && *h > 0.0) {
                return Err(Error::Usage(format!(
                    "the search bounds of {} have width {}: every bound must be positive (--bounds LEN,ANG)",
                    names.get(i).map_or("a parameter", |s| s.as_str()),
                    2.0 * h
                )));
            }
        }
        Ok(Bounds {
            lo: center.iter().zip(half).map(|(c, h)| c - h).collect(),
            hi: center.iter().zip(half).map(|(c, h)| c + h).collect(),
        })
    }
    /// `n` points drawn uniformly in the box, component by component (the initial population
    /// of every search here: Khanesar et al.'s `x_ij = x_min + r (x_max - x_min)`).
    pub fn random_population<R: rand::Rng>(&self, n: usize, rng: &mut R) -> Vec<Vec<f64>> {
        (0..n)
            .map(|_| {
                (0..self.dim())
                    .map(|j| rng.gen_range(self.lo[j]..=self.hi[j]))
                    .collect()
            })
            .collect()
    }
    /// Number of parameters.
    pub fn dim(&self) -> usize {
        self.lo.len()
    }
    /// Map a point of the unit cube into the box.
    pub fn from_unit(&self, u: &[f64]) -> Vec<f64> {
        u.iter()
            .zip(self.lo.iter().zip(&self.hi))
            .map(|(u, (l, h))| l + u * (h - l))
            .collect()
    }
    /// Map a point of the box into the unit cube.
    pub fn to_unit(&self, x: &[f64]) -> Vec<f64> {
        x.iter()
            .zip(self.lo.iter().zip(&self.hi))
            .map(|(x, (l, h))| (x - l) / (h - l))
            .collect()
    }
}

/// An objective seen through the unit cube: `cost(u) = f(lo + u (hi - lo))`.
pub struct UnitCube<'a> {
    /// The objective.
    pub f: &'a dyn Objective,
    /// The box.
    pub bounds: &'a Bounds,
}

impl Objective for UnitCube<'_> {
    fn dim(&self) -> usize {
        self.f.dim()
    }
    fn cost(&self, u: &[f64]) -> f64 {
        self.f.cost(&self.bounds.from_unit(u))
    }
}

/// Evaluate `f` at every point of `xs`, split into contiguous chunks over the available cores.
/// The result does not depend on the number of cores.
pub fn evaluate(f: &dyn Objective, xs: &[Vec<f64>]) -> Vec<f64> {
    let parts = super::threads().min(xs.len() / 8).max(1);
    if parts == 1 {
        return xs.iter().map(|x| f.cost(x)).collect();
    }
    let ranges = super::chunks(xs.len(), parts);
    std::thread::scope(|s| {
        let hs: Vec<_> = ranges
            .into_iter()
            .map(|r| s.spawn(move || xs[r].iter().map(|x| f.cost(x)).collect::<Vec<f64>>()))
            .collect();
        hs.into_iter()
            .flat_map(|h| h.join().expect("cost worker"))
            .collect()
    })
}

/// The result of a derivative-free search.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    /// The best point found (in the box's coordinates).
    pub x: Vec<f64>,
    /// Its cost.
    pub cost: f64,
    /// The best cost after the initial population (entry 0) and after each iteration: the
    /// convergence history (Khanesar et al. Fig. 9).
    pub history: Vec<f64>,
    /// Cost evaluations made.
    pub evaluations: usize,
    /// Iterations run.
    pub iterations: usize,
}

/// The best point a search has evaluated, its convergence history and the count of cost
/// evaluations: the bookkeeping that DE, PSO, ABC and GSA share.
#[derive(Debug, Clone)]
pub struct Incumbent {
    x: Vec<f64>,
    cost: f64,
    history: Vec<f64>,
    evaluations: usize,
}

impl Incumbent {
    /// Evaluate the initial population `xs` (at least one point); its best starts the history.
    /// Returns the costs too.
    pub fn first(f: &dyn Objective, xs: &[Vec<f64>]) -> (Incumbent, Vec<f64>) {
        let c = evaluate(f, xs);
        let b = argmin(&c);
        let inc = Incumbent {
            x: xs[b].clone(),
            cost: c[b],
            history: vec![c[b]],
            evaluations: xs.len(),
        };
        (inc, c)
    }

    /// Evaluate `xs` (counted) and keep the best of them if it beats the incumbent.
    pub fn evaluate(&mut self, f: &dyn Objective, xs: &[Vec<f64>]) -> Vec<f64> {
        let c = evaluate(f, xs);
        self.evaluations += xs.len();
        if !c.is_empty() {
            let b = argmin(&c);
            self.offer(&xs[b], c[b]);
        }
        c
    }

    /// Evaluate one point (counted) and keep it if it beats the incumbent.
    pub fn evaluate_one(&mut self, f: &dyn Objective, x: &[f64]) -> f64 {
        let c = f.cost(x);
        self.evaluations += 1;
        self.offer(x, c);
        c
    }

    /// Keep `x` if its cost `c` is lower than the incumbent's.
    pub fn offer(&mut self, x: &[f64], c: f64) {
        if c < self.cost {
            self.cost = c;
            self.x.clear();
            self.x.extend_from_slice(x);
        }
    }

    /// The best cost so far.
    pub fn cost(&self) -> f64 {
        self.cost
    }

    /// End of iteration `t` (0-based): record the best cost and report progress.
    pub fn end_iteration(&mut self, t: usize, progress: &mut dyn FnMut(usize, f64)) {
        self.history.push(self.cost);
        progress(t + 1, self.cost);
    }

    /// The search's result after `iterations` iterations.
    pub fn outcome(self, iterations: usize) -> Outcome {
        Outcome {
            x: self.x,
            cost: self.cost,
            history: self.history,
            evaluations: self.evaluations,
            iterations,
        }
    }
}

/// A derivative-free minimiser over a box (DE, PSO, ABC, GSA).
pub trait Minimizer {
    /// Short name (`de`, `pso`, `abc`, `gsa`).
    fn name(&self) -> &'static str;
    /// Minimise `f` over `bounds` from random number stream `seed`; `progress(iteration, best)`
    /// is called after every iteration.
    fn minimize(
        &self,
        f: &dyn Objective,
        bounds: &Bounds,
        seed: u64,
        progress: &mut dyn FnMut(usize, f64),
    ) -> Outcome;
}

/// Run `solver` in the unit cube of `bounds` and map the answer back (the common entry point).
pub fn run_in_unit_cube(
    solver: &dyn Minimizer,
    f: &dyn Objective,
    bounds: &Bounds,
    seed: u64,
    progress: &mut dyn FnMut(usize, f64),
) -> Outcome {
    let unit = Bounds {
        lo: vec![0.0; bounds.dim()],
        hi: vec![1.0; bounds.dim()],
    };
    let g = UnitCube { f, bounds };
    let mut o = solver.minimize(&g, &unit, seed, progress);
    o.x = bounds.from_unit(&o.x);
    o
}

/// Index of the smallest value (the first of equals).
pub(crate) fn argmin(v: &[f64]) -> usize {
    let mut b = 0;
    for (i, c) in v.iter().enumerate() {
        if *c < v[b] {
            b = i;
        }
    }
    b
}

#[cfg(test)]
mod tests;

/// Settings of the derivative-free solvers inside `identify`.
#[derive(Debug, Clone, PartialEq)]
pub struct SearchOptions {
    /// Differential evolution.
    pub de: super::de::De,
    /// Particle swarm.
    pub pso: super::pso::Pso,
    /// Artificial bee colony.
    pub abc: super::abc::Abc,
    /// Gravitational search.
    pub gsa: super::gsa::Gsa,
    /// Half-width of the search box of a length parameter around its start value (mm).
    pub length: f64,
    /// Half-width of the search box of an angle parameter (rad).
    pub angle: f64,
    /// Refine the answer with Levenberg-Marquardt.
    pub polish: bool,
    /// Seed of the search.
    pub seed: u64,
}

impl Default for SearchOptions {
    fn default() -> Self {
        SearchOptions {
            de: Default::default(),
            pso: Default::default(),
            abc: Default::default(),
            gsa: Default::default(),
            length: 1.0,
            angle: 0.1f64.to_radians(),
            polish: false,
            seed: 0,
        }
    }
}

impl SearchOptions {
    /// The minimiser of a solver kind (`None` for lm and linear).
    pub fn minimizer(&self, kind: super::solver::SolverKind) -> Option<&dyn Minimizer> {
        use super::solver::SolverKind as K;
        match kind {
            K::De => Some(&self.de),
            K::Pso => Some(&self.pso),
            K::Abc => Some(&self.abc),
            K::Gsa => Some(&self.gsa),
            _ => None,
        }
    }
    /// The settings of a solver kind, by name, for the report.
    pub fn settings(&self, kind: super::solver::SolverKind) -> Vec<(String, f64)> {
        use super::solver::SolverKind as K;
        let v = |a: &[(&str, f64)]| a.iter().map(|(k, v)| (k.to_string(), *v)).collect();
        match kind {
            K::De => v(&[
                ("population", self.de.population as f64),
                ("iterations", self.de.iterations as f64),
                ("f", self.de.f),
                ("cr", self.de.cr),
            ]),
            K::Pso => v(&[
                ("population", self.pso.population as f64),
                ("iterations", self.pso.iterations as f64),
                ("w", self.pso.w),
                ("c1", self.pso.c1),
                ("c2", self.pso.c2),
            ]),
            K::Abc => v(&[
                ("sources", self.abc.sources as f64),
                ("onlookers", self.abc.onlookers as f64),
                ("iterations", self.abc.iterations as f64),
                ("limit", self.abc.limit as f64),
            ]),
            K::Gsa => v(&[
                ("population", self.gsa.population as f64),
                ("iterations", self.gsa.iterations as f64),
                ("g0", self.gsa.g0),
                ("beta", self.gsa.beta),
                ("rp", self.gsa.rp),
                ("kb", self.gsa.kb as f64),
                ("epsilon", self.gsa.epsilon),
            ]),
            _ => Vec::new(),
        }
    }
}

/// What a derivative-free search did, for the `identify` report (robot file units).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SearchRecord {
    /// The solver's settings.
    pub settings: std::collections::BTreeMap<String, f64>,
    /// Half-widths of the search box: `[length, angle]`.
    pub bounds: [f64; 2],
    /// The seed.
    pub seed: u64,
    /// Whether the measurement frame was re-registered at every evaluation (Khanesar et al.
    /// eq. 8) instead of searched.
    pub registered: bool,
    /// The cost of eq. 11 (mean 3D error) at the search's answer.
    pub cost: f64,
    /// The same at the start (nominal, registered).
    pub cost_start: f64,
    /// Cost evaluations.
    pub evaluations: usize,
    /// Iterations.
    pub iterations: usize,
    /// Best cost after the initial population and after every iteration (Fig. 9).
    pub history: Vec<f64>,
    /// Searched parameters whose answer lies on the box's edge (the box may be too small).
    pub on_bound: Vec<String>,
    /// Levenberg-Marquardt refinement, when asked for.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub polish: Option<PolishRecord>,
}

/// The LM refinement of a search's answer.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PolishRecord {
    /// The cost of eq. 11 after the refinement.
    pub cost: f64,
    /// LM iterations.
    pub iterations: usize,
}
