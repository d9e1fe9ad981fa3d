//! Gravitational search (Khanesar et al. eq. 19-27, after Rashedi et al.).

use super::metaheuristic::{Bounds, Incumbent, Minimizer, Objective, Outcome};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Settings of [`Gsa`]; `r_p`, `epsilon`, `beta`, `k_b` and `t_max` are Khanesar et al. Table 3,
/// the population is that of the other solvers (150), and `G_0` (absent from the paper) is
/// Rashedi et al.'s 100, for a search in the unit cube of the bounds.
#[derive(Debug, Clone, PartialEq)]
pub struct Gsa {
    /// Objects `N` (150).
    pub population: usize,
    /// Iterations `t_max` (300).
    pub iterations: usize,
    /// Initial gravitational constant `G_0` of eq. 25 (100).
    pub g0: f64,
    /// Decay `beta` of eq. 25 (20).
    pub beta: f64,
    /// Power `r_p` of the distance in eq. 24 (1).
    pub rp: f64,
    /// Number of attracting best objects `k_b` of eq. 24 (2).
    pub kb: usize,
    /// `epsilon` of eq. 24 (2.22e-16).
    pub epsilon: f64,
}

impl Default for Gsa {
    fn default() -> Self {
        Gsa {
            population: 150,
            iterations: 300,
            g0: 100.0,
            beta: 20.0,
            rp: 1.0,
            kb: 2,
            epsilon: 2.22e-16,
        }
    }
}

impl Minimizer for Gsa {
    fn name(&self) -> &'static str {
        "gsa"
    }

    /// Per iteration `t`: masses `m_i = (f_i - f_worst) / (f_best - f_worst)` (eq. 20-22, all 1
    /// when every cost is equal) normalised to `M_i` (eq. 23); `G(t) = G_0 exp(-beta t / t_max)`
    /// (eq. 25); acceleration from the `k_b` best objects
    /// `A_i = sum_j r_j G M_j (X_j - X_i) / (|X_i - X_j|^r_p + epsilon)` (eq. 26, the force of
    /// eq. 24 divided by `M_i`), with `r_j` uniform in [0, 1]; velocity `V_i <- rand_i V_i + A_i`
    /// (Rashedi et al. eq. 11, `rand_i` per component) and position `X_i <- X_i + V_i` (eq. 27).
    /// An object leaving the box is put on the bound and that velocity component zeroed. The best
    /// object ever evaluated is the answer.
    fn minimize(
        &self,
        f: &dyn Objective,
        b: &Bounds,
        seed: u64,
        progress: &mut dyn FnMut(usize, f64),
    ) -> Outcome {
        let d = b.dim();
        let n = self.population.max(1);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut x = b.random_population(n, &mut rng);
        let mut v = vec![vec![0.0; d]; n];
        let (mut inc, mut c) = Incumbent::first(f, &x);
        let tmax = self.iterations.max(1) as f64;
        for t in 0..self.iterations {
            let fbest = c.iter().cloned().fold(f64::INFINITY, f64::min);
            let fworst = c.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            let m: Vec<f64> = if fworst > fbest {
                c.iter().map(|&v| (v - fworst) / (fbest - fworst)).collect()
            } else {
                vec![1.0; n]
            };
            let msum: f64 = m.iter().sum();
            let mm: Vec<f64> = m.iter().map(|v| v / msum).collect();
            let g = self.g0 * (-self.beta * t as f64 / tmax).exp();
            let mut order: Vec<usize> = (0..n).collect();
            order.sort_by(|&a, &b| c[a].total_cmp(&c[b]).then(a.cmp(&b)));
            let kbest = &order[..self.kb.clamp(1, n)];
            for i in 0..n {
                let mut a = vec![0.0; d];
                for &j in kbest {
                    if j == i {
                        continue;
                    }
                    let r: f64 = rng.gen();
                    let dist = x[i]
                        .iter()
                        .zip(&x[j])
                        .map(|(p, q)| (p - q) * (p - q))
                        .sum::<f64>()
                        .sqrt();
                    let k = r * g * mm[j] / (dist.powf(self.rp) + self.epsilon);
                    for (aq, (xj, xi)) in a.iter_mut().zip(x[j].iter().zip(&x[i])) {
                        *aq += k * (xj - xi);
                    }
                }
                for q in 0..d {
                    let mut vq = rng.gen::<f64>() * v[i][q] + a[q];
                    let mut xq = x[i][q] + vq;
                    if xq < b.lo[q] || xq > b.hi[q] {
                        xq = xq.clamp(b.lo[q], b.hi[q]);
                        vq = 0.0;
                    }
                    v[i][q] = vq;
                    x[i][q] = xq;
                }
            }
            c = inc.evaluate(f, &x);
            inc.end_iteration(t, progress);
        }
        inc.outcome(self.iterations)
    }
}
