//! One-step linearised least squares (Zhong and Lewis eq. 4) and its regularised form (eq. 17).
//!
//! The measurement deviations are linearised about the start: `r(x0 + dx) ~ r(x0) + J dx`, and the
//! single step `dx = -(J^T J)^-1 J^T r` (eq. 4, whose `delta x` is our `-r`) is taken. With a
//! ridge coefficient `alpha` the step minimises `|J dx + r|^2 + alpha |D dx|^2` (eq. 17, where
//! `H dx + Delta X` is our `J dx + r`), `D` being the Jacobian's column norms: the penalty acts on
//! the column-scaled step, so `alpha` is dimensionless (relative to a unit column norm) and the
//! answer does not depend on the units of the parameters.

use super::lm::column_scales;
use super::solver::{Solution, Stop};
use super::{normal_equations, Problem};
use crate::error::{Error, Result};
use nalgebra::{DMatrix, DVector};
use serde::Serialize;

/// Settings of [`solve`].
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct LinearOptions {
    /// Zhong and Lewis's regularisation coefficient `alpha` (eq. 17) on the column-scaled step;
    /// `None` or 0 for plain least squares (eq. 4).
    pub ridge: Option<f64>,
}

/// Take one linearised least-squares step from `x0`.
pub fn solve(problem: &dyn Problem, x0: &[f64], opts: &LinearOptions) -> Result<Solution> {
    let k = problem.dim();
    let start = normal_equations(problem, x0);
    let d = column_scales(&start);
    let alpha = opts.ridge.unwrap_or(0.0);
    let mut a = DMatrix::from_fn(k, k, |i, j| start.jtj[(i, j)] / (d[i] * d[j]));
    for i in 0..k {
        a[(i, i)] += alpha;
    }
    let g = DVector::from_fn(k, |i, _| start.jtr[i] / d[i]);
    let h = a.cholesky().map(|c| c.solve(&(-g))).ok_or_else(|| {
        Error::Failed(
            "the linearised normal equations are singular; give --ridge ALPHA (e.g. 1e-6) or free fewer parameters".into(),
        )
    })?;
    let x: Vec<f64> = (0..k).map(|i| x0[i] + h[i] / d[i]).collect();
    let normal = normal_equations(problem, &x);
    Ok(Solution {
        x,
        stop: Stop::OneStep,
        iterations: 1,
        ssr_start: Some(start.ssr),
        normal,
    })
}
