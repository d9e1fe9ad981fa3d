//! Robust losses and the outlier report, for every measurement kind at once.
//!
//! A robust fit minimises `sum_i rho(|r_i|)` over the measurements' residual blocks `r_i` instead
//! of `sum_i |r_i|^2`. It is solved by iteratively reweighted least squares (Holland and Welsch
//! 1977; Triggs et al., "Bundle adjustment - a modern synthesis", 2000, section 4.3): each round
//! solves the ordinary least-squares problem with block `i` scaled by `sqrt(w_i)`, where
//! `w_i = rho'(|r_i|) / |r_i|` at the previous answer ([`Weighted`]), until the weights settle.
//! The weights act on whole blocks (a measured point or pose, a touch), so one bad row cannot
//! be half-trusted, and the residual problems themselves do not change: every solver that works
//! on a [`Problem`] works on a weighted one.
//!
//! With scale `c` (a length, internal mm) and `s = |r| / c`:
//!
//! | loss | `rho(r) / c^2` | weight `w` |
//! |---|---|---|
//! | least squares | `s^2` | 1 |
//! | Huber | `s^2` for `s <= 1`, `2 s - 1` beyond | `min(1, 1 / s)` |
//! | Cauchy | `ln(1 + s^2)` | `1 / (1 + s^2)` |
//! | soft-l1 | `2 (sqrt(1 + s^2) - 1)` | `1 / sqrt(1 + s^2)` |
//!
//! (up to the constant factor that does not change the minimiser).
//!
//! The outliers are the blocks whose residual norm is far beyond the rest: robust z-score
//! `(|r_i| - median) / (1.4826 MAD) > 7` ([`OUTLIER_Z`]; Rousseeuw and Croux 1993 for the MAD
//! as a consistent estimate of the standard deviation), with the MAD floored at
//! [`MIN_SPREAD`] so that rounding noise of an exact fit is not called an outlier.

use super::solver::{self, Solution, SolverKind, SolverOptions};
use super::{map_chunks, BlockSink, Normal, Problem};
use crate::error::Result;
use serde::Serialize;
use std::ops::Range;

/// The loss a fit minimises.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Loss {
    /// Sum of squares (the default).
    #[default]
    LeastSquares,
    /// Huber: quadratic inside the scale, linear beyond.
    Huber,
    /// Cauchy (Lorentzian): logarithmic beyond the scale, so gross outliers get almost no weight.
    Cauchy,
    /// Soft L1: a smooth approximation of the absolute value beyond the scale.
    SoftL1,
}

impl Loss {
    /// The name used on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            Loss::LeastSquares => "least-squares",
            Loss::Huber => "huber",
            Loss::Cauchy => "cauchy",
            Loss::SoftL1 => "soft-l1",
        }
    }
    /// `rho(r)` at scale `c`, with `rho(r) = r^2` for small `r` (so least squares and every
    /// robust loss agree on good measurements).
    pub fn rho(self, r: f64, c: f64) -> f64 {
        let s = r / c;
        match self {
            Loss::LeastSquares => r * r,
            Loss::Huber => {
                if s <= 1.0 {
                    r * r
                } else {
                    c * c * (2.0 * s - 1.0)
                }
            }
            Loss::Cauchy => c * c * (s * s).ln_1p(),
            Loss::SoftL1 => 2.0 * c * c * ((1.0 + s * s).sqrt() - 1.0),
        }
    }
    /// The IRLS weight `rho'(r) / (2 r)` of a block with residual norm `r` at scale `c`.
    pub fn weight(self, r: f64, c: f64) -> f64 {
        let s = r / c;
        match self {
            Loss::LeastSquares => 1.0,
            Loss::Huber => {
                if s <= 1.0 {
                    1.0
                } else {
                    1.0 / s
                }
            }
            Loss::Cauchy => 1.0 / (1.0 + s * s),
            Loss::SoftL1 => 1.0 / (1.0 + s * s).sqrt(),
        }
    }
}

/// The robust-fitting settings of `identify`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RobustOptions {
    /// The loss.
    pub loss: Loss,
    /// Its scale (mm); `None`: [`default_scale`] of the least-squares fit's residuals.
    pub scale: Option<f64>,
    /// Refit without the outliers of the first fit.
    pub drop_outliers: bool,
}

/// Robust z-score beyond which a block is an outlier. The z-score is of residual *norms*, whose
/// median and MAD are smaller than a residual component's standard deviation suggests (for one
/// Gaussian row `|r|` has median 0.674 sigma and 1.4826 MAD about 0.6 sigma), so 7 means about
/// 4.9 sigma for a touch (one row, a false alarm in about a million) and more for a point.
pub const OUTLIER_Z: f64 = 7.0;

/// Smallest spread (mm) the outlier test divides by: far below any measurement noise.
pub const MIN_SPREAD: f64 = 1e-6;

/// Most reweighting rounds of [`solve`].
pub const MAX_ROUNDS: usize = 50;

/// A problem whose blocks are scaled by per-block factors (`sqrt` of the IRLS weights); blocks
/// past the end of `scale` (such as a gauge row after the measurements) keep factor 1.
pub struct Weighted<'a> {
    /// The unweighted problem.
    pub inner: &'a dyn Problem,
    /// `sqrt(w_i)` per block.
    pub scale: Vec<f64>,
}

impl Problem for Weighted<'_> {
    fn dim(&self) -> usize {
        self.inner.dim()
    }
    fn blocks(&self) -> usize {
        self.inner.blocks()
    }
    fn max_rows(&self) -> usize {
        self.inner.max_rows()
    }
    fn eval(&self, x: &[f64], range: Range<usize>, want_jac: bool, sink: &mut BlockSink) {
        let mut r2 = Vec::new();
        let mut j2 = Vec::new();
        self.inner.eval(x, range, want_jac, &mut |b, r, j| {
            let f = self.scale.get(b).copied().unwrap_or(1.0);
            r2.clear();
            r2.extend(r.iter().map(|v| v * f));
            j2.clear();
            j2.extend(j.iter().map(|v| v * f));
            sink(b, &r2, &j2);
        });
    }
    fn eval_list(&self, x: &[f64], blocks: &[usize], want_jac: bool, sink: &mut BlockSink) {
        let mut r2 = Vec::new();
        let mut j2 = Vec::new();
        self.inner.eval_list(x, blocks, want_jac, &mut |i, r, j| {
            let f = self.scale.get(blocks[i]).copied().unwrap_or(1.0);
            r2.clear();
            r2.extend(r.iter().map(|v| v * f));
            j2.clear();
            j2.extend(j.iter().map(|v| v * f));
            sink(i, &r2, &j2);
        });
    }
    fn magnitude(&self) -> f64 {
        // A weighted residual is rounded like the unweighted one, times its factor.
        let largest = self.scale.iter().copied().fold(1.0, f64::max);
        self.inner.magnitude() * largest
    }
}

/// The residual norm of each of the first `n` blocks of `problem` at `x` (the same on every
/// machine: fixed chunks, [`map_chunks`]).
pub fn block_norms(problem: &dyn Problem, x: &[f64], n: usize) -> Vec<f64> {
    let mut out = vec![0.0; n];
    for part in map_chunks(problem.blocks(), |range| {
        let mut v = Vec::new();
        problem.eval(x, range, false, &mut |b, r, _| {
            v.push((b, r.iter().map(|a| a * a).sum::<f64>().sqrt()));
        });
        v
    }) {
        for (b, r) in part {
            if b < n {
                out[b] = r;
            }
        }
    }
    out
}

/// The objective `sum_i rho(r_i)` of residual norms under `loss` at `scale` (`None`: least
/// squares).
pub fn objective(norms: &[f64], loss: Loss, scale: Option<f64>) -> f64 {
    match scale {
        Some(c) if loss != Loss::LeastSquares => norms.iter().map(|&r| loss.rho(r, c)).sum(),
        _ => norms.iter().map(|r| r * r).sum(),
    }
}

/// Median of a list (0 when empty).
pub fn median(v: &[f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    // The middle of the sorted values by selection (the same values as a full sort: equal
    // under `total_cmp` is equal to the bit).
    let mut s = v.to_vec();
    let m = s.len() / 2;
    let (below, &mut mid, _) = s.select_nth_unstable_by(m, f64::total_cmp);
    if v.len() % 2 == 1 {
        mid
    } else {
        let prev = below.iter().copied().max_by(f64::total_cmp).unwrap_or(mid);
        0.5 * (prev + mid)
    }
}

/// The median of residual norms and their spread `1.4826 MAD` (at least [`MIN_SPREAD`]).
pub fn median_spread(norms: &[f64]) -> (f64, f64) {
    let med = median(norms);
    let dev: Vec<f64> = norms.iter().map(|r| (r - med).abs()).collect();
    (med, (1.4826 * median(&dev)).max(MIN_SPREAD))
}

/// The default loss scale (mm): `median + 3 * 1.4826 MAD` of the residual norms, the norm below
/// which nearly every good measurement lies, so that good measurements keep (nearly) full weight
/// and only those beyond are discounted. [`solve`] takes it from the least-squares answer first
/// and from each reweighted answer after.
pub fn default_scale(norms: &[f64]) -> f64 {
    let (med, spread) = median_spread(norms);
    med + 3.0 * spread
}

/// One outlier: which block, its residual norm (mm) and robust z-score.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outlier {
    /// Block (measurement) index.
    pub block: usize,
    /// Residual norm (mm).
    pub residual: f64,
    /// `(residual - median) / (1.4826 MAD)`.
    pub z: f64,
}

/// The blocks whose residual norm has a robust z-score above [`OUTLIER_Z`], worst first.
pub fn outliers(norms: &[f64]) -> Vec<Outlier> {
    let (med, spread) = median_spread(norms);
    let mut out: Vec<Outlier> = norms
        .iter()
        .enumerate()
        .map(|(block, &residual)| Outlier {
            block,
            residual,
            z: (residual - med) / spread,
        })
        .filter(|o| o.z > OUTLIER_Z)
        .collect();
    out.sort_by(|a, b| b.z.total_cmp(&a.z).then(a.block.cmp(&b.block)));
    out
}

/// The outlier part of a report (robot file units): the loss, the rule, and the rows beyond it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OutlierReport {
    /// The loss the fit minimised.
    pub loss: Loss,
    /// Its scale (robust losses), in the log's length unit.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub loss_scale: Option<f64>,
    /// Reweighting rounds of a robust fit.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rounds: Option<usize>,
    /// The rule that calls a measurement an outlier.
    pub rule: String,
    /// The outliers of the fit, worst first.
    pub rows: Vec<OutlierRow>,
    /// The outliers of a first fit that `--drop-outliers` left out of this one.
    pub dropped: Vec<OutlierRow>,
}

/// One outlying measurement.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OutlierRow {
    /// The log line.
    pub line: u64,
    /// Its `id`, when the log has the column.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub id: Option<String>,
    /// Residual norm (the log's length unit; orientation rows of a pose count with the
    /// orientation weight) where the rule was applied.
    pub residual: f64,
    /// Robust z-score.
    pub z: f64,
}

/// The rule of [`outliers`] in words.
pub fn rule() -> String {
    format!(
        "a measurement whose residual norm exceeds the median of all by more than {OUTLIER_Z} times 1.4826 MAD (robust z-score > {OUTLIER_Z}), at the answer of a robust fit, or for least squares at a Cauchy refit from its answer when the answer shows any"
    )
}

impl OutlierReport {
    /// The report of the outliers `found` among measurements with these `lines` and `ids`
    /// (block order), with lengths converted by `len_out`.
    pub fn new(
        robust: &RobustOptions,
        fit: Option<RobustFit>,
        found: &[Outlier],
        lines: &[u64],
        ids: Option<&crate::io::TextColumn>,
        len_out: impl Fn(f64) -> f64,
    ) -> OutlierReport {
        OutlierReport {
            loss: robust.loss,
            loss_scale: fit.map(|f| len_out(f.scale)),
            rounds: fit.map(|f| f.rounds),
            rule: rule(),
            rows: found
                .iter()
                .map(|o| OutlierRow {
                    line: lines.get(o.block).copied().unwrap_or(o.block as u64 + 1),
                    id: ids.and_then(|v| v.get(o.block)).map(String::from),
                    residual: len_out(o.residual),
                    z: o.z,
                })
                .collect(),
            dropped: Vec::new(),
        }
    }
    /// The summary line and warning about the outliers (none when there are none).
    pub fn warning(&self, source: &str, unit: &str) -> Option<String> {
        if self.rows.is_empty() {
            return None;
        }
        let list: Vec<String> = self
            .rows
            .iter()
            .take(20)
            .map(|r| format!("line {} ({:.4} {unit}, z {:.1})", r.line, r.residual, r.z))
            .collect();
        let more = if self.rows.len() > 20 {
            format!(" and {} more (see the report)", self.rows.len() - 20)
        } else {
            String::new()
        };
        Some(format!(
            "{} outlier{} in {source}: {}{more}; {}",
            self.rows.len(),
            if self.rows.len() == 1 { "" } else { "s" },
            list.join(", "),
            if self.loss == Loss::LeastSquares {
                "they pull the least-squares fit: check those rows, or refit with --loss huber (or cauchy) or --drop-outliers"
            } else {
                "the robust loss discounts them; check those rows"
            }
        ))
    }
}

/// The warning that `--drop-outliers` left these rows out.
pub fn dropped_warning(dropped: &[OutlierRow], source: &str) -> String {
    let lines: Vec<String> = dropped.iter().map(|r| r.line.to_string()).collect();
    format!(
        "--drop-outliers: refitted without the {} outlier{} of the first fit ({source} line{} {})",
        dropped.len(),
        if dropped.len() == 1 { "" } else { "s" },
        if dropped.len() == 1 { "" } else { "s" },
        lines.join(", ")
    )
}

/// The outliers of a fit at `x` whose block norms are `norms`. Least squares can hide an outlier
/// by bending toward it, so when a least-squares answer shows any, they are taken from a Cauchy
/// refit from it instead ([`cauchy_refit`]; clean logs pay nothing).
pub fn find_outliers(
    problem: &dyn Problem,
    x: &[f64],
    n: usize,
    norms: &[f64],
    loss: Loss,
) -> Vec<Outlier> {
    let first = outliers(norms);
    if first.is_empty() || loss != Loss::LeastSquares {
        return first;
    }
    let refit = cauchy_refit(problem, x, n);
    outliers(&block_norms(problem, &refit.x, n))
}

/// Most rounds of [`cauchy_refit`].
pub const REFIT_MAX_ROUNDS: usize = 100;

/// [`cauchy_refit`] stops when no block's `sqrt` weight moved by more than this relative to
/// itself (to `max(w, 1e-3)`, as [`solve`]'s rounds) and the objective by no more than this
/// relative to itself from one round to the next.
pub const REFIT_TOLERANCE: f64 = 1e-9;

/// [`cauchy_refit`] keeps the last undamped round's factor of the Newton matrix while no `sqrt`
/// weight moves by more than this relative to itself.
const REFIT_CHORD: f64 = 1e-2;

/// A rise of the objective within this fraction of it is its rounding, not a failed step.
const REFIT_ROUNDING: f64 = 1e-12;

/// Largest damping of [`cauchy_refit`]'s steps.
const REFIT_MU_MAX: f64 = 1e16;

/// Smallest radial factor `beta` the rows of [`Corrected`] carry; blocks with less (residual
/// norms near or beyond the loss scale) keep their reweighted rows and have their radial
/// curvature corrected in the matrix instead ([`newton_system`]).
const BETA_MIN: f64 = 0.1;

/// A problem whose measurement blocks carry the Cauchy loss's second-order correction at fixed
/// per-block factors (Triggs et al. 2000, section 4.3): block `b` with residual `r`, Jacobian
/// `J`, `sqrt` weight `sqrt(w)` and radial factor `beta` becomes `r' = sqrt(w) / beta r`,
/// `J' = sqrt(w) (I - (1 - beta) u u^T) J` with `u = r / |r|`, so that `J'^T r' = w J^T r` (the
/// robust gradient) and `J'^T J' = w J^T (I - (1 - beta^2) u u^T) J` (the block's curvature).
/// Blocks past the end of `factors` (a prior) are unchanged.
struct Corrected<'a> {
    inner: &'a dyn Problem,
    /// `(sqrt(w), beta)` per measurement block.
    factors: Vec<(f64, f64)>,
}

impl Corrected<'_> {
    /// Block `b`'s corrected residual and Jacobian into `r2` and `j2`; `t` is scratch.
    fn correct(&self, b: usize, r: &[f64], j: &[f64], out: &mut Scratch) {
        let Scratch { r2, j2, t } = out;
        r2.clear();
        j2.clear();
        let Some(&(sw, beta)) = self.factors.get(b) else {
            r2.extend_from_slice(r);
            j2.extend_from_slice(j);
            return;
        };
        r2.extend(r.iter().map(|v| v * sw / beta));
        j2.extend(j.iter().map(|v| v * sw));
        let norm = r.iter().map(|v| v * v).sum::<f64>().sqrt();
        if j.is_empty() || beta == 1.0 || norm == 0.0 {
            return;
        }
        let k = j.len() / r.len();
        // t = u^T J, then J' = sqrt(w) J - sqrt(w) (1 - beta) u t.
        t.clear();
        t.resize(k, 0.0);
        for (row, ri) in j.chunks_exact(k).zip(r) {
            let u = ri / norm;
            for (tc, jc) in t.iter_mut().zip(row) {
                *tc += u * jc;
            }
        }
        let f = sw * (1.0 - beta);
        for (row, ri) in j2.chunks_exact_mut(k).zip(r) {
            let u = f * (ri / norm);
            for (jc, tc) in row.iter_mut().zip(t.iter()) {
                if *tc != 0.0 {
                    *jc -= u * tc;
                }
            }
        }
    }
}

/// Scratch of [`Corrected::correct`].
#[derive(Default)]
struct Scratch {
    r2: Vec<f64>,
    j2: Vec<f64>,
    t: Vec<f64>,
}

impl Problem for Corrected<'_> {
    fn dim(&self) -> usize {
        self.inner.dim()
    }
    fn blocks(&self) -> usize {
        self.inner.blocks()
    }
    fn max_rows(&self) -> usize {
        self.inner.max_rows()
    }
    fn eval(&self, x: &[f64], range: Range<usize>, want_jac: bool, sink: &mut BlockSink) {
        let mut s = Scratch::default();
        self.inner.eval(x, range, want_jac, &mut |b, r, j| {
            self.correct(b, r, j, &mut s);
            sink(b, &s.r2, &s.j2);
        });
    }
    fn eval_list(&self, x: &[f64], blocks: &[usize], want_jac: bool, sink: &mut BlockSink) {
        let mut s = Scratch::default();
        self.inner.eval_list(x, blocks, want_jac, &mut |i, r, j| {
            self.correct(blocks[i], r, j, &mut s);
            sink(i, &s.r2, &s.j2);
        });
    }
    fn magnitude(&self) -> f64 {
        self.inner.magnitude()
    }
}

/// The Newton system of the Cauchy objective `sum_b rho(|r_b|)` at scale `c` (least squares on
/// the blocks past the first `n`, a prior) at `x`, where the residual norms are `norms`: with
/// `s = |r| / c`, `w = 1 / (1 + s^2)` and `u = r / |r|`, the gradient `sum_b w J^T r` and the
/// Gauss-Newton curvature of the robust loss (Triggs et al. 2000, section 4.3, the
/// "second-order correction" of iteratively reweighted least squares) `sum_b w J^T (I - (1 -
/// beta^2) u u^T) J` with `beta^2 = (1 - s^2) / (1 + s^2)` (the ratio `1 + 2 z rho''(z) /
/// rho'(z)` at `z = |r|^2` for `rho(z) = c^2 ln(1 + z / c^2)`). Blocks with `beta^2 >=`
/// [`BETA_MIN`]`^2` carry it in their rows ([`Corrected`]); the others (near and beyond the
/// scale, where the curvature along `u` is small or negative) keep their reweighted rows and
/// have `w (1 - beta^2) (J^T u) (J^T u)^T` taken off the matrix, one block after the other in
/// block order. The returned matrix may be indefinite far from a minimum.
fn newton_system(problem: &dyn Problem, x: &[f64], norms: &[f64], c: f64) -> Normal {
    let k = problem.dim();
    let radial = |r: f64| {
        let s2 = (r / c).powi(2);
        (1.0 - s2) / (1.0 + s2)
    };
    let factors: Vec<(f64, f64)> = norms
        .iter()
        .map(|&r| {
            let b2 = radial(r);
            let beta = if b2 >= BETA_MIN * BETA_MIN {
                b2.sqrt()
            } else {
                1.0
            };
            (Loss::Cauchy.weight(r, c).sqrt(), beta)
        })
        .collect();
    let down: Vec<usize> = (0..norms.len())
        .filter(|&b| norms[b] > 0.0 && radial(norms[b]) < BETA_MIN * BETA_MIN)
        .collect();
    let mut ne = super::normal_equations(
        &Corrected {
            inner: problem,
            factors,
        },
        x,
    );
    let mut v = vec![0.0; k];
    let mut nz: Vec<usize> = Vec::with_capacity(k);
    problem.eval_list(x, &down, true, &mut |i, r, j| {
        let norm = norms[down[i]];
        let coef = Loss::Cauchy.weight(norm, c) * (1.0 - radial(norm));
        v.iter_mut().for_each(|e| *e = 0.0);
        for (row, ri) in j.chunks_exact(k).zip(r) {
            let u = ri / norm;
            for (e, jc) in v.iter_mut().zip(row) {
                *e += u * jc;
            }
        }
        nz.clear();
        nz.extend((0..k).filter(|&e| v[e] != 0.0));
        let m = ne.jtj.as_mut_slice();
        for &a in &nz {
            let f = coef * v[a];
            let col = &mut m[a * k..(a + 1) * k];
            for &e in &nz {
                col[e] -= f * v[e];
            }
        }
    });
    ne
}

/// The robust gradient `sum_b w_b J_b^T r_b` at `x` (`sw`: `sqrt(w_b)` of the measurement blocks;
/// the blocks past them with weight 1): one pass without the normal matrix, summed per fixed
/// chunk in chunk order ([`map_chunks`]), so the same on every machine.
fn robust_gradient(problem: &dyn Problem, x: &[f64], sw: &[f64]) -> Vec<f64> {
    let k = problem.dim();
    let mut g = vec![0.0; k];
    for part in map_chunks(problem.blocks(), |range| {
        let mut v = vec![0.0; k];
        problem.eval(x, range, true, &mut |b, r, j| {
            let w = sw.get(b).map_or(1.0, |s| s * s);
            for (row, ri) in j.chunks_exact(k).zip(r) {
                let f = w * ri;
                if f != 0.0 {
                    for (e, jc) in v.iter_mut().zip(row) {
                        *e += f * jc;
                    }
                }
            }
        });
        v
    }) {
        for (a, b) in g.iter_mut().zip(&part) {
            *a += b;
        }
    }
    g
}

/// What [`cauchy_refit`] did.
#[derive(Debug, Clone)]
pub struct Refit {
    /// The answer.
    pub x: Vec<f64>,
    /// Rounds (each one pass over the data with the Jacobian).
    pub rounds: usize,
    /// Whether the weights and the objective settled within [`REFIT_TOLERANCE`].
    pub settled: bool,
}

/// The Cauchy fit from the least-squares answer `x0` (of a problem whose first `n` blocks are
/// measurements) that [`find_outliers`] takes the outliers from: the fixed point of
/// [`solve_with`]'s reweighting with the Cauchy loss and the default scale (the weights
/// `w = 1 / (1 + s^2)` at the scale [`default_scale`] of the current residuals, and `x` the
/// weighted least-squares answer with them), reached by one damped Newton step per round
/// instead of a whole least-squares solve per round: Holland and Welsch 1977 reweighting with
/// each round one robustified Gauss-Newton step, with the second-order correction of Triggs et
/// al., "Bundle adjustment - a modern synthesis", 2000, section 4.3 (the blocks' curvature along
/// their residual, `w (1 - s^2) / (1 + s^2)`). A step is taken when it does not raise the Cauchy
/// objective at the round's scale beyond its rounding (1e-12 of it), else it is damped
/// (`(A_s + mu I) h_s = -g_s` on the column-scaled system) until it does. Once no `sqrt` weight
/// moves by more than 1e-2 relative between rounds, the last undamped round's factor is kept and
/// only the gradient is recomputed while its steps are taken (the same fixed point: only the
/// gradient defines it). Converged when, from one round to the next, no `sqrt` weight moves by
/// more than [`REFIT_TOLERANCE`] relative to itself and the objective by no more than that
/// relative to itself; at most [`REFIT_MAX_ROUNDS`] rounds.
pub fn cauchy_refit(problem: &dyn Problem, x0: &[f64], n: usize) -> Refit {
    let all = problem.blocks();
    let mut x = x0.to_vec();
    let mut norms = block_norms(problem, &x, all);
    let mut prev: Option<(Vec<f64>, f64)> = None;
    let mut mu = 0.0f64;
    let mut frozen: Option<super::lm::Damped> = None;
    let finish = |x, rounds, settled| Refit { x, rounds, settled };
    for round in 0..REFIT_MAX_ROUNDS {
        let scale = default_scale(&norms[..n]);
        let sw: Vec<f64> = norms[..n]
            .iter()
            .map(|&r| Loss::Cauchy.weight(r, scale).sqrt())
            .collect();
        let cost = |v: &[f64]| -> f64 {
            let m: f64 = v[..n].iter().map(|&r| Loss::Cauchy.rho(r, scale)).sum();
            m + v[n..].iter().map(|r| r * r).sum::<f64>()
        };
        let here = cost(&norms);
        if let Some((pw, pc)) = &prev {
            let weights = sw
                .iter()
                .zip(pw)
                .all(|(a, b)| (a - b).abs() <= REFIT_TOLERANCE * b.max(1e-3));
            if weights && (here - pc).abs() <= REFIT_TOLERANCE * here {
                return finish(x, round, true);
            }
        }
        // Near the answer the weights hardly move: the last round's factor serves again, with
        // only the gradient new (a pass without the matrix), while its steps are taken.
        let settling = matches!(&prev, Some((pw, _)) if sw
            .iter()
            .zip(pw)
            .all(|(a, b)| (a - b).abs() <= REFIT_CHORD * b.max(1e-3)));
        if settling {
            if let Some(sys) = &frozen {
                let g = robust_gradient(problem, &x, &sw);
                if let Some(h) = sys.step(&g) {
                    let xn: Vec<f64> = x.iter().zip(&h).map(|(a, b)| a + b).collect();
                    let nn = block_norms(problem, &xn, all);
                    if cost(&nn) - here <= REFIT_ROUNDING * here {
                        x = xn;
                        norms = nn;
                        prev = Some((sw, here));
                        continue;
                    }
                }
            }
        }
        frozen = None;
        let ne = newton_system(problem, &x, &norms[..n], scale);
        loop {
            let sys = super::lm::Damped::new(&ne, mu);
            let trial = sys
                .as_ref()
                .and_then(|s| s.step(ne.jtr.as_slice()))
                .map(|h| {
                    let xn: Vec<f64> = x.iter().zip(&h).map(|(a, b)| a + b).collect();
                    let nn = block_norms(problem, &xn, all);
                    (xn, nn)
                });
            match trial {
                Some((xn, nn)) if cost(&nn) - here <= REFIT_ROUNDING * here => {
                    x = xn;
                    norms = nn;
                    if mu == 0.0 {
                        frozen = sys;
                    }
                    mu = if mu <= 1e-9 { 0.0 } else { mu / 10.0 };
                    break;
                }
                _ => {
                    mu = if mu == 0.0 { 1e-3 } else { mu * 10.0 };
                    if mu > REFIT_MU_MAX {
                        return finish(x, round + 1, false);
                    }
                }
            }
        }
        prev = Some((sw, here));
    }
    finish(x, REFIT_MAX_ROUNDS, false)
}

/// What a robust fit did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobustFit {
    /// The scale used (mm).
    pub scale: f64,
    /// Reweighting rounds.
    pub rounds: usize,
    /// Whether the weights settled within [`MAX_ROUNDS`].
    pub settled: bool,
}

/// Solve `problem` (whose first `n` blocks are measurements) with `kind` under `loss`: least
/// squares first, then IRLS rounds from its answer. The returned solution's normal equations are
/// the weighted ones at the answer (its `ssr` is the weighted sum of squares).
pub fn solve(
    kind: SolverKind,
    problem: &dyn Problem,
    x0: &[f64],
    n: usize,
    opts: &SolverOptions,
    robust: &RobustOptions,
) -> Result<(Solution, Option<RobustFit>)> {
    solve_with(problem, x0, n, robust, &|p, x| {
        solver::solve(kind, p, x, opts)
    })
}

/// A least-squares solver: `ls(problem, start)`.
pub type LeastSquares<'a> = dyn Fn(&dyn Problem, &[f64]) -> Result<Solution> + 'a;

/// [`solve`] with any least-squares solver `ls(problem, start)`.
pub fn solve_with(
    problem: &dyn Problem,
    x0: &[f64],
    n: usize,
    robust: &RobustOptions,
    ls: &LeastSquares,
) -> Result<(Solution, Option<RobustFit>)> {
    let first = ls(problem, x0)?;
    if robust.loss == Loss::LeastSquares {
        return Ok((first, None));
    }
    let mut sol = first;
    let mut prev: Vec<f64> = Vec::new();
    let mut iterations = sol.iterations;
    let mut scale = 0.0;
    for round in 1..=MAX_ROUNDS {
        let norms = block_norms(problem, &sol.x, n);
        // The default scale follows the fit: a least-squares answer dragged by outliers spreads
        // the good residuals too, and the first robust rounds shrink them back.
        scale = robust.scale.unwrap_or_else(|| default_scale(&norms));
        let w: Vec<f64> = norms
            .iter()
            .map(|&r| robust.loss.weight(r, scale).sqrt())
            .collect();
        let settled = !prev.is_empty()
            && w.iter()
                .zip(&prev)
                .all(|(a, b)| (a - b).abs() <= 1e-9 * b.max(1e-3));
        if settled {
            sol.iterations = iterations;
            return Ok((
                sol,
                Some(RobustFit {
                    scale,
                    rounds: round - 1,
                    settled: true,
                }),
            ));
        }
        let weighted = Weighted {
            inner: problem,
            scale: w.clone(),
        };
        let x = sol.x.clone();
        sol = ls(&weighted, &x)?;
        iterations += sol.iterations;
        prev = w;
    }
    sol.iterations = iterations;
    Ok((
        sol,
        Some(RobustFit {
            scale,
            rounds: MAX_ROUNDS,
            settled: false,
        }),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solve::lm::LmOptions;

    /// A line `y = a + b t` with per-point blocks.
    struct Line {
        t: Vec<f64>,
        y: Vec<f64>,
    }
    impl Problem for Line {
        fn dim(&self) -> usize {
            2
        }
        fn blocks(&self) -> usize {
            self.t.len()
        }
        fn max_rows(&self) -> usize {
            1
        }
        fn eval(&self, x: &[f64], range: Range<usize>, want_jac: bool, sink: &mut BlockSink) {
            for i in range {
                let r = x[0] + x[1] * self.t[i] - self.y[i];
                if want_jac {
                    sink(i, &[r], &[1.0, self.t[i]]);
                } else {
                    sink(i, &[r], &[]);
                }
            }
        }
    }

    fn line_with_outliers() -> Line {
        let t: Vec<f64> = (0..60).map(|i| i as f64 / 10.0).collect();
        let mut y: Vec<f64> = t
            .iter()
            .enumerate()
            .map(|(i, t)| 1.0 + 2.0 * t + 0.01 * ((i as f64) * 1.7).sin())
            .collect();
        y[7] += 30.0;
        y[40] -= 25.0;
        Line { t, y }
    }

    #[test]
    fn weights_match_the_losses() {
        assert_eq!(Loss::Huber.weight(0.5, 1.0), 1.0);
        assert_eq!(Loss::Huber.weight(4.0, 1.0), 0.25);
        assert_eq!(Loss::Cauchy.weight(1.0, 1.0), 0.5);
        assert!((Loss::SoftL1.weight(1.0, 1.0) - 0.5f64.sqrt()).abs() < 1e-15);
        assert_eq!(Loss::LeastSquares.weight(1e9, 1.0), 1.0);
    }

    #[test]
    fn robust_losses_ignore_gross_outliers_least_squares_does_not() {
        let p = line_with_outliers();
        let opts = SolverOptions {
            lm: LmOptions::default(),
            ..Default::default()
        };
        let run = |loss| {
            let r = RobustOptions {
                loss,
                ..Default::default()
            };
            solve(SolverKind::Lm, &p, &[0.0, 0.0], 60, &opts, &r)
                .unwrap()
                .0
                .x
        };
        let ls = run(Loss::LeastSquares);
        assert!((ls[0] - 1.0).abs() > 0.05, "{ls:?}");
        for loss in [Loss::Huber, Loss::Cauchy, Loss::SoftL1] {
            let x = run(loss);
            assert!((x[0] - 1.0).abs() < 0.02, "{loss:?}: {x:?}");
            assert!((x[1] - 2.0).abs() < 0.005, "{loss:?}: {x:?}");
        }
        let norms = block_norms(&p, &run(Loss::Cauchy), 60);
        let o: Vec<usize> = outliers(&norms).iter().map(|o| o.block).collect();
        assert_eq!(o, vec![7, 40]);
    }

    /// `y = a exp(b t)` with gross outliers and a ridge prior block on `(a, b)` after the
    /// measurements: nonlinear, and with a block past `n`.
    struct ExpPrior {
        t: Vec<f64>,
        y: Vec<f64>,
    }
    impl Problem for ExpPrior {
        fn dim(&self) -> usize {
            2
        }
        fn blocks(&self) -> usize {
            self.t.len() + 1
        }
        fn max_rows(&self) -> usize {
            2
        }
        fn eval(&self, x: &[f64], range: Range<usize>, want_jac: bool, sink: &mut BlockSink) {
            for i in range {
                if i == self.t.len() {
                    let jac: &[f64] = if want_jac { &[0.1, 0.0, 0.0, 0.1] } else { &[] };
                    sink(i, &[0.1 * x[0], 0.1 * x[1]], jac);
                    continue;
                }
                let e = ((x[1] - 1.3) * self.t[i]).exp();
                let r = (x[0] + 2.5) * e - self.y[i];
                let jac = [e, (x[0] + 2.5) * self.t[i] * e];
                sink(i, &[r], if want_jac { &jac } else { &[] });
            }
        }
    }

    fn exp_with_outliers() -> ExpPrior {
        let t: Vec<f64> = (0..80).map(|i| i as f64 / 40.0).collect();
        let mut y: Vec<f64> = t
            .iter()
            .enumerate()
            .map(|(i, t)| 2.5 * (-1.3 * t).exp() + 0.01 * ((i as f64) * 2.3).sin())
            .collect();
        y[5] += 3.0;
        y[33] -= 2.0;
        y[61] += 1.5;
        ExpPrior { t, y }
    }

    /// The gradient `sum_b w_b J_b^T r_b` (prior blocks with weight 1) at `x`, with the Cauchy
    /// weights at the default scale of the residuals there, and that scale.
    fn robust_gradient(p: &dyn Problem, x: &[f64], n: usize) -> (Vec<f64>, f64) {
        let norms = block_norms(p, x, n);
        let c = default_scale(&norms);
        let scale = norms
            .iter()
            .map(|&r| Loss::Cauchy.weight(r, c).sqrt())
            .collect();
        let ne = crate::solve::normal_equations(&Weighted { inner: p, scale }, x);
        (ne.jtr.iter().copied().collect(), c)
    }

    #[test]
    fn the_cauchy_refit_reaches_the_reweighting_fixed_point() {
        let line = line_with_outliers();
        let exp = exp_with_outliers();
        let cases: [(&dyn Problem, usize, Vec<usize>); 2] =
            [(&line, 60, vec![7, 40]), (&exp, 80, vec![5, 33, 61])];
        for (p, n, expected) in cases {
            let ls = crate::solve::lm::solve(p, &[0.0, 0.0], &LmOptions::default()).unwrap();
            let refit = cauchy_refit(p, &ls.x, n);
            assert!(refit.settled, "{refit:?}");
            assert!(refit.rounds < 20, "{refit:?}");
            // The answer is the fixed point: the weighted gradient vanishes at its own weights,
            // while at the least-squares answer it does not.
            let (g, c) = robust_gradient(p, &refit.x, n);
            let (g0, _) = robust_gradient(p, &ls.x, n);
            let size = |g: &[f64]| g.iter().map(|v| v * v).sum::<f64>().sqrt();
            assert!(size(&g) < 1e-9 * size(&g0), "{g:?} {g0:?} (scale {c})");
            // The same outliers as the reweighting of `solve_with` with whole solves.
            let tight = LmOptions {
                ftol: 1e-15,
                xtol: 1e-15,
                gtol: 1e-15,
                ..LmOptions::default()
            };
            let cauchy = RobustOptions {
                loss: Loss::Cauchy,
                ..Default::default()
            };
            let (whole, _) = solve_with(p, &ls.x, n, &cauchy, &|q, x| {
                crate::solve::lm::solve(q, x, &tight)
            })
            .unwrap();
            for (a, b) in refit.x.iter().zip(&whole.x) {
                assert!(
                    (a - b).abs() < 1e-6 * (1.0 + b.abs()),
                    "{:?} {:?}",
                    refit.x,
                    whole.x
                );
            }
            let norms = block_norms(p, &ls.x, n);
            let found: Vec<usize> = find_outliers(p, &ls.x, n, &norms, Loss::LeastSquares)
                .iter()
                .map(|o| o.block)
                .collect();
            let mut sorted = found.clone();
            sorted.sort();
            assert_eq!(sorted, expected);
        }
    }

    #[test]
    fn an_exact_fit_has_no_outliers() {
        let norms = vec![1e-12, 3e-12, 0.0, 2e-11];
        assert!(outliers(&norms).is_empty());
        assert_eq!(median(&[3.0, 1.0, 2.0, 10.0]), 2.5);
    }
}
