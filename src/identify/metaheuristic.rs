//! What the derivative-free solvers share: box bounds, the cost of Khanesar et al. eq. 11 over any
//! [`Problem`], the robot-to-tracker registration of eq. 8 as a [`Problem`], the [`Minimizer`]
//! trait, batch evaluation on all cores, and the progress bar.
//!
//! Every solver searches the unit cube `[0, 1]^d` mapped affinely onto the bounds, so that their
//! settings (DE's F, PSO's velocities, ABC's steps, GSA's gravitational constant) do not depend on
//! the units or the widths of the box. They are seeded ([`rand_chacha::ChaCha8Rng`]) and generate
//! every random number in the main thread, in a fixed order; only cost evaluations run in
//! parallel, and a cost is a pure function of its argument, so the same seed gives the same
//! result on any number of cores.

use super::{BlockSink, Problem};
use crate::error::{Error, Result};
use crate::kinematics::{register, Frame, Op};
use crate::measure::{PointProblem, Points};
use nalgebra::{Matrix3, Vector3};
use std::ops::Range;

/// A scalar cost to minimise.
pub trait Objective: Sync {
    /// Number of parameters.
    fn dim(&self) -> usize;
    /// The cost at `x`.
    fn cost(&self, x: &[f64]) -> f64;
}

/// The mean over residual blocks of each block's Euclidean norm: for point residuals after the
/// least-squares robot-to-tracker transform ([`RegisteredPoints`]) this is the mean 3D error of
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

/// Point residuals after the least-squares robot-to-tracker transform of Khanesar et al. eq. 8-9:
/// for parameters `x`, the model points `p_i(x)` (nominal chain with the free elements offset by
/// `x`) are registered onto the measured points by [`register::rigid`], and block `i` is
/// `T p_i(x) - p_measured_i`. The Jacobian (when asked) is `R dp_i/dx` with the transform held
/// fixed, exact for the gradient of the sum of squares at the registration's optimum (envelope
/// theorem).
///
/// Without a Jacobian the model points come from a precomputed evaluator: per point the chain
/// between the free elements is multiplied out once, so an evaluation costs one small matrix-vector
/// product per free element per point instead of a full forward kinematics.
pub struct RegisteredPoints<'a> {
    inner: PointProblem<'a>,
    fast: Option<FastPoints>,
}

impl<'a> RegisteredPoints<'a> {
    /// The registered problem of `data` with the free chain elements `params`.
    pub fn new(chain: &'a crate::kinematics::Chain, params: Vec<usize>, data: &'a Points) -> Self {
        // Bound the memory of the precomputation (about 100 bytes per point and segment).
        let fast = (data.len() * (params.len() + 1) <= 4_000_000)
            .then(|| FastPoints::new(chain, &params, data));
        RegisteredPoints {
            inner: PointProblem {
                chain,
                params,
                data,
            },
            fast,
        }
    }

    /// Model points at `x` (before registration).
    pub fn model_points(&self, x: &[f64]) -> Vec<Vector3<f64>> {
        match &self.fast {
            Some(f) => f.points(x),
            None => {
                let mut m = Vec::with_capacity(self.inner.data.len());
                self.inner
                    .eval(x, 0..self.inner.data.len(), false, &mut |i, r, _| {
                        m.push(Vector3::new(r[0], r[1], r[2]) + self.inner.data.p[i]);
                    });
                m
            }
        }
    }

    /// The robot-to-tracker transform at `x` (identity when the points do not determine it).
    pub fn transform(&self, x: &[f64]) -> Frame {
        register::rigid(&self.model_points(x), &self.inner.data.p).unwrap_or_default()
    }
}

impl Problem for RegisteredPoints<'_> {
    fn dim(&self) -> usize {
        self.inner.params.len()
    }
    fn blocks(&self) -> usize {
        self.inner.data.len()
    }
    fn max_rows(&self) -> usize {
        3
    }
    fn eval(&self, x: &[f64], range: Range<usize>, want_jac: bool, sink: &mut BlockSink) {
        let model = self.model_points(x);
        let t = register::rigid(&model, &self.inner.data.p).unwrap_or_default();
        let meas = &self.inner.data.p;
        if !want_jac {
            for i in range {
                let r = t.transform_point(&model[i]) - meas[i];
                sink(i, &[r.x, r.y, r.z], &[]);
            }
            return;
        }
        let n = self.dim();
        let mut jac = vec![0.0; 3 * n];
        self.inner.eval(x, range, true, &mut |i, _, j| {
            rotate_rows(&t.r, j, n, &mut jac);
            let r = t.transform_point(&model[i]) - meas[i];
            sink(i, &[r.x, r.y, r.z], &jac);
        });
    }
}

fn rotate_rows(r: &Matrix3<f64>, j: &[f64], n: usize, out: &mut [f64]) {
    for k in 0..n {
        let v = r * Vector3::new(j[k], j[n + k], j[2 * n + k]);
        out[k] = v.x;
        out[n + k] = v.y;
        out[2 * n + k] = v.z;
    }
}

/// Tool points of a fixed set of joint configurations as a function of a few free chain values:
/// `p = F_0 E_1(v_1) F_1 ... E_K(v_K) F_K o`, with the constant segments `F_k` multiplied out per
/// point.
struct FastPoints {
    /// Free elements in chain order: (op, position in x, nominal value).
    free: Vec<(Op, usize, f64)>,
    /// Per point: K + 1 segments.
    seg: Vec<Frame>,
    /// Per point and free element: the joint variable added to it (0 when none).
    q: Vec<f64>,
    /// Per point and free element: cos and sin of (nominal + joint) for rotations.
    cs: Vec<(f64, f64)>,
    points: usize,
}

impl FastPoints {
    fn new(chain: &crate::kinematics::Chain, params: &[usize], data: &Points) -> FastPoints {
        let mut order: Vec<(usize, usize)> =
            params.iter().enumerate().map(|(i, &e)| (e, i)).collect();
        order.sort();
        let free: Vec<(Op, usize, f64)> = order
            .iter()
            .map(|&(e, i)| (chain.elements[e].op, i, chain.elements[e].value))
            .collect();
        let k = free.len();
        let mut seg = Vec::with_capacity(data.len() * (k + 1));
        let mut q = Vec::with_capacity(data.len() * k);
        let mut cs = Vec::with_capacity(data.len() * k);
        for i in 0..data.len() {
            let qi = data.joints(i);
            let mut f = Frame::identity();
            let mut next = 0;
            for (e, el) in chain.elements.iter().enumerate() {
                let jv = el.joint.map_or(0.0, |j| qi[j]);
                if next < k && order[next].0 == e {
                    seg.push(f);
                    f = Frame::identity();
                    q.push(jv);
                    let (s, c) = (el.value + jv).sin_cos();
                    cs.push((c, s));
                    next += 1;
                } else {
                    f.apply(el.op, el.value + jv);
                }
            }
            seg.push(f);
        }
        FastPoints {
            free,
            seg,
            q,
            cs,
            points: data.len(),
        }
    }

    fn points(&self, x: &[f64]) -> Vec<Vector3<f64>> {
        let k = self.free.len();
        let dx: Vec<(f64, f64, f64)> = self
            .free
            .iter()
            .map(|&(_, i, _)| {
                let (s, c) = x[i].sin_cos();
                (x[i], c, s)
            })
            .collect();
        (0..self.points)
            .map(|i| {
                let seg = &self.seg[i * (k + 1)..(i + 1) * (k + 1)];
                let mut v = seg[k].p;
                for m in (0..k).rev() {
                    let (op, _, nominal) = self.free[m];
                    let (d, cx, sx) = dx[m];
                    match op {
                        Op::Tx => v.x += nominal + self.q[i * k + m] + d,
                        Op::Ty => v.y += nominal + self.q[i * k + m] + d,
                        Op::Tz => v.z += nominal + self.q[i * k + m] + d,
                        _ => {
                            let (ca, sa) = self.cs[i * k + m];
                            let (c, s) = (ca * cx - sa * sx, sa * cx + ca * sx);
                            v = match op {
                                Op::Rx => Vector3::new(v.x, c * v.y - s * v.z, s * v.y + c * v.z),
                                Op::Ry => Vector3::new(c * v.x + s * v.z, v.y, -s * v.x + c * v.z),
                                _ => Vector3::new(c * v.x - s * v.y, s * v.x + c * v.y, v.z),
                            };
                        }
                    }
                    v = seg[m].r * v + seg[m].p;
                }
                v
            })
            .collect()
    }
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
    fn settings(&self, kind: super::solver::SolverKind) -> Vec<(String, f64)> {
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
    kind: super::solver::SolverKind,
    chain0: &crate::kinematics::Chain,
    set: &crate::params::ParamSet,
    train: &super::run::Measurements,
    problem: &dyn Problem,
    opts: &super::solver::SolverOptions,
    units: crate::units::Units,
) -> Result<(super::solver::Solution, SearchRecord)> {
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
        super::solver::SolverKind::De => m.de.iterations,
        super::solver::SolverKind::Pso => m.pso.iterations,
        super::solver::SolverKind::Abc => m.abc.iterations,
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
    let ssr_start = super::sum_of_squares(problem, &zero);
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
        let mut s = super::lm::solve(problem, &x, &opts.lm)?;
        s.ssr_start = Some(ssr_start);
        record.polish = Some(PolishRecord {
            cost: units.len_out(MeanBlockNorm { problem }.cost(&s.x)),
            iterations: s.iterations,
        });
        s
    } else {
        super::solver::Solution {
            normal: super::normal_equations(problem, &x),
            x,
            stop: super::solver::Stop::Budget,
            iterations: out.iterations,
            ssr_start: Some(ssr_start),
        }
    };
    Ok((solution, record))
}
