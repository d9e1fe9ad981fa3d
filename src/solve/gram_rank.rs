//! The rank decision of [`super::identifiability`] for wide Jacobians (error models with maps),
//! from the Gram matrix of the unit columns in double-double arithmetic.
//!
//! In exact arithmetic the Gram-Schmidt of the unit columns `v_c` in priority order and the
//! Cholesky factorisation of their Gram matrix `G = V^T V` in the same order, skipping the
//! columns that are set aside, give the same numbers: a column's projection on the `p`-th basis
//! vector is `R_pc = (G_{k_p c} - sum_{q<p} R_{q k_p} R_qc) / R_{p k_p}` and its residual is
//! `sqrt(G_cc - sum_p R_pc^2)` (Golub and Van Loan, "Matrix Computations", 4th ed., section
//! 5.2.8, the Cholesky factor of `A^T A` is the R of `A = QR`). In double precision the Gram
//! matrix loses half the digits (its condition number is the square of the Jacobian's), so a
//! residual near the tolerance (1e-6, a squared residual of 1e-12) would be decided on rounding.
//! Here `G` is summed with every product's rounding error kept (Ogita, Rump and Oishi 2005,
//! "Accurate sum and dot product", algorithm Dot2: as accurate as twice the working precision)
//! and the factorisation runs in double-double arithmetic (about 32 digits; Dekker 1971,
//! Bailey's QD), so a squared residual of 1e-12 is known to about 1e-20: better than the
//! Gram-Schmidt's own rounding (about 1e-16 on the residual), so the two decide alike except on
//! columns within that rounding of the tolerance.
//!
//! The Gram matrix takes the sparsity of the map columns (a spline value is non-zero on four
//! knot spans): sparse columns are summed only over their non-zero rows. The cost is that of a
//! few normal-equation passes and a factorisation of the parameter count, instead of the
//! Gram-Schmidt's two passes over the basis for every column (`4 m n^2` for `m` rows).
//!
//! The exact product error `a b - fl(a b)` is taken with a fused multiply-add where the
//! processor has one and by Dekker's splitting otherwise: both give the exact error, so the
//! same bytes on every machine.

/// A double-double number `hi + lo`, `|lo| <= ulp(hi) / 2`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Dd {
    hi: f64,
    lo: f64,
}

/// `a + b` and its rounding error (Knuth's TwoSum).
#[inline(always)]
fn two_sum(a: f64, b: f64) -> (f64, f64) {
    let s = a + b;
    let z = s - a;
    (s, (a - (s - z)) + (b - z))
}

/// `a + b` and its rounding error when `|a| >= |b|` (Dekker's FastTwoSum).
#[inline(always)]
fn fast_two_sum(a: f64, b: f64) -> (f64, f64) {
    let s = a + b;
    (s, b - (s - a))
}

/// The exact error of the product `a b` (`a b - fl(a b)`): the processor's fused multiply-add
/// where [`FMA`] says it has one, Dekker's product by splitting otherwise (the same value).
#[inline(always)]
fn product_error<const FMA: bool>(a: f64, b: f64, p: f64) -> f64 {
    if FMA {
        a.mul_add(b, -p)
    } else {
        const SPLIT: f64 = 134_217_729.0; // 2^27 + 1
        let split = |x: f64| {
            let t = SPLIT * x;
            let h = t - (t - x);
            (h, x - h)
        };
        let (ah, al) = split(a);
        let (bh, bl) = split(b);
        ((ah * bh - p) + ah * bl + al * bh) + al * bl
    }
}

impl Dd {
    const ZERO: Dd = Dd { hi: 0.0, lo: 0.0 };

    fn from_sum(s: f64, c: f64) -> Dd {
        let (hi, lo) = two_sum(s, c);
        Dd { hi, lo }
    }
    fn add(self, b: Dd) -> Dd {
        let (s, e) = two_sum(self.hi, b.hi);
        let (t, f) = two_sum(self.lo, b.lo);
        let (s, e) = fast_two_sum(s, e + t);
        let (hi, lo) = fast_two_sum(s, e + f);
        Dd { hi, lo }
    }
    fn neg(self) -> Dd {
        Dd {
            hi: -self.hi,
            lo: -self.lo,
        }
    }
    fn sub(self, b: Dd) -> Dd {
        self.add(b.neg())
    }
    fn mul<const FMA: bool>(self, b: Dd) -> Dd {
        let p = self.hi * b.hi;
        let e = product_error::<FMA>(self.hi, b.hi, p) + (self.hi * b.lo + self.lo * b.hi);
        let (hi, lo) = fast_two_sum(p, e);
        Dd { hi, lo }
    }
    fn div<const FMA: bool>(self, b: Dd) -> Dd {
        let q1 = self.hi / b.hi;
        let r = self.sub(b.mul::<FMA>(Dd { hi: q1, lo: 0.0 }));
        let q2 = r.hi / b.hi;
        let r = r.sub(b.mul::<FMA>(Dd { hi: q2, lo: 0.0 }));
        let q3 = r.hi / b.hi;
        let (hi, lo) = fast_two_sum(q1, q2);
        Dd { hi, lo }.add(Dd { hi: q3, lo: 0.0 })
    }
    fn sqrt<const FMA: bool>(self) -> Dd {
        if self.hi <= 0.0 {
            return Dd::ZERO;
        }
        let s = self.hi.sqrt();
        let p = s * s;
        let e = product_error::<FMA>(s, s, p);
        let r = ((self.hi - p) - e + self.lo) / (2.0 * s);
        let (hi, lo) = fast_two_sum(s, r);
        Dd { hi, lo }
    }
}

/// Four-lane Dot2 accumulators: `s` the running sums, `c` their collected errors.
#[derive(Clone, Copy)]
struct Acc4 {
    s: [f64; 4],
    c: [f64; 4],
}

impl Acc4 {
    const ZERO: Acc4 = Acc4 {
        s: [0.0; 4],
        c: [0.0; 4],
    };
    /// Add the exact products `a_l b_l` lane by lane.
    #[inline(always)]
    fn add<const FMA: bool>(&mut self, a: &[f64; 4], b: &[f64; 4]) {
        for l in 0..4 {
            let p = a[l] * b[l];
            let e = product_error::<FMA>(a[l], b[l], p);
            let (s, q) = two_sum(self.s[l], p);
            self.s[l] = s;
            self.c[l] += q + e;
        }
    }
    /// The lanes summed in order.
    fn total(&self) -> Dd {
        let mut t = Dd::ZERO;
        for l in 0..4 {
            t = t.add(Dd::from_sum(self.s[l], self.c[l]));
        }
        t
    }
}

/// `sum_i a_i b_i` of plain doubles, as a double-double (Dot2 on four lanes, the tail on lane 0).
#[inline(always)]
fn dot2<const FMA: bool>(a: &[f64], b: &[f64]) -> Dd {
    let mut acc = Acc4::ZERO;
    let main = a.len() - a.len() % 4;
    for (x, y) in a[..main].chunks_exact(4).zip(b[..main].chunks_exact(4)) {
        acc.add::<FMA>(x.try_into().expect("four"), y.try_into().expect("four"));
    }
    for (x, y) in a[main..].iter().zip(&b[main..]) {
        acc.add::<FMA>(&[*x, 0.0, 0.0, 0.0], &[*y, 0.0, 0.0, 0.0]);
    }
    acc.total()
}

/// `sum_i (ah_i + al_i)(bh_i + bl_i)` of double-double vectors held as their high and low parts,
/// on four lanes (the products of the low parts, below the precision kept, left out).
#[inline(always)]
fn dot_dd<const FMA: bool>(ah: &[f64], al: &[f64], bh: &[f64], bl: &[f64]) -> Dd {
    let n = ah.len();
    let main = n - n % 4;
    let mut s = [0.0f64; 4];
    let mut c = [0.0f64; 4];
    let mut i = 0;
    while i < main {
        for l in 0..4 {
            let (x, y) = (ah[i + l], bh[i + l]);
            let p = x * y;
            let e = product_error::<FMA>(x, y, p) + (x * bl[i + l] + al[i + l] * y);
            let (t, q) = two_sum(s[l], p);
            s[l] = t;
            c[l] += q + e;
        }
        i += 4;
    }
    while i < n {
        let (x, y) = (ah[i], bh[i]);
        let p = x * y;
        let e = product_error::<FMA>(x, y, p) + (x * bl[i] + al[i] * y);
        let (t, q) = two_sum(s[0], p);
        s[0] = t;
        c[0] += q + e;
        i += 1;
    }
    let mut t = Dd::ZERO;
    for l in 0..4 {
        t = t.add(Dd::from_sum(s[l], c[l]));
    }
    t
}

/// What the decision gives for one live column: kept with its column of R (projections, then
/// its residual), or set aside with its projections on the basis.
pub(crate) enum Decision {
    Kept(Vec<f64>),
    Dependent(Vec<f64>),
}

/// The decisions for the unit columns `cols` (each `m` long, in priority order, none zero) with
/// `tolerance` on the residual and at most `m` kept, as the Gram-Schmidt of
/// [`super::identifiability`] makes them (module documentation).
pub(crate) fn decide(cols: &[Vec<f64>], m: usize, tolerance: f64) -> Vec<Decision> {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
        // SAFETY: the processor supports AVX2 and FMA, checked just above.
        return unsafe { decide_fma(cols, m, tolerance) };
    }
    decide_with::<false>(cols, m, tolerance)
}

/// [`decide`] with the fused multiply-add for the exact product errors (the caller checks the
/// processor has AVX2 and FMA).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn decide_fma(cols: &[Vec<f64>], m: usize, tolerance: f64) -> Vec<Decision> {
    decide_with::<true>(cols, m, tolerance)
}

#[inline(always)]
fn decide_with<const FMA: bool>(cols: &[Vec<f64>], m: usize, tolerance: f64) -> Vec<Decision> {
    let g = gram::<FMA>(cols, m);
    let l = cols.len();
    let at = |i: usize, j: usize| if i <= j { g[i * l + j] } else { g[j * l + i] };
    // R column by column (left-looking), in high and low parts: rh[j][p] for the p-th kept.
    let mut rh: Vec<Vec<f64>> = Vec::with_capacity(l);
    let mut rl: Vec<Vec<f64>> = Vec::with_capacity(l);
    let mut kept: Vec<usize> = Vec::new();
    let mut diag: Vec<Dd> = Vec::new();
    let mut out = Vec::with_capacity(l);
    for j in 0..l {
        let k = kept.len();
        let mut ch = vec![0.0; k];
        let mut cl = vec![0.0; k];
        for p in 0..k {
            let kp = kept[p];
            let d = dot_dd::<FMA>(&rh[kp][..p], &rl[kp][..p], &ch[..p], &cl[..p]);
            let r = at(kp, j).sub(d).div::<FMA>(diag[p]);
            ch[p] = r.hi;
            cl[p] = r.lo;
        }
        let s2 = at(j, j).sub(dot_dd::<FMA>(&ch, &cl, &ch, &cl));
        let res = s2.sqrt::<FMA>();
        let proj: Vec<f64> = ch.iter().zip(&cl).map(|(h, l)| h + l).collect();
        if res.hi + res.lo > tolerance && m > k {
            let mut r = proj;
            r.push(res.hi + res.lo);
            out.push(Decision::Kept(r));
            ch.push(res.hi);
            cl.push(res.lo);
            kept.push(j);
            diag.push(res);
        } else {
            out.push(Decision::Dependent(proj));
        }
        rh.push(ch);
        rl.push(cl);
    }
    out
}

/// The Gram matrix of `cols` (upper triangle, row-major `l x l`), each entry summed by Dot2:
/// dense columns with each other over all rows, a sparse column (non-zero in under a quarter
/// of the rows) with the dense ones over its non-zero rows, sparse columns with each other row
/// by row over the pairs a row holds.
#[inline(always)]
fn gram<const FMA: bool>(cols: &[Vec<f64>], m: usize) -> Vec<Dd> {
    let l = cols.len();
    let mut g = vec![Dd::ZERO; l * l];
    let nnz: Vec<usize> = cols
        .iter()
        .map(|c| c.iter().filter(|v| **v != 0.0).count())
        .collect();
    let sparse: Vec<bool> = nnz.iter().map(|&k| 4 * k < m).collect();
    let dense: Vec<usize> = (0..l).filter(|&c| !sparse[c]).collect();
    // Dense with dense.
    for (i, &a) in dense.iter().enumerate() {
        for &b in &dense[i..] {
            g[a * l + b] = dot2::<FMA>(&cols[a], &cols[b]);
        }
    }
    // The dense values row by row, for the sparse columns' passes.
    let nd = dense.len();
    let mut rows = vec![0.0; m * nd];
    for (i, &a) in dense.iter().enumerate() {
        for (r, &v) in cols[a].iter().enumerate() {
            rows[r * nd + i] = v;
        }
    }
    // Each row's sparse values, for the sparse pairs.
    let mut by_row: Vec<Vec<(usize, f64)>> = vec![Vec::new(); m];
    let mut s = vec![0.0f64; nd];
    let mut c = vec![0.0f64; nd];
    for a in (0..l).filter(|&c| sparse[c]) {
        s.fill(0.0);
        c.fill(0.0);
        for (r, &v) in cols[a].iter().enumerate() {
            if v == 0.0 {
                continue;
            }
            by_row[r].push((a, v));
            for ((sd, cd), &x) in s
                .iter_mut()
                .zip(c.iter_mut())
                .zip(&rows[r * nd..(r + 1) * nd])
            {
                let p = v * x;
                let e = product_error::<FMA>(v, x, p);
                let (t, q) = two_sum(*sd, p);
                *sd = t;
                *cd += q + e;
            }
        }
        for (i, &b) in dense.iter().enumerate() {
            let (lo, hi) = (a.min(b), a.max(b));
            g[lo * l + hi] = Dd::from_sum(s[i], c[i]);
        }
    }
    // Sparse with sparse (lists in increasing column order).
    let mut sc: Vec<(f64, f64)> = vec![(0.0, 0.0); 0];
    let sparse_cols: Vec<usize> = (0..l).filter(|&c| sparse[c]).collect();
    let mut index = vec![usize::MAX; l];
    for (k, &a) in sparse_cols.iter().enumerate() {
        index[a] = k;
    }
    let ns = sparse_cols.len();
    sc.resize(ns * ns, (0.0, 0.0));
    for list in &by_row {
        for (e, &(a, va)) in list.iter().enumerate() {
            let ia = index[a];
            for &(b, vb) in &list[e..] {
                let slot = &mut sc[ia * ns + index[b]];
                let p = va * vb;
                let err = product_error::<FMA>(va, vb, p);
                let (t, q) = two_sum(slot.0, p);
                slot.0 = t;
                slot.1 += q + err;
            }
        }
    }
    for (ia, &a) in sparse_cols.iter().enumerate() {
        for (ib, &b) in sparse_cols.iter().enumerate().skip(ia) {
            let (s, c) = sc[ia * ns + ib];
            g[a * l + b] = Dd::from_sum(s, c);
        }
    }
    g
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn double_double_arithmetic_keeps_the_low_digits() {
        let third = Dd { hi: 1.0, lo: 0.0 }.div::<false>(Dd { hi: 3.0, lo: 0.0 });
        let back = third.mul::<false>(Dd { hi: 3.0, lo: 0.0 });
        assert!((back.hi - 1.0).abs() + back.lo.abs() < 1e-30);
        let two = Dd { hi: 2.0, lo: 0.0 }.sqrt::<false>();
        let sq = two.mul::<false>(two);
        assert!((sq.hi - 2.0 + sq.lo).abs() < 1e-30);
        // 1 + 1e-20 - 1 is 1e-20, not 0.
        let a = Dd { hi: 1.0, lo: 0.0 }.add(Dd { hi: 1e-20, lo: 0.0 });
        assert_eq!(a.sub(Dd { hi: 1.0, lo: 0.0 }).hi, 1e-20);
        // The split product error is the exact one, as a fused multiply-add gives it.
        for (x, y) in [(0.1, 0.7), (1.0 / 3.0, 3.0e5), (-2.5e-3, 7.77e2)] {
            let p = x * y;
            assert_eq!(
                product_error::<false>(x, y, p),
                product_error::<true>(x, y, p)
            );
        }
        // Dot2 of a sum that cancels.
        let d = dot2::<false>(&[1e16, 1.0, -1e16, 3.0, 1.0], &[1.0; 5]);
        assert_eq!(d.hi + d.lo, 5.0);
    }
}
