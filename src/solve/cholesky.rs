//! The Cholesky factorisation of small dense symmetric matrices held row-major in a slice, without
//! allocating: the one copy that the measurement planner's determinant updates (`plan::design`)
//! and the folded-chain IK steps (`compensate::folded`) both use.

/// Replace the lower triangle of the symmetric `n` x `n` row-major matrix `a` by its Cholesky
/// factor `L` (`a = L L^T`); false when `a` is not numerically positive definite (a pivot that is
/// not a finite positive number), then `a` is partly overwritten.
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
