//! Which parameters a set of measurements can identify, and how well.
//!
//! The stacked Jacobian's columns are first scaled to unit length, so the decision does not depend
//! on units. Columns are then taken in priority order (base first, then tool, then the joints from
//! base to tip) by Gram-Schmidt with re-orthogonalisation: a column whose component outside the
//! span of those kept before it is below `tolerance` is unidentifiable, and the kept columns it
//! is made of are named ("d1 moves with base.z"). This is a rank-revealing QR whose pivot order is
//! the priority order, so the parameters held fixed are the ones a technician expects.
//!
//! The observability indices are computed from the singular values `s_1 >= ... >= s_L` of the
//! scaled Jacobian of the identifiable parameters over `m` measurements:
//! O1 = (s_1 ... s_L)^(1/L) / sqrt(m) (Borm and Menq), O2 = s_L / s_1 (inverse condition number),
//! O3 = s_L (minimum singular value), O4 = s_L^2 / s_1 (noise amplification index, Nahvi and
//! Hollerbach).

use nalgebra::{DMatrix, DVector};
use serde::Serialize;

/// A parameter the data cannot see.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Unidentifiable {
    /// Position in the analysed parameter list.
    #[serde(skip)]
    pub index: usize,
    /// Parameter name.
    pub name: String,
    /// Why, in words: "moves with base.z", "does not affect the measurements".
    pub why: String,
}

/// Observability indices of a measurement set (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Observability {
    /// Borm and Menq's O1.
    pub o1: f64,
    /// Inverse condition number O2.
    pub o2: f64,
    /// Minimum singular value O3.
    pub o3: f64,
    /// Noise amplification index O4 (Nahvi and Hollerbach).
    pub o4: f64,
}

/// The result of an identifiability analysis.
#[derive(Debug, Clone)]
pub struct Analysis {
    /// Positions (in the analysed list) of the identifiable parameters, in list order.
    pub identifiable: Vec<usize>,
    /// The parameters held at nominal, with the reason.
    pub unidentifiable: Vec<Unidentifiable>,
    /// Singular values of the scaled Jacobian of the identifiable parameters, largest first.
    pub singular_values: Vec<f64>,
    /// Condition number `s_1 / s_L` of that scaled Jacobian.
    pub condition_number: f64,
    /// Observability indices.
    pub observability: Observability,
}

/// Default tolerance on the sine of the angle between a scaled column and the span of the kept
/// columns.
pub const DEFAULT_TOLERANCE: f64 = 1e-6;

/// Analyse a stacked Jacobian `jac` (rows x params) whose columns are named `names`.
/// `priority` gives the order in which columns are considered (a permutation of `0..params`).
/// `measurements` is the number of measurements the rows came from (for O1).
pub fn analyse(
    jac: &DMatrix<f64>,
    names: &[String],
    priority: &[usize],
    measurements: usize,
    tolerance: f64,
) -> Analysis {
    let (m, n) = jac.shape();
    let norms: Vec<f64> = (0..n).map(|c| jac.column(c).norm()).collect();
    let max_norm = norms.iter().cloned().fold(0.0, f64::max);
    // The Gram matrix of the unit-scaled columns, once, for wide Jacobians (see [`WIDE`]).
    let gram = (n > WIDE).then(|| {
        let mut g = jac.tr_mul(jac);
        for a in 0..n {
            for b in 0..n {
                let d = norms[a] * norms[b];
                g[(a, b)] = if d > 0.0 { g[(a, b)] / d } else { 0.0 };
            }
        }
        g
    });
    let mut basis: Vec<DVector<f64>> = Vec::new(); // orthonormal
    let mut kept: Vec<usize> = Vec::new();
    let mut unident = Vec::new();
    for &c in priority {
        if norms[c] <= 1e-12 * max_norm.max(1e-300) || norms[c] == 0.0 {
            unident.push(Unidentifiable {
                index: c,
                name: names[c].clone(),
                why: "does not affect the measurements".into(),
            });
            continue;
        }
        let mut v: DVector<f64> = jac.column(c) / norms[c];
        for _ in 0..2 {
            for b in &basis {
                let d = b.dot(&v);
                v.axpy(-d, b, 1.0);
            }
        }
        let res = v.norm();
        if res > tolerance && m > kept.len() {
            basis.push(v / res);
            kept.push(c);
        } else {
            unident.push(Unidentifiable {
                index: c,
                name: names[c].clone(),
                why: explain(jac, gram.as_ref(), &norms, &kept, c, names),
            });
        }
    }
    kept.sort_unstable();
    unident.sort_by_key(|u| u.index);
    let (sv, cond, obs) = indices(jac, gram.as_ref(), &norms, &kept, measurements);
    Analysis {
        identifiable: kept,
        unidentifiable: unident,
        singular_values: sv,
        condition_number: cond,
        observability: obs,
    }
}

/// Above this many columns (models with map terms) dependent columns are explained and singular
/// values computed from the Gram matrix `A^T A` instead of the tall SVD of `A`.
const WIDE: usize = 100;

/// Name the kept columns that a dependent column is made of.
fn explain(
    jac: &DMatrix<f64>,
    gram: Option<&DMatrix<f64>>,
    norms: &[f64],
    kept: &[usize],
    c: usize,
    names: &[String],
) -> String {
    if kept.is_empty() {
        return "not enough measurements".into();
    }
    // The least-squares combination from the (small) normal equations when the Jacobian has many
    // columns (error-model terms): the same names at a fraction of the cost of the tall SVD.
    let solved = match gram {
        Some(g) => {
            let ata = DMatrix::from_fn(kept.len(), kept.len(), |i, j| g[(kept[i], kept[j])]);
            let atb = DVector::from_fn(kept.len(), |i, _| g[(kept[i], c)]);
            ata.svd(true, true).solve(&atb, 1e-12)
        }
        None => {
            let m = jac.nrows();
            let mut a = DMatrix::zeros(m, kept.len());
            for (k, &col) in kept.iter().enumerate() {
                a.set_column(k, &(jac.column(col) / norms[col]));
            }
            let b: DVector<f64> = jac.column(c) / norms[c];
            a.svd(true, true).solve(&b, 1e-12)
        }
    };
    let coef = match solved {
        Ok(x) => x,
        Err(_) => return "depends on the other parameters".into(),
    };
    let maxc = coef.iter().map(|v| v.abs()).fold(0.0, f64::max);
    let mut parts: Vec<(f64, usize)> = coef
        .iter()
        .enumerate()
        .filter(|(_, v)| v.abs() >= 0.1 * maxc && v.abs() > 1e-9)
        .map(|(k, v)| (v.abs(), kept[k]))
        .collect();
    parts.sort_by(|x, y| y.0.total_cmp(&x.0));
    let list: Vec<&str> = parts
        .iter()
        .take(4)
        .map(|(_, k)| names[*k].as_str())
        .collect();
    match list.len() {
        0 => "depends on the other parameters".into(),
        1 => format!("moves with {}", list[0]),
        _ if parts.len() > 4 => {
            format!("moves with a combination of {} and others", list.join(", "))
        }
        _ => format!("moves with a combination of {}", list.join(", ")),
    }
}

fn indices(
    jac: &DMatrix<f64>,
    gram: Option<&DMatrix<f64>>,
    norms: &[f64],
    kept: &[usize],
    measurements: usize,
) -> (Vec<f64>, f64, Observability) {
    if kept.is_empty() {
        return (
            vec![],
            f64::INFINITY,
            Observability {
                o1: 0.0,
                o2: 0.0,
                o3: 0.0,
                o4: 0.0,
            },
        );
    }
    let mut sv: Vec<f64> = match gram {
        Some(g) => DMatrix::from_fn(kept.len(), kept.len(), |i, j| g[(kept[i], kept[j])])
            .symmetric_eigenvalues()
            .iter()
            .map(|e| e.max(0.0).sqrt())
            .collect(),
        None => {
            let m = jac.nrows();
            let mut a = DMatrix::zeros(m, kept.len());
            for (k, &col) in kept.iter().enumerate() {
                a.set_column(k, &(jac.column(col) / norms[col]));
            }
            a.singular_values().iter().cloned().collect()
        }
    };
    sv.sort_by(|x, y| y.total_cmp(x));
    let s1 = sv[0];
    let sl = *sv.last().unwrap();
    let l = sv.len() as f64;
    let o1 = sv.iter().map(|s| s.max(1e-300).ln()).sum::<f64>() / l;
    let obs = Observability {
        o1: o1.exp() / (measurements.max(1) as f64).sqrt(),
        o2: sl / s1,
        o3: sl,
        o4: sl * sl / s1,
    };
    (sv, s1 / sl, obs)
}

/// The priority order of parameters for [`analyse`]: base, then tool, then joints base to tip,
/// each group in chain order, then non-geometric term coefficients joint by joint.
pub fn priority(groups: &[crate::robot::ParamGroup]) -> Vec<usize> {
    use crate::robot::ParamGroup;
    let mut order: Vec<usize> = (0..groups.len()).collect();
    order.sort_by_key(|&i| match groups[i] {
        ParamGroup::Base => (0, 0, i),
        ParamGroup::Tool => (1, 0, i),
        ParamGroup::Joint(j) => (2, j, i),
        ParamGroup::Term(j) => (3, j, i),
    });
    order
}

/// Pairs of identifiable parameters whose estimates are correlated above `threshold`, from the
/// covariance (or `(J^T J)^-1`) of those parameters.
pub fn correlated_pairs(
    cov: &DMatrix<f64>,
    names: &[String],
    threshold: f64,
) -> Vec<(String, String, f64)> {
    let n = cov.nrows();
    let mut out = Vec::new();
    for a in 0..n {
        for b in a + 1..n {
            let d = (cov[(a, a)] * cov[(b, b)]).sqrt();
            if d > 0.0 {
                let r = cov[(a, b)] / d;
                if r.abs() > threshold {
                    out.push((names[a].clone(), names[b].clone(), r));
                }
            }
        }
    }
    out
}

/// Most measurements used to build the stacked Jacobian of an analysis; larger problems are
/// sampled evenly (the rank structure depends on the spread of configurations, not their number).
pub const MAX_ANALYSIS_BLOCKS: usize = 5000;

/// Analyse the identifiability of a [`super::Problem`] at `x`, whose parameters are `params`.
pub fn analyse_problem(
    problem: &dyn super::Problem,
    x: &[f64],
    params: &[crate::robot::Param],
    tolerance: f64,
) -> Analysis {
    let sample = super::sample_blocks(problem.blocks(), MAX_ANALYSIS_BLOCKS);
    let (jac, _) = super::stacked(problem, x, Some(&sample));
    let names: Vec<String> = params.iter().map(|p| p.name.clone()).collect();
    let groups: Vec<_> = params.iter().map(|p| p.group).collect();
    analyse(&jac, &names, &priority(&groups), sample.len(), tolerance)
}
