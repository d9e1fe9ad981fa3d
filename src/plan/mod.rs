//! `kincal plan`: which configurations to measure, and what accuracy to expect from them.
//!
//! 1. A pool of admissible random configurations ([`admissible`]): within the joint limits, and
//!    passing the workspace, tracker and singularity checks on the nominal model.
//! 2. The identification Jacobian of every candidate, taken from the measurement problem
//!    ([`crate::solve::Problem`]) identify would solve (points or poses, the same free
//!    parameters, the base parameters freed as identify frees them by default), its columns
//!    scaled to unit RMS over the pool; the parameters no pool measurement can identify
//!    ([`identifiability::analyse_problem`]) are dropped, as identify holds them.
//! 3. A design ([`design`]): D-optimal (greedy determinant-lemma updates, then Fedorov exchange),
//!    I-optimal (minimum mean predicted error over the pool or a region), or hybrid (half
//!    maximin-spread in joint space, half D-optimal top-up).
//! 4. The prediction: with noise `sigma` on every measured coordinate and an exact model, the
//!    identified parameters have covariance `sigma^2 (J^T J)^-1`, so the mean squared error of the
//!    identified model's tool point at held-out configurations is
//!    `sigma^2 trace(W (J^T J)^-1)`, `W` the mean of `J_k^T J_k` over the position rows of the
//!    evaluation configurations (Atkinson, Donev and Tobias 2007, eq. 10.7, the I-criterion).
//!    This is a lower bound: errors the model does not contain come on top.

pub mod admissible;
pub mod design;
pub mod file;

pub use file::{csv, read_configurations, Configurations};

use crate::error::{Error, Result};
use crate::identify::pipeline::BaseMode;
use crate::measure::{MeasureKind, Measurements};
use crate::params::ParamSet;
use crate::robot::Robot;
use crate::solve::identifiability::{self, Observability, Unidentifiable};
use admissible::Constraints;
use design::{Blocks, SearchOptions};
use nalgebra::DMatrix;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

/// How the measurement configurations are chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Criterion {
    /// Maximum determinant of the information matrix.
    D,
    /// Minimum mean predicted error over the pool or a region.
    I,
    /// Half maximin-spread configurations, half D-optimal top-up.
    Hybrid,
}

impl Criterion {
    /// The name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Criterion::D => "d",
            Criterion::I => "i",
            Criterion::Hybrid => "hybrid",
        }
    }
}

/// A validated plan configuration (internal units).
#[derive(Debug, Clone)]
pub struct Config {
    /// New configurations to plan.
    pub count: usize,
    /// The criterion.
    pub criterion: Criterion,
    /// Points or poses.
    pub measure: MeasureKind,
    /// The parameters identify would free (before the base mode is applied).
    pub params: ParamSet,
    /// How identify will treat the measurement frame.
    pub base: BaseMode,
    /// Orientation weight of pose rows, mm per rad; `None`: the robot's reach, as identify.
    pub orientation_weight: Option<f64>,
    /// Admissible configurations wanted in the pool.
    pub pool: usize,
    /// Most configurations drawn to fill the pool.
    pub max_draws: usize,
    /// The checks on each configuration.
    pub constraints: Constraints,
    /// Configurations already measured (internal units): in the design, not exchanged.
    pub augment: Vec<Vec<f64>>,
    /// Random validation configurations to add.
    pub validation: usize,
    /// Evaluation configurations of the I-criterion and the prediction; `None`: the pool.
    pub region: Option<Vec<Vec<f64>>>,
    /// Instrument noise, standard deviation per coordinate (mm).
    pub sigma: f64,
    /// Numbers of configurations to predict for besides `count`.
    pub ladder: Vec<usize>,
    /// Random designs averaged for the random-configuration prediction.
    pub random_designs: usize,
    /// Seed of every random choice.
    pub seed: u64,
}

impl Config {
    /// Defaults for `count` configurations with the parameters `params`.
    pub fn new(count: usize, params: ParamSet) -> Self {
        Config {
            count,
            criterion: DEFAULT_CRITERION,
            measure: MeasureKind::Points,
            params,
            base: BaseMode::Identify,
            orientation_weight: None,
            pool: 5000,
            max_draws: 100_000,
            constraints: Constraints::default(),
            augment: Vec::new(),
            validation: 20,
            region: None,
            sigma: 0.02,
            ladder: LADDER.to_vec(),
            random_designs: 20,
            seed: 1,
        }
    }
}

/// The default criterion, chosen by the measurements in docs/plan.md.
pub const DEFAULT_CRITERION: Criterion = Criterion::I;

/// The largest pool of candidates.
pub const MAX_POOL: usize = 100_000;

/// The numbers of configurations a plan predicts for, besides its own.
pub const LADDER: [usize; 6] = [10, 15, 20, 30, 50, 100];

/// The identification problem of a plan: column-scaled Jacobian blocks of the pool.
#[derive(Debug, Clone)]
pub struct Setup {
    /// The free parameters after the base mode, identifiable ones only.
    pub params: ParamSet,
    /// Parameters no pool configuration can identify (held at nominal by identify too).
    pub unidentifiable: Vec<Unidentifiable>,
    /// Column scales: the RMS of each column per pool measurement.
    pub scales: Vec<f64>,
    /// Rows per measurement (3 points, 6 poses).
    pub rows: usize,
    /// Orientation weight (mm per rad) of pose rows.
    pub weight: f64,
}

/// The parameters identify frees for `mode`: `Identify` adds every base parameter,
/// `Register` and `Fixed` remove them ([`BaseMode::free_parameters`], the rule identify uses).
pub fn effective_params(robot: &Robot, params: &ParamSet, mode: BaseMode) -> ParamSet {
    mode.free_parameters(robot, params).0
}

/// The Jacobian blocks of `configs` for the chain elements `elements`, divided by `scales`
/// (none: unscaled), from the measurement problem's own derivatives.
fn jacobian_blocks(
    robot: &Robot,
    kind: MeasureKind,
    elements: &[usize],
    weight: f64,
    configs: &[Vec<f64>],
    scales: Option<&[f64]>,
) -> Blocks {
    let chain = robot.chain();
    let data = Measurements::placeholder(kind, robot.dof(), configs);
    let problem = data.problem(&chain, elements.to_vec(), weight);
    let p = problem.dim();
    let rows = problem.max_rows();
    let x = vec![0.0; p];
    let parts = crate::solve::map_chunks(problem.blocks(), |range| {
        let mut out = Vec::with_capacity(range.len() * rows * p);
        problem.eval(&x, range, true, &mut |_, _, jac| out.extend_from_slice(jac));
        out
    });
    let mut data: Vec<f64> = parts.concat();
    if let Some(s) = scales {
        for (k, v) in data.iter_mut().enumerate() {
            *v /= s[k % p];
        }
    }
    Blocks { rows, dim: p, data }
}

/// The plan's identification problem on `pool`: the effective parameters, those the pool cannot
/// identify dropped, and the column scales.
pub fn setup(robot: &Robot, cfg: &Config, pool: &[Vec<f64>]) -> Result<Setup> {
    let set = effective_params(robot, &cfg.params, cfg.base);
    if set.is_empty() {
        return Err(Error::Usage("no free parameters to plan for".into()));
    }
    let weight = cfg.orientation_weight.unwrap_or_else(|| robot.reach());
    let chain = robot.chain();
    let data = Measurements::placeholder(cfg.measure, robot.dof(), pool);
    let problem = data.problem(&chain, set.elements(), weight);
    let zero = vec![0.0; set.len()];
    let analysis = identifiability::analyse_problem(
        problem.as_ref(),
        &zero,
        &set.params,
        identifiability::DEFAULT_TOLERANCE,
    );
    if analysis.identifiable.is_empty() {
        return Err(Error::BadData(
            "no configuration of the pool identifies any of the chosen parameters".into(),
        ));
    }
    let params = set.subset(&analysis.identifiable);
    let raw = jacobian_blocks(robot, cfg.measure, &params.elements(), weight, pool, None);
    let p = raw.dim;
    let mut scales = vec![0.0; p];
    for (k, v) in raw.data.iter().enumerate() {
        scales[k % p] += v * v;
    }
    let n = pool.len().max(1) as f64;
    for s in scales.iter_mut() {
        *s = (*s / n).sqrt();
        if !(*s > 0.0 && s.is_finite()) {
            *s = 1.0;
        }
    }
    Ok(Setup {
        params,
        unidentifiable: analysis.unidentifiable,
        scales,
        rows: problem.max_rows(),
        weight,
    })
}

impl Setup {
    /// The scaled Jacobian blocks of `configs`.
    pub fn blocks(&self, robot: &Robot, kind: MeasureKind, configs: &[Vec<f64>]) -> Blocks {
        jacobian_blocks(
            robot,
            kind,
            &self.params.elements(),
            self.weight,
            configs,
            Some(&self.scales),
        )
    }
}

/// A chosen design of `count` pool candidates after the fixed blocks, by `criterion`.
pub fn choose(
    criterion: Criterion,
    pool: &Blocks,
    fixed: &Blocks,
    count: usize,
    w: &DMatrix<f64>,
    joints: &[Vec<f64>],
    seed: u64,
) -> design::SearchOutcome {
    let opts = SearchOptions::default();
    match criterion {
        Criterion::D => design::d_optimal(pool, fixed, &[], count, &opts),
        Criterion::I => design::i_optimal(pool, fixed, &[], count, w, &opts),
        Criterion::Hybrid => {
            let spread = count.div_ceil(2);
            let first = stream(seed, 11).gen_range(0..pool.len().max(1));
            let start = design::maximin(joints, &[], spread, first);
            design::d_optimal(pool, fixed, &start, count - start.len(), &opts)
        }
    }
}

fn stream(seed: u64, k: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(k);
    r
}

/// Joint values scaled to their range over the pool, for distances in joint space.
pub fn scaled_joints(configs: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let dof = configs.first().map_or(0, |q| q.len());
    let (lo, hi): (Vec<f64>, Vec<f64>) = (0..dof)
        .map(|j| {
            configs
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), q| {
                    (l.min(q[j]), h.max(q[j]))
                })
        })
        .unzip();
    configs
        .iter()
        .map(|q| {
            (0..dof)
                .map(|j| {
                    let r = hi[j] - lo[j];
                    if r > 0.0 {
                        (q[j] - lo[j]) / r
                    } else {
                        0.0
                    }
                })
                .collect()
        })
        .collect()
}

/// One line of the prediction ladder.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Prediction {
    /// New configurations measured (besides any augmented ones).
    pub count: usize,
    /// Predicted noise-only held-out RMS 3D error of the identified model against the true
    /// robot, planned configurations (robot file's length unit); a lower bound.
    pub planned_rms: Option<f64>,
    /// The same for random admissible configurations (mean over random designs).
    pub random_rms: Option<f64>,
}

/// The report of a plan (JSON with `--report`).
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// Robot name.
    pub robot: String,
    /// Robot file units.
    pub units: crate::units::Units,
    /// Points or poses.
    pub measure: MeasureKind,
    /// Criterion.
    pub criterion: Criterion,
    /// Configurations planned.
    pub count: usize,
    /// Configurations already measured (--augment).
    pub augmented: usize,
    /// Random validation configurations added.
    pub validation: usize,
    /// The seed.
    pub seed: u64,
    /// Admissible configurations in the pool.
    pub pool: usize,
    /// Random configurations drawn to fill it.
    pub drawn: usize,
    /// How many drawn configurations each constraint rejected.
    pub rejected: std::collections::BTreeMap<String, usize>,
    /// The parameters planned for (identifiable from the pool).
    pub parameters: Vec<String>,
    /// Parameters no pool configuration identifies.
    pub unidentifiable: Vec<Unidentifiable>,
    /// Instrument noise per coordinate (length unit).
    pub sigma: f64,
    /// What the predictions are.
    pub prediction_basis: String,
    /// Predicted held-out RMS 3D model error of the plan (length unit), a lower bound.
    pub predicted_rms: Option<f64>,
    /// What identify's held-out RMS (measured minus model, so noise included) is predicted to be.
    pub predicted_test_rms: Option<f64>,
    /// The same prediction for random configurations.
    pub random_rms: Option<f64>,
    /// The ladder: predictions for other numbers of configurations.
    pub ladder: Vec<Prediction>,
    /// Condition number of the plan's column-scaled Jacobian.
    pub condition_number: f64,
    /// O1-O4 of that Jacobian.
    pub observability: Observability,
    /// Exchange passes and accepted swaps.
    pub exchange_passes: usize,
    /// Accepted swaps.
    pub swaps: usize,
    /// Warnings.
    pub warnings: Vec<String>,
}

/// Whether a planned row is for fitting or validation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlanSet {
    /// To fit.
    Train,
    /// To check the fitted model.
    Validation,
}

/// A plan: configurations (internal units) with their set, and the report.
#[derive(Debug, Clone)]
pub struct Plan {
    /// Planned configurations, train first.
    pub configs: Vec<Vec<f64>>,
    /// The set of each.
    pub sets: Vec<PlanSet>,
    /// The report.
    pub report: Report,
}

/// Predicted noise-only RMS (mm) of a design: `sigma sqrt(trace(W M^-1))`.
fn predicted(
    pool: &Blocks,
    fixed: &Blocks,
    chosen: &[usize],
    w: &DMatrix<f64>,
    sigma: f64,
) -> Option<f64> {
    let m = pool.information(chosen, pool.rows)
        + fixed.information(&(0..fixed.len()).collect::<Vec<_>>(), fixed.rows);
    design::predicted_variance(&m, w).map(|v| sigma * v.sqrt())
}

/// The mean predicted RMS (mm) of `draws` random designs of `count` pool candidates.
fn random_prediction(
    pool: &Blocks,
    fixed: &Blocks,
    count: usize,
    w: &DMatrix<f64>,
    sigma: f64,
    draws: usize,
    seed: u64,
) -> Option<f64> {
    let mut rng = stream(seed, 12 + count as u64);
    let mut idx: Vec<usize> = (0..pool.len()).collect();
    let mut sum = 0.0;
    let mut n = 0;
    for _ in 0..draws {
        let (pick, _) = idx.partial_shuffle(&mut rng, count.min(pool.len()));
        if let Some(v) = predicted(pool, fixed, pick, w, sigma) {
            sum += v;
            n += 1;
        }
    }
    (n * 2 > draws).then(|| sum / n as f64)
}

/// Plan the measurements of `robot` (see the module documentation).
pub fn plan(robot: &Robot, cfg: &Config) -> Result<Plan> {
    if cfg.count == 0 {
        return Err(Error::Usage(
            "--count 0: plan at least one configuration".into(),
        ));
    }
    if !(cfg.sigma > 0.0 && cfg.sigma.is_finite()) {
        return Err(Error::Usage(format!(
            "--sigma must be a positive length, found {}",
            cfg.sigma
        )));
    }
    let needed = cfg.count + cfg.validation;
    if needed > cfg.pool {
        return Err(Error::Usage(format!(
            "--count {} plus --validation {} is more than the pool of {} candidates to choose from: raise --pool (at least ten times the count is useful)",
            cfg.count, cfg.validation, cfg.pool
        )));
    }
    if cfg.pool > MAX_POOL {
        return Err(Error::Usage(format!(
            "--pool {} is more than {MAX_POOL} candidates: a larger pool costs memory and time and barely changes the design",
            cfg.pool
        )));
    }
    let mut cfg_rng = crate::simulate::rng(cfg.seed, crate::simulate::Stream::Configurations);
    let pool = admissible::pool(
        robot,
        &cfg.constraints,
        cfg.pool,
        cfg.max_draws.max(cfg.pool),
        &mut cfg_rng,
    );
    if pool.configs.len() < needed.max(2) {
        return Err(pool.too_small(needed.max(2)));
    }
    let mut warnings = Vec::new();
    if pool.configs.len() < cfg.pool {
        warnings.push(format!(
            "the pool has only {} admissible configurations of {} drawn (asked for {}): the constraints leave little room",
            pool.configs.len(),
            pool.drawn,
            cfg.pool
        ));
    }
    let st = setup(robot, cfg, &pool.configs)?;
    let u = robot.units;
    let p = st.params.len();
    let total = cfg.count + cfg.augment.len();
    if total * st.rows < p {
        return Err(Error::Usage(format!(
            "--count {}{} gives {} equations for {p} identifiable parameters; plan at least {} configurations",
            cfg.count,
            if cfg.augment.is_empty() {
                String::new()
            } else {
                format!(" with {} augmented", cfg.augment.len())
            },
            total * st.rows,
            p.div_ceil(st.rows).saturating_sub(cfg.augment.len()).max(1)
        )));
    }
    let blocks = st.blocks(robot, cfg.measure, &pool.configs);
    let fixed = st.blocks(robot, cfg.measure, &cfg.augment);
    let eval = match &cfg.region {
        Some(r) => st.blocks(robot, cfg.measure, r),
        None => blocks.clone(),
    };
    let w = design::evaluation_matrix(&eval, 3);
    let joints = scaled_joints(&pool.configs);
    let out = choose(
        cfg.criterion,
        &blocks,
        &fixed,
        cfg.count,
        &w,
        &joints,
        cfg.seed,
    );
    let sigma = cfg.sigma;
    let planned = predicted(&blocks, &fixed, &out.chosen, &w, sigma);
    let random = random_prediction(
        &blocks,
        &fixed,
        cfg.count,
        &w,
        sigma,
        cfg.random_designs,
        cfg.seed,
    );
    let mut counts: Vec<usize> = cfg
        .ladder
        .iter()
        .copied()
        .chain([cfg.count])
        .filter(|&n| {
            (n + cfg.augment.len()) * st.rows >= p && n + cfg.validation <= pool.configs.len()
        })
        .collect();
    counts.sort_unstable();
    counts.dedup();
    let ladder = counts
        .iter()
        .map(|&n| {
            let planned_rms = if n == cfg.count {
                planned
            } else {
                let o = choose(cfg.criterion, &blocks, &fixed, n, &w, &joints, cfg.seed);
                predicted(&blocks, &fixed, &o.chosen, &w, sigma)
            };
            Prediction {
                count: n,
                planned_rms: planned_rms.map(|v| u.len_out(v)),
                random_rms: random_prediction(
                    &blocks,
                    &fixed,
                    n,
                    &w,
                    sigma,
                    cfg.random_designs,
                    cfg.seed,
                )
                .map(|v| u.len_out(v)),
            }
        })
        .collect();
    // Diagnostics of the plan's Jacobian (augmented rows included), as identify reports them.
    let mut rows: Vec<f64> = Vec::new();
    for &c in &out.chosen {
        rows.extend_from_slice(blocks.block(c));
    }
    rows.extend_from_slice(&fixed.data);
    let m = rows.len() / p;
    let jac = DMatrix::from_row_slice(m, p, &rows);
    let groups: Vec<_> = st.params.params.iter().map(|q| q.group).collect();
    let analysis = identifiability::analyse(
        &jac,
        &st.params.names(),
        &identifiability::priority(&groups),
        total,
        identifiability::DEFAULT_TOLERANCE,
    );
    if !analysis.unidentifiable.is_empty() {
        warnings.push(format!(
            "the planned configurations do not identify {}: plan more configurations",
            analysis
                .unidentifiable
                .iter()
                .map(|x| x.name.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }
    // Validation: random pool configurations outside the design.
    let mut rest: Vec<usize> = {
        let mut used = vec![false; pool.configs.len()];
        for &c in &out.chosen {
            used[c] = true;
        }
        (0..pool.configs.len()).filter(|&i| !used[i]).collect()
    };
    let mut vrng = stream(cfg.seed, 13);
    let take = cfg.validation.min(rest.len());
    let (val, _) = rest.partial_shuffle(&mut vrng, take);
    let val = val.to_vec();
    let mut configs: Vec<Vec<f64>> = out
        .chosen
        .iter()
        .map(|&c| pool.configs[c].clone())
        .collect();
    let mut sets = vec![PlanSet::Train; configs.len()];
    for &c in &val {
        configs.push(pool.configs[c].clone());
        sets.push(PlanSet::Validation);
    }
    let report = Report {
        robot: robot.name.clone(),
        units: u,
        measure: cfg.measure,
        criterion: cfg.criterion,
        count: cfg.count,
        augmented: cfg.augment.len(),
        validation: val.len(),
        seed: cfg.seed,
        pool: pool.configs.len(),
        drawn: pool.drawn,
        rejected: admissible::NAMES
            .iter()
            .zip(pool.rejected)
            .filter(|(_, n)| *n > 0)
            .map(|(k, n)| (k.to_string(), n))
            .collect(),
        parameters: st.params.names(),
        unidentifiable: st.unidentifiable.clone(),
        sigma: u.len_out(sigma),
        prediction_basis: format!(
            "noise only (sigma {} {} per coordinate, exact model): held-out RMS 3D error of the identified model against the true robot over {}; a lower bound, since errors the model does not contain add to it",
            crate::io::fmt_num(u.len_out(sigma)),
            u.length.name(),
            if cfg.region.is_some() {
                "the --region"
            } else {
                "the admissible pool"
            }
        ),
        predicted_rms: planned.map(|v| u.len_out(v)),
        predicted_test_rms: planned.map(|v| u.len_out((v * v + 3.0 * sigma * sigma).sqrt())),
        random_rms: random.map(|v| u.len_out(v)),
        ladder,
        condition_number: analysis.condition_number,
        observability: analysis.observability,
        exchange_passes: out.passes,
        swaps: out.swaps,
        warnings,
    };
    Ok(Plan {
        configs,
        sets,
        report,
    })
}

/// A few lines for a technician (standard error).
pub fn summary(r: &Report) -> String {
    let lu = r.units.length.name();
    let num = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{x:.4}"));
    let mut s = format!(
        "plan {}: {} {} by criterion {}{}{}, from {} admissible configurations ({} drawn)\n",
        r.robot,
        r.count,
        r.measure.value(),
        r.criterion.name(),
        if r.augmented > 0 {
            format!(" topping up {} measured", r.augmented)
        } else {
            String::new()
        },
        if r.validation > 0 {
            format!(", plus {} random for validation", r.validation)
        } else {
            String::new()
        },
        r.pool,
        r.drawn
    );
    if !r.rejected.is_empty() {
        s.push_str(&format!(
            "rejected: {}\n",
            r.rejected
                .iter()
                .map(|(k, n)| format!("{k} {n}"))
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }
    s.push_str(&format!(
        "{} parameters, condition number {:.4e}, O1 {:.4e} O2 {:.4e} O3 {:.4e} O4 {:.4e}\n",
        r.parameters.len(),
        r.condition_number,
        r.observability.o1,
        r.observability.o2,
        r.observability.o3,
        r.observability.o4
    ));
    if !r.unidentifiable.is_empty() {
        s.push_str(&format!(
            "not identifiable from any configuration, held at nominal: {}\n",
            r.unidentifiable
                .iter()
                .map(|x| x.name.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }
    s.push_str(&format!(
        "predicted held-out RMS 3D error ({lu}), a lower bound: {}\n",
        r.prediction_basis
    ));
    s.push_str(&format!(
        "  this plan {}  (identify's test RMS, noise included: {}); random configurations {}\n",
        num(r.predicted_rms),
        num(r.predicted_test_rms),
        num(r.random_rms)
    ));
    s.push_str("  count   planned    random\n");
    for l in &r.ladder {
        s.push_str(&format!(
            "  {:>5}  {:>8}  {:>8}\n",
            l.count,
            num(l.planned_rms),
            num(l.random_rms)
        ));
    }
    for w in &r.warnings {
        s.push_str(&format!("warning: {w}\n"));
    }
    s
}
