//! Levenberg-Marquardt on any [`Problem`], with the analytic Jacobian.
//!
//! Each iteration solves `(A_s + mu M) h_s = -g_s` on the column-scaled normal equations
//! (`A_s = D^-1 J^T J D^-1`, `g_s = D^-1 J^T r`, `D` the Jacobian's column norms at the start), so
//! the damping, the convergence tests and the answer do not depend on whether a parameter is a
//! length or an angle, or on the units. Two damping laws:
//!
//! - [`Damping::Marquardt`] (default): `M = diag(A_s)` (Marquardt's scaling, kept at its running
//!   maximum as Moré does), `mu` updated from the gain ratio `rho` (actual over predicted
//!   reduction) by Nielsen's rule: on success `mu *= max(1/3, 1 - (2 rho - 1)^3)`, on failure
//!   `mu *= nu, nu *= 2`. This is a trust-region method in all but name.
//! - [`Damping::Motta`]: Motta et al.'s law, eq. 6: `M = I`, `mu_0 = 0.001`, divided by `lambda`
//!   after a step that reduces `|Delta P|` and multiplied by `lambda` after one that does not
//!   (`2.5 < lambda < 10`). We read the paper's `0.001 lambda` and `0.001 / lambda` as
//!   `mu_k lambda` and `mu_k / lambda` (otherwise `mu` could never grow past `0.001 lambda`), and a
//!   step that does not reduce the cost is rejected rather than taken.
//!
//! Besides the usual relative tests on cost, step and gradient, LM stops when the Gauss-Newton
//! step is predicted to lower the sum of squares by no more than the residuals' floating-point
//! rounding can account for ([`rounding_floor`]; Stop::Rounding): on error-free data the
//! answer is the start (every offset zero), where the step test relative to `|D x|` cannot hold
//! and the cost only fluctuates with rounding.
//!
//! Every trial point is evaluated with its Jacobian, so an accepted step already has the normal
//! equations for the next iteration: one pass over the data per iteration. Large problems are
//! first solved on an evenly spaced sample of [`LmOptions::warm_start_blocks`] measurements and
//! then finished on all of them (typically two passes over the full data).

use super::cholesky::cholesky;
use super::solver::{Solution, Stop};
use super::{normal_equations, sample_blocks, BlockSink, Normal, Problem};
use crate::error::{Error, Result};
use nalgebra::{DMatrix, DVector};
use serde::Serialize;
use std::ops::Range;

/// How the damping `mu` is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "law", rename_all = "lowercase")]
pub enum Damping {
    /// Marquardt scaling with Nielsen's gain-ratio update (the default).
    Marquardt,
    /// Motta et al. eq. 6 with this `lambda` (2.5 < lambda < 10).
    Motta {
        /// The factor `mu` is multiplied or divided by.
        lambda: f64,
    },
}

/// Settings and convergence criteria of [`solve`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LmOptions {
    /// Damping law.
    pub damping: Damping,
    /// Most iterations (trial steps, accepted or not).
    pub max_iterations: usize,
    /// Stop when an accepted step lowers the sum of squares by less than this fraction.
    pub ftol: f64,
    /// Stop when `|h_s| <= xtol (|D x| + xtol)` (scaled step against scaled parameters).
    pub xtol: f64,
    /// Stop when every column's cosine with the residual vector is below this.
    pub gtol: f64,
    /// Problems with more blocks than twice this are first solved on this many evenly spaced
    /// blocks (0: never).
    pub warm_start_blocks: usize,
}

impl Default for LmOptions {
    fn default() -> Self {
        LmOptions {
            damping: Damping::Marquardt,
            max_iterations: 200,
            ftol: 1e-10,
            xtol: 1e-10,
            gtol: 1e-10,
            warm_start_blocks: 20_000,
        }
    }
}

/// Largest damping before the solver gives up.
const MU_MAX: f64 = 1e16;

/// Rounding error of one residual, in units in the last place of the problem's
/// [`Problem::magnitude`]: a generous bound for a chain of a few dozen frame products (each
/// residual is a difference of two coordinates of that size, one at the end of the chain). On
/// the UR5 the Gauss-Newton step at the floor predicts about `k (11 ulps)^2`, so the floor test
/// has a margin of about 100 in the squared size.
pub const ROUNDING_ULPS: f64 = 128.0;

/// The rounding floor of the Gauss-Newton step's predicted decrease `g^T A^-1 g` on a problem
/// of `k` parameters whose residuals are computed from values up to `magnitude`.
///
/// With every residual off by an independent rounding error of size `e`, the residual vector
/// carries a component of expected squared length `k e^2` in the Jacobian's column space (the
/// trace of the projection onto it is `k`), and the Gauss-Newton step fits exactly that: a step
/// predicted to lower the sum of squares by no more than `k e^2` fits rounding, not the data.
/// `e` is [`ROUNDING_ULPS`] units in the last place of `magnitude`.
pub fn rounding_floor(k: usize, magnitude: f64) -> f64 {
    let e = ROUNDING_ULPS * f64::EPSILON * magnitude;
    if e.is_finite() {
        k as f64 * e * e
    } else {
        0.0
    }
}

/// The blocks `blocks` of another problem, as a problem of their own.
struct Sampled<'a> {
    inner: &'a dyn Problem,
    blocks: Vec<usize>,
}

impl Problem for Sampled<'_> {
    fn dim(&self) -> usize {
        self.inner.dim()
    }
    fn blocks(&self) -> usize {
        self.blocks.len()
    }
    fn max_rows(&self) -> usize {
        self.inner.max_rows()
    }
    fn eval(&self, x: &[f64], range: Range<usize>, want_jac: bool, sink: &mut BlockSink) {
        let start = range.start;
        self.inner
            .eval_list(x, &self.blocks[range], want_jac, &mut |i, r, j| {
                sink(start + i, r, j)
            });
    }
    fn eval_list(&self, x: &[f64], blocks: &[usize], want_jac: bool, sink: &mut BlockSink) {
        let inner: Vec<usize> = blocks.iter().map(|&i| self.blocks[i]).collect();
        self.inner.eval_list(x, &inner, want_jac, sink);
    }
    fn magnitude(&self) -> f64 {
        self.inner.magnitude()
    }
}

/// Minimise the sum of squared residuals of `problem` from `x0` (Levenberg-Marquardt; Motta et
/// al. eq. 5 and, with [`Damping::Motta`], eq. 6).
pub fn solve(problem: &dyn Problem, x0: &[f64], opts: &LmOptions) -> Result<Solution> {
    let ws = opts.warm_start_blocks;
    if ws > 0 && problem.blocks() > 2 * ws {
        let sample = Sampled {
            inner: problem,
            blocks: sample_blocks(problem.blocks(), ws),
        };
        let warm = solve_direct(&sample, x0, opts, 1e-3)?;
        // Near the answer already: start as Gauss-Newton. The iteration limit covers both phases.
        let rest = LmOptions {
            max_iterations: opts.max_iterations.saturating_sub(warm.iterations).max(1),
            ..*opts
        };
        let mut full = solve_direct(problem, &warm.x, &rest, 1e-9)?;
        full.iterations += warm.iterations;
        full.ssr_start = None;
        return Ok(full);
    }
    solve_direct(problem, x0, opts, 1e-3)
}

/// The scaled system of one set of normal equations.
fn scaled(n: &Normal, d: &[f64]) -> (DMatrix<f64>, DVector<f64>) {
    let k = d.len();
    let a = DMatrix::from_fn(k, k, |i, j| n.jtj[(i, j)] / (d[i] * d[j]));
    let g = DVector::from_fn(k, |i, _| n.jtr[i] / d[i]);
    (a, g)
}

/// The factored damped system of one set of normal equations `n`: `(A_s + mu I)` on the
/// column-scaled system (`A_s` has a unit diagonal wherever `J^T J` has a positive one, so this
/// is Marquardt's scaling; `mu = 0`: Gauss-Newton), from which [`Damped::step`] takes steps for
/// any gradient.
pub(crate) struct Damped {
    factor: nalgebra::Cholesky<f64, nalgebra::Dyn>,
    d: Vec<f64>,
}

impl Damped {
    /// The factor of `n`'s damped system; `None` when it is not numerically positive definite.
    pub(crate) fn new(n: &Normal, mu: f64) -> Option<Damped> {
        let d = column_scales(n);
        let (mut a, _) = scaled(n, &d);
        if mu > 0.0 {
            for i in 0..d.len() {
                a[(i, i)] += mu;
            }
        }
        Some(Damped {
            factor: cholesky(a)?,
            d,
        })
    }
    /// The step `h = -D^-1 (A_s + mu I)^-1 D^-1 g` for the gradient `g` (`J^T r`); `None` when
    /// it is not finite.
    pub(crate) fn step(&self, g: &[f64]) -> Option<Vec<f64>> {
        let gs = DVector::from_fn(self.d.len(), |i, _| -g[i] / self.d[i]);
        let h = self.factor.solve(&gs);
        let step: Vec<f64> = h.iter().zip(&self.d).map(|(h, d)| h / d).collect();
        step.iter().all(|v| v.is_finite()).then_some(step)
    }
}

/// Column norms of the Jacobian from `J^T J` (1 for columns that are zero).
pub fn column_scales(n: &Normal) -> Vec<f64> {
    (0..n.jtj.nrows())
        .map(|i| {
            let v = n.jtj[(i, i)].sqrt();
            if v > 0.0 && v.is_finite() {
                v
            } else {
                1.0
            }
        })
        .collect()
}

fn solve_direct(problem: &dyn Problem, x0: &[f64], opts: &LmOptions, mu0: f64) -> Result<Solution> {
    let k = problem.dim();
    let mut x = x0.to_vec();
    let mut cur = normal_equations(problem, &x);
    if !cur.ssr.is_finite() {
        return Err(Error::Failed(
            "the residuals at the start are not finite numbers".into(),
        ));
    }
    let ssr_start = cur.ssr;
    let floor = rounding_floor(k, problem.magnitude());
    let d = column_scales(&cur);
    let mut mu = mu0;
    let mut nu = 2.0;
    let mut mdiag = vec![0.0f64; k];
    let mut iterations = 0;
    let finish = |x: Vec<f64>, stop, iterations, normal| Solution {
        x,
        stop,
        iterations,
        ssr_start: Some(ssr_start),
        normal,
        search: None,
    };
    if k == 0 {
        return Ok(finish(x, Stop::Gradient, 0, cur));
    }
    loop {
        let (a, g) = scaled(&cur, &d);
        if cur.ssr <= f64::MIN_POSITIVE {
            return Ok(finish(x, Stop::ZeroResidual, iterations, cur));
        }
        // Gradient test: cosine between each column and the residual vector.
        let rn = cur.ssr.sqrt();
        let cosmax = (0..k)
            .map(|i| {
                let cn = a[(i, i)].sqrt();
                if cn > 0.0 {
                    (g[i] / (cn * rn)).abs()
                } else {
                    0.0
                }
            })
            .fold(0.0, f64::max);
        if cosmax <= opts.gtol {
            return Ok(finish(x, Stop::Gradient, iterations, cur));
        }
        // Predicted-decrease test: no step can lower the quadratic model of the sum of squares
        // by more than g^T A^-1 g (the Gauss-Newton step's decrease).
        if let Some(c) = cholesky(a.clone()) {
            let pred_gn = g.dot(&c.solve(&g));
            if pred_gn >= 0.0 && pred_gn <= 0.5 * opts.ftol * cur.ssr {
                return Ok(finish(x, Stop::Cost, iterations, cur));
            }
            // At the rounding floor: the step would fit the residuals' rounding errors.
            if pred_gn >= 0.0 && pred_gn <= floor {
                return Ok(finish(x, Stop::Rounding, iterations, cur));
            }
        }
        for i in 0..k {
            mdiag[i] = match opts.damping {
                Damping::Marquardt => mdiag[i].max(a[(i, i)]),
                Damping::Motta { .. } => 1.0,
            };
        }
        // Find an acceptable step.
        loop {
            if iterations >= opts.max_iterations {
                return Ok(finish(x, Stop::MaxIterations, iterations, cur));
            }
            iterations += 1;
            let mut m = a.clone();
            for i in 0..k {
                m[(i, i)] += mu * mdiag[i];
            }
            let h = match cholesky(m) {
                Some(c) => c.solve(&(-&g)),
                None => {
                    mu *= 10.0;
                    if mu > MU_MAX {
                        return Ok(finish(x, Stop::Stalled, iterations, cur));
                    }
                    continue;
                }
            };
            let xs_norm = (0..k).map(|i| (d[i] * x[i]).powi(2)).sum::<f64>().sqrt();
            let small_step = h.norm() <= opts.xtol * (xs_norm + opts.xtol);
            let xn: Vec<f64> = (0..k).map(|i| x[i] + h[i] / d[i]).collect();
            let trial = normal_equations(problem, &xn);
            // Predicted reduction of r^T r from the quadratic model.
            let pred = -(2.0 * h.dot(&g) + h.dot(&(&a * &h)));
            let actual = cur.ssr - trial.ssr;
            if trial.ssr.is_finite() && actual > 0.0 {
                let rel = actual / cur.ssr;
                match opts.damping {
                    Damping::Marquardt => {
                        let rho = if pred > 0.0 { actual / pred } else { 1.0 };
                        mu *= (1.0 / 3.0f64).max(1.0 - (2.0 * rho - 1.0).powi(3));
                        nu = 2.0;
                    }
                    Damping::Motta { lambda } => mu /= lambda,
                }
                mu = mu.max(1e-15);
                x = xn;
                cur = trial;
                if small_step {
                    return Ok(finish(x, Stop::Step, iterations, cur));
                }
                if rel <= opts.ftol {
                    return Ok(finish(x, Stop::Cost, iterations, cur));
                }
                break;
            }
            if small_step {
                // The step is below the resolution of the parameters: x is the answer.
                return Ok(finish(x, Stop::Step, iterations, cur));
            }
            match opts.damping {
                Damping::Marquardt => {
                    mu *= nu;
                    nu *= 2.0;
                }
                Damping::Motta { lambda } => mu *= lambda,
            }
            if mu > MU_MAX {
                return Ok(finish(x, Stop::Stalled, iterations, cur));
            }
        }
    }
}

/// `(J^T J)^-1` from the normal equations, through the column-scaled system (so it is as accurate
/// as the scaled condition number allows). `None` when singular.
pub fn inverse_normal(n: &Normal) -> Option<DMatrix<f64>> {
    let d = column_scales(n);
    let (a, _) = scaled(n, &d);
    let inv = cholesky(a)?.inverse();
    let k = d.len();
    Some(DMatrix::from_fn(k, k, |i, j| inv[(i, j)] / (d[i] * d[j])))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Exponential fit y = a exp(b t): a small nonlinear problem with a known answer.
    struct Exp {
        t: Vec<f64>,
        y: Vec<f64>,
    }
    impl Problem for Exp {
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
                let e = (x[1] * self.t[i]).exp();
                let r = x[0] * e - self.y[i];
                if want_jac {
                    sink(i, &[r], &[e, x[0] * self.t[i] * e]);
                } else {
                    sink(i, &[r], &[]);
                }
            }
        }
    }

    fn exp_problem(n: usize) -> Exp {
        let t: Vec<f64> = (0..n).map(|i| i as f64 / n as f64 * 3.0).collect();
        let y = t.iter().map(|t| 2.5 * (-1.3 * t).exp()).collect();
        Exp { t, y }
    }

    #[test]
    fn both_damping_laws_solve_a_nonlinear_fit() {
        let p = exp_problem(50);
        for damping in [Damping::Marquardt, Damping::Motta { lambda: 5.0 }] {
            let opts = LmOptions {
                damping,
                ..Default::default()
            };
            let s = solve(&p, &[1.0, 0.0], &opts).unwrap();
            assert!(s.converged(), "{damping:?}: {:?}", s.stop);
            assert!((s.x[0] - 2.5).abs() < 1e-9, "{:?}", s.x);
            assert!((s.x[1] + 1.3).abs() < 1e-9, "{:?}", s.x);
        }
    }

    #[test]
    fn warm_start_reaches_the_same_answer() {
        let p = exp_problem(1000);
        let opts = LmOptions {
            warm_start_blocks: 100,
            ..Default::default()
        };
        let s = solve(&p, &[1.0, 0.0], &opts).unwrap();
        assert!(s.converged());
        assert!((s.x[0] - 2.5).abs() < 1e-9 && (s.x[1] + 1.3).abs() < 1e-9);
        assert!(s.ssr_start.is_none());
    }

    /// The exponential fit in offsets from the true values, as `identify` parametrises a chain:
    /// on noise-free data the answer is `x = 0`, so the step test (relative to `|D x|`) cannot
    /// hold and the residuals at the answer are rounding errors.
    struct ExpOffsets {
        exp: Exp,
        magnitude: f64,
    }
    impl Problem for ExpOffsets {
        fn dim(&self) -> usize {
            2
        }
        fn blocks(&self) -> usize {
            self.exp.blocks()
        }
        fn max_rows(&self) -> usize {
            1
        }
        fn eval(&self, x: &[f64], range: Range<usize>, want_jac: bool, sink: &mut BlockSink) {
            self.exp
                .eval(&[2.5 + x[0], -1.3 + x[1]], range, want_jac, sink);
        }
        fn magnitude(&self) -> f64 {
            self.magnitude
        }
    }

    #[test]
    fn noise_free_data_stops_at_the_rounding_floor() {
        let mut exp = exp_problem(20_000);
        // The same values rounded differently: the residuals at the answer are a few ulps.
        for (y, t) in exp.y.iter_mut().zip(&exp.t) {
            *y = (2.5f64.ln() - 1.3 * t).exp();
        }
        assert!(exp
            .y
            .iter()
            .zip(&exp.t)
            .any(|(y, t)| *y != 2.5 * (-1.3 * t).exp()));
        let magnitude = exp.y.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let p = ExpOffsets { exp, magnitude };
        let opts = LmOptions {
            warm_start_blocks: 0,
            ..Default::default()
        };
        let s = solve(&p, &[0.3, 0.2], &opts).unwrap();
        assert_eq!(s.stop, Stop::Rounding, "{} iterations", s.iterations);
        assert!(s.iterations <= 10, "{} iterations", s.iterations);
        assert!(s.x[0].abs() < 1e-12 && s.x[1].abs() < 1e-12, "{:?}", s.x);
        // The residuals left are rounding: the remaining step predicts a decrease at the floor.
        assert!(s.normal.ssr < 20_000.0 * (ROUNDING_ULPS * f64::EPSILON * magnitude).powi(2));
        // Without the size of the values the floor is unknown and LM runs on at the floor.
        let unknown = ExpOffsets {
            magnitude: 0.0,
            ..p
        };
        let s0 = solve(&unknown, &[0.3, 0.2], &opts).unwrap();
        assert_ne!(s0.stop, Stop::Rounding);
        assert!(s0.iterations > s.iterations, "{} iterations", s0.iterations);
    }

    #[test]
    fn iteration_limit_is_not_convergence() {
        let p = exp_problem(50);
        let opts = LmOptions {
            max_iterations: 1,
            ..Default::default()
        };
        let s = solve(&p, &[1.0, 0.0], &opts).unwrap();
        assert_eq!(s.stop, Stop::MaxIterations);
        assert!(!s.converged());
    }
}
