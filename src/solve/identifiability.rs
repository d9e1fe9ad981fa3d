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
    let rank = rank(jac, names, priority, tolerance);
    let norms = column_norms(jac);
    // The Gram matrix of the unit-scaled columns for wide Jacobians (see [`WIDE`]).
    let gram = (jac.ncols() > WIDE).then(|| {
        let n = jac.ncols();
        let mut g = jac.tr_mul(jac);
        for a in 0..n {
            for b in 0..n {
                let d = norms[a] * norms[b];
                g[(a, b)] = if d > 0.0 { g[(a, b)] / d } else { 0.0 };
            }
        }
        g
    });
    let (sv, cond, obs) = indices(jac, gram.as_ref(), &norms, &rank.identifiable, measurements);
    Analysis {
        identifiable: rank.identifiable,
        unidentifiable: rank.unidentifiable,
        singular_values: sv,
        condition_number: cond,
        observability: obs,
    }
}

/// The identifiable and unidentifiable parameters of an [`Analysis`], without its singular
/// values (what `identify` needs before it solves).
#[derive(Debug, Clone)]
pub struct Rank {
    /// Positions (in the analysed list) of the identifiable parameters, in list order.
    pub identifiable: Vec<usize>,
    /// The parameters held at nominal, with the reason.
    pub unidentifiable: Vec<Unidentifiable>,
}

fn column_norms(jac: &DMatrix<f64>) -> Vec<f64> {
    (0..jac.ncols()).map(|c| jac.column(c).norm()).collect()
}

/// The rank-revealing Gram-Schmidt QR of the module documentation (modified Gram-Schmidt applied
/// twice, "twice is enough": Giraud, Langou and Rozloznik 2005), in `priority` order.
///
/// The projections of every column onto the orthonormal basis are kept as the upper-triangular
/// factor `R` of `A_kept = Q R`. A dependent column `c` is then `Q d` up to its small residual,
/// `d` its projections, so its least-squares combination of the kept columns is `R^-1 d`: one
/// triangular solve per dependent column instead of a factorisation of the kept columns each time.
pub fn rank(jac: &DMatrix<f64>, names: &[String], priority: &[usize], tolerance: f64) -> Rank {
    let m = jac.nrows();
    let norms = column_norms(jac);
    let max_norm = norms.iter().cloned().fold(0.0, f64::max);
    let mut basis: Vec<DVector<f64>> = Vec::new(); // orthonormal
                                                   // Column k of R: the projections of kept column k on basis vectors 0..k, then its residual.
    let mut r_cols: Vec<Vec<f64>> = Vec::new();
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
        let mut proj = vec![0.0; basis.len()];
        for _ in 0..2 {
            for (b, p) in basis.iter().zip(proj.iter_mut()) {
                let d = b.dot(&v);
                v.axpy(-d, b, 1.0);
                *p += d;
            }
        }
        let res = v.norm();
        if res > tolerance && m > kept.len() {
            basis.push(v / res);
            proj.push(res);
            r_cols.push(proj);
            kept.push(c);
        } else {
            unident.push(Unidentifiable {
                index: c,
                name: names[c].clone(),
                why: explain(&r_cols, &proj, &kept, names),
            });
        }
    }
    kept.sort_unstable();
    unident.sort_by_key(|u| u.index);
    Rank {
        identifiable: kept,
        unidentifiable: unident,
    }
}

/// Above this many columns (models with map terms) singular values are computed from the Gram
/// matrix `A^T A` instead of the tall SVD of `A`.
const WIDE: usize = 100;

/// Name the kept columns that a dependent column is made of: its least-squares combination
/// `R^-1 d` of the kept columns (`r_cols` the columns of `R`, `d` the column's projections on
/// the basis, both from [`rank`]).
fn explain(r_cols: &[Vec<f64>], d: &[f64], kept: &[usize], names: &[String]) -> String {
    if kept.is_empty() {
        return "not enough measurements".into();
    }
    // Back substitution: R is upper triangular with the (positive) residuals on its diagonal.
    let k = kept.len();
    let mut coef = d.to_vec();
    for j in (0..k).rev() {
        coef[j] /= r_cols[j][j];
        let cj = coef[j];
        for (i, r) in r_cols[j][..j].iter().enumerate() {
            coef[i] -= r * cj;
        }
    }
    if coef.iter().any(|v| !v.is_finite()) {
        return "depends on the other parameters".into();
    }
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
        let (cond, obs) = observability(&[], measurements);
        return (vec![], cond, obs);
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
    let (cond, obs) = observability(&sv, measurements);
    (sv, cond, obs)
}

/// The condition number and the observability indices O1-O4 (module documentation) of the
/// singular values `sv` of a column-scaled Jacobian, largest first, from `measurements`
/// measurements; with no singular value, an infinite condition number and zero indices.
pub fn observability(sv: &[f64], measurements: usize) -> (f64, Observability) {
    let (Some(&s1), Some(&sl)) = (sv.first(), sv.last()) else {
        return (
            f64::INFINITY,
            Observability {
                o1: 0.0,
                o2: 0.0,
                o3: 0.0,
                o4: 0.0,
            },
        );
    };
    let l = sv.len() as f64;
    let o1 = sv.iter().map(|s| s.max(1e-300).ln()).sum::<f64>() / l;
    let obs = Observability {
        o1: o1.exp() / (measurements.max(1) as f64).sqrt(),
        o2: sl / s1,
        o3: sl,
        o4: sl * sl / s1,
    };
    (s1 / sl, obs)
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

/// The stacked, sampled Jacobian of a problem and its parameter names and priority order.
fn sampled_jacobian(
    problem: &dyn super::Problem,
    x: &[f64],
    params: &[crate::robot::Param],
) -> (DMatrix<f64>, Vec<String>, Vec<usize>, usize) {
    let sample = super::sample_blocks(problem.blocks(), MAX_ANALYSIS_BLOCKS);
    let (jac, _) = super::stacked(problem, x, Some(&sample));
    let names: Vec<String> = params.iter().map(|p| p.name.clone()).collect();
    let groups: Vec<_> = params.iter().map(|p| p.group).collect();
    (jac, names, priority(&groups), sample.len())
}

/// Analyse the identifiability of a [`super::Problem`] at `x`, whose parameters are `params`.
pub fn analyse_problem(
    problem: &dyn super::Problem,
    x: &[f64],
    params: &[crate::robot::Param],
    tolerance: f64,
) -> Analysis {
    let (jac, names, order, m) = sampled_jacobian(problem, x, params);
    analyse(&jac, &names, &order, m, tolerance)
}

/// The [`rank`] of a [`super::Problem`] at `x`: [`analyse_problem`] without the singular values.
pub fn rank_problem(
    problem: &dyn super::Problem,
    x: &[f64],
    params: &[crate::robot::Param],
    tolerance: f64,
) -> Rank {
    let (jac, names, order, _) = sampled_jacobian(problem, x, params);
    rank(&jac, &names, &order, tolerance)
}
