//! Artificial bee colony (Khanesar et al. section 2.4.3, steps a-h, after Karaboga and Basturk).

use super::metaheuristic::{Bounds, Incumbent, Minimizer, Objective, Outcome};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Settings of [`Abc`]; population, sources and iterations are Khanesar et al. Table 3.
#[derive(Debug, Clone, PartialEq)]
pub struct Abc {
    /// Food sources `SN`, one employed bee each (150).
    pub sources: usize,
    /// Onlooker bees `N` (150).
    pub onlookers: usize,
    /// Iterations `T_max` (300).
    pub iterations: usize,
    /// Unsuccessful trials after which a source is abandoned to a scout (100; the paper gives
    /// none, and Karaboga's `SN * D` would exceed the run here).
    pub limit: usize,
}

impl Default for Abc {
    fn default() -> Self {
        Abc {
            sources: 150,
            onlookers: 150,
            iterations: 300,
            limit: 100,
        }
    }
}

/// Step a: `v_ij = x_ij + phi (x_ij - x_kj)` for one random component `j` and a random other
/// source `k`, `phi` uniform in [0, 1] as the paper states (Karaboga draws it in [-1, 1]);
/// clamped to the box.
fn neighbour(rng: &mut ChaCha8Rng, x: &[Vec<f64>], i: usize, b: &Bounds) -> Vec<f64> {
    let n = x.len();
    let d = b.dim();
    let k = if n > 1 {
        let mut k = rng.gen_range(0..n - 1);
        if k >= i {
            k += 1;
        }
        k
    } else {
        i
    };
    let j = rng.gen_range(0..d);
    let phi: f64 = rng.gen_range(0.0..=1.0);
    let mut v = x[i].clone();
    v[j] = (x[i][j] + phi * (x[i][j] - x[k][j])).clamp(b.lo[j], b.hi[j]);
    v
}

impl Minimizer for Abc {
    fn name(&self) -> &'static str {
        "abc"
    }

    /// Steps 1-2 initialise `SN` sources uniformly in the box. Each iteration: (a) every employed
    /// bee makes a neighbour of its source; (b) these are evaluated and kept greedily, counting
    /// unsuccessful trials; (c) selection probabilities `p_i = 0.04 fit_i / max fit + 0.96`, with
    /// fitness `fit = 1 / (1 + cost)`; (d) onlookers visit sources in turn, each accepted with
    /// probability `p_i`, and make neighbours; (e) greedy selection for them, in order; (f) the
    /// source with most trials beyond `limit` is replaced by a uniform random one
    /// (`x_ij = x_min + r (x_max - x_min)`); (g) the best source ever seen is kept; (h) stop after
    /// `T_max` iterations. The neighbours of one phase are all made from the sources as they were
    /// when it began, so that they can be evaluated together.
    fn minimize(
        &self,
        f: &dyn Objective,
        b: &Bounds,
        seed: u64,
        progress: &mut dyn FnMut(usize, f64),
    ) -> Outcome {
        let d = b.dim();
        let sn = self.sources.max(1);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut x = b.random_population(sn, &mut rng);
        // (g): the incumbent keeps the best source ever evaluated, so an abandoned source that
        // was the best is not lost.
        let (mut inc, mut c) = Incumbent::first(f, &x);
        let mut trials = vec![0usize; sn];
        for t in 0..self.iterations {
            // (a), (b): employed bees.
            let cand: Vec<Vec<f64>> = (0..sn).map(|i| neighbour(&mut rng, &x, i, b)).collect();
            let cc = inc.evaluate(f, &cand);
            for (i, (v, cv)) in cand.into_iter().zip(cc).enumerate() {
                if cv < c[i] {
                    x[i] = v;
                    c[i] = cv;
                    trials[i] = 0;
                } else {
                    trials[i] += 1;
                }
            }
            // (c): selection probabilities.
            let fit: Vec<f64> = c.iter().map(|&v| 1.0 / (1.0 + v.max(0.0))).collect();
            let fmax = fit.iter().cloned().fold(f64::MIN_POSITIVE, f64::max);
            let p: Vec<f64> = fit.iter().map(|v| 0.04 * v / fmax + 0.96).collect();
            // (d): onlookers choose sources in turn and make neighbours.
            let mut chosen = Vec::with_capacity(self.onlookers);
            let mut i = 0;
            while chosen.len() < self.onlookers {
                if rng.gen::<f64>() < p[i] {
                    chosen.push(i);
                }
                i = (i + 1) % sn;
            }
            let cand: Vec<Vec<f64>> = chosen
                .iter()
                .map(|&i| neighbour(&mut rng, &x, i, b))
                .collect();
            let cc = inc.evaluate(f, &cand);
            // (e): greedy selection, in order.
            for ((&i, v), cv) in chosen.iter().zip(cand).zip(cc) {
                if cv < c[i] {
                    x[i] = v;
                    c[i] = cv;
                    trials[i] = 0;
                } else {
                    trials[i] += 1;
                }
            }
            // (f): one scout.
            let worn = (0..sn).max_by_key(|&i| (trials[i], std::cmp::Reverse(i)));
            if let Some(s) = worn.filter(|&s| trials[s] > self.limit) {
                x[s] = (0..d)
                    .map(|j| b.lo[j] + rng.gen::<f64>() * (b.hi[j] - b.lo[j]))
                    .collect();
                c[s] = inc.evaluate_one(f, &x[s]);
                trials[s] = 0;
            }
            inc.end_iteration(t, progress);
        }
        inc.outcome(self.iterations)
    }
}
