//! Differential evolution, DE/best/1 with binomial crossover (Khanesar et al. eq. 12-14, after
//! Mallipeddi and Suganthan).

use super::metaheuristic::{argmin, Bounds, Incumbent, Minimizer, Objective, Outcome};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Settings of [`De`]; the defaults are Khanesar et al. Table 3.
#[derive(Debug, Clone, PartialEq)]
pub struct De {
    /// Individuals `N` (150).
    pub population: usize,
    /// Generations (300).
    pub iterations: usize,
    /// Scale factor `F` of eq. 12 (0.55).
    pub f: f64,
    /// Crossover rate `CR` of eq. 13 (2, as in Table 3: every component comes from the mutant).
    pub cr: f64,
}

impl Default for De {
    fn default() -> Self {
        De {
            population: 150,
            iterations: 300,
            f: 0.55,
            cr: 2.0,
        }
    }
}

/// Two distinct indices in `0..n`, both different from `i` when `n > 3`.
fn pick_two(rng: &mut ChaCha8Rng, n: usize, i: usize) -> (usize, usize) {
    let avoid_i = n > 3;
    loop {
        let a = rng.gen_range(0..n);
        let b = rng.gen_range(0..n);
        if a != b && (!avoid_i || (a != i && b != i)) {
            return (a, b);
        }
    }
}

impl Minimizer for De {
    fn name(&self) -> &'static str {
        "de"
    }

    /// Eq. 12: mutant `V_i = X_best + F (X_r1 - X_r2)` with `r1 != r2` (and both `!= i`).
    /// Eq. 13: `U_ij = V_ij` if `rand_j <= CR` (or `j` is one random index, so that the trial
    /// differs from its parent, as Storn and Price do), else `X_ij`. A component the mutation puts
    /// outside the box is set halfway between the parent's value and the bound it crossed.
    /// Eq. 14: the trial replaces its parent when its cost is not larger.
    fn minimize(
        &self,
        f: &dyn Objective,
        b: &Bounds,
        seed: u64,
        progress: &mut dyn FnMut(usize, f64),
    ) -> Outcome {
        let d = b.dim();
        let n = self.population.max(2);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut x = b.random_population(n, &mut rng);
        let (mut inc, mut c) = Incumbent::first(f, &x);
        for t in 0..self.iterations {
            let best = argmin(&c);
            let trials: Vec<Vec<f64>> = (0..n)
                .map(|i| {
                    let (r1, r2) = pick_two(&mut rng, n, i);
                    let jr = rng.gen_range(0..d);
                    (0..d)
                        .map(|j| {
                            let take = rng.gen::<f64>() <= self.cr || j == jr;
                            if !take {
                                return x[i][j];
                            }
                            let v = x[best][j] + self.f * (x[r1][j] - x[r2][j]);
                            if v < b.lo[j] {
                                0.5 * (x[i][j] + b.lo[j])
                            } else if v > b.hi[j] {
                                0.5 * (x[i][j] + b.hi[j])
                            } else {
                                v
                            }
                        })
                        .collect()
                })
                .collect();
            let ct = inc.evaluate(f, &trials);
            for (i, (u, cu)) in trials.into_iter().zip(ct).enumerate() {
                if cu <= c[i] {
                    x[i] = u;
                    c[i] = cu;
                }
            }
            inc.end_iteration(t, progress);
        }
        inc.outcome(self.iterations)
    }
}
