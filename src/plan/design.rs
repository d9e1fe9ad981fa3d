//! Optimal experimental design over a pool of candidate measurements.
//!
//! Every candidate `i` contributes a block `A_i` (`r` rows, `p` columns: 3 for a point, 6 for a
//! pose) of the column-scaled identification Jacobian, and a design's information matrix is
//! `M = lambda I + sum A_i^T A_i` (a small ridge `lambda` makes it invertible before the design
//! has full rank). Two criteria are implemented (Atkinson, Donev and Tobias, *Optimum
//! Experimental Designs, with SAS*, 2007, ch. 10-12):
//!
//! - **D-optimal**: maximise `log det M`. Adding block `i` multiplies the determinant by
//!   `det(I_r + A_i M^-1 A_i^T)` (matrix determinant lemma), and `M^-1` follows by the
//!   Sherman-Morrison-Woodbury identity `M^-1 - U (I + S)^-1 U^T`, `U = M^-1 A_i^T`, so each
//!   greedy step costs `O(pool r^2 p)` with the per-candidate `S_i = A_i M^-1 A_i^T` updated in
//!   place. Exchange passes (Fedorov 1972, *Theory of Optimal Experiments*, sec. 3.1; the
//!   "modified Fedorov" pass of Cook and Nachtsheim 1980, Technometrics 22(3)) then swap a design
//!   block `j` for a candidate `i` while `det(M - A_j^T A_j + A_i^T A_i) > det M`:
//!   `log det(I - S_j) + log det(I + S_i + X D X^T)` with `X = A_i M^-1 A_j^T`,
//!   `D = (I - S_j)^-1`.
//! - **I-optimal** (integrated variance): minimise `trace(W M^-1)`, `W` the mean of `B_k^T B_k`
//!   over evaluation rows `B_k` (the position rows of the pool or of a task region), which is the
//!   mean predicted squared position error per unit noise variance. Adding block `i` lowers it by
//!   `trace((I + S_i)^-1 A_i M^-1 W M^-1 A_i^T)`. It starts from the D-optimal design and
//!   exchanges by the same rule.
//!
//! Everything is sequential and ties go to the lowest index, so a design depends only on the pool.

use crate::solve::cholesky;
use nalgebra::DMatrix;

/// Blocks of a column-scaled Jacobian, `rows` x `dim` each, row-major, stored flat.
#[derive(Debug, Clone)]
pub struct Blocks {
    /// Rows per block.
    pub rows: usize,
    /// Columns (parameters).
    pub dim: usize,
    /// `len() * rows * dim` values.
    pub data: Vec<f64>,
}

impl Blocks {
    /// Number of blocks.
    pub fn len(&self) -> usize {
        self.data
            .len()
            .checked_div(self.rows * self.dim)
            .unwrap_or(0)
    }
    /// True when there are none.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Block `i`, row-major.
    pub fn block(&self, i: usize) -> &[f64] {
        let s = self.rows * self.dim;
        &self.data[i * s..(i + 1) * s]
    }
    /// `sum A_i^T A_i` over `which`, rows `0..rows_used` of each block.
    pub fn information(&self, which: &[usize], rows_used: usize) -> DMatrix<f64> {
        let p = self.dim;
        let mut m = DMatrix::zeros(p, p);
        for &i in which {
            add_outer(&mut m, self.block(i), rows_used.min(self.rows), p, 1.0);
        }
        m
    }
}

/// `m += sign * A^T A` for the first `rows` rows of the row-major block `a` (`p` columns).
fn add_outer(m: &mut DMatrix<f64>, a: &[f64], rows: usize, p: usize, sign: f64) {
    for k in 0..rows {
        let row = &a[k * p..(k + 1) * p];
        for c in 0..p {
            let v = sign * row[c];
            if v == 0.0 {
                continue;
            }
            for d in 0..p {
                m[(c, d)] += v * row[d];
            }
        }
    }
}

/// `A X` for a row-major block `a` (`r` x `p`) and a `p` x `p` matrix: `r` x `p`, row-major.
fn block_times(a: &[f64], r: usize, p: usize, x: &DMatrix<f64>, out: &mut [f64]) {
    out.iter_mut().for_each(|v| *v = 0.0);
    for k in 0..r {
        let row = &a[k * p..(k + 1) * p];
        let dst = &mut out[k * p..(k + 1) * p];
        for (c, &v) in row.iter().enumerate() {
            if v == 0.0 {
                continue;
            }
            // Column-major storage: row c of a symmetric x is its column c.
            let col = x.column(c);
            for d in 0..p {
                dst[d] += v * col[d];
            }
        }
    }
}

/// `G B^T` for row-major `g` (`r` x `p`) and `b` (`s` x `p`): `r` x `s`, row-major.
fn times_transpose(g: &[f64], r: usize, b: &[f64], s: usize, p: usize, out: &mut [f64]) {
    for k in 0..r {
        let gk = &g[k * p..(k + 1) * p];
        for l in 0..s {
            let bl = &b[l * p..(l + 1) * p];
            out[k * s + l] = gk.iter().zip(bl).map(|(x, y)| x * y).sum();
        }
    }
}

/// Largest block size (rows per measurement) the small-matrix helpers handle.
const MAX_ROWS: usize = 6;

/// `log det` of a symmetric positive definite `n` x `n` row-major matrix, `-inf` if it is not.
fn logdet(a: &[f64], n: usize) -> f64 {
    let mut l = a.to_vec();
    if !cholesky::factor(&mut l, n) {
        return f64::NEG_INFINITY;
    }
    (0..n).map(|i| 2.0 * l[i * n + i].ln()).sum()
}

/// The Cholesky factor of `I + sign * S` for a symmetric `r` x `r` row-major `s` (`r <= 6`),
/// `None` when that matrix is not positive definite.
fn factor_identity_plus(s: &[f64], r: usize, sign: f64) -> Option<[f64; MAX_ROWS * MAX_ROWS]> {
    let mut a = [0.0; MAX_ROWS * MAX_ROWS];
    for (d, v) in a[..r * r].iter_mut().zip(s) {
        *d = sign * v;
    }
    for k in 0..r {
        a[k * r + k] += 1.0;
    }
    cholesky::factor(&mut a[..r * r], r).then_some(a)
}

/// `det(I + sign * S)` for a symmetric `r` x `r` row-major `s` (`r <= 6`), 0 when that matrix
/// is not positive definite.
fn det_identity_plus(s: &[f64], r: usize, sign: f64) -> f64 {
    factor_identity_plus(s, r, sign).map_or(0.0, |a| {
        (0..r).map(|k| a[k * r + k]).product::<f64>().powi(2)
    })
}

/// `(I + sign * S)^-1` of a symmetric `r` x `r` row-major `s` (`r <= 6`) into `out`; false when
/// `I + sign * S` is not positive definite.
fn inverse_identity_plus(s: &[f64], r: usize, sign: f64, out: &mut [f64]) -> bool {
    let Some(l) = factor_identity_plus(s, r, sign) else {
        return false;
    };
    // Columns of L^-1 by forward substitution, then out = L^-T L^-1.
    let mut li = [0.0; MAX_ROWS * MAX_ROWS];
    for c in 0..r {
        for i in c..r {
            let mut v = if i == c { 1.0 } else { 0.0 };
            for k in c..i {
                v -= l[i * r + k] * li[k * r + c];
            }
            li[i * r + c] = v / l[i * r + i];
        }
    }
    for i in 0..r {
        for j in 0..r {
            out[i * r + j] = (i.max(j)..r).map(|k| li[k * r + i] * li[k * r + j]).sum();
        }
    }
    true
}

/// `S + X D X^T` for `r` x `r` row-major `s`, `x`, `d` into `out`.
fn add_sandwich(s: &[f64], x: &[f64], d: &[f64], r: usize, out: &mut [f64]) {
    let mut xd = [0.0; MAX_ROWS * MAX_ROWS];
    for a in 0..r {
        for b in 0..r {
            xd[a * r + b] = (0..r).map(|t| x[a * r + t] * d[t * r + b]).sum();
        }
    }
    for a in 0..r {
        for b in 0..r {
            out[a * r + b] =
                s[a * r + b] + (0..r).map(|t| xd[a * r + t] * x[b * r + t]).sum::<f64>();
        }
    }
}

/// What a design optimises.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Objective {
    /// Maximise `log det M`.
    D,
    /// Minimise `trace(W M^-1)`.
    I,
}

/// The state of a design: chosen blocks (fixed ones first), `M^-1` and `S_i` for every candidate.
struct State<'a> {
    pool: &'a Blocks,
    ridge: f64,
    /// Blocks that may not be exchanged (already measured), as blocks of their own.
    fixed: &'a Blocks,
    chosen: Vec<usize>,
    in_design: Vec<bool>,
    minv: DMatrix<f64>,
    /// `S_i = A_i M^-1 A_i^T`, `r * r` per candidate.
    s: Vec<f64>,
}

impl<'a> State<'a> {
    fn new(pool: &'a Blocks, fixed: &'a Blocks, ridge: f64, chosen: &[usize]) -> Self {
        let mut st = State {
            pool,
            ridge,
            fixed,
            chosen: chosen.to_vec(),
            in_design: vec![false; pool.len()],
            minv: DMatrix::zeros(pool.dim, pool.dim),
            s: vec![0.0; pool.len() * pool.rows * pool.rows],
        };
        for &c in chosen {
            st.in_design[c] = true;
        }
        st.refresh();
        st
    }

    /// The information matrix of the design, ridge included.
    fn information(&self) -> DMatrix<f64> {
        let p = self.pool.dim;
        let mut m = DMatrix::identity(p, p) * self.ridge;
        m += self.pool.information(&self.chosen, self.pool.rows);
        m += self
            .fixed
            .information(&(0..self.fixed.len()).collect::<Vec<_>>(), self.fixed.rows);
        m
    }

    /// Recompute `M^-1` and every `S_i` from scratch (after updates have accumulated rounding).
    fn refresh(&mut self) {
        let m = self.information();
        self.minv = match m.clone().cholesky() {
            Some(c) => c.inverse(),
            None => {
                let p = m.nrows();
                m.pseudo_inverse(1e-300)
                    .unwrap_or_else(|_| DMatrix::identity(p, p) / self.ridge)
            }
        };
        let (r, p) = (self.pool.rows, self.pool.dim);
        let mut g = vec![0.0; r * p];
        for i in 0..self.pool.len() {
            let a = self.pool.block(i);
            block_times(a, r, p, &self.minv, &mut g);
            times_transpose(&g, r, a, r, p, &mut self.s[i * r * r..(i + 1) * r * r]);
        }
    }

    fn s_of(&self, i: usize) -> &[f64] {
        let r = self.pool.rows;
        &self.s[i * r * r..(i + 1) * r * r]
    }

    /// Add (`sign = 1`) or remove (`sign = -1`) candidate `k`: rank-`r` Woodbury update of `M^-1`
    /// and of every `S_i`.
    fn update(&mut self, k: usize, sign: f64) {
        let (r, p) = (self.pool.rows, self.pool.dim);
        let a = self.pool.block(k).to_vec();
        // U^T = A_k M^-1 (r x p); C = (I + sign S_k)^-1.
        let mut ut = vec![0.0; r * p];
        block_times(&a, r, p, &self.minv, &mut ut);
        let mut c = vec![0.0; r * r];
        if !inverse_identity_plus(self.s_of(k), r, sign, &mut c) {
            self.apply_change(k, sign);
            self.refresh();
            return;
        }
        // M^-1 <- M^-1 - sign U C U^T.
        let mut cu = vec![0.0; r * p]; // C U^T
        for a_ in 0..r {
            for b in 0..r {
                let v = c[a_ * r + b];
                for d in 0..p {
                    cu[a_ * p + d] += v * ut[b * p + d];
                }
            }
        }
        for x in 0..p {
            for y in 0..p {
                let mut v = 0.0;
                for a_ in 0..r {
                    v += ut[a_ * p + x] * cu[a_ * p + y];
                }
                self.minv[(x, y)] -= sign * v;
            }
        }
        // S_i <- S_i - sign X C X^T, X = A_i U.
        let mut x = vec![0.0; r * r];
        let mut xc = vec![0.0; r * r];
        for i in 0..self.pool.len() {
            times_transpose(self.pool.block(i), r, &ut, r, p, &mut x);
            for a_ in 0..r {
                for b in 0..r {
                    xc[a_ * r + b] = (0..r).map(|t| x[a_ * r + t] * c[t * r + b]).sum();
                }
            }
            let s = &mut self.s[i * r * r..(i + 1) * r * r];
            for a_ in 0..r {
                for b in 0..r {
                    let v: f64 = (0..r).map(|t| xc[a_ * r + t] * x[b * r + t]).sum();
                    s[a_ * r + b] -= sign * v;
                }
            }
        }
        self.apply_change(k, sign);
    }

    fn apply_change(&mut self, k: usize, sign: f64) {
        if sign > 0.0 {
            self.chosen.push(k);
            self.in_design[k] = true;
        } else {
            self.chosen.retain(|&c| c != k);
            self.in_design[k] = false;
        }
    }
}

/// `trace(W M^-1)` for symmetric `w` and `minv`.
pub fn integrated_variance(w: &DMatrix<f64>, minv: &DMatrix<f64>) -> f64 {
    w.component_mul(minv).sum()
}

/// The evaluation matrix `W = mean B_k^T B_k` of the first `rows` rows of every block.
pub fn evaluation_matrix(eval: &Blocks, rows: usize) -> DMatrix<f64> {
    let n = eval.len().max(1) as f64;
    eval.information(&(0..eval.len()).collect::<Vec<_>>(), rows) / n
}

/// Options of a search.
#[derive(Debug, Clone)]
pub struct SearchOptions {
    /// The ridge `lambda` of `M = lambda I + ...` (scaled units).
    pub ridge: f64,
    /// Most exchange passes.
    pub max_passes: usize,
    /// Smallest relative improvement of the criterion that counts as one.
    pub tolerance: f64,
}

impl Default for SearchOptions {
    fn default() -> Self {
        SearchOptions {
            ridge: 1e-6,
            max_passes: 30,
            tolerance: 1e-9,
        }
    }
}

/// What a search did.
#[derive(Debug, Clone, PartialEq)]
pub struct SearchOutcome {
    /// Chosen candidates (pool indices), the `start` ones first, then in selection order.
    pub chosen: Vec<usize>,
    /// Exchange passes run.
    pub passes: usize,
    /// Swaps accepted.
    pub swaps: usize,
}

/// Greedy D-optimal selection of `count` more candidates after `start` (kept; `fixed` blocks are
/// in the information matrix but not in the pool), then D exchange passes over the candidates
/// that are not in `keep` (the first `keep` entries of the design never leave).
pub fn d_optimal(
    pool: &Blocks,
    fixed: &Blocks,
    start: &[usize],
    count: usize,
    opts: &SearchOptions,
) -> SearchOutcome {
    let r = pool.rows;
    let mut st = State::new(pool, fixed, opts.ridge, start);
    let want = (start.len() + count).min(pool.len());
    while st.chosen.len() < want {
        let best = best_candidate(&st.in_design, f64::NEG_INFINITY, |i| {
            Some(det_identity_plus(st.s_of(i), r, 1.0))
        });
        if best == usize::MAX {
            break;
        }
        st.update(best, 1.0);
    }
    let (passes, swaps) = exchange(&mut st, start.len(), Objective::D, None, opts);
    SearchOutcome {
        chosen: st.chosen,
        passes,
        swaps,
    }
}

/// I-optimal design: the D-optimal design of the same size, then I exchange passes minimising
/// `trace(W M^-1)` (see the module documentation).
pub fn i_optimal(
    pool: &Blocks,
    fixed: &Blocks,
    start: &[usize],
    count: usize,
    w: &DMatrix<f64>,
    opts: &SearchOptions,
) -> SearchOutcome {
    let d = d_optimal(pool, fixed, start, count, opts);
    let mut st = State::new(pool, fixed, opts.ridge, &d.chosen);
    let (passes, swaps) = exchange(&mut st, start.len(), Objective::I, Some(w), opts);
    SearchOutcome {
        chosen: st.chosen,
        passes: d.passes + passes,
        swaps: d.swaps + swaps,
    }
}

/// The candidate not in the design with the highest `score` above `floor` (`usize::MAX` if none),
/// scored in contiguous chunks on all cores. Ties go to the lowest index whatever the number of
/// threads, and each score is computed the same way on any of them, so the choice is the same
/// on every machine.
fn best_candidate(
    in_design: &[bool],
    floor: f64,
    score: impl Fn(usize) -> Option<f64> + Sync,
) -> usize {
    let n = in_design.len();
    let scan = |range: std::ops::Range<usize>| {
        let mut best = (floor, usize::MAX);
        for i in range {
            if in_design[i] {
                continue;
            }
            if let Some(v) = score(i) {
                if v > best.0 {
                    best = (v, i);
                }
            }
        }
        best
    };
    let parts = crate::solve::chunks(
        n,
        if n >= 1000 {
            crate::solve::threads()
        } else {
            1
        },
    );
    let results: Vec<(f64, usize)> = if parts.len() <= 1 {
        parts.into_iter().map(scan).collect()
    } else {
        let scan = &scan;
        std::thread::scope(|sc| {
            let hs: Vec<_> = parts
                .into_iter()
                .map(|r| sc.spawn(move || scan(r)))
                .collect();
            hs.into_iter()
                .map(|h| h.join().expect("design worker"))
                .collect()
        })
    };
    let mut best = (floor, usize::MAX);
    for r in results {
        if r.1 != usize::MAX && r.0 > best.0 {
            best = r;
        }
    }
    best.1
}

/// `T_i = A_i Q A_i^T` for every candidate, `Q = M^-1 W M^-1` (the I-criterion's gain terms).
fn gain_terms(st: &State, w: &DMatrix<f64>) -> Vec<f64> {
    let (r, p) = (st.pool.rows, st.pool.dim);
    let q = &st.minv * w * &st.minv;
    let mut g = vec![0.0; r * p];
    let mut t = vec![0.0; st.pool.len() * r * r];
    for i in 0..st.pool.len() {
        let a = st.pool.block(i);
        block_times(a, r, p, &q, &mut g);
        times_transpose(&g, r, a, r, p, &mut t[i * r * r..(i + 1) * r * r]);
    }
    t
}

/// Exchange passes: for each exchangeable design block in turn, the best candidate to replace it;
/// swapped when that improves the criterion by more than the tolerance (relative). Stops after a
/// pass with no swap. Returns (passes, swaps).
fn exchange(
    st: &mut State,
    keep: usize,
    objective: Objective,
    w: Option<&DMatrix<f64>>,
    opts: &SearchOptions,
) -> (usize, usize) {
    let (r, p) = (st.pool.rows, st.pool.dim);
    let tol = opts.tolerance.max(1e-12);
    let mut swaps = 0;
    let mut passes = 0;
    let mut t = Vec::new();
    while passes < opts.max_passes {
        passes += 1;
        st.refresh();
        if let Some(w) = w {
            t = gain_terms(st, w);
        }
        let mut swapped = false;
        for pos in keep..st.chosen.len() {
            let j = st.chosen[pos];
            let sj = st.s_of(j).to_vec();
            // D = (I - S_j)^-1: removing j must leave M positive definite.
            let mut dj = vec![0.0; r * r];
            if !inverse_identity_plus(&sj, r, -1.0, &mut dj) {
                continue;
            }
            let mut gj = vec![0.0; r * p]; // G = A_j M^-1
            block_times(st.pool.block(j), r, p, &st.minv, &mut gj);
            let best = match (objective, w) {
                (Objective::I, Some(w)) => {
                    // K = M^-1 W G^T (p x r), E = G W G^T (r x r); phi_- = phi + trace(D E).
                    let gm = DMatrix::from_row_slice(r, p, &gj);
                    let wg = w * gm.transpose();
                    let k = &st.minv * &wg;
                    let e = &gm * &wg;
                    let kt: Vec<f64> = (0..r * p).map(|n| k[(n % p, n / p)]).collect();
                    let e: Vec<f64> = (0..r * r).map(|n| e[(n / r, n % r)]).collect();
                    let phi = integrated_variance(w, &st.minv);
                    let phi_minus = phi + (0..r * r).map(|n| dj[n] * e[n]).sum::<f64>();
                    let st = &*st;
                    let t = &t;
                    best_candidate(&st.in_design, phi * tol, |i| {
                        const Z: [f64; MAX_ROWS * MAX_ROWS] = [0.0; MAX_ROWS * MAX_ROWS];
                        let (mut x, mut xd, mut sm, mut c, mut h, mut tm) = (Z, Z, Z, Z, Z, Z);
                        let rr = r * r;
                        let a = st.pool.block(i);
                        times_transpose(a, r, &gj, r, p, &mut x[..rr]);
                        // XD once; S_- = S_i + (XD) X^T.
                        for u in 0..r {
                            for v in 0..r {
                                xd[u * r + v] = (0..r).map(|k| x[u * r + k] * dj[k * r + v]).sum();
                            }
                        }
                        let si = st.s_of(i);
                        for u in 0..r {
                            for v in 0..r {
                                sm[u * r + v] = si[u * r + v]
                                    + (0..r).map(|k| xd[u * r + k] * x[v * r + k]).sum::<f64>();
                            }
                        }
                        if !inverse_identity_plus(&sm[..rr], r, 1.0, &mut c[..rr]) {
                            return None;
                        }
                        // T_- = T_i + Y + Y^T + (XD) E (XD)^T, Y = (XD) H^T, H = A_i K.
                        times_transpose(a, r, &kt, r, p, &mut h[..rr]);
                        let ti = &t[i * rr..(i + 1) * rr];
                        let mut xde = Z;
                        for u in 0..r {
                            for v in 0..r {
                                xde[u * r + v] = (0..r).map(|k| xd[u * r + k] * e[k * r + v]).sum();
                            }
                        }
                        for u in 0..r {
                            for v in 0..r {
                                let y = |m: usize, n: usize| -> f64 {
                                    (0..r).map(|k| xd[m * r + k] * h[n * r + k]).sum()
                                };
                                let q: f64 = (0..r).map(|k| xde[u * r + k] * xd[v * r + k]).sum();
                                tm[u * r + v] = ti[u * r + v] + y(u, v) + y(v, u) + q;
                            }
                        }
                        let drop: f64 = (0..rr).map(|n| c[n] * tm[n]).sum();
                        Some(phi - (phi_minus - drop))
                    })
                }
                _ => {
                    let base = det_identity_plus(&sj, r, -1.0);
                    let st = &*st;
                    best_candidate(&st.in_design, 1.0 + tol, |i| {
                        const Z: [f64; MAX_ROWS * MAX_ROWS] = [0.0; MAX_ROWS * MAX_ROWS];
                        let (mut x, mut sm) = (Z, Z);
                        let rr = r * r;
                        times_transpose(st.pool.block(i), r, &gj, r, p, &mut x[..rr]);
                        add_sandwich(st.s_of(i), &x[..rr], &dj, r, &mut sm[..rr]);
                        Some(base * det_identity_plus(&sm[..rr], r, 1.0))
                    })
                }
            };
            if best != usize::MAX {
                st.update(j, -1.0);
                st.update(best, 1.0);
                // Keep the design order: the newcomer takes the leaver's place.
                let last = st.chosen.pop().expect("just added");
                st.chosen.insert(pos, last);
                swaps += 1;
                swapped = true;
                if let Some(w) = w {
                    t = gain_terms(st, w);
                }
            }
        }
        if !swapped {
            break;
        }
    }
    (passes, swaps)
}

/// Farthest-point (maximin distance) selection of `count` candidates in the scaled joint space,
/// after `start`: each pick maximises its distance to the nearest point already chosen; the
/// first one, when `start` is empty, is candidate `first`. Johnson, Moore and Ylvisaker 1990,
/// "Minimax and maximin distance designs", J. Statist. Plann. Inference 26.
pub fn maximin(points: &[Vec<f64>], start: &[usize], count: usize, first: usize) -> Vec<usize> {
    let n = points.len();
    let mut chosen = start.to_vec();
    let mut dist = vec![f64::INFINITY; n];
    let d2 = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>();
    let update = |dist: &mut Vec<f64>, c: usize| {
        for i in 0..n {
            dist[i] = dist[i].min(d2(&points[i], &points[c]));
        }
    };
    for &c in &chosen {
        update(&mut dist, c);
    }
    let want = (start.len() + count).min(n);
    if chosen.is_empty() && want > 0 && first < n {
        chosen.push(first);
        update(&mut dist, first);
    }
    while chosen.len() < want {
        let mut best = (-1.0, usize::MAX);
        for (i, &d) in dist.iter().enumerate() {
            if d > best.0 && !chosen.contains(&i) {
                best = (d, i);
            }
        }
        if best.1 == usize::MAX {
            break;
        }
        chosen.push(best.1);
        update(&mut dist, best.1);
    }
    chosen
}

/// Predicted mean squared position error per unit noise variance at the evaluation rows,
/// `trace(W M^-1)` without ridge, or `None` when `M` is singular (the design does not identify
/// every parameter).
pub fn predicted_variance(m: &DMatrix<f64>, w: &DMatrix<f64>) -> Option<f64> {
    let minv = m.clone().cholesky()?.inverse();
    let v = integrated_variance(w, &minv);
    (v.is_finite() && v >= 0.0).then_some(v)
}

/// `J^T J` eigen-diagnostics helper: the singular values of the design's scaled Jacobian,
/// largest first, from its information matrix.
pub fn singular_values(m: &DMatrix<f64>) -> Vec<f64> {
    let mut sv: Vec<f64> = m
        .clone()
        .symmetric_eigenvalues()
        .iter()
        .map(|e| e.max(0.0).sqrt())
        .collect();
    sv.sort_by(|x, y| y.total_cmp(x));
    sv
}

/// `log det` of an information matrix (`-inf` when singular).
pub fn log_det(m: &DMatrix<f64>) -> f64 {
    let n = m.nrows();
    let flat: Vec<f64> = (0..n * n).map(|k| m[(k / n, k % n)]).collect();
    logdet(&flat, n)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn random_blocks(n: usize, r: usize, p: usize, seed: u64) -> Blocks {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        Blocks {
            rows: r,
            dim: p,
            data: (0..n * r * p).map(|_| rng.gen_range(-1.0..1.0)).collect(),
        }
    }

    fn empty(r: usize, p: usize) -> Blocks {
        Blocks {
            rows: r,
            dim: p,
            data: vec![],
        }
    }

    #[test]
    fn woodbury_updates_match_a_fresh_inverse() {
        let pool = random_blocks(40, 3, 7, 1);
        let fixed = empty(3, 7);
        let mut st = State::new(&pool, &fixed, 1e-3, &[]);
        for k in [3, 9, 17, 4] {
            st.update(k, 1.0);
        }
        st.update(9, -1.0);
        let fresh = State::new(&pool, &fixed, 1e-3, &st.chosen.clone());
        assert!((&st.minv - &fresh.minv).abs().max() < 1e-8 * fresh.minv.abs().max());
        for (a, b) in st.s.iter().zip(&fresh.s) {
            assert!((a - b).abs() < 1e-8 * (1.0 + b.abs()), "{a} {b}");
        }
    }

    #[test]
    fn exchange_reaches_a_local_optimum_no_single_swap_improves() {
        let pool = random_blocks(60, 3, 6, 2);
        let fixed = empty(3, 6);
        let opts = SearchOptions::default();
        let out = d_optimal(&pool, &fixed, &[], 5, &opts);
        assert_eq!(out.chosen.len(), 5);
        let det = |c: &[usize]| log_det(&(pool.information(c, 3) + DMatrix::identity(6, 6) * 1e-6));
        let best = det(&out.chosen);
        for pos in 0..5 {
            for i in 0..60 {
                if out.chosen.contains(&i) {
                    continue;
                }
                let mut c = out.chosen.clone();
                c[pos] = i;
                assert!(det(&c) <= best + 1e-7, "swap {pos}->{i} improves");
            }
        }
        // Greedy alone is no better than greedy plus exchange.
        let greedy = SearchOptions {
            max_passes: 0,
            ..opts
        };
        let g = d_optimal(&pool, &fixed, &[], 5, &greedy);
        assert!(det(&g.chosen) <= best + 1e-12);
    }

    #[test]
    fn i_exchange_lowers_the_integrated_variance() {
        let pool = random_blocks(80, 3, 6, 3);
        let fixed = empty(3, 6);
        let opts = SearchOptions::default();
        let w = evaluation_matrix(&pool, 3);
        let d = d_optimal(&pool, &fixed, &[], 6, &opts);
        let i = i_optimal(&pool, &fixed, &[], 6, &w, &opts);
        let v = |c: &[usize]| predicted_variance(&pool.information(c, 3), &w).unwrap();
        assert!(v(&i.chosen) <= v(&d.chosen) + 1e-12);
        for pos in 0..6 {
            for k in 0..80 {
                if i.chosen.contains(&k) {
                    continue;
                }
                let mut c = i.chosen.clone();
                c[pos] = k;
                assert!(
                    v(&c) >= v(&i.chosen) * (1.0 - 1e-6),
                    "swap {pos}->{k} improves"
                );
            }
        }
    }

    #[test]
    fn fixed_and_start_blocks_stay_in_the_design() {
        let pool = random_blocks(50, 3, 6, 4);
        let fixed = random_blocks(2, 3, 6, 5);
        let out = d_optimal(&pool, &fixed, &[7, 11], 4, &SearchOptions::default());
        assert_eq!(&out.chosen[..2], &[7, 11]);
        assert_eq!(out.chosen.len(), 6);
    }

    #[test]
    fn maximin_spreads_points() {
        let pts: Vec<Vec<f64>> = (0..11).map(|i| vec![i as f64]).collect();
        let c = maximin(&pts, &[], 3, 0);
        assert_eq!(c, vec![0, 10, 5]);
    }
}
