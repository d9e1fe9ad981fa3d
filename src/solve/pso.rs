//! Particle swarm optimisation (Khanesar et al. eq. 15-18).

use super::metaheuristic::{argmin, Bounds, Incumbent, Minimizer, Objective, Outcome};
use crate::error::{Error, Result};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Settings of [`Pso`]. Khanesar et al. give no PSO values in Table 3; the defaults keep its
/// population and iterations (150, 300) and choose `w = 0.2, c1 = c2 = 1`, inside the stability
/// region of eq. 18 (`c1 + c2 = 2 < 4 (1 - w)^2 / (1 + w) = 2.133`); `w = 0.3, c1 = c2 = 0.7`
/// stagnated on a badly scaled quadratic in a test.
#[derive(Debug, Clone, PartialEq)]
pub struct Pso {
    /// Particles `N` (150).
    pub population: usize,
    /// Iterations (300).
    pub iterations: usize,
    /// Inertia weight `w` (0.2).
    pub w: f64,
    /// Personal-best coefficient `c1` (1).
    pub c1: f64,
    /// Global-best coefficient `c2` (1).
    pub c2: f64,
}

impl Default for Pso {
    fn default() -> Self {
        Pso {
            population: 150,
            iterations: 300,
            w: 0.2,
            c1: 1.0,
            c2: 1.0,
        }
    }
}

impl Pso {
    /// Check the stability condition of eq. 18 (Dong and Zhang; Kadirkamanathan et al.):
    /// `0 < w`, `0 < c1`, `0 < c2` and `c1 + c2 < 4 (1 - 2w + w^2) / (1 + w)`.
    pub fn check(&self) -> Result<()> {
        let limit = 4.0 * (1.0 - 2.0 * self.w + self.w * self.w) / (1.0 + self.w);
        if !(self.w > 0.0 && self.c1 > 0.0 && self.c2 > 0.0) || self.c1 + self.c2 >= limit {
            return Err(Error::Usage(format!(
                "PSO settings w = {}, c1 = {}, c2 = {} are outside the stability region of Khanesar et al. eq. 18: it needs w > 0, c1 > 0, c2 > 0 and c1 + c2 < 4(1 - 2w + w^2)/(1 + w) = {limit:.4} (c1 + c2 = {})",
                self.w,
                self.c1,
                self.c2,
                self.c1 + self.c2
            )));
        }
        Ok(())
    }
}

impl Minimizer for Pso {
    fn name(&self) -> &'static str {
        "pso"
    }

    /// Eq. 16: `V_i <- w V_i + r1 c1 (pbest_i - X_i) + r2 c2 (gbest - X_i)`, with `r1, r2`
    /// uniform in [0, 1] drawn per component (Kennedy and Eberhart); eq. 17: `X_i <- X_i + V_i`.
    /// The swarm moves synchronously (gbest of the previous iteration). Velocities start uniform
    /// in +-10% of the box and are limited to half its width; a particle leaving the box is put on
    /// the bound and that velocity component zeroed.
    fn minimize(
        &self,
        f: &dyn Objective,
        b: &Bounds,
        seed: u64,
        progress: &mut dyn FnMut(usize, f64),
    ) -> Outcome {
        let d = b.dim();
        let n = self.population.max(1);
        let width: Vec<f64> = (0..d).map(|j| b.hi[j] - b.lo[j]).collect();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut x: Vec<Vec<f64>> = (0..n)
            .map(|_| (0..d).map(|j| rng.gen_range(b.lo[j]..=b.hi[j])).collect())
            .collect();
        let mut v: Vec<Vec<f64>> = (0..n)
            .map(|_| {
                (0..d)
                    .map(|j| 0.1 * width[j] * rng.gen_range(-1.0..=1.0))
                    .collect()
            })
            .collect();
        let (mut inc, c) = Incumbent::first(f, &x);
        let mut pbest = x.clone();
        let mut pcost = c;
        let mut g = argmin(&pcost);
        for t in 0..self.iterations {
            let gbest = pbest[g].clone();
            for i in 0..n {
                for j in 0..d {
                    let (r1, r2): (f64, f64) = (rng.gen(), rng.gen());
                    let vmax = 0.5 * width[j];
                    let mut vj = self.w * v[i][j]
                        + r1 * self.c1 * (pbest[i][j] - x[i][j])
                        + r2 * self.c2 * (gbest[j] - x[i][j]);
                    vj = vj.clamp(-vmax, vmax);
                    let mut xj = x[i][j] + vj;
                    if xj < b.lo[j] || xj > b.hi[j] {
                        xj = xj.clamp(b.lo[j], b.hi[j]);
                        vj = 0.0;
                    }
                    v[i][j] = vj;
                    x[i][j] = xj;
                }
            }
            let c = inc.evaluate(f, &x);
            for i in 0..n {
                if c[i] <= pcost[i] {
                    pcost[i] = c[i];
                    pbest[i].clone_from(&x[i]);
                }
            }
            g = argmin(&pcost);
            inc.end_iteration(t, progress);
        }
        inc.outcome(self.iterations)
    }
}
