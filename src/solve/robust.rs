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
use super::{map_chunks, BlockSink, Problem};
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
/// refit from it instead (clean logs pay nothing).
pub fn find_outliers(
    problem: &dyn Problem,
    x: &[f64],
    n: usize,
    norms: &[f64],
    loss: Loss,
    ls: &LeastSquares,
) -> Result<Vec<Outlier>> {
    let first = outliers(norms);
    if first.is_empty() || loss != Loss::LeastSquares {
        return Ok(first);
    }
    let cauchy = RobustOptions {
        loss: Loss::Cauchy,
        ..Default::default()
    };
    let (sol, _) = solve_with(problem, x, n, &cauchy, ls)?;
    Ok(outliers(&block_norms(problem, &sol.x, n)))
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

    #[test]
    fn an_exact_fit_has_no_outliers() {
        let norms = vec![1e-12, 3e-12, 0.0, 2e-11];
        assert!(outliers(&norms).is_empty());
        assert_eq!(median(&[3.0, 1.0, 2.0, 10.0]), 2.5);
    }
}
