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

use super::column_norms;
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

/// The rank-revealing Gram-Schmidt QR of the module documentation (modified Gram-Schmidt applied
/// twice, "twice is enough": Giraud, Langou and Rozloznik 2005), in `priority` order.
///
/// The projections of every column onto the orthonormal basis are kept as the upper-triangular
/// factor `R` of `A_kept = Q R`. A dependent column `c` is then `Q d` up to its small residual,
/// `d` its projections, so its least-squares combination of the kept columns is `R^-1 d`: one
/// triangular solve per dependent column instead of a factorisation of the kept columns each time.
///
/// Above 100 columns (models with map terms) the same decisions are taken from the Gram
/// matrix in double-double arithmetic (`solve/gram_rank.rs`), which exploits the sparse map
/// columns and costs a small part of the Gram-Schmidt's two passes per column.
pub fn rank(jac: &DMatrix<f64>, names: &[String], priority: &[usize], tolerance: f64) -> Rank {
    let norms = column_norms(jac);
    let steps = if jac.ncols() > WIDE {
        orthogonalise_gram(jac, &norms, priority, tolerance)
    } else {
        orthogonalise(jac, &norms, priority, tolerance)
    };
    rank_of(steps, names)
}

/// The [`Rank`] of the steps of an orthogonalisation.
fn rank_of(steps: Vec<(usize, Step)>, names: &[String]) -> Rank {
    let mut r_cols: Vec<Vec<f64>> = Vec::new();
    let mut kept: Vec<usize> = Vec::new();
    let mut unident = Vec::new();
    for (c, step) in steps {
        match step {
            Step::Zero => unident.push(Unidentifiable {
                index: c,
                name: names[c].clone(),
                why: "does not affect the measurements".into(),
            }),
            Step::Kept(r) => {
                r_cols.push(r);
                kept.push(c);
            }
            Step::Dependent(proj) => unident.push(Unidentifiable {
                index: c,
                name: names[c].clone(),
                why: explain(&r_cols, &proj, &kept, names),
            }),
        }
    }
    kept.sort_unstable();
    unident.sort_by_key(|u| u.index);
    Rank {
        identifiable: kept,
        unidentifiable: unident,
    }
}

/// What [`orthogonalise`] found for one column.
#[derive(Debug, Clone, PartialEq)]
enum Step {
    /// A zero column (or one below `1e-12` of the largest).
    Zero,
    /// Kept: its column of `R` (projections on the basis before it, then its residual).
    Kept(Vec<f64>),
    /// Dependent on the kept columns: its projections on them.
    Dependent(Vec<f64>),
}

/// The Gram-Schmidt of [`rank`], column by column in `priority` order (`norms` the columns'
/// lengths), on two threads when there are two cores and enough columns ([`LOOKAHEAD`]).
///
/// Each projection is one pass over the rows: the update of the column by the previous basis
/// vector and its dot product with the next (nalgebra's eight-way `dot`, lane by lane) run in one
/// loop, so a basis vector is read from memory once per pass instead of twice. The operations on
/// every value are those of `b.dot(&v)` then `v.axpy(-d, b, 1.0)` in turn, in the same order: the
/// same bytes (tested against that loop), on one thread or two.
fn orthogonalise(
    jac: &DMatrix<f64>,
    norms: &[f64],
    priority: &[usize],
    tolerance: f64,
) -> Vec<(usize, Step)> {
    if priority.len() >= LOOKAHEAD && crate::parallel::threads() >= 2 {
        orthogonalise_ahead(jac, norms, priority, tolerance)
    } else {
        orthogonalise_on_one(jac, norms, priority, tolerance)
    }
}

/// The decisions of [`orthogonalise`] from the Gram matrix of the unit columns in
/// double-double arithmetic ([`super::gram_rank`]).
fn orthogonalise_gram(
    jac: &DMatrix<f64>,
    norms: &[f64],
    priority: &[usize],
    tolerance: f64,
) -> Vec<(usize, Step)> {
    use super::gram_rank::Decision;
    let cols: Vec<Vec<f64>> = priority
        .iter()
        .filter(|&&c| !is_zero(norms, c))
        .map(|&c| (jac.column(c) / norms[c]).iter().copied().collect())
        .collect();
    let mut decided = super::gram_rank::decide(&cols, jac.nrows(), tolerance).into_iter();
    priority
        .iter()
        .map(|&c| {
            if is_zero(norms, c) {
                return (c, Step::Zero);
            }
            match decided.next().expect("one decision per live column") {
                Decision::Kept(r) => (c, Step::Kept(r)),
                Decision::Dependent(p) => (c, Step::Dependent(p)),
            }
        })
        .collect()
}

/// Columns from which [`orthogonalise`] uses a second thread.
const LOOKAHEAD: usize = 64;

/// Whether column `c` counts as zero: below `1e-12` of the longest column, or exactly zero.
fn is_zero(norms: &[f64], c: usize) -> bool {
    let max_norm = norms.iter().cloned().fold(0.0, f64::max);
    norms[c] <= 1e-12 * max_norm.max(1e-300) || norms[c] == 0.0
}

/// The first pass of column `v` over the basis vectors `basis` (from the first on): each
/// projection `d` recorded as `0 + d` (the start of the reference's `*p += d` on a zero).
fn first_pass(v: &mut [f64], basis: &[&[f64]], proj: &mut Vec<f64>) {
    let Some(first) = basis.first() else {
        return;
    };
    let mut d = dot8(first, v);
    for (i, b) in basis.iter().enumerate() {
        proj.push(0.0 + d);
        match basis.get(i + 1) {
            Some(next) => d = axpy_dot(v, -d, b, next),
            None => {
                axpy_dot(v, -d, b, &[]);
            }
        }
    }
}

/// The second pass of `v` over the whole basis, adding each projection to `proj`.
fn second_pass(v: &mut [f64], basis: &[&[f64]], proj: &mut [f64]) {
    first_pass_into(v, basis, proj);
}

/// [`first_pass`] adding each projection to `proj[i]` instead of recording it.
fn first_pass_into(v: &mut [f64], basis: &[&[f64]], proj: &mut [f64]) {
    let Some(first) = basis.first() else {
        return;
    };
    let mut d = dot8(first, v);
    for (i, b) in basis.iter().enumerate() {
        proj[i] += d;
        match basis.get(i + 1) {
            Some(next) => d = axpy_dot(v, -d, b, next),
            None => {
                axpy_dot(v, -d, b, &[]);
            }
        }
    }
}

/// Column `c` of `jac` divided by `norm` (`jac.column(c) / norm`, element by element), read
/// as the slice it is in the column-major matrix.
fn unit_column(jac: &DMatrix<f64>, c: usize, norm: f64) -> DVector<f64> {
    let m = jac.nrows();
    let col = &jac.as_slice()[c * m..(c + 1) * m];
    DVector::from_iterator(m, col.iter().map(|x| x / norm))
}

/// Keep or set aside column `c` from its orthogonalised `v` and projections `proj` on the `k`
/// basis vectors: the new basis vector when kept.
fn decide(
    v: DVector<f64>,
    mut proj: Vec<f64>,
    m: usize,
    k: usize,
    tolerance: f64,
) -> (Step, Option<Vec<f64>>) {
    // nalgebra's `v.norm()`: the square root of `0 + v.dotc(v)`, which sums as [`dot8`] (a sum
    // of squares is not negative, so the zero added changes no bit); `v / res` element by element.
    let res = dot8(v.as_slice(), v.as_slice()).sqrt();
    if res > tolerance && m > k {
        let b: Vec<f64> = v.as_slice().iter().map(|x| x / res).collect();
        proj.push(res);
        (Step::Kept(proj), Some(b))
    } else {
        (Step::Dependent(proj), None)
    }
}

/// [`orthogonalise`] on the calling thread.
fn orthogonalise_on_one(
    jac: &DMatrix<f64>,
    norms: &[f64],
    priority: &[usize],
    tolerance: f64,
) -> Vec<(usize, Step)> {
    let m = jac.nrows();
    let mut basis: Vec<Vec<f64>> = Vec::new();
    let mut steps = Vec::with_capacity(priority.len());
    for &c in priority {
        if is_zero(norms, c) {
            steps.push((c, Step::Zero));
            continue;
        }
        let mut v = unit_column(jac, c, norms[c]);
        let refs: Vec<&[f64]> = basis.iter().map(|b| b.as_slice()).collect();
        let mut proj = Vec::with_capacity(refs.len() + 1);
        first_pass(v.as_mut_slice(), &refs, &mut proj);
        second_pass(v.as_mut_slice(), &refs, &mut proj);
        let (step, b) = decide(v, proj, m, refs.len(), tolerance);
        steps.push((c, step));
        basis.extend(b);
    }
    steps
}

/// [`orthogonalise`] with a look-ahead thread: while this thread finishes a column (the rest of
/// its first pass, its second pass, the decision), the helper makes the next column's first pass
/// over the basis as it was when this column began, so each pass of each column runs over the
/// basis vectors in order as on one thread.
fn orthogonalise_ahead(
    jac: &DMatrix<f64>,
    norms: &[f64],
    priority: &[usize],
    tolerance: f64,
) -> Vec<(usize, Step)> {
    use std::sync::{mpsc, Arc};
    let m = jac.nrows();
    let live: Vec<usize> = priority
        .iter()
        .copied()
        .filter(|&c| !is_zero(norms, c))
        .collect();
    let column = |c: usize| -> DVector<f64> { unit_column(jac, c, norms[c]) };
    let mut decided: Vec<(usize, Step)> = Vec::with_capacity(live.len());
    std::thread::scope(|s| {
        type Job = (usize, Vec<Arc<Vec<f64>>>);
        let (to_helper, jobs) = mpsc::channel::<Job>();
        let (to_main, done) = mpsc::channel::<(DVector<f64>, Vec<f64>)>();
        let (live, column) = (&live, &column);
        s.spawn(move || {
            for (u, snapshot) in jobs {
                let mut v = column(live[u]);
                let refs: Vec<&[f64]> = snapshot.iter().map(|b| b.as_slice()).collect();
                let mut proj = Vec::with_capacity(refs.len() + 1);
                first_pass(v.as_mut_slice(), &refs, &mut proj);
                if to_main.send((v, proj)).is_err() {
                    return;
                }
            }
        });
        let mut basis: Vec<Arc<Vec<f64>>> = Vec::new();
        for (u, &c) in live.iter().enumerate() {
            if u + 1 < live.len() {
                to_helper
                    .send((u + 1, basis.clone()))
                    .expect("the look-ahead thread runs until the last column");
            }
            let (mut v, mut proj) = if u == 0 {
                (column(c), Vec::new())
            } else {
                done.recv()
                    .expect("the look-ahead thread answers every column")
            };
            let refs: Vec<&[f64]> = basis.iter().map(|b| b.as_slice()).collect();
            let from = proj.len();
            first_pass_rest(v.as_mut_slice(), &refs, from, &mut proj);
            second_pass(v.as_mut_slice(), &refs, &mut proj);
            let (step, b) = decide(v, proj, m, refs.len(), tolerance);
            decided.push((c, step));
            basis.extend(b.map(Arc::new));
        }
        drop(to_helper);
    });
    // Back in priority order, the zero columns in their places.
    let mut decided = decided.into_iter();
    priority
        .iter()
        .map(|&c| {
            if is_zero(norms, c) {
                (c, Step::Zero)
            } else {
                decided.next().expect("one decision per live column")
            }
        })
        .collect()
}

/// The rest of a first pass begun over `basis[..from]`: over `basis[from..]`, recorded after.
fn first_pass_rest(v: &mut [f64], basis: &[&[f64]], from: usize, proj: &mut Vec<f64>) {
    first_pass(v, &basis[from..], proj);
}

/// `b . v` as nalgebra's `dot` sums it: eight running sums over the rows in steps of eight,
/// combined as `((0 + (s0 + s4)) + (s1 + s5)) + ...`, then the rows left over one by one.
fn dot8(b: &[f64], v: &[f64]) -> f64 {
    let main = v.len() - v.len() % 8;
    let mut acc = [0.0f64; 8];
    for (vc, bc) in v[..main].chunks_exact(8).zip(b.chunks_exact(8)) {
        for l in 0..8 {
            acc[l] += bc[l] * vc[l];
        }
    }
    combine8(&acc, &b[main..], &v[main..])
}

/// The end of nalgebra's `dot`: the eight running sums combined, then the `tail` products.
#[inline(always)]
fn combine8(acc: &[f64; 8], b: &[f64], v: &[f64]) -> f64 {
    let mut res = 0.0;
    res += acc[0] + acc[4];
    res += acc[1] + acc[5];
    res += acc[2] + acc[6];
    res += acc[3] + acc[7];
    for (x, y) in b.iter().zip(v) {
        res += x * y;
    }
    res
}

/// `v <- a b + v` (nalgebra's `v.axpy(a, b, 1.0)`: each `a b_r` rounded, then the sum), then
/// `next . v` summed as [`dot8`]; 0 when `next` is empty.
fn axpy_dot(v: &mut [f64], a: f64, b: &[f64], next: &[f64]) -> f64 {
    avx2_or_plain!(axpy_dot_impl; v: &mut [f64], a: f64, b: &[f64], next: &[f64] => f64)
}

/// The loop of [`axpy_dot`].
#[inline(always)]
fn axpy_dot_impl(v: &mut [f64], a: f64, b: &[f64], next: &[f64]) -> f64 {
    let m = v.len();
    let main = m - m % 8;
    let mut acc = [0.0f64; 8];
    let (vm, vt) = v.split_at_mut(main);
    for (y, x) in vt.iter_mut().zip(&b[main..]) {
        *y += a * x;
    }
    if next.is_empty() {
        for (vc, bc) in vm.chunks_exact_mut(8).zip(b.chunks_exact(8)) {
            for l in 0..8 {
                vc[l] += a * bc[l];
            }
        }
        return 0.0;
    }
    for ((vc, bc), nc) in vm
        .chunks_exact_mut(8)
        .zip(b.chunks_exact(8))
        .zip(next.chunks_exact(8))
    {
        for l in 0..8 {
            vc[l] += a * bc[l];
        }
        for l in 0..8 {
            acc[l] += nc[l] * vc[l];
        }
    }
    combine8(&acc, &next[main..], vt)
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The Gram-Schmidt loop [`orthogonalise`] replaces, on nalgebra's `dot` and `axpy`.
    fn orthogonalise_reference(
        jac: &DMatrix<f64>,
        norms: &[f64],
        priority: &[usize],
        tolerance: f64,
    ) -> Vec<(usize, Step)> {
        let m = jac.nrows();
        let max_norm = norms.iter().cloned().fold(0.0, f64::max);
        let mut basis: Vec<DVector<f64>> = Vec::new();
        let mut steps = Vec::new();
        for &c in priority {
            if norms[c] <= 1e-12 * max_norm.max(1e-300) || norms[c] == 0.0 {
                steps.push((c, Step::Zero));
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
            if res > tolerance && m > basis.len() {
                basis.push(v / res);
                proj.push(res);
                steps.push((c, Step::Kept(proj)));
            } else {
                steps.push((c, Step::Dependent(proj)));
            }
        }
        steps
    }

    fn bits(steps: &[(usize, Step)]) -> Vec<(usize, u8, Vec<u64>)> {
        steps
            .iter()
            .map(|(c, s)| match s {
                Step::Zero => (*c, 0, vec![]),
                Step::Kept(r) => (*c, 1, r.iter().map(|v| v.to_bits()).collect()),
                Step::Dependent(r) => (*c, 2, r.iter().map(|v| v.to_bits()).collect()),
            })
            .collect()
    }

    #[test]
    fn the_gram_decisions_and_reasons_are_the_gram_schmidt_ones() {
        // A wide Jacobian like a spline model's: dense chain-like columns, sparse spline
        // columns (four non-zero per row, a partition of unity: their sum moves with the
        // constant column), zero columns, exact and near dependencies away from the tolerance,
        // and a long dependency that needs a combination.
        let mut state = 9u64;
        let mut next = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let rows = 900;
        let (nd, knots) = (24, 90);
        let cols = nd + knots + 6;
        let mut jac = DMatrix::zeros(rows, cols);
        for i in 0..rows {
            for c in 0..nd {
                jac[(i, c)] = next() * 10f64.powi((c % 5) as i32 - 2);
            }
            jac[(i, 0)] = 1.0; // the constant column
            let t = (i as f64 * 0.37).rem_euclid(1.0) * (knots - 3) as f64;
            let k = t.floor() as usize;
            let u = t - k as f64;
            let b = [
                (1.0 - u).powi(3) / 6.0,
                (3.0 * u.powi(3) - 6.0 * u * u + 4.0) / 6.0,
                (-3.0 * u.powi(3) + 3.0 * u * u + 3.0 * u + 1.0) / 6.0,
                u.powi(3) / 6.0,
            ];
            for (j, v) in b.iter().enumerate() {
                jac[(i, nd + k + j)] = *v * 3.0;
            }
            let e = nd + knots;
            jac[(i, e)] = 2.0 * jac[(i, 3)] - jac[(i, 5)]; // exactly dependent
            jac[(i, e + 1)] = jac[(i, 7)] + 1e-9 * next(); // nearly dependent
            jac[(i, e + 2)] = jac[(i, 8)] + 1e-3 * next(); // independent
            jac[(i, e + 4)] = jac[(i, 1)] + jac[(i, 2)] + jac[(i, 4)] + jac[(i, 6)] + jac[(i, 9)];
        }
        let names: Vec<String> = (0..cols).map(|c| format!("p{c}")).collect();
        let priority: Vec<usize> = (0..cols).collect();
        let norms = column_norms(&jac);
        let gram = rank_of(orthogonalise_gram(&jac, &norms, &priority, 1e-6), &names);
        let gs = rank_of(orthogonalise(&jac, &norms, &priority, 1e-6), &names);
        assert_eq!(gram.identifiable, gs.identifiable);
        assert_eq!(gram.unidentifiable, gs.unidentifiable);
        let why: Vec<&str> = gs.unidentifiable.iter().map(|u| u.why.as_str()).collect();
        assert!(
            why.iter()
                .any(|w| w.starts_with("moves with a combination of")),
            "{why:?}"
        );
        assert!(why.contains(&"does not affect the measurements"), "{why:?}");
        assert!(gs.unidentifiable.len() >= 5, "{why:?}");
    }

    #[test]
    fn the_fused_gram_schmidt_is_the_same_bytes_as_dot_then_axpy() {
        let mut state = 5u64;
        let mut next = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        // Row counts around multiples of eight; dependent, zero, tiny and sparse columns.
        for rows in [1, 3, 7, 8, 9, 16, 23, 64, 101] {
            let cols = 13;
            let mut jac = DMatrix::from_fn(rows, cols, |_, _| next());
            for i in 0..rows {
                jac[(i, 3)] = 2.0 * jac[(i, 0)] - jac[(i, 1)]; // dependent
                jac[(i, 5)] = 0.0; // no effect
                jac[(i, 7)] = jac[(i, 2)] + 1e-9 * jac[(i, 4)]; // nearly dependent
                if i % 3 != 0 {
                    jac[(i, 9)] = 0.0; // sparse
                }
                jac[(i, 11)] *= 1e-13; // tiny against the largest
            }
            let norms = column_norms(&jac);
            let priority: Vec<usize> = (0..cols).rev().collect();
            for order in [priority, (0..cols).collect()] {
                for tol in [DEFAULT_TOLERANCE, 1e-12] {
                    let theirs = bits(&orthogonalise_reference(&jac, &norms, &order, tol));
                    let one = orthogonalise_on_one(&jac, &norms, &order, tol);
                    assert_eq!(bits(&one), theirs, "{rows} rows, tolerance {tol}");
                    let two = orthogonalise_ahead(&jac, &norms, &order, tol);
                    assert_eq!(
                        bits(&two),
                        theirs,
                        "{rows} rows, tolerance {tol}, two threads"
                    );
                }
            }
        }
    }
}
