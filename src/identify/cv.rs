//! Cross-validated held-out error of a model (`identify --cv K`).
//!
//! The training measurements are split into K folds; each fold is held out in turn, the model is
//! fitted on the others and its tool points are compared with the held-out measurements. The
//! estimate is the mean 3D error and the RMS error over every held-out point, with the standard
//! error over the folds, `sd(fold errors) / sqrt(K)` (Hastie, Tibshirani and Friedman, *The
//! Elements of Statistical Learning*, 2nd ed., section 7.10, eq. 7.48 and the one-standard-error
//! rule built on it).
//!
//! Two ways of making folds:
//! - **K-fold**: the rows are shuffled with a seeded generator and dealt round-robin into K folds,
//!   so the folds depend only on the row count, K and the seed (never on the number of cores).
//! - **Leave-campaign-out**: where the log has campaigns (a `campaign` column, or several logs),
//!   each campaign is held out whole. A campaign is a later session (the tracker moved, months
//!   passed), so this is the error a user sees when calibrating once and working on. Unless the
//!   base is fixed, the measurement frame of the held-out campaign is refitted first (the rigid
//!   transform from the model's points onto the campaign's measured ones,
//!   [`crate::kinematics::register::rigid`]): a tracker set up again is in a new frame.
//!
//! Each held-out point is also classed as inside or outside the joint ranges its fold was fitted
//! on (every joint within the training minimum and maximum), because maps of the joint angle hold
//! only where they were fitted.
//!
//! The model is anything implementing [`Fitter`]: "fit on these measurements -> a
//! [`FittedModel`] that predicts the tool frame for joints". [`ModelFitter`] is kincal's
//! model, the chain with or without error-model terms ([`crate::model`]).

use super::pipeline::{self, BaseMode, Config};
use crate::error::{Error, Result};
use crate::kinematics::{register, Chain, Frame};
use crate::measure::logs::LogMeta;
use crate::measure::Measurements;
use crate::model::{ErrorModel, ModelSpec};
use crate::params::ParamSet;
use crate::robot::{ParamGroup, Robot};
use crate::solve::identifiability;
use crate::solve::threads;
use nalgebra::Vector3;
use rand::seq::SliceRandom;
use rand::SeedableRng;
use serde::Serialize;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// A model fitted to measurements: predicts the tool frame (in the measurement frame, internal
/// units) for joints (internal units).
pub trait FittedModel: Send + Sync {
    /// Number of identified parameters.
    fn parameters(&self) -> usize;
    /// The predicted tool frame at joints `q` with the row's payload (`None`: the robot
    /// file's).
    fn tool_frame(&self, q: &[f64], payload: Option<&crate::model::compliance::Payload>) -> Frame;
}

/// A model to fit: the terms and how they are fitted.
pub trait Fitter: Sync {
    /// A short name for reports (`geometric`, ...).
    fn name(&self) -> String;
    /// Fit the model on `train`, whose rows are described by `meta` (for messages).
    fn fit(&self, train: &Measurements, meta: &LogMeta) -> Result<Box<dyn FittedModel>>;
    /// A rough size of the fit (its free parameters, when known), so that a pool of folds of
    /// several models starts the larger ones first; it changes no result.
    fn size(&self) -> usize {
        0
    }
}

/// kincal's model: the chain's parameters `set`, and the error-model terms of `terms` when given,
/// fitted as `identify` fits them (base placed by registration, unidentifiable parameters held,
/// the configured solver). The terms are built afresh on each training set, so their maps cover
/// its joint ranges; their coefficients are all free (a `--params` selection of terms is not
/// carried into the folds).
pub struct ModelFitter<'a> {
    /// The nominal robot.
    pub robot: &'a Robot,
    /// The free parameters (including the base ones the base mode frees); term coefficients in
    /// it are replaced by those of the terms built on each training set.
    pub set: &'a ParamSet,
    /// Solver, base mode, tolerances, ridge.
    pub cfg: &'a Config,
    /// Orientation weight (mm per rad) for pose logs.
    pub weight: f64,
    /// The error-model terms; `None` or geometric: the chain alone.
    pub terms: Option<ModelSpec>,
    /// Only these parameters are freed (the ones identified on the whole training split), so the
    /// folds skip the identifiability analysis's explanations; `None`: all of them.
    pub keep: Option<Vec<String>>,
    /// Parameters never freed (found unidentifiable before, by a simpler model).
    pub exclude: Vec<String>,
}

/// A fitted chain.
pub struct FittedChain {
    /// The calibrated chain.
    pub chain: Chain,
    /// Its fitted terms, if any.
    pub model: Option<ErrorModel>,
    /// Parameters identified.
    pub parameters: usize,
    /// Their names.
    pub identified: Vec<String>,
    /// The names of the parameters the data could not identify.
    pub unidentifiable: Vec<String>,
}

impl FittedModel for FittedChain {
    fn parameters(&self) -> usize {
        self.parameters
    }
    fn tool_frame(&self, q: &[f64], payload: Option<&crate::model::compliance::Payload>) -> Frame {
        match &self.model {
            Some(m) => m.fk_with(&self.chain, q, payload),
            None => self.chain.fk(q),
        }
    }
}

/// What the identifiability analysis of a whole training split finds ([`ModelFitter::analyse`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Analysed {
    /// The names of the parameters identified, in set order.
    pub identified: Vec<String>,
    /// The names of the parameters the data could not identify.
    pub unidentifiable: Vec<String>,
}

impl ModelFitter<'_> {
    /// The chain's parameters of [`ModelFitter::set`] (its term coefficients left out).
    fn geometric_set(&self) -> ParamSet {
        ParamSet {
            params: self
                .set
                .params
                .iter()
                .filter(|p| !matches!(p.group, ParamGroup::Term(_)))
                .cloned()
                .collect(),
        }
    }

    /// `set` restricted to [`ModelFitter::keep`] and without [`ModelFitter::exclude`].
    fn kept(&self, mut set: ParamSet) -> ParamSet {
        if let Some(k) = &self.keep {
            set.params.retain(|p| k.contains(&p.name));
        }
        set.params.retain(|p| !self.exclude.contains(&p.name));
        set
    }

    /// The parameters this model frees on `train` before the identifiability analysis holds any
    /// (the chain's of `set` and the terms' coefficients built on `train`, after
    /// [`ModelFitter::keep`] and [`ModelFitter::exclude`]).
    pub(crate) fn free_parameters(&self, train: &Measurements) -> Result<usize> {
        let mut set = self.geometric_set();
        if let Some(spec) = self.terms.as_ref().filter(|t| !t.is_geometric()) {
            set.params
                .extend(ErrorModel::for_data(self.robot, spec, train)?.params());
        }
        Ok(self.kept(set).len())
    }

    /// Which parameters the whole of `train` identifies: the identifiability analysis of
    /// [`ModelFitter::fit_chain`] (and `pipeline::fit`) on the same placed robot and parameter set,
    /// without the solve and the outlier search that follow it. A ladder rung needs only this on
    /// the whole training split; its folds then fit what it identifies. Where `pipeline::fit` would
    /// stop with an error before or in the analysis (too few equations, nothing identifiable, a
    /// solver that cannot fit terms), or for the derivative-free solvers, this is the full fit,
    /// so the messages are the same.
    pub fn analyse(&self, train: &Measurements, meta: &LogMeta) -> Result<Analysed> {
        let full = |f: &Self| -> Result<Analysed> {
            let r = f.fit_chain(train, meta)?;
            Ok(Analysed {
                identified: r.identified,
                unidentifiable: r.unidentifiable,
            })
        };
        if self.cfg.solver.is_metaheuristic() {
            return full(self);
        }
        let rows: Vec<usize> = (0..train.len()).collect();
        let (start, _) = pipeline::place_base(self.robot, train, meta, &rows, self.cfg.base)?;
        let mut set = self.geometric_set();
        let em = match self.terms.as_ref().filter(|t| !t.is_geometric()) {
            Some(spec) => {
                let em = ErrorModel::for_data(self.robot, spec, train)?;
                set.params.extend(em.params());
                Some(em)
            }
            None => None,
        };
        let set = self.kept(set);
        if set.is_empty() || train.len() * train.rows_per_measurement() < set.len() {
            return full(self);
        }
        let chain0 = start.chain();
        let zero = vec![0.0; set.len()];
        // The problem `pipeline::fit` analyses: no prior rows.
        let rank = match &em {
            Some(m) => {
                let p = crate::model::ModelProblem::new(&chain0, m, &set, train, self.weight, 0.0);
                identifiability::rank_problem(&p, &zero, &set.params, self.cfg.tolerance)
            }
            None => {
                let p = train.problem(&chain0, set.elements(), self.weight);
                identifiability::rank_problem(p.as_ref(), &zero, &set.params, self.cfg.tolerance)
            }
        };
        if rank.identifiable.is_empty() {
            return full(self);
        }
        Ok(Analysed {
            identified: set.subset(&rank.identifiable).names(),
            unidentifiable: rank.unidentifiable.iter().map(|u| u.name.clone()).collect(),
        })
    }

    /// Fit on `train` (rows described by `meta`).
    pub fn fit_chain(&self, train: &Measurements, meta: &LogMeta) -> Result<FittedChain> {
        let rows: Vec<usize> = (0..train.len()).collect();
        let (start, _) = pipeline::place_base(self.robot, train, meta, &rows, self.cfg.base)?;
        let geometric = self.geometric_set();
        let keep = |set: ParamSet| self.kept(set);
        // A fold of a ladder rung frees only what the whole training split identified: it needs
        // neither the identifiability analysis nor the outlier search of a full fit.
        let lean = self.keep.is_some() && !self.cfg.solver.is_metaheuristic();
        let r = match self.terms.as_ref().filter(|t| !t.is_geometric()) {
            None if lean => {
                let set = keep(geometric);
                return self.fit_identified(&start, set, None, train, meta);
            }
            Some(spec) if lean => {
                let em = ErrorModel::for_data(self.robot, spec, train)?;
                let mut set = geometric;
                set.params.extend(em.params());
                return self.fit_identified(&start, keep(set), Some(em), train, meta);
            }
            None => {
                let cfg = Config {
                    model: None,
                    ..self.cfg.clone()
                };
                pipeline::fit(
                    &start,
                    &keep(geometric),
                    train,
                    self.weight,
                    &cfg,
                    &meta.source,
                )?
            }
            Some(spec) => {
                let em = ErrorModel::for_data(self.robot, spec, train)?;
                let mut set = geometric;
                set.params.extend(em.params());
                let cfg = Config {
                    model: Some(em),
                    ..self.cfg.clone()
                };
                pipeline::fit(&start, &keep(set), train, self.weight, &cfg, &meta.source)?
            }
        };
        Ok(FittedChain {
            chain: r.chain,
            model: r.model,
            parameters: r.identified.len(),
            identified: r.identified.names(),
            unidentifiable: r.unidentifiable.iter().map(|u| u.name.clone()).collect(),
        })
    }
}

impl ModelFitter<'_> {
    /// Fit the parameters `set`, all taken as identifiable, from the placed robot `start`: the
    /// configured solver and loss on the problem of `pipeline::fit`, without its identifiability
    /// analysis, outlier search or residual norms (the folds of a rung use only the fitted model).
    /// Falls back to `pipeline::fit` where there are fewer equations than parameters, for its message.
    fn fit_identified(
        &self,
        start: &Robot,
        set: ParamSet,
        model: Option<ErrorModel>,
        train: &Measurements,
        meta: &LogMeta,
    ) -> Result<FittedChain> {
        let rows = train.len() * train.rows_per_measurement();
        if set.is_empty() || rows < set.len() {
            let cfg = Config {
                model,
                ..self.cfg.clone()
            };
            let r = pipeline::fit(start, &set, train, self.weight, &cfg, &meta.source)?;
            return Ok(FittedChain {
                chain: r.chain,
                model: r.model,
                parameters: r.identified.len(),
                identified: r.identified.names(),
                unidentifiable: r.unidentifiable.iter().map(|u| u.name.clone()).collect(),
            });
        }
        let chain0 = start.chain();
        let x0 = vec![0.0; set.len()];
        let solve = |p: &dyn crate::solve::Problem| {
            crate::solve::robust::solve(
                self.cfg.solver,
                p,
                &x0,
                train.len(),
                &self.cfg.options,
                &self.cfg.robust,
            )
            .map(|r| r.0)
        };
        let (chain, model) = match model {
            Some(m) => {
                let ridge = crate::model::ridge_weight(self.cfg.ridge_maps, start.reach());
                let p =
                    crate::model::ModelProblem::new(&chain0, &m, &set, train, self.weight, ridge);
                let sol = solve(&p)?;
                let (chain, coef) = p.at(&sol.x);
                (chain, Some(ErrorModel { coef, ..m.clone() }))
            }
            None => {
                let p = train.problem(&chain0, set.elements(), self.weight);
                let sol = solve(p.as_ref())?;
                (chain0.perturbed(&set.elements(), &sol.x), None)
            }
        };
        Ok(FittedChain {
            chain,
            model,
            parameters: set.len(),
            identified: set.names(),
            unidentifiable: Vec::new(),
        })
    }
}

impl Fitter for ModelFitter<'_> {
    fn name(&self) -> String {
        match &self.terms {
            Some(t) => t.to_string(),
            None => "geometric".into(),
        }
    }
    fn fit(&self, train: &Measurements, meta: &LogMeta) -> Result<Box<dyn FittedModel>> {
        Ok(Box::new(self.fit_chain(train, meta)?))
    }
    fn size(&self) -> usize {
        self.keep.as_ref().map_or(self.set.len(), Vec::len)
    }
}

/// How the folds were made.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Scheme {
    /// Seeded random K-fold.
    KFold,
    /// Each campaign held out whole.
    LeaveCampaignOut,
}

/// Held-out errors of some points (robot file's length unit).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Errors {
    /// Points.
    pub count: usize,
    /// Mean 3D error.
    pub mean: f64,
    /// RMS 3D error.
    pub rms: f64,
}

impl Errors {
    fn of(e: &[f64]) -> Errors {
        let n = e.len().max(1) as f64;
        Errors {
            count: e.len(),
            mean: e.iter().sum::<f64>() / n,
            rms: (e.iter().map(|v| v * v).sum::<f64>() / n).sqrt(),
        }
    }
}

/// One fold.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Fold {
    /// `1`, `2`, ... for K-fold; the campaign's label for leave-campaign-out.
    pub label: String,
    /// Measurements the fold's model was fitted on.
    pub trained_on: usize,
    /// Parameters the fold's model identified.
    pub parameters: usize,
    /// The held-out errors.
    pub held_out: Errors,
    /// Held-out points outside the joint ranges the fold was fitted on.
    pub outside_ranges: usize,
}

/// A cross-validated estimate of the held-out error (robot file's length unit).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Estimate {
    /// How the folds were made.
    pub scheme: Scheme,
    /// The model.
    pub model: String,
    /// Every held-out point pooled.
    pub held_out: Errors,
    /// Standard error of the mean 3D error over the folds, `sd(fold means) / sqrt(K)`.
    pub mean_se: f64,
    /// Standard error of the RMS error over the folds.
    pub rms_se: f64,
    /// Held-out points inside the joint ranges of their fold's training points.
    pub inside_ranges: Errors,
    /// Held-out points outside them (some joint beyond the training minimum or maximum).
    pub outside_ranges: Errors,
    /// Whether the measurement frame was refitted on each held-out fold (leave-campaign-out
    /// unless the base is fixed).
    pub frame_refitted: bool,
    /// The folds.
    pub folds: Vec<Fold>,
}

/// The `cv` section of the identify report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CvReport {
    /// Seeded random K-fold on the training measurements.
    pub k_fold: Estimate,
    /// Whole campaigns held out, when the training measurements have two or more.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub leave_campaign_out: Option<Estimate>,
}

/// Fold of each of `n` rows for seeded K-fold: a shuffle of `0..n` by ChaCha8 from `seed`, dealt
/// round-robin, so fold sizes differ by at most one.
pub fn kfold_assignment(n: usize, k: usize, seed: u64) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..n).collect();
    // A stream of its own, so the folds do not repeat the train/test split drawn from `seed`.
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(0xc5);
    idx.shuffle(&mut rng);
    let mut fold = vec![0; n];
    for (pos, &i) in idx.iter().enumerate() {
        fold[i] = pos % k.max(1);
    }
    fold
}

/// The campaigns of the rows, in order of first appearance, and each row's campaign index.
pub fn campaign_assignment(labels: &[String]) -> (Vec<String>, Vec<usize>) {
    let mut names: Vec<String> = Vec::new();
    let fold = labels
        .iter()
        .map(|l| match names.iter().position(|n| n == l) {
            Some(k) => k,
            None => {
                names.push(l.clone());
                names.len() - 1
            }
        })
        .collect();
    (names, fold)
}

/// The rows of each fold.
fn members(fold: &[usize], k: usize) -> Vec<Vec<usize>> {
    let mut m = vec![Vec::new(); k];
    for (i, &f) in fold.iter().enumerate() {
        m[f].push(i);
    }
    m
}

/// Held-out 3D errors (mm) of a fitted model, with the frame refitted first if asked, and
/// whether each point lies outside the training joint ranges `lo..=hi`.
fn held_out_errors(
    model: &dyn FittedModel,
    test: &Measurements,
    refit_frame: bool,
    lo: &[f64],
    hi: &[f64],
) -> (Vec<f64>, Vec<bool>) {
    let mut pred: Vec<Vector3<f64>> = (0..test.len())
        .map(|i| model.tool_frame(test.joints(i), test.payload(i)).p)
        .collect();
    let meas: Vec<Vector3<f64>> = (0..test.len()).map(|i| test.position(i)).collect();
    if refit_frame {
        if let Some(t) = register::rigid(&pred, &meas) {
            for p in pred.iter_mut() {
                *p = t.transform_point(p);
            }
        }
    }
    let err = pred
        .iter()
        .zip(&meas)
        .map(|(a, b)| (a - b).norm())
        .collect();
    let outside = (0..test.len())
        .map(|i| {
            test.joints(i)
                .iter()
                .enumerate()
                .any(|(j, &q)| q < lo[j] || q > hi[j])
        })
        .collect();
    (err, outside)
}

/// What one fold gives: its label, training size, parameters, errors and range flags.
pub(crate) type FoldResult = (Fold, Vec<f64>, Vec<bool>);

/// Which fold each row is in and how the folds were made.
#[derive(Debug, Clone, PartialEq)]
pub struct Folds {
    /// Fold of each row, `0..labels.len()`.
    pub fold: Vec<usize>,
    /// Each fold's label.
    pub labels: Vec<String>,
    /// How they were made.
    pub scheme: Scheme,
    /// Refit the measurement frame on each held-out fold (leave-campaign-out).
    pub refit_frame: bool,
}

/// Cross-validate `spec` on `data` (rows described by `meta`) with `folds`; the folds are fitted
/// in parallel, and the results are the same on any number of cores.
pub fn estimate(
    spec: &dyn Fitter,
    data: &Measurements,
    meta: &LogMeta,
    folds: &Folds,
    robot: &Robot,
) -> Result<Estimate> {
    estimate_on(threads(), spec, data, meta, folds, robot)
}

/// [`estimate`] with the folds on at most `workers` threads.
fn estimate_on(
    workers: usize,
    spec: &dyn Fitter,
    data: &Measurements,
    meta: &LogMeta,
    folds: &Folds,
    robot: &Robot,
) -> Result<Estimate> {
    let plan = [Planned { spec, folds }];
    let none = |_: usize, _: usize, _: &str| {};
    let mut all = estimate_all(workers, &plan, data, meta, robot, &none)?;
    Ok(all.remove(0))
}

/// One cross-validation to run: a model and its folds.
pub struct Planned<'a> {
    /// The model.
    pub spec: &'a dyn Fitter,
    /// Its folds.
    pub folds: &'a Folds,
}

/// The rows of each fold of `folds`, or the error that a fold is empty.
pub(crate) fn fold_members(folds: &Folds, data: &Measurements) -> Result<Vec<Vec<usize>>> {
    let sets = members(&folds.fold, folds.labels.len());
    if let Some(f) = sets.iter().position(|s| s.is_empty()) {
        return Err(Error::Usage(format!(
            "cross-validation fold {} holds no measurement; give --cv at most the number of training measurements ({})",
            folds.labels[f],
            data.len()
        )));
    }
    Ok(sets)
}

/// Fit fold `f` of `folds` (its members `sets`) and take its held-out errors.
pub(crate) fn run_fold(
    spec: &dyn Fitter,
    data: &Measurements,
    meta: &LogMeta,
    folds: &Folds,
    sets: &[Vec<usize>],
    f: usize,
) -> Result<FoldResult> {
    let (fold, labels, refit_frame) = (&folds.fold, &folds.labels, folds.refit_frame);
    let dof = data.joints(0).len();
    let test_idx = &sets[f];
    let train_idx: Vec<usize> = (0..data.len()).filter(|&i| fold[i] != f).collect();
    if train_idx.is_empty() {
        return Err(Error::Usage(format!(
            "cross-validation needs measurements outside fold {} to fit on",
            labels[f]
        )));
    }
    let (train, test) = (data.subset(&train_idx), data.subset(test_idx));
    let tmeta = meta.subset(&train_idx);
    let model = spec.fit(&train, &tmeta)?;
    let (mut lo, mut hi) = (vec![f64::INFINITY; dof], vec![f64::NEG_INFINITY; dof]);
    for i in 0..train.len() {
        for (j, &q) in train.joints(i).iter().enumerate() {
            lo[j] = lo[j].min(q);
            hi[j] = hi[j].max(q);
        }
    }
    let (err, outside) = held_out_errors(model.as_ref(), &test, refit_frame, &lo, &hi);
    let held = Errors::of(&err);
    Ok((
        Fold {
            label: labels[f].clone(),
            trained_on: train.len(),
            parameters: model.parameters(),
            held_out: held,
            outside_ranges: outside.iter().filter(|&&o| o).count(),
        },
        err,
        outside,
    ))
}

/// The estimate of `spec` with `folds` from its folds' results, in fold order.
pub(crate) fn assemble(
    spec: &dyn Fitter,
    folds: &Folds,
    results: Vec<FoldResult>,
    robot: &Robot,
) -> Estimate {
    let u = robot.units;
    let mut all = Vec::new();
    let (mut inside, mut out) = (Vec::new(), Vec::new());
    let mut done = Vec::new();
    for (mut fd, err, outside) in results {
        for (e, o) in err.iter().zip(&outside) {
            all.push(*e);
            if *o {
                out.push(*e);
            } else {
                inside.push(*e);
            }
        }
        fd.held_out = to_file_units(fd.held_out, u);
        done.push(fd);
    }
    let se = |v: Vec<f64>| -> f64 {
        let n = v.len();
        if n < 2 {
            return f64::NAN;
        }
        let m = v.iter().sum::<f64>() / n as f64;
        let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1) as f64;
        (var / n as f64).sqrt()
    };
    Estimate {
        scheme: folds.scheme,
        model: spec.name(),
        held_out: to_file_units(Errors::of(&all), u),
        mean_se: se(done.iter().map(|f| f.held_out.mean).collect()),
        rms_se: se(done.iter().map(|f| f.held_out.rms).collect()),
        inside_ranges: to_file_units(Errors::of(&inside), u),
        outside_ranges: to_file_units(Errors::of(&out), u),
        frame_refitted: folds.refit_frame,
        folds: done,
    }
}

/// Every cross-validation of `plan` on `data`, their folds fitted as one pool of tasks on at
/// most `workers` threads (so the cores stay busy across models, not only within one model's
/// K folds), the larger models' folds started first. Each fold's fit and errors depend only on
/// its model and rows, and the results are gathered in plan and fold order, so the estimates are
/// the same bytes on any number of cores; the first error in plan and fold order wins, as if the
/// folds were fitted one after the other. `progress(done, total, what)` is told as folds start
/// and finish.
pub fn estimate_all(
    workers: usize,
    plan: &[Planned],
    data: &Measurements,
    meta: &LogMeta,
    robot: &Robot,
    progress: &(dyn Fn(usize, usize, &str) + Sync),
) -> Result<Vec<Estimate>> {
    let mut members = Vec::with_capacity(plan.len());
    for p in plan {
        members.push(fold_members(p.folds, data)?);
    }
    // Tasks in plan and fold order; started largest model first (a stable order on the
    // parameter count, which does not change any result).
    let tasks: Vec<(usize, usize)> = plan
        .iter()
        .enumerate()
        .flat_map(|(i, p)| (0..p.folds.labels.len()).map(move |f| (i, f)))
        .collect();
    let mut start: Vec<usize> = (0..tasks.len()).collect();
    start.sort_by_key(|&t| std::cmp::Reverse(plan[tasks[t].0].spec.size()));
    let total = tasks.len();
    let done = AtomicUsize::new(0);
    let what = |t: usize| {
        let (i, f) = tasks[t];
        let p = &plan[i];
        let scheme = match p.folds.scheme {
            Scheme::KFold => "fold",
            Scheme::LeaveCampaignOut => "campaign",
        };
        format!(
            "{scheme} {} of {}: {}",
            p.folds.labels[f],
            p.folds.labels.len(),
            p.spec.name()
        )
    };
    let mut results = parallel_in_order(workers, &start, |t| {
        progress(done.load(Ordering::Relaxed), total, &what(t));
        let (i, f) = tasks[t];
        let r = run_fold(plan[i].spec, data, meta, plan[i].folds, &members[i], f);
        let d = done.fetch_add(1, Ordering::Relaxed) + 1;
        progress(d, total, &what(t));
        r
    })?
    .into_iter();
    Ok(plan
        .iter()
        .map(|p| {
            let k = p.folds.labels.len();
            assemble(p.spec, p.folds, results.by_ref().take(k).collect(), robot)
        })
        .collect())
}

fn to_file_units(e: Errors, u: crate::units::Units) -> Errors {
    Errors {
        count: e.count,
        mean: u.len_out(e.mean),
        rms: u.len_out(e.rms),
    }
}

/// `f(i)` for every `i` of `start` (a permutation of `0..start.len()`), started in that order
/// on up to `workers` threads; the results in index order, the first error (lowest index)
/// winning.
fn parallel_in_order<T: Send>(
    workers: usize,
    start: &[usize],
    f: impl Fn(usize) -> Result<T> + Sync,
) -> Result<Vec<T>> {
    let n = start.len();
    let workers = workers.min(n);
    if workers <= 1 {
        let mut slots: Vec<Option<Result<T>>> = (0..n).map(|_| None).collect();
        for &i in start {
            slots[i] = Some(f(i));
        }
        return slots
            .into_iter()
            .map(|s| {
                s.unwrap_or_else(|| {
                    Err(Error::Failed("a cross-validation task was not run".into()))
                })
            })
            .collect();
    }
    let slots: Vec<Mutex<Option<Result<T>>>> = (0..n).map(|_| Mutex::new(None)).collect();
    let next = AtomicUsize::new(0);
    std::thread::scope(|s| {
        for _ in 0..workers {
            s.spawn(|| loop {
                let k = next.fetch_add(1, Ordering::Relaxed);
                if k >= n {
                    break;
                }
                let i = start[k];
                let r = f(i);
                *slots[i].lock().unwrap_or_else(|e| e.into_inner()) = Some(r);
            });
        }
    });
    slots
        .into_iter()
        .map(|m| {
            m.into_inner()
                .unwrap_or_else(|e| e.into_inner())
                .unwrap_or_else(|| Err(Error::Failed("a cross-validation worker stopped".into())))
        })
        .collect()
}

/// The folds of a CV report on `train` (rows described by `meta`): seeded K-fold, then
/// leave-campaign-out when the rows carry two or more campaigns; or the error that `k` does not
/// fit the data.
pub fn plan_folds(
    train: &Measurements,
    meta: &LogMeta,
    k: usize,
    cfg: &Config,
) -> Result<Vec<Folds>> {
    if k < 2 {
        return Err(Error::Usage(format!(
            "--cv must be at least 2 folds, found {k}"
        )));
    }
    if k > train.len() {
        return Err(Error::Usage(format!(
            "--cv {k}: more folds than the {} training measurements; give --cv {} or fewer",
            train.len(),
            train.len()
        )));
    }
    let mut out = vec![Folds {
        fold: kfold_assignment(train.len(), k, cfg.seed),
        labels: (1..=k).map(|i| i.to_string()).collect(),
        scheme: Scheme::KFold,
        refit_frame: false,
    }];
    if let Some(c) = &meta.campaigns {
        let (names, fold) = campaign_assignment(c);
        if names.len() >= 2 {
            out.push(Folds {
                fold,
                labels: names,
                scheme: Scheme::LeaveCampaignOut,
                refit_frame: cfg.base != BaseMode::Fixed,
            });
        }
    }
    Ok(out)
}

/// The CV reports of several models on the same training measurements and folds
/// ([`plan_folds`]), all their folds fitted in one pool ([`estimate_all`]).
pub fn cross_validate_all(
    specs: &[&dyn Fitter],
    train: &Measurements,
    meta: &LogMeta,
    k: usize,
    cfg: &Config,
    robot: &Robot,
    progress: &(dyn Fn(usize, usize, &str) + Sync),
) -> Result<Vec<CvReport>> {
    let folds = plan_folds(train, meta, k, cfg)?;
    let plan: Vec<Planned> = specs
        .iter()
        .flat_map(|&spec| folds.iter().map(move |folds| Planned { spec, folds }))
        .collect();
    let mut est = estimate_all(threads(), &plan, train, meta, robot, progress)?.into_iter();
    Ok(specs
        .iter()
        .map(|_| {
            let k_fold = est.next().expect("one estimate per planned scheme");
            let leave_campaign_out = (folds.len() > 1).then(|| est.next().expect("planned"));
            CvReport {
                k_fold,
                leave_campaign_out,
            }
        })
        .collect())
}

/// The CV report of `spec` on the training measurements: seeded K-fold, and leave-campaign-out
/// when the rows carry two or more campaigns.
pub fn cross_validate(
    spec: &dyn Fitter,
    train: &Measurements,
    meta: &LogMeta,
    k: usize,
    cfg: &Config,
    robot: &Robot,
) -> Result<CvReport> {
    let none = |_: usize, _: usize, _: &str| {};
    let mut r = cross_validate_all(&[spec], train, meta, k, cfg, robot, &none)?;
    Ok(r.remove(0))
}

/// Summary lines of a CV report.
pub fn summary_lines(r: &CvReport, robot: &Robot) -> String {
    let lu = robot.units.length.name();
    let dl = robot.units.decimals(crate::units::Quantity::Length, 6);
    let line = |e: &Estimate| {
        let what = match e.scheme {
            Scheme::KFold => format!("{}-fold cross-validation", e.folds.len()),
            Scheme::LeaveCampaignOut => format!(
                "leave-campaign-out ({} campaigns{})",
                e.folds.len(),
                if e.frame_refitted {
                    ", frame refitted on each"
                } else {
                    ""
                }
            ),
        };
        let mut s = format!(
            "{what}, {} model: held-out mean 3D error {:.dl$} +- {:.dl$} {lu}, RMS {:.dl$} +- {:.dl$} {lu} (+- one standard error over the folds)\n",
            e.model, e.held_out.mean, e.mean_se, e.held_out.rms, e.rms_se
        );
        if e.outside_ranges.count > 0 {
            s.push_str(&format!(
                "  inside the fitted joint ranges: {} points, mean {:.dl$} {lu}; outside: {} points, mean {:.dl$} {lu}\n",
                e.inside_ranges.count, e.inside_ranges.mean, e.outside_ranges.count, e.outside_ranges.mean
            ));
        }
        s
    };
    let mut s = line(&r.k_fold);
    if let Some(c) = &r.leave_campaign_out {
        s.push_str(&line(c));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::measure::Points;
    use rand::SeedableRng;

    #[test]
    fn kfold_is_balanced_seeded_and_a_partition() {
        let a = kfold_assignment(103, 5, 7);
        assert_eq!(a, kfold_assignment(103, 5, 7));
        assert_ne!(a, kfold_assignment(103, 5, 8));
        let sizes: Vec<usize> = (0..5)
            .map(|f| a.iter().filter(|&&x| x == f).count())
            .collect();
        assert_eq!(sizes, [21, 21, 21, 20, 20]);
        // Not the identity order: rows are shuffled before being dealt.
        assert!((0..103).any(|i| a[i] != i % 5));
    }

    #[test]
    fn campaigns_are_numbered_in_order_of_appearance() {
        let labels: Vec<String> = ["b", "a", "b", "c", "a"].map(String::from).to_vec();
        let (names, of) = campaign_assignment(&labels);
        assert_eq!(names, ["b", "a", "c"]);
        assert_eq!(of, [0, 1, 0, 2, 1]);
    }

    #[test]
    fn the_estimate_does_not_depend_on_the_workers() {
        let robot = Robot::from_file(std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/robots/ur5.toml"
        )))
        .unwrap();
        let truth = robot
            .with_errors([("a2", 0.4), ("theta3", 0.02), ("d4", -0.3)])
            .unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let qs = crate::simulate::random_configurations(&robot, 60, &mut rng);
        let chain = truth.chain();
        let mut pts = Points::new(6);
        for (i, q) in qs.iter().enumerate() {
            // A deterministic wobble standing in for noise.
            let w = 0.01 * ((i * 7919) % 13) as f64 / 13.0;
            pts.push(q, chain.fk(q).p + Vector3::new(w, -w, 0.5 * w));
        }
        let data = Measurements::Points(pts);
        let meta = LogMeta {
            source: "sim".into(),
            lines: (2..62).collect(),
            ..Default::default()
        };
        let set = crate::params::select(&robot, None, "test").unwrap();
        let cfg = Config::default();
        let fitter = ModelFitter {
            robot: &robot,
            set: &set,
            cfg: &cfg,
            weight: 1.0,
            terms: None,
            keep: None,
            exclude: Vec::new(),
        };
        let folds = Folds {
            fold: kfold_assignment(60, 4, 0),
            labels: (1..=4).map(|i| i.to_string()).collect(),
            scheme: Scheme::KFold,
            refit_frame: false,
        };
        let run = |w| estimate_on(w, &fitter, &data, &meta, &folds, &robot).unwrap();
        let one = run(1);
        assert_eq!(one, run(3));
        assert!(one.held_out.mean > 0.0 && one.held_out.mean < 0.05);
    }
}
