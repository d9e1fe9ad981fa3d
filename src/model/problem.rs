//! The identification problem of a chain with an error model: point or pose residuals whose free
//! parameters are chain elements and term coefficients, plus one prior row per regularised map
//! coefficient (ridge regression towards zero, Hoerl and Kennard 1970; Tikhonov form
//! `min |r|^2 + sum_k (w c_k)^2`).

use super::{apply_basis, term_twist, ErrorModel};
use crate::kinematics::{Chain, Twist};
use crate::measure::Measurements;
use crate::params::ParamSet;
use crate::robot::ParamGroup;
use crate::solve::{BlockSink, Problem};
use std::ops::Range;

/// Point or pose residuals of `chain` with `model`; parameters `x` are offsets of the free chain
/// elements followed by offsets of the free coefficients.
pub struct ModelProblem<'a> {
    /// The start chain.
    pub chain: &'a Chain,
    /// The error model at its start coefficients.
    pub model: &'a ErrorModel,
    /// Free chain elements.
    pub elements: Vec<usize>,
    /// Free coefficients (indices into the model's terms).
    pub terms: Vec<usize>,
    /// The measurements.
    pub data: &'a Measurements,
    /// Orientation weight (mm per rad) for pose rows.
    pub weight: f64,
    /// Prior rows: (column of `x`, weight in mm per coefficient unit).
    pub prior: Vec<(usize, f64)>,
    /// The basis values of every measurement ([`ErrorModel::basis_with`]), computed at the first
    /// evaluation: they depend on the commanded joints and the payload only, not on `x`.
    basis: std::sync::OnceLock<Vec<Vec<(usize, f64)>>>,
}

impl<'a> ModelProblem<'a> {
    /// The problem for the parameters of `set` (chain elements and [`ParamGroup::Term`]
    /// coefficients), with ridge weight `ridge` (mm per coefficient unit) on every free map
    /// coefficient.
    pub fn new(
        chain: &'a Chain,
        model: &'a ErrorModel,
        set: &ParamSet,
        data: &'a Measurements,
        weight: f64,
        ridge: f64,
    ) -> Self {
        let (elements, terms) = split(set);
        let ne = elements.len();
        let prior = if ridge > 0.0 {
            let torque = torque_scales(model, &terms, data);
            terms
                .iter()
                .enumerate()
                .filter_map(|(k, &t)| {
                    if model.terms[t].map {
                        Some((ne + k, ridge))
                    } else {
                        // A compliance: its basis value is a torque, so the lever is the arm's
                        // at the largest torque it sees.
                        torque[k]
                            .filter(|&s| s > 0.0 && s.is_finite())
                            .map(|s| (ne + k, ridge * s))
                    }
                })
                .collect()
        } else {
            Vec::new()
        };
        ModelProblem {
            chain,
            model,
            elements,
            terms,
            data,
            weight,
            prior,
            basis: std::sync::OnceLock::new(),
        }
    }

    /// The basis values of every measurement, computed once.
    fn bases(&self) -> &[Vec<(usize, f64)>] {
        self.basis.get_or_init(|| {
            crate::parallel::map_chunks(self.data.len(), |range| {
                range
                    .map(|i| {
                        let mut b = Vec::new();
                        self.model
                            .basis_with(self.data.joints(i), self.data.payload(i), &mut b);
                        b
                    })
                    .collect::<Vec<_>>()
            })
            .into_iter()
            .flatten()
            .collect()
        })
    }

    /// The chain and coefficients at parameters `x`.
    pub fn at(&self, x: &[f64]) -> (Chain, Vec<f64>) {
        let ne = self.elements.len();
        let chain = self.chain.perturbed(&self.elements, &x[..ne]);
        let mut coef = self.model.coef.clone();
        for (k, &t) in self.terms.iter().enumerate() {
            coef[t] += x[ne + k];
        }
        (chain, coef)
    }
}

/// For each coefficient of `terms` that is a compliance (not a map), the largest magnitude of its
/// basis (the gravity torque, N m per unit mass, or N for a prismatic joint) over the rows of
/// `data`; `None` for maps.
///
/// The compliance prior (docs/models.md, "Ridge"): a compliance coefficient `c` moves the tool by
/// about `reach * tau * c`, so the map prior `w = sqrt(lambda) * reach` becomes
/// `w * tau_max`: as if the deflection at the largest torque the coefficient sees were measured
/// to be zero `lambda` times. With lumped unit masses many compliance columns are nearly
/// collinear on a given set of poses (`c3.m3` against `c3.m5`); without a prior such pairs take
/// large cancelling values that hold on the training poses and not on others.
pub fn torque_scales(model: &ErrorModel, terms: &[usize], data: &Measurements) -> Vec<Option<f64>> {
    let mut scale: Vec<Option<f64>> = terms
        .iter()
        .map(|&t| (!model.terms[t].map).then_some(0.0))
        .collect();
    if scale.iter().all(Option::is_none) {
        return scale;
    }
    let mut col = vec![None; model.len()];
    for (k, &t) in terms.iter().enumerate() {
        col[t] = Some(k);
    }
    let mut basis = Vec::new();
    for i in 0..data.len() {
        model.basis_with(data.joints(i), data.payload(i), &mut basis);
        for &(t, phi) in &basis {
            if let Some(s) = col[t].and_then(|k| scale[k].as_mut()) {
                *s = s.max(phi.abs());
            }
        }
    }
    scale
}

/// The chain elements and the coefficient indices of a parameter set, each in set order.
pub fn split(set: &ParamSet) -> (Vec<usize>, Vec<usize>) {
    let mut elements = Vec::new();
    let mut terms = Vec::new();
    for p in &set.params {
        match p.group {
            ParamGroup::Term(_) => terms.push(p.element),
            _ => elements.push(p.element),
        }
    }
    (elements, terms)
}

impl Problem for ModelProblem<'_> {
    fn dim(&self) -> usize {
        self.elements.len() + self.terms.len()
    }
    fn blocks(&self) -> usize {
        self.data.len() + self.prior.len()
    }
    fn max_rows(&self) -> usize {
        self.data.rows_per_measurement()
    }
    fn eval(&self, x: &[f64], range: Range<usize>, want_jac: bool, sink: &mut BlockSink) {
        self.eval_blocks(x, range.map(|i| (i, i)), want_jac, sink);
    }
    fn eval_list(&self, x: &[f64], blocks: &[usize], want_jac: bool, sink: &mut BlockSink) {
        self.eval_blocks(x, blocks.iter().copied().enumerate(), want_jac, sink);
    }
    fn magnitude(&self) -> f64 {
        self.data.magnitude(self.weight)
    }
}

impl ModelProblem<'_> {
    /// The blocks `(sink index, block)` of `blocks` at `x`, the chain and terms set up once.
    fn eval_blocks(
        &self,
        x: &[f64],
        blocks: impl Iterator<Item = (usize, usize)>,
        want_jac: bool,
        sink: &mut BlockSink,
    ) {
        let (chain, coef) = self.at(x);
        let n = self.dim();
        let ne = self.elements.len();
        let mut free = vec![None; self.model.len()];
        for (k, &t) in self.terms.iter().enumerate() {
            free[t] = Some(k);
        }
        let bases = self.bases();
        let rows = self.data.rows_per_measurement();
        // The Jacobian rows of one block: zero except the chain elements' columns and the
        // columns of the row's non-zero basis values, which are set for the block and put back
        // to zero after it (`set`), so every block sees the dense rows `apply` would give.
        let mut jac = vec![0.0; if want_jac { rows * n } else { 0 }];
        let mut res = vec![0.0; rows];
        let mut set: Vec<usize> = Vec::new();
        let (mut which, mut tw) = (Vec::new(), Vec::new());
        let m = self.data.len();
        let w = self.weight;
        for (s, i) in blocks {
            if i >= m {
                let (col, pw) = self.prior[i - m];
                let t = self.terms[col - self.elements.len()];
                let mut row = vec![0.0; if want_jac { n } else { 0 }];
                if want_jac {
                    row[col] = pw;
                }
                sink(s, &[pw * coef[t]], &row);
                continue;
            }
            let q = self.data.joints(i);
            let basis = &bases[i];
            let f = apply_basis(
                &chain,
                self.model,
                &coef,
                q,
                basis,
                want_jac.then_some((&self.elements[..], &mut which, &mut tw)),
            );
            self.data.residual(i, &f, w, &mut res);
            if want_jac {
                for &k in &set {
                    for a in 0..rows {
                        jac[a * n + k] = 0.0;
                    }
                }
                set.clear();
                for (k, t) in tw[..ne].iter().enumerate() {
                    self.data.jacobian_column(t, k, n, w, &mut jac);
                }
                for &(t, phi) in basis {
                    if let Some(col) = free[t] {
                        let jt = term_twist(self.model, &chain, &tw, ne, t);
                        let v = Twist {
                            lin: jt.lin * phi,
                            ang: jt.ang * phi,
                        };
                        self.data.jacobian_column(&v, ne + col, n, w, &mut jac);
                        set.push(ne + col);
                    }
                }
            }
            sink(s, &res, &jac);
        }
    }
}
