//! `identify --model auto`: a ladder of ever richer error models, each judged by its
//! cross-validated held-out error, and the simplest one within one standard error of the best
//! chosen (the one-standard-error rule: Hastie, Tibshirani and Friedman, *The Elements of
//! Statistical Learning*, 2nd ed., section 7.10).
//!
//! The rungs, each adding to the one before:
//! 1. `geometric`: the chain's parameters.
//! 2. `+compliance`: gravity-torque joint compliance on every joint ([`crate::model`]).
//! 3. `+tilt`: link tilts on every joint ([`crate::model`]). Its terms are carried up to the
//!    rungs above only when the one-standard-error rule on rungs 1-3 chooses it (the ladder waits
//!    for their folds); otherwise the rung is reported with `set_aside` and not chosen.
//! 4. `+harmonics`: joint-angle harmonics of the orders a greedy search of the residual of rung 2
//!    finds ([`search_harmonics`]: orders 1 to [`MAX_ORDER`] on every revolute joint).
//! 5. `+spline:S` for S = 10, 5, 3, 2 deg: cubic B-spline joint-error maps on the joints whose
//!    rung-2 residual gains from a 10 deg spline ([`gaining_joints`]).
//!
//! A richer rung the training split cannot carry (more free parameters than equations, more
//! identified parameters than the smallest fold's equations, or a fold that fails) is skipped
//! with the reason (`LadderReport::skipped`); geometric is always fitted.
//!
//! Map coefficients (harmonics, splines) carry the ridge prior of `--ridge-maps`
//! ([`crate::model::ridge_weight`]). The order search
//! and the joint choice read the whole training split once; the cross-validation then refits each
//! rung on every fold.

use super::cv::{self, CvReport, FittedChain, Fitter, ModelFitter};
use super::pipeline::Config;
use crate::error::Result;
use crate::kinematics::Twist;
use crate::measure::logs::LogMeta;
use crate::measure::Measurements;
use crate::model::{self, ModelSpec, TermSpec};
use crate::params::ParamSet;
use crate::robot::{JointType, Robot};
use serde::Serialize;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex, OnceLock};

/// Highest harmonic order searched (gear orders on the robots measured reach about 120).
pub const MAX_ORDER: u32 = 120;
/// Most harmonic pairs the search picks in all.
pub const MAX_HARMONICS: usize = 12;
/// Spline knot spacings of the ladder (deg).
pub const SPLINE_SPACINGS_DEG: [f64; 4] = [10.0, 5.0, 3.0, 2.0];

/// The residuals (model - measured, mm) of a fitted model on `data`, and the joint Jacobian of
/// the tool point per measurement (one 3-vector per joint).
fn residuals_and_joint_jacobians(
    fitted: &FittedChain,
    data: &Measurements,
) -> (
    Vec<nalgebra::Vector3<f64>>,
    Vec<Vec<nalgebra::Vector3<f64>>>,
) {
    let dof = data.joints(0).len();
    let mut tw = vec![Twist::default(); dof];
    let mut r = Vec::with_capacity(data.len());
    let mut jj = Vec::with_capacity(data.len());
    for i in 0..data.len() {
        let qe = match &fitted.model {
            Some(m) => m.effective_with(data.joints(i), data.payload(i)),
            None => data.joints(i).to_vec(),
        };
        let f = fitted.chain.joint_jacobian(&qe, &mut tw);
        r.push(f.p - data.position(i));
        jj.push(tw.iter().map(|t| t.lin).collect());
    }
    (r, jj)
}

/// Greedy search of joint-angle harmonic orders on a residual (a periodogram of the residual
/// projected on each joint's Jacobian): at each step the pair `sin(k q_j), cos(k q_j)` times the
/// joint's Jacobian column that explains the most of the residual is taken and its fit removed,
/// while it explains more than `2 (ln(rows) + ln(candidates))` residual variances: the BIC price
/// of two coefficients (Schwarz 1978) plus the price of having searched `candidates` pairs (for
/// noise alone the best of them explains about `2 ln(candidates)`), for orders 1 to `max_order`,
/// at most `max_pairs` pairs. When the best pair falls short of that price, the best pair whose
/// order is twice or half an order already picked on the same joint (a gear's meshing error and
/// its second harmonic, the `{N, 2N}` of issue 18) is taken if it explains more than the same
/// price with `candidates` the number of such pairs: a two-tier search whose second tier tests
/// few, physically expected orders. Returns the orders per joint (0-based), ascending.
pub fn search_harmonics(
    residual: &[nalgebra::Vector3<f64>],
    joint_jac: &[Vec<nalgebra::Vector3<f64>>],
    joints: &[Vec<f64>],
    revolute: &[bool],
    max_order: u32,
    max_pairs: usize,
) -> Vec<Vec<u32>> {
    let m = residual.len();
    let dof = revolute.len();
    let mut picked: Vec<Vec<u32>> = vec![Vec::new(); dof];
    if m == 0 {
        return picked;
    }
    let mut r: Vec<nalgebra::Vector3<f64>> = residual.to_vec();
    let rows = (3 * m) as f64;
    let ko = max_order as usize;
    // Column norms |J_j|^2 and the sines and cosines, by recurrence, per joint and order.
    for _ in 0..max_pairs {
        let ssr: f64 = r.iter().map(|v| v.norm_squared()).sum();
        let sigma2 = ssr / rows;
        let mut best: Option<(f64, usize, u32, f64, f64)> = None;
        // The best pair among the orders twice or half an order already picked on the same
        // joint (a gear's meshing error comes with its second harmonic), and how many such
        // pairs there are.
        let mut best_family: Option<(f64, usize, u32, f64, f64)> = None;
        let mut family = 0usize;
        for j in (0..dof).filter(|&j| revolute[j]) {
            // Sums over points for every order: a.a, a.b, b.b, a.r, b.r with a = J sin, b = J cos.
            let mut saa = vec![0.0; ko + 1];
            let mut sab = vec![0.0; ko + 1];
            let mut sbb = vec![0.0; ko + 1];
            let mut sar = vec![0.0; ko + 1];
            let mut sbr = vec![0.0; ko + 1];
            for i in 0..m {
                let jv = joint_jac[i][j];
                let w = jv.norm_squared();
                let u = jv.dot(&r[i]);
                let q = joints[i][j];
                let (s1, c1) = crate::kinematics::trig::sin_cos(q);
                let (mut sp, mut cp) = (0.0, 1.0); // order 0
                let (mut s, mut c) = (s1, c1);
                for k in 1..=ko {
                    saa[k] += w * s * s;
                    sab[k] += w * s * c;
                    sbb[k] += w * c * c;
                    sar[k] += u * s;
                    sbr[k] += u * c;
                    let (sn, cn) = (2.0 * c1 * s - sp, 2.0 * c1 * c - cp);
                    sp = s;
                    cp = c;
                    s = sn;
                    c = cn;
                }
            }
            for k in 1..=ko {
                if picked[j].contains(&(k as u32)) {
                    continue;
                }
                let det = saa[k] * sbb[k] - sab[k] * sab[k];
                if det <= 1e-12 * (saa[k] * sbb[k]).max(1e-300) {
                    continue;
                }
                let ca = (sbb[k] * sar[k] - sab[k] * sbr[k]) / det;
                let cb = (saa[k] * sbr[k] - sab[k] * sar[k]) / det;
                let gain = ca * sar[k] + cb * sbr[k];
                if best.map_or(true, |b| gain > b.0) {
                    best = Some((gain, j, k as u32, ca, cb));
                }
                let k32 = k as u32;
                if picked[j].iter().any(|&p| p == 2 * k32 || k32 == 2 * p) {
                    family += 1;
                    if best_family.map_or(true, |b| gain > b.0) {
                        best_family = Some((gain, j, k32, ca, cb));
                    }
                }
            }
        }
        let Some(top) = best else {
            break;
        };
        let candidates = (revolute.iter().filter(|&&r| r).count() * ko).max(1) as f64;
        let passes = |g: f64, n: f64| !g.is_nan() && g > 2.0 * (rows.ln() + n.ln()) * sigma2;
        let (_, j, k, ca, cb) = if passes(top.0, candidates) {
            top
        } else {
            match best_family.filter(|b| passes(b.0, family.max(1) as f64)) {
                Some(b) => b,
                None => break,
            }
        };
        picked[j].push(k);
        for i in 0..m {
            let (s, c) = crate::kinematics::trig::sin_cos(k as f64 * joints[i][j]);
            r[i] -= joint_jac[i][j] * (ca * s + cb * c);
        }
    }
    for p in picked.iter_mut() {
        p.sort_unstable();
    }
    picked
}

/// The revolute joints whose residual a cubic B-spline map of `spacing` (rad) over the training
/// range explains more of than `ln(rows)` residual variances per coefficient (the BIC price),
/// ridge-stabilised with `ridge` (mm per rad).
pub fn gaining_joints(
    residual: &[nalgebra::Vector3<f64>],
    joint_jac: &[Vec<nalgebra::Vector3<f64>>],
    joints: &[Vec<f64>],
    revolute: &[bool],
    spacing: f64,
    ridge: f64,
) -> Vec<usize> {
    let m = residual.len();
    let dof = revolute.len();
    if m == 0 {
        return Vec::new();
    }
    let rows = (3 * m) as f64;
    let ssr: f64 = residual.iter().map(|v| v.norm_squared()).sum();
    let sigma2 = ssr / rows;
    let ranges = model::joint_ranges(dof, m, |i| joints[i].clone());
    (0..dof)
        .filter(|&j| revolute[j])
        .filter(|&j| {
            let [lo, hi] = ranges[j];
            if hi.is_nan() || lo.is_nan() || hi <= lo {
                return false;
            }
            let knots = model::spline::Knots::cover(lo, hi, spacing);
            let n = knots.count();
            let mut g = nalgebra::DMatrix::<f64>::zeros(n, n);
            let mut b = nalgebra::DVector::<f64>::zeros(n);
            for i in 0..m {
                let Some(basis) = knots.basis(joints[i][j]) else {
                    continue;
                };
                let jv = joint_jac[i][j];
                let w = jv.norm_squared();
                let u = jv.dot(&residual[i]);
                for &(a, va) in &basis {
                    b[a] += va * u;
                    for &(c, vc) in &basis {
                        g[(a, c)] += w * va * vc;
                    }
                }
            }
            for a in 0..n {
                g[(a, a)] += ridge * ridge;
            }
            let Some(ch) = g.cholesky() else {
                return false;
            };
            let c = ch.solve(&b);
            let gain = c.dot(&b);
            gain > n as f64 * rows.ln() * sigma2
        })
        .collect()
}

/// One rung in the report (robot file's length unit).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Rung {
    /// The model, as `--model` spells it.
    pub model: String,
    /// Parameters identified on the whole training split.
    pub parameters: usize,
    /// Its cross-validation.
    pub cv: CvReport,
    /// Why the rung's terms are not carried up the ladder and the rung is not chosen, when they
    /// are not (a `+tilt` rung whose gain over `+compliance` is within one standard error).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub set_aside: Option<String>,
}

/// The `ladder` section of the identify report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LadderReport {
    /// The rungs, simplest first.
    pub rungs: Vec<Rung>,
    /// Index of the chosen rung.
    pub chosen: usize,
    /// The chosen model.
    pub model: String,
    /// How it was chosen.
    pub rule: String,
    /// The estimate the rungs were judged on: `leave-campaign-out` when the training
    /// measurements hold two or more campaigns, else `k-fold`.
    pub judged_on: cv::Scheme,
    /// Why the chosen rung is not the one with the lowest judged error, when it is not (geometric
    /// kept, or a rung set aside for being worse than geometric on some estimate).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
    /// Ridge strength on the map coefficients (`--ridge-maps`).
    pub ridge: f64,
    /// Rungs not fitted, with the reason (more parameters than the training split or a
    /// cross-validation fold can carry, or a fold that failed).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub skipped: Vec<Skipped>,
}

/// A rung of the ladder that was not fitted.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Skipped {
    /// The model, as `--model` spells it.
    pub model: String,
    /// Why.
    pub reason: String,
}

/// The one-standard-error rule on a ladder ordered simplest first: the first rung whose error is
/// within one standard error (of the best rung) of the best error.
pub fn one_standard_error(errors: &[(f64, f64)]) -> usize {
    let best = errors
        .iter()
        .enumerate()
        .filter(|(_, e)| e.0.is_finite())
        .min_by(|a, b| a.1 .0.total_cmp(&b.1 .0))
        .map_or(0, |b| b.0);
    let (e, se) = errors[best];
    let limit = e + if se.is_finite() { se } else { 0.0 };
    errors.iter().position(|x| x.0 <= limit).unwrap_or(best)
}

/// The choice among the rungs (simplest first, rung 0 geometric): the one-standard-error rule
/// ([`one_standard_error`]) on the leave-campaign-out error when every rung has one, else on the
/// K-fold error, among the rungs whose held-out mean error is no worse than geometric's on every
/// estimate they have (K-fold and leave-campaign-out). Returns the rung, the scheme judged on, and
/// a note saying why when geometric is kept though a richer rung had a lower error somewhere, or
/// when a rung was set aside.
pub fn choose(rungs: &[Rung]) -> (usize, cv::Scheme, Option<String>) {
    if rungs.is_empty() {
        return (0, cv::Scheme::KFold, None);
    }
    let by_campaign = rungs.iter().all(|r| r.cv.leave_campaign_out.is_some());
    let judged = |r: &Rung| -> (f64, f64) {
        let e = match (&r.cv.leave_campaign_out, by_campaign) {
            (Some(c), true) => c,
            _ => &r.cv.k_fold,
        };
        (e.held_out.mean, e.mean_se)
    };
    let estimates = |r: &Rung| -> Vec<f64> {
        std::iter::once(r.cv.k_fold.held_out.mean)
            .chain(r.cv.leave_campaign_out.as_ref().map(|c| c.held_out.mean))
            .collect()
    };
    let geo = estimates(&rungs[0]);
    let no_worse = |r: &Rung| {
        estimates(r)
            .iter()
            .zip(&geo)
            .all(|(e, g)| e.is_finite() && *e <= *g)
    };
    let eligible: Vec<usize> = (0..rungs.len())
        .filter(|&i| i == 0 || (rungs[i].set_aside.is_none() && no_worse(&rungs[i])))
        .collect();
    let errors: Vec<(f64, f64)> = eligible.iter().map(|&i| judged(&rungs[i])).collect();
    let chosen = eligible[one_standard_error(&errors)];
    let scheme = if by_campaign {
        cv::Scheme::LeaveCampaignOut
    } else {
        cv::Scheme::KFold
    };
    let what = if by_campaign {
        "leave-campaign-out"
    } else {
        "K-fold"
    };
    let better_somewhere = |i: usize| estimates(&rungs[i]).iter().zip(&geo).any(|(e, g)| *e < *g);
    // Rungs better than geometric on one estimate and worse on another.
    let set_aside: Vec<&str> = (1..rungs.len())
        .filter(|&i| rungs[i].set_aside.is_none() && !eligible.contains(&i) && better_somewhere(i))
        .map(|i| rungs[i].model.as_str())
        .collect();
    let note = if chosen == 0
        && (1..rungs.len()).any(|i| rungs[i].set_aside.is_none() && better_somewhere(i))
    {
        Some(if set_aside.is_empty() {
            format!("geometric kept: the richer rungs' {what} gain is within one standard error of geometric's error")
        } else {
            format!("geometric kept: better than geometric on one held-out estimate but worse on another (the terms do not carry over): {}", set_aside.join(", "))
        })
    } else if !set_aside.is_empty() {
        Some(format!(
            "set aside, better than geometric on one held-out estimate but worse on another: {}",
            set_aside.join(", ")
        ))
    } else {
        None
    };
    (chosen, scheme, note)
}

/// What the ladder reports while it climbs: rung index (0-based), most rungs, model; at the end
/// the rung count twice.
pub type Progress<'a> = &'a (dyn Fn(usize, usize, &str) + Sync);

/// The callback a [`ProgressFn`] holds.
pub type ProgressCallback = dyn Fn(usize, usize, &str) + Send + Sync;

/// A [`Progress`] callback a [`Config`] can carry (the command line feeds a progress bar with it).
#[derive(Clone)]
pub struct ProgressFn(pub std::sync::Arc<ProgressCallback>);

impl std::fmt::Debug for ProgressFn {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("ProgressFn")
    }
}

/// The folds of the ladder (K-fold, then leave-campaign-out) and the rows of each fold.
type Planned = (Vec<cv::Folds>, Vec<Vec<Vec<usize>>>);

/// A fitted fold: its `(rung, scheme, fold)` and result.
type Done = ((usize, usize, usize), cv::FoldResult);

/// Closes a [`FoldPool`] when dropped.
struct ClosePool<'p, 'a>(&'p FoldPool<'a>);

impl Drop for ClosePool<'_, '_> {
    fn drop(&mut self) {
        self.0.close();
    }
}

/// One fold of one rung to fit.
struct FoldTask<'a> {
    rung: usize,
    scheme: usize,
    fold: usize,
    size: usize,
    fitter: Arc<ModelFitter<'a>>,
}

/// What the workers share: the folds waiting, whether more may come, and the results.
#[derive(Default)]
struct PoolState<'a> {
    tasks: Vec<FoldTask<'a>>,
    closed: bool,
    results: Vec<((usize, usize, usize), Result<cv::FoldResult>)>,
}

/// The folds of the rungs analysed so far, for the cores to fit while the next rung is analysed.
#[derive(Default)]
struct FoldPool<'a> {
    state: Mutex<PoolState<'a>>,
    ready: Condvar,
}

impl<'a> FoldPool<'a> {
    fn lock(&self) -> std::sync::MutexGuard<'_, PoolState<'a>> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }
    /// The `folds` folds of scheme `scheme` of rung `rung` (`size` parameters).
    fn add(
        &self,
        rung: usize,
        scheme: usize,
        folds: usize,
        size: usize,
        fitter: &Arc<ModelFitter<'a>>,
    ) {
        let mut s = self.lock();
        for fold in 0..folds {
            s.tasks.push(FoldTask {
                rung,
                scheme,
                fold,
                size,
                fitter: Arc::clone(fitter),
            });
        }
        self.ready.notify_all();
    }
    /// The largest waiting fold (the earliest among equals), waiting for one while more may
    /// come; `None` once the pool is closed and empty. The order changes no result.
    fn next(&self) -> Option<FoldTask<'a>> {
        let mut s = self.lock();
        loop {
            let best = s
                .tasks
                .iter()
                .enumerate()
                .max_by_key(|(_, t)| (t.size, std::cmp::Reverse((t.rung, t.scheme, t.fold))))
                .map(|(i, _)| i);
            if let Some(i) = best {
                return Some(s.tasks.swap_remove(i));
            }
            if s.closed {
                return None;
            }
            s = self.ready.wait(s).unwrap_or_else(|e| e.into_inner());
        }
    }
    /// The largest waiting fold, without waiting; `None` when none is waiting.
    fn try_next(&self) -> Option<FoldTask<'a>> {
        let mut s = self.lock();
        let best = s
            .tasks
            .iter()
            .enumerate()
            .max_by_key(|(_, t)| (t.size, std::cmp::Reverse((t.rung, t.scheme, t.fold))))
            .map(|(i, _)| i)?;
        Some(s.tasks.swap_remove(best))
    }
    fn done(&self, key: (usize, usize, usize), r: Result<cv::FoldResult>) {
        self.lock().results.push((key, r));
        self.ready.notify_all();
    }
    /// Fit waiting folds on this thread (with `run`) until the `count` folds of the rungs below
    /// `rungs` are done, then the results of those rungs (in rung, scheme and fold order), or
    /// `None` when one of them failed (the ladder reports that error at its end).
    fn wait_for(
        &self,
        rungs: usize,
        count: usize,
        run: &dyn Fn(FoldTask<'a>),
    ) -> Option<Vec<Done>> {
        loop {
            {
                let s = self.lock();
                let got = s.results.iter().filter(|r| r.0 .0 < rungs).count();
                if got >= count {
                    let mut out = Vec::with_capacity(count);
                    for (key, r) in s.results.iter().filter(|r| r.0 .0 < rungs) {
                        out.push((*key, r.as_ref().ok()?.clone()));
                    }
                    out.sort_by_key(|r| r.0);
                    return Some(out);
                }
                let waiting = s.tasks.iter().any(|t| t.rung < rungs);
                if !waiting {
                    // Every fold of those rungs is being fitted on another thread.
                    drop(self.ready.wait(s).unwrap_or_else(|e| e.into_inner()));
                    continue;
                }
            }
            if let Some(t) = self.try_next() {
                run(t);
            }
        }
    }
    /// No more folds will come.
    fn close(&self) {
        self.lock().closed = true;
        self.ready.notify_all();
    }
    fn into_results(self) -> Vec<((usize, usize, usize), Result<cv::FoldResult>)> {
        self.state
            .into_inner()
            .unwrap_or_else(|e| e.into_inner())
            .results
    }
}

/// A rung's report from its folds' results (`(rung, scheme, fold)` keys, in that order): one
/// estimate per scheme of `folds` (K-fold, then leave-campaign-out).
fn scored_rung(
    f: &ModelFitter,
    parameters: usize,
    results: &[Done],
    folds: &[cv::Folds],
    robot: &Robot,
) -> Result<Rung> {
    let mut estimates = Vec::with_capacity(folds.len());
    for (scheme, fo) in folds.iter().enumerate() {
        let got: Vec<cv::FoldResult> = results
            .iter()
            .filter(|x| x.0 .1 == scheme)
            .map(|x| x.1.clone())
            .collect();
        if got.len() != fo.labels.len() {
            return Err(crate::error::Error::Failed(
                "a cross-validation fold of the model ladder was not fitted".into(),
            ));
        }
        estimates.push(cv::assemble(f, fo, got, robot));
    }
    let mut estimates = estimates.into_iter();
    let Some(k_fold) = estimates.next() else {
        return Err(crate::error::Error::Failed(
            "the model ladder planned no folds".into(),
        ));
    };
    Ok(Rung {
        model: f.name(),
        parameters,
        cv: CvReport {
            k_fold,
            leave_campaign_out: estimates.next(),
        },
        set_aside: None,
    })
}

/// Climb the ladder on the training measurements with `k` folds: the report and the chosen spec.
#[allow(clippy::too_many_arguments)]
pub fn climb<'a>(
    robot: &'a Robot,
    set: &'a ParamSet,
    train: &Measurements,
    meta: &LogMeta,
    k: usize,
    cfg: &'a Config,
    weight: f64,
    progress: Progress,
) -> Result<(LadderReport, ModelSpec)> {
    let ridge = model::ridge_weight(cfg.ridge_maps, robot.reach());
    let fitter = |spec: &ModelSpec| ModelFitter::<'a> {
        robot,
        set,
        cfg,
        weight,
        terms: Some(spec.clone()),
        keep: None,
        exclude: Vec::new(),
    };
    let revolute: Vec<bool> = robot
        .joints
        .iter()
        .map(|j| j.kind == JointType::Revolute)
        .collect();
    let joints: Vec<Vec<f64>> = (0..train.len()).map(|i| train.joints(i).to_vec()).collect();
    // The folds of every rung, as their progress counts them (a campaign column doubles them).
    let per_rung = k + meta.campaigns.as_ref().map_or(0, |c| {
        let n = cv::campaign_assignment(c).0.len();
        if n >= 2 {
            n
        } else {
            0
        }
    });
    let most = 4 + SPLINE_SPACINGS_DEG.len();
    let done = AtomicUsize::new(0);
    let total = AtomicUsize::new(most * (1 + per_rung));
    let tell = |what: &str| {
        progress(
            done.load(Ordering::Relaxed),
            total.load(Ordering::Relaxed),
            what,
        )
    };
    // The folds (K-fold, then leave-campaign-out) and the rows of each, once the geometric rung
    // has been analysed.
    let planned: OnceLock<Planned> = OnceLock::new();
    let pool = FoldPool::default();
    // The rungs' identifiability analyses on the whole training split run one after the other
    // on this thread: term coefficients a simpler rung found unidentifiable (the compliance
    // terms' pattern is the chain's) are held in the richer rungs too, which spares their
    // explanations. As each rung is analysed its folds (which free what the whole training split
    // identifies) join a pool that the other cores work through meanwhile, and this thread too
    // once the last rung is analysed. Each fold's result depends only on its rung and rows, and
    // they are gathered in rung and fold order, so the report is the same on any number of cores.
    let run = |t: FoldTask<'a>| {
        if let Some((folds, members)) = planned.get() {
            let f = &folds[t.scheme];
            let what = format!(
                "{} {} of {}: {}",
                match f.scheme {
                    cv::Scheme::KFold => "fold",
                    cv::Scheme::LeaveCampaignOut => "campaign",
                },
                f.labels[t.fold],
                f.labels.len(),
                t.fitter.name()
            );
            tell(&what);
            // A fold that panics (a bug) still reports, as a failed fold, so no thread waits
            // for it for ever.
            let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                cv::run_fold(
                    t.fitter.as_ref(),
                    train,
                    meta,
                    f,
                    &members[t.scheme],
                    t.fold,
                )
            }))
            .unwrap_or_else(|_| {
                Err(crate::error::Error::Failed(format!(
                    "{what} stopped on an internal error (a bug in kincal; please report it)"
                )))
            });
            pool.done((t.rung, t.scheme, t.fold), r);
            done.fetch_add(1, Ordering::Relaxed);
            tell(&what);
        }
    };
    let work = || {
        while let Some(t) = pool.next() {
            run(t);
        }
    };
    type Rungs<'f> = Vec<(ModelSpec, Arc<ModelFitter<'f>>, usize)>;
    let mut set_aside_tilt: Option<String> = None;
    let skipped: Mutex<Vec<Skipped>> = Mutex::new(Vec::new());
    let chain = std::thread::scope(|scope| {
        let work = &work;
        for _ in 1..crate::solve::threads() {
            scope.spawn(work);
        }
        // Closed however this thread leaves the scope, so the workers never wait forever.
        let _closing = ClosePool(&pool);
        let chain = (|| -> Result<Rungs<'a>> {
            let mut rungs: Rungs<'a> = Vec::new();
            // The names the rungs added so far found unidentifiable, held in every richer rung
            // (a rung that is skipped, or a tilt rung set aside, adds none).
            let held: std::cell::RefCell<Vec<String>> = Default::default();
            // A richer rung the training split cannot carry (more free parameters than its
            // equations, or more identified ones than a fold's) is skipped with the reason:
            // returns whether the rung was added.
            let add_rung = |spec: ModelSpec, rungs: &mut Rungs<'a>| -> Result<bool> {
                let mut f = fitter(&spec);
                f.exclude = held.borrow().clone();
                let equations = train.len() * train.rows_per_measurement();
                if !rungs.is_empty() {
                    let free = f.free_parameters(train)?;
                    if free > equations {
                        skipped.lock().unwrap_or_else(|e| e.into_inner()).push(Skipped {
                            model: f.name(),
                            reason: format!("{free} free parameters for the {equations} equations of {} training measurements", train.len()),
                        });
                        return Ok(false);
                    }
                }
                tell(&format!("identifiability: {}", f.name()));
                let whole = f.analyse(train, meta)?;
                done.fetch_add(1, Ordering::Relaxed);
                let parameters = whole.identified.len();
                if let (false, Some((_, members))) = (rungs.is_empty(), planned.get()) {
                    // The fewest measurements a fold is fitted on.
                    let fewest = members
                        .iter()
                        .flatten()
                        .map(|m| train.len() - m.len())
                        .min()
                        .unwrap_or(train.len());
                    let rows = fewest * train.rows_per_measurement();
                    if parameters > rows {
                        skipped.lock().unwrap_or_else(|e| e.into_inner()).push(Skipped {
                            model: f.name(),
                            reason: format!("{parameters} identified parameters for the {rows} equations of the smallest cross-validation fold ({fewest} measurements)"),
                        });
                        return Ok(false);
                    }
                }
                // Spline coefficients are numbered per knot spacing, so only the others carry
                // over.
                held.borrow_mut().extend(
                    whole
                        .unidentifiable
                        .iter()
                        .filter(|n| !n.contains(".spline."))
                        .cloned(),
                );
                f.keep = Some(whole.identified);
                let f = Arc::new(f);
                if planned.get().is_none() {
                    // A --cv that does not fit the data stops here, after the geometric rung,
                    // as it always has.
                    let folds = cv::plan_folds(train, meta, k, cfg)?;
                    let members = folds
                        .iter()
                        .map(|f| cv::fold_members(f, train))
                        .collect::<Result<Vec<_>>>()?;
                    let _ = planned.set((folds, members));
                }
                if let Some((folds, _)) = planned.get() {
                    for (scheme, fo) in folds.iter().enumerate() {
                        pool.add(rungs.len(), scheme, fo.labels.len(), parameters, &f);
                    }
                }
                rungs.push((spec, f, parameters));
                Ok(true)
            };
            add_rung(ModelSpec::geometric(), &mut rungs)?;
            let compliance = ModelSpec {
                terms: vec![TermSpec::Compliance { joints: None }],
            };
            if !add_rung(compliance.clone(), &mut rungs)? {
                // Every richer rung carries compliance.
                return Ok(rungs);
            }
            // Link tilts on every joint, carried up the ladder only when their cross-validated
            // gain over compliance passes the one-standard-error rule: that needs the folds of
            // the first three rungs, which this thread helps fit.
            let mut tilt = compliance.clone();
            tilt.terms.push(TermSpec::Tilt { joints: None });
            let per_rung_folds = planned
                .get()
                .map_or(0, |(f, _)| f.iter().map(|f| f.labels.len()).sum::<usize>());
            let held_without_tilt = held.borrow().clone();
            let tilt_added = add_rung(tilt.clone(), &mut rungs)?;
            let mut folds_failed = false;
            let tilt_kept = tilt_added
                && match pool.wait_for(3, 3 * per_rung_folds, &run) {
                    Some(results) => {
                        let scored: Vec<Rung> = rungs
                            .iter()
                            .enumerate()
                            .map(|(r, (_, f, parameters))| {
                                let got: Vec<_> =
                                    results.iter().filter(|x| x.0 .0 == r).cloned().collect();
                                scored_rung(
                                    f.as_ref(),
                                    *parameters,
                                    &got,
                                    planned.get().map_or(&[][..], |(f, _)| f.as_slice()),
                                    robot,
                                )
                            })
                            .collect::<Result<_>>()?;
                        choose(&scored).0 == 2
                    }
                    None => {
                        folds_failed = true;
                        false
                    }
                };
            let base = if tilt_kept {
                tilt.clone()
            } else {
                if tilt_added {
                    set_aside_tilt = Some(if folds_failed {
                        "+tilt: a cross-validation fold of the first three rungs failed, so its gain could not be judged; the rungs above build on +compliance".to_string()
                    } else {
                        "+tilt: its gain over +compliance is not beyond one standard error (or it is worse than geometric on a held-out estimate); the rungs above build on +compliance".to_string()
                    });
                    // What only the tilts made unidentifiable is free again without them.
                    *held.borrow_mut() = held_without_tilt;
                }
                compliance.clone()
            };
            // Harmonic orders from the residual of the compliance rung on the whole training
            // split (the rung's fit of what it identifies), with or without the tilts: the maps
            // model joint errors, which the tilts' residual hides no less than compliance's.
            let fitted = rungs[1].1.fit_chain(train, meta)?;
            let (res, jj) = residuals_and_joint_jacobians(&fitted, train);
            let orders = search_harmonics(&res, &jj, &joints, &revolute, MAX_ORDER, MAX_HARMONICS);
            let mut with_harmonics = base.clone();
            for (j, o) in orders.iter().enumerate() {
                if !o.is_empty() {
                    with_harmonics.terms.push(TermSpec::Harmonics {
                        orders: o.clone(),
                        joints: Some(vec![j]),
                    });
                }
            }
            if with_harmonics != base {
                add_rung(with_harmonics.clone(), &mut rungs)?;
            }
            // Joints that gain from a spline, on the same residual (the harmonics model the
            // same physics, so after them little is left to show which joints have it).
            let gain = gaining_joints(
                &res,
                &jj,
                &joints,
                &revolute,
                SPLINE_SPACINGS_DEG[0].to_radians(),
                ridge,
            );
            if !gain.is_empty() {
                for s in SPLINE_SPACINGS_DEG {
                    let mut spec = with_harmonics.clone();
                    spec.terms.push(TermSpec::Spline {
                        // In the robot's angle unit, rounded so that 3 deg prints as 3.
                        spacing: (robot.units.ang_out(s.to_radians()) * 1e9).round() / 1e9,
                        joints: Some(gain.clone()),
                    });
                    if !add_rung(spec, &mut rungs)? {
                        // The finer spacings have more coefficients still.
                        break;
                    }
                }
            }
            Ok(rungs)
        })();
        if let Ok(r) = &chain {
            total.store(r.len() * (1 + per_rung), Ordering::Relaxed);
        }
        pool.close();
        work();
        chain
    });
    let n = done.load(Ordering::Relaxed);
    progress(n, n, "");
    // An error of a geometric fold is the ladder's; a richer rung with a fold that fails is
    // skipped with the first such error of its folds as the reason.
    let mut results = pool.into_results();
    results.sort_by_key(|r| r.0);
    let mut by_task = Vec::with_capacity(results.len());
    let mut failed: Vec<(usize, String)> = Vec::new();
    for (key, r) in results {
        match r {
            Ok(v) => by_task.push((key, v)),
            Err(e) if key.0 == 0 => return Err(e),
            Err(e) => {
                if failed.last().map_or(true, |f| f.0 != key.0) {
                    failed.push((key.0, e.to_string()));
                }
            }
        }
    }
    let rungs = chain?;
    let mut skipped = skipped.into_inner().unwrap_or_else(|e| e.into_inner());
    let Some((folds, _)) = planned.get() else {
        return Err(crate::error::Error::Failed(
            "the model ladder planned no folds".into(),
        ));
    };
    let folds = folds.as_slice();
    let mut out: Vec<(ModelSpec, Rung)> = Vec::with_capacity(rungs.len());
    for (r, (spec, f, parameters)) in rungs.into_iter().enumerate() {
        if let Some((_, e)) = failed.iter().find(|x| x.0 == r) {
            skipped.push(Skipped {
                model: f.name(),
                reason: format!("a cross-validation fold failed: {e}"),
            });
            continue;
        }
        let got: Vec<_> = by_task.iter().filter(|x| x.0 .0 == r).cloned().collect();
        let mut rung = scored_rung(f.as_ref(), parameters, &got, folds, robot)?;
        if r == 2 {
            rung.set_aside = set_aside_tilt.clone();
        }
        out.push((spec, rung));
    }
    let rungs = out;
    let scored: Vec<Rung> = rungs.iter().map(|r| r.1.clone()).collect();
    let (chosen, judged_on, note) = choose(&scored);
    let spec = rungs[chosen].0.clone();
    let what = match judged_on {
        cv::Scheme::LeaveCampaignOut => "leave-campaign-out",
        cv::Scheme::KFold => "K-fold",
    };
    let report = LadderReport {
        model: rungs[chosen].1.model.clone(),
        chosen,
        rule: format!("among the rungs no worse than geometric on every held-out estimate, the simplest whose {what} held-out mean 3D error is within one standard error of the best one's (Hastie, Tibshirani and Friedman, ESL 7.10)"),
        judged_on,
        note,
        ridge: cfg.ridge_maps,
        skipped,
        rungs: rungs.into_iter().map(|r| r.1).collect(),
    };
    Ok((report, spec))
}

/// Summary lines of a ladder.
pub fn summary_lines(r: &LadderReport, robot: &Robot) -> String {
    let lu = robot.units.length.name();
    let dl = robot.units.decimals(crate::units::Quantity::Length, 6);
    let mut s = format!(
        "model ladder ({}-fold held-out mean 3D error +- one standard error, {lu}):\n",
        r.rungs.first().map_or(0, |x| x.cv.k_fold.folds.len())
    );
    for (i, g) in r.rungs.iter().enumerate() {
        let k = &g.cv.k_fold;
        s.push_str(&format!(
            "  {} {:>4} parameters  {:.dl$} +- {:.dl$}{}  {}\n",
            if i == r.chosen { "*" } else { " " },
            g.parameters,
            k.held_out.mean,
            k.mean_se,
            g.cv.leave_campaign_out
                .as_ref()
                .map_or(String::new(), |c| format!(
                    "  (leave-campaign-out {:.dl$})",
                    c.held_out.mean
                )),
            g.model
        ));
    }
    s.push_str(&format!(
        "chosen (one-standard-error rule on the {} error): {}\n",
        match r.judged_on {
            cv::Scheme::LeaveCampaignOut => "leave-campaign-out",
            cv::Scheme::KFold => "K-fold",
        },
        r.model
    ));
    if let Some(n) = &r.note {
        s.push_str(&format!("  {n}\n"));
    }
    for g in r.rungs.iter().filter_map(|g| g.set_aside.as_ref()) {
        s.push_str(&format!("  not carried up the ladder: {g}\n"));
    }
    for k in &r.skipped {
        s.push_str(&format!("  skipped {}: {}\n", k.model, k.reason));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn one_standard_error_takes_the_simplest_rung_near_the_best() {
        // Best is rung 3 (0.060 +- 0.004); rung 2 (0.063) is within one SE of it, rung 1 is not.
        let ladder = [
            (0.100, 0.005),
            (0.080, 0.004),
            (0.063, 0.004),
            (0.060, 0.004),
            (0.061, 0.005),
        ];
        assert_eq!(one_standard_error(&ladder), 2);
        // A tight best: only the best itself qualifies.
        assert_eq!(one_standard_error(&[(0.1, 0.001), (0.05, 0.001)]), 1);
        // Everything within: the simplest.
        assert_eq!(one_standard_error(&[(0.052, 0.01), (0.05, 0.01)]), 0);
        // Unknown standard error (one fold): the best.
        assert_eq!(one_standard_error(&[(0.2, f64::NAN), (0.1, f64::NAN)]), 1);
    }

    fn rung(model: &str, k_fold: (f64, f64), campaigns: Option<(f64, f64)>) -> Rung {
        let estimate = |scheme, (mean, se): (f64, f64)| cv::Estimate {
            scheme,
            model: model.into(),
            held_out: cv::Errors {
                count: 10,
                mean,
                rms: mean,
            },
            mean_se: se,
            rms_se: se,
            inside_ranges: cv::Errors {
                count: 10,
                mean,
                rms: mean,
            },
            outside_ranges: cv::Errors {
                count: 0,
                mean: 0.0,
                rms: 0.0,
            },
            frame_refitted: false,
            folds: Vec::new(),
        };
        Rung {
            model: model.into(),
            parameters: 1,
            set_aside: None,
            cv: CvReport {
                k_fold: estimate(cv::Scheme::KFold, k_fold),
                leave_campaign_out: campaigns.map(|c| estimate(cv::Scheme::LeaveCampaignOut, c)),
            },
        }
    }

    #[test]
    fn campaigns_judge_the_ladder_and_nothing_worse_than_geometric_is_chosen() {
        // Without campaigns: the K-fold one-standard-error rule.
        let plain = [
            rung("geometric", (0.40, 0.01), None),
            rung("+c", (0.30, 0.01), None),
            rung("+h", (0.20, 0.01), None),
        ];
        let (c, scheme, note) = choose(&plain);
        assert_eq!((c, scheme, note), (2, cv::Scheme::KFold, None));
        // With campaigns the leave-campaign-out error judges: +h gains within a campaign but is
        // worse than geometric on the next one, so +c is chosen, and +h is named as set aside.
        let split = [
            rung("geometric", (0.40, 0.01), Some((0.50, 0.02))),
            rung("+c", (0.38, 0.01), Some((0.45, 0.02))),
            rung("+h", (0.20, 0.01), Some((0.60, 0.02))),
        ];
        let (c, scheme, note) = choose(&split);
        assert_eq!((c, scheme), (1, cv::Scheme::LeaveCampaignOut));
        assert!(note.unwrap().contains("+h"));
        // Every richer rung worse than geometric on one estimate: geometric, and it says so.
        let worse = [
            rung("geometric", (0.40, 0.01), Some((0.50, 0.02))),
            rung("+c", (0.30, 0.01), Some((0.55, 0.02))),
            rung("+h", (0.41, 0.01), Some((0.45, 0.02))),
        ];
        let (c, _, note) = choose(&worse);
        assert_eq!(c, 0);
        assert!(note.unwrap().starts_with("geometric kept"));
        // A lower error within one standard error only: geometric, with the reason.
        let close = [
            rung("geometric", (0.40, 0.02), None),
            rung("+c", (0.39, 0.02), None),
        ];
        let (c, _, note) = choose(&close);
        assert_eq!(c, 0);
        assert!(note.unwrap().contains("within one standard error"));
    }

    #[test]
    fn harmonic_search_finds_the_order_in_a_residual() {
        // A joint-2 error of 1e-4 sin(17 q2) + 5e-5 cos(17 q2) (about 0.09 mm at the tool) seen
        // through the joint's Jacobian, plus N(0, 0.01 mm) noise.
        let m = 400;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let nd = rand_distr::Normal::new(0.0, 0.01).unwrap();
        let noise: Vec<nalgebra::Vector3<f64>> = (0..m)
            .map(|_| {
                use rand_distr::Distribution;
                nalgebra::Vector3::new(
                    nd.sample(&mut rng),
                    nd.sample(&mut rng),
                    nd.sample(&mut rng),
                )
            })
            .collect();
        let mut joints = Vec::new();
        let mut jj = Vec::new();
        let mut res = Vec::new();
        for (i, n) in noise.iter().enumerate() {
            let t = i as f64 / m as f64;
            let q = vec![
                (7.0 * t).sin(),
                -3.0 + 6.0 * t,
                (3.0 * t).cos(),
                0.5 * t,
                t * t,
                0.0,
            ];
            let lever = |a: f64| nalgebra::Vector3::new(800.0 * a.cos(), 800.0 * a.sin(), 300.0);
            let jv: Vec<nalgebra::Vector3<f64>> = (0..6).map(|j| lever(j as f64 + t)).collect();
            let dq = 1e-4 * (17.0 * q[1]).sin() + 5e-5 * (17.0 * q[1]).cos();
            res.push(jv[1] * dq + n);
            joints.push(q);
            jj.push(jv);
        }
        let rev = [true, true, true, true, true, false];
        let found = search_harmonics(&res, &jj, &joints, &rev, 120, 4);
        assert_eq!(found[1], vec![17]);
        assert!(found[0].is_empty() && found[2].is_empty() && found[5].is_empty());
        // Nothing to find in the noise alone.
        let none = search_harmonics(&noise, &jj, &joints, &rev, 120, 4);
        assert!(none.iter().all(|o| o.is_empty()), "{none:?}");
    }

    /// Residuals of joint-2 errors `dq(q2)` seen through a fixed lever, with N(0, 0.01 mm)
    /// noise, on `m` rows.
    #[allow(clippy::type_complexity)]
    fn joint2_residual(
        m: usize,
        dq: impl Fn(f64) -> f64,
    ) -> (
        Vec<nalgebra::Vector3<f64>>,
        Vec<Vec<nalgebra::Vector3<f64>>>,
        Vec<Vec<f64>>,
    ) {
        use rand_distr::Distribution;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let nd = rand_distr::Normal::new(0.0, 0.01).unwrap();
        let (mut res, mut jj, mut joints) = (Vec::new(), Vec::new(), Vec::new());
        for i in 0..m {
            let t = i as f64 / m as f64;
            let q = vec![
                (5.0 * t).sin(),
                -3.0 + 6.0 * t,
                (2.0 * t).cos(),
                t,
                t * t,
                0.0,
            ];
            let jv: Vec<nalgebra::Vector3<f64>> = (0..6)
                .map(|j| {
                    let a = j as f64 + 3.0 * t;
                    nalgebra::Vector3::new(800.0 * a.cos(), 800.0 * a.sin(), 300.0)
                })
                .collect();
            let n = nalgebra::Vector3::new(
                nd.sample(&mut rng),
                nd.sample(&mut rng),
                nd.sample(&mut rng),
            );
            res.push(jv[1] * dq(q[1]) + n);
            joints.push(q);
            jj.push(jv);
        }
        (res, jj, joints)
    }

    #[test]
    fn the_second_harmonic_of_a_found_gear_order_pays_a_smaller_price() {
        // Order 50 on joint 2, strong, and its second harmonic 100, too weak for the price of
        // searching every order on every joint but not for that of the two orders (25, 100)
        // twice or half of 50.
        let rev = [true, true, true, true, true, false];
        // (At this seed order 100 alone is found from 6e-6 up, and not at 5e-6; with order 50 from
        // 5e-6 up, not at 4e-6.)
        let weak = 5e-6;
        let (res, jj, q) =
            joint2_residual(490, |a| 4e-5 * (50.0 * a).sin() + weak * (100.0 * a).cos());
        let found = search_harmonics(&res, &jj, &q, &rev, 120, 12);
        assert_eq!(found[1], vec![50, 100], "{found:?}");
        assert!(found
            .iter()
            .enumerate()
            .all(|(j, o)| j == 1 || o.is_empty()));
        // The same weak order 100 without its gear order: not found.
        let (res, jj, q) = joint2_residual(490, |a| weak * (100.0 * a).cos());
        let alone = search_harmonics(&res, &jj, &q, &rev, 120, 12);
        assert!(alone.iter().all(|o| o.is_empty()), "{alone:?}");
    }
}
