//! Cholesky factorisations, two kinds, each the one copy of its kind.
//!
//! - [`cholesky`]: the factor `A = L L^T` of the normal equations Levenberg-Marquardt solves,
//!   blocked for the cache: the same factor to the bit as nalgebra's `Matrix::cholesky`.
//! - [`factor`] and [`solve_factored`]: small dense symmetric matrices held row-major in a slice,
//!   without allocating, which the measurement planner's determinant updates (`plan::design`)
//!   and the folded-chain IK steps (`compensate::folded`) both use.
//!
//! nalgebra's factorisation is left-looking, column by column (Golub and Van Loan, "Matrix
//! Computations", 4th ed., algorithm 4.2.1, gaxpy Cholesky): column `j` receives
//! `a_ij <- a_ij + (-l_jk) l_ik` for `k = 0, 1, ..., j - 1` in that order (each a rounded product
//! then a rounded sum), then `l_jj = sqrt(a_jj)` and `l_ij = a_ij / l_jj`. Every entry's value
//! is fixed by that sequence of operations alone, so any schedule that gives each entry the same
//! updates in the same order of `k` gives the same bytes. [`cholesky`] takes the columns in
//! panels of `PANEL` (32): first the updates of the whole panel from the columns before it, four
//! rows by four columns at a time with the sixteen running values in registers while `k` runs
//! (the product and the sum stay separate instructions, no fused multiply-add), then the columns
//! of the panel one after the other exactly as nalgebra does. On a 459-parameter model this is
//! several times faster than the column-by-column loop, which reads every column before `j`
//! once per column.

use nalgebra::{Cholesky, DMatrix, Dyn};

/// Columns per panel of [`cholesky`].
const PANEL: usize = 32;

/// The Cholesky factor of the symmetric positive definite `m` (its lower triangle is read),
/// `None` when a pivot is zero, negative or not a number: nalgebra's `m.cholesky()` to the bit
/// (the module documentation), the strictly upper triangle left as it was given.
pub fn cholesky(mut m: DMatrix<f64>) -> Option<Cholesky<f64, Dyn>> {
    assert!(m.is_square(), "the matrix to factorise must be square");
    let n = m.nrows();
    let s = m.as_mut_slice();
    for j0 in (0..n).step_by(PANEL) {
        let j1 = (j0 + PANEL).min(n);
        update_panel(s, n, j0, j1);
        for j in j0..j1 {
            for k in j0..j {
                let f = -s[k * n + j];
                let (head, tail) = s.split_at_mut(j * n);
                let col_k = &head[k * n + j..k * n + n];
                for (y, x) in tail[j..n].iter_mut().zip(col_k) {
                    *y += f * x;
                }
            }
            let diag = s[j * n + j];
            if diag.is_nan() || diag <= 0.0 {
                return None;
            }
            let denom = diag.sqrt();
            s[j * n + j] = denom;
            for y in &mut s[j * n + j + 1..j * n + n] {
                *y /= denom;
            }
        }
    }
    Some(Cholesky::pack_dirty(m))
}

/// The updates of the columns `j0..j1` (rows `j` and below) from the columns `0..j0`, in the
/// order of those columns (column-major `s`, `n x n`). With two cores and a large enough update
/// the rows are split between them: each entry still receives its updates in the order of `k`
/// from one thread, so the same bytes on one core or two.
fn update_panel(s: &mut [f64], n: usize, j0: usize, j1: usize) {
    if j0 == 0 {
        return;
    }
    let (done, rest) = s.split_at_mut(j0 * n);
    let cols = &mut rest[..(j1 - j0) * n];
    let mid = j0 + (n - j0) / 2;
    if j0 >= SPLIT && n - mid >= SPLIT && crate::parallel::threads() >= 2 {
        let (mut top, mut bottom): (Vec<&mut [f64]>, Vec<&mut [f64]>) = cols
            .chunks_mut(n)
            .map(|c| {
                let (t, b) = c.split_at_mut(mid);
                (&mut t[j0..], b)
            })
            .unzip();
        let done = &*done;
        std::thread::scope(|sc| {
            sc.spawn(|| update_rows(done, n, j0, j1, &mut bottom, mid));
            update_rows(done, n, j0, j1, &mut top, j0);
        });
    } else {
        let mut all: Vec<&mut [f64]> = cols.chunks_mut(n).map(|c| &mut c[j0..]).collect();
        update_rows(done, n, j0, j1, &mut all, j0);
    }
}

/// Columns done and rows below the middle from which [`update_panel`] uses a second thread.
const SPLIT: usize = 64;

/// [`update_panel`] on the rows `r0..` held by `cols` (`cols[c]` the rows `r0..r0 + len` of
/// column `j0 + c`), compiled for AVX2 where the processor has it (separate multiplies and adds,
/// so the same bytes as without it).
fn update_rows(done: &[f64], n: usize, j0: usize, j1: usize, cols: &mut [&mut [f64]], r0: usize) {
    avx2_or_plain!(update_rows_loops;
        done: &[f64], n: usize, j0: usize, j1: usize, cols: &mut [&mut [f64]], r0: usize)
}

/// The loops of [`update_rows`]: four columns and four rows at a time below each group's
/// diagonal block, entry by entry inside it and in the rows left over (only rows `i >= j` of
/// column `j` are updated). Entry `(i, j)` receives `+ (-l_jk) l_ik` for `k = 0, 1, ..., j0 - 1`.
#[inline(always)]
fn update_rows_loops(
    done: &[f64],
    n: usize,
    j0: usize,
    j1: usize,
    cols: &mut [&mut [f64]],
    r0: usize,
) {
    let r1 = r0 + cols.first().map_or(0, |c| c.len());
    let entry = |col: &mut [f64], j: usize, i: usize| {
        let mut v = col[i - r0];
        for k in 0..j0 {
            v += -done[k * n + j] * done[k * n + i];
        }
        col[i - r0] = v;
    };
    let mut j = j0;
    while j < j1 {
        let w = (j1 - j).min(4);
        if w < 4 {
            for jj in 0..w {
                for i in r0.max(j + jj)..r1 {
                    entry(&mut *cols[j + jj - j0], j + jj, i);
                }
            }
            j += w;
            continue;
        }
        // The diagonal block of these four columns, entry by entry.
        let mut i = r0.max(j);
        while i < r1 && i < j + 4 {
            for jj in 0..4 {
                if i >= j + jj {
                    entry(&mut *cols[j + jj - j0], j + jj, i);
                }
            }
            i += 1;
        }
        // Four rows at a time.
        while i + 4 <= r1 {
            let mut acc = [[0.0f64; 4]; 4];
            for (jj, a) in acc.iter_mut().enumerate() {
                a.copy_from_slice(&cols[j + jj - j0][i - r0..i - r0 + 4]);
            }
            for k in 0..j0 {
                let ck = &done[k * n..(k + 1) * n];
                let x: [f64; 4] = ck[i..i + 4].try_into().expect("four rows");
                let f: [f64; 4] = ck[j..j + 4].try_into().expect("four columns");
                for jj in 0..4 {
                    let fj = -f[jj];
                    for ii in 0..4 {
                        acc[jj][ii] += fj * x[ii];
                    }
                }
            }
            for (jj, a) in acc.iter().enumerate() {
                cols[j + jj - j0][i - r0..i - r0 + 4].copy_from_slice(a);
            }
            i += 4;
        }
        // The rows left over.
        while i < r1 {
            for jj in 0..4 {
                entry(&mut *cols[j + jj - j0], j + jj, i);
            }
            i += 1;
        }
        j += 4;
    }
}

/// Replace the lower triangle of the symmetric `n` x `n` row-major matrix `a` by its Cholesky
/// factor `L` (`a = L L^T`); false when `a` is not numerically positive definite (a pivot that is
/// not a finite positive number), then `a` is partly overwritten.
#[inline(always)]
pub fn factor(a: &mut [f64], n: usize) -> bool {
    for j in 0..n {
        let mut d = a[j * n + j];
        for k in 0..j {
            d -= a[j * n + k] * a[j * n + k];
        }
        if d.is_nan() || d <= 0.0 || !d.is_finite() {
            return false;
        }
        let d = d.sqrt();
        a[j * n + j] = d;
        for i in j + 1..n {
            let mut s = a[i * n + j];
            for k in 0..j {
                s -= a[i * n + k] * a[j * n + k];
            }
            a[i * n + j] = s / d;
        }
    }
    true
}

/// Solve `L L^T x = b` for the factor `l` that [`factor`] left in its lower triangle.
#[inline(always)]
pub fn solve_factored(l: &[f64], b: &[f64], x: &mut [f64], n: usize) {
    for i in 0..n {
        let mut v = b[i];
        for k in 0..i {
            v -= l[i * n + k] * x[k];
        }
        x[i] = v / l[i * n + i];
    }
    for i in (0..n).rev() {
        let mut v = x[i];
        for k in i + 1..n {
            v -= l[k * n + i] * x[k];
        }
        x[i] = v / l[i * n + i];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bits(m: &DMatrix<f64>) -> Vec<u64> {
        m.iter().map(|v| v.to_bits()).collect()
    }

    /// A symmetric positive definite matrix `B^T B + shift I` of size `n` with entries spread
    /// over many magnitudes (as column-scaled normal equations are not), from `seed`.
    fn spd(n: usize, seed: u64, shift: f64) -> DMatrix<f64> {
        let mut state = seed;
        let mut next = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let u = (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
            u * 10f64.powi((state % 7) as i32 - 3)
        };
        let b = DMatrix::from_fn(n + 3, n, |_, _| next());
        let mut a = b.tr_mul(&b);
        for i in 0..n {
            a[(i, i)] += shift;
        }
        // A strictly upper triangle that is not the mirror: it must be left alone.
        for j in 0..n {
            for i in 0..j {
                a[(i, j)] = next();
            }
        }
        a
    }

    #[test]
    fn the_same_factor_as_nalgebra_to_the_bit() {
        for n in [
            0, 1, 2, 3, 4, 5, 7, 8, 31, 32, 33, 36, 37, 64, 67, 100, 131, 203, 300,
        ] {
            for seed in 0..3 {
                let a = spd(n, seed * 1000 + n as u64, 1e-3);
                let ours = cholesky(a.clone()).expect("positive definite");
                let theirs = a.clone().cholesky().expect("positive definite");
                assert_eq!(bits(ours.l_dirty()), bits(theirs.l_dirty()), "n = {n}");
                let b = DMatrix::from_fn(n, 1, |i, _| i as f64 - 1.5);
                assert_eq!(bits(&ours.solve(&b)), bits(&theirs.solve(&b)), "n = {n}");
            }
        }
    }

    #[test]
    fn refuses_what_nalgebra_refuses() {
        for n in [1, 5, 40, 70] {
            // Indefinite: a negative pivot, late in the matrix (past the first panels).
            let mut a = spd(n, 7, 0.0);
            let k = n - 1;
            a[(k, k)] = -1.0;
            assert!(a.clone().cholesky().is_none());
            assert!(cholesky(a).is_none(), "n = {n}");
            // Singular: a zero column and row.
            let mut z = spd(n, 9, 0.0);
            for i in 0..n {
                z[(i, k)] = 0.0;
                z[(k, i)] = 0.0;
            }
            assert!(z.clone().cholesky().is_none());
            assert!(cholesky(z).is_none(), "n = {n}");
            // Not a number.
            let mut q = spd(n, 11, 1.0);
            q[(n / 2, n / 2)] = f64::NAN;
            assert!(q.clone().cholesky().is_none());
            assert!(cholesky(q).is_none(), "n = {n}");
        }
    }

    #[test]
    fn factors_and_solves_and_refuses_indefinite() {
        // A = M M^T + I for a fixed M: symmetric positive definite.
        let n = 4;
        let m: Vec<f64> = (0..n * n).map(|k| ((k * 7 % 11) as f64) - 5.0).collect();
        let mut a = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                a[i * n + j] = (0..n).map(|k| m[i * n + k] * m[j * n + k]).sum::<f64>()
                    + if i == j { 1.0 } else { 0.0 };
            }
        }
        let x_true = [1.0, -2.0, 0.5, 3.0];
        let b: Vec<f64> = (0..n)
            .map(|i| (0..n).map(|j| a[i * n + j] * x_true[j]).sum())
            .collect();
        let mut l = a.clone();
        assert!(factor(&mut l, n));
        let mut x = vec![0.0; n];
        solve_factored(&l, &b, &mut x, n);
        for (u, v) in x.iter().zip(x_true) {
            assert!((u - v).abs() < 1e-9, "{u} vs {v}");
        }
        let mut bad = vec![1.0, 2.0, 2.0, 1.0];
        assert!(!factor(&mut bad, 2));
        let mut nan = vec![f64::NAN];
        assert!(!factor(&mut nan, 1));
    }
}
