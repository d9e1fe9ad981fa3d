//! The library-level "identify a robot from a log" pipeline behind `kincal identify`.
//!
//! 1. Split the measurements into training and held-out sets (the log's `set` column, else a
//!    seeded random fraction, else all for training).
//! 2. Check the data: finite, enough equations, spread over the workspace, in the robot's units.
//! 3. Place the measurement frame: with [`BaseMode::Identify`] (default) and
//!    [`BaseMode::Register`] the nominal tool points are registered onto the measured ones by the
//!    least-squares rigid transform (Khanesar et al. eq. 8, [`crate::kinematics::register::rigid`]);
//!    `Identify` then frees the six base parameters with the kinematic errors, `Register` holds
//!    them there (Khanesar's procedure). [`BaseMode::Fixed`] keeps the robot file's base: the
//!    measurements are in the robot's base frame, as for the controller's reported TCP in Motta et
//!    al.'s control-unit model identification.
//! 4. Find the parameters the data cannot identify, before solving
//!    ([`crate::solve::identifiability::analyse_problem`]), and hold them at their start values.
//! 5. Solve ([`crate::solve::solver::solve`]), then compute standard deviations from the residual
//!    variance and `(J^T J)^-1`, the condition number and O1-O4 of the column-scaled Jacobian at
//!    the answer, and the strongly correlated pairs.

use super::report::{
    CalibrationRecord, Comparison, Convergence, Correlation, Fit, ParameterEstimate, Report,
    SplitRecord, Status, TestFit,
};
use crate::error::{Error, Location, Result};
use crate::kinematics::{register, Chain, Compiled, Frame};
use crate::measure::logs::{LogMeta, Split};
use crate::measure::{MeasureKind, Measurements};
use crate::model::{ErrorModel, Kinematics, ModelProblem};
use crate::params::ParamSet;
use crate::robot::{ParamGroup, Robot};
use crate::solve::identifiability::{self, Observability, Unidentifiable};
use crate::solve::lm::{column_scales, inverse_normal};
use crate::solve::robust::{self, OutlierReport, RobustFit, RobustOptions};
use crate::solve::solver::{Solution, SolverKind, SolverOptions, Stop};
use crate::solve::{map_chunks, Problem};
use crate::units::Quantity;
use nalgebra::{DMatrix, Vector3};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use serde::Serialize;

/// How the measurement (world) frame is handled.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum BaseMode {
    /// Unknown: registered, then identified with the kinematic errors (default).
    #[default]
    Identify,
    /// Unknown: registered to the nominal model once and held there (Khanesar et al.).
    Register,
    /// Known: the robot file's base (measurements in the robot base frame, e.g. the controller's
    /// reported TCP).
    Fixed,
}

impl BaseMode {
    /// The parameters identify frees from `params` in this mode, and the note of what changed:
    /// `Identify` adds every base parameter (the measurement frame is unknown), `Register` and
    /// `Fixed` remove them (the frame is the registration's or the file's). The one rule of the
    /// base-frame set-up, for identify and for `kincal plan`.
    pub fn free_parameters(self, robot: &Robot, params: &ParamSet) -> (ParamSet, Option<String>) {
        let (_, all_params) = robot.compile();
        let mut set = params.clone();
        let mut note = None;
        match self {
            BaseMode::Identify => {
                let missing: Vec<String> = all_params
                    .iter()
                    .filter(|p| p.group == ParamGroup::Base && set.position(&p.name).is_none())
                    .map(|p| p.name.clone())
                    .collect();
                if !missing.is_empty() {
                    note = Some(format!(
                        "{} added to the free parameters: the measurement frame is unknown (give --base fixed if the measurements are in the robot's base frame, or --base register to hold it at the registration)",
                        missing.join(", ")
                    ));
                    let names: Vec<String> = set.names();
                    let terms = set
                        .params
                        .iter()
                        .filter(|p| matches!(p.group, ParamGroup::Term(_)))
                        .cloned();
                    set = ParamSet {
                        params: all_params
                            .iter()
                            .filter(|p| names.contains(&p.name) || missing.contains(&p.name))
                            .cloned()
                            .chain(terms)
                            .collect(),
                    };
                }
            }
            BaseMode::Register | BaseMode::Fixed => {
                if set.has_base() {
                    note = Some(format!(
                        "base parameters held {}: --base {} (give --base identify to identify them)",
                        if self == BaseMode::Fixed {
                            "at the robot file's base"
                        } else {
                            "at the registration"
                        },
                        if self == BaseMode::Fixed {
                            "fixed"
                        } else {
                            "register"
                        }
                    ));
                    set.params.retain(|p| p.group != ParamGroup::Base);
                }
            }
        }
        (set, note)
    }
}

/// A validated identification configuration.
#[derive(Debug, Clone)]
pub struct Config {
    /// The solver.
    pub solver: SolverKind,
    /// Its settings.
    pub options: SolverOptions,
    /// The measurement frame.
    pub base: BaseMode,
    /// Orientation weight for pose logs in mm per rad; `None`: the robot's reach.
    pub orientation_weight: Option<f64>,
    /// Fraction of the measurements used for training when the log has no `set` column.
    pub train: Option<f64>,
    /// Seed of the random split.
    pub seed: u64,
    /// Identifiability tolerance ([`identifiability::DEFAULT_TOLERANCE`]).
    pub tolerance: f64,
    /// Correlation above which a pair of estimates is warned about.
    pub correlation_threshold: f64,
    /// A fuller parameter set to compare the chosen one with, on the same data.
    pub compare_with: Option<ParamSet>,
    /// The loss, its scale and whether to refit without outliers ([`crate::solve::robust`]).
    pub robust: RobustOptions,
    /// Folds of the cross-validated held-out error on the training measurements
    /// ([`super::cv`]); `None`: no cross-validation.
    pub cv: Option<usize>,
    /// Non-geometric terms to fit with the chain ([`crate::model`]), at their start coefficients;
    /// their coefficients in the parameter set are [`ParamGroup::Term`] parameters.
    pub model: Option<crate::model::ErrorModel>,
    /// Ridge strength on the joint-angle map coefficients
    /// ([`crate::model::DEFAULT_RIDGE_MAPS`]).
    pub ridge_maps: f64,
    /// Climb the model ladder ([`super::ladder`], `--model auto`) with `cv` folds (default 5).
    pub auto_model: bool,
    /// Told about each rung of the ladder as it starts.
    pub progress: Option<super::ladder::ProgressFn>,
    /// Most model updates of Zhong and Lewis's plane models (touches with `--solver linear`;
    /// their ridge is the linear step's, `options.linear.ridge`).
    pub plane_updates: usize,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            solver: SolverKind::Lm,
            options: SolverOptions::default(),
            base: BaseMode::Identify,
            orientation_weight: None,
            train: None,
            seed: 0,
            tolerance: identifiability::DEFAULT_TOLERANCE,
            correlation_threshold: 0.95,
            compare_with: None,
            robust: RobustOptions::default(),
            cv: None,
            model: None,
            ridge_maps: crate::model::DEFAULT_RIDGE_MAPS,
            auto_model: false,
            progress: None,
            plane_updates: crate::measure::planes::linear::PlanesLinearOptions::default()
                .max_iterations,
        }
    }
}

/// The result of [`identify`].
#[derive(Debug, Clone)]
pub struct Identified {
    /// The report (SPEC.md shape).
    pub report: Report,
    /// The calibrated robot: nominal plus identified errors, in the file's units.
    pub calibrated: Robot,
    /// The calibrated chain (internal units).
    pub chain: Chain,
    /// The fitted non-geometric terms, when the configuration had any.
    pub model: Option<crate::model::ErrorModel>,
    /// A short human summary (several lines).
    pub summary: String,
}

impl Identified {
    /// Whether the solver converged.
    pub fn converged(&self) -> bool {
        self.report.converged
    }
}

/// Model tool points of every measurement.
fn model_points(chain: &Chain, data: &Measurements) -> Vec<Vector3<f64>> {
    map_chunks(data.len(), |r| {
        let mut c = Compiled::new(chain, &[]);
        let mut p = Vec::with_capacity(r.len());
        c.fk_each(r.map(|i| data.joints(i)), |f| p.push(f.p));
        p
    })
    .into_iter()
    .flatten()
    .collect()
}

/// Sums of squared position (mm^2) and orientation (rad^2) errors of a chain on `data`.
fn error_sums(chain: &Chain, data: &Measurements) -> (f64, f64) {
    error_sums_of(&Kinematics::geometric(chain.clone()), data)
}

/// [`error_sums`] of a chain with its error model.
fn error_sums_of(kin: &Kinematics, data: &Measurements) -> (f64, f64) {
    map_chunks(data.len(), |r| {
        let (mut sp, mut sr) = (0.0, 0.0);
        // The chain alone compiled once per chunk (the same numbers as `kin.fk`).
        // Four rows a walk ([`Compiled::fk_each`]), summed in row order as before.
        if kin.model.is_none() {
            let mut i = r.start;
            Compiled::new(&kin.chain, &[]).fk_each(r.map(|k| data.joints(k)), |f| {
                let (p, r) = data.squared_errors(i, &f);
                sp += p;
                sr += r;
                i += 1;
            });
        } else {
            for i in r {
                let f = kin.fk_with(data.joints(i), data.payload(i));
                let (p, r) = data.squared_errors(i, &f);
                sp += p;
                sr += r;
            }
        }
        (sp, sr)
    })
    .into_iter()
    .fold((0.0, 0.0), |a, b| (a.0 + b.0, a.1 + b.1))
}

/// RMS position (mm) and orientation (rad, pose logs) error of a chain on some measurements.
pub fn rms_errors(chain: &Chain, data: &Measurements) -> (f64, Option<f64>) {
    rms_errors_of(&Kinematics::geometric(chain.clone()), data)
}

/// [`rms_errors`] of a chain with its error model ([`crate::model::record::kinematics`] of a
/// calibrated robot file).
pub fn rms_errors_of(kin: &Kinematics, data: &Measurements) -> (f64, Option<f64>) {
    let (sp, sr) = error_sums_of(kin, data);
    let n = data.len().max(1) as f64;
    (
        (sp / n).sqrt(),
        data.has_orientation().then(|| (sr / n).sqrt()),
    )
}

/// The training and held-out row indices.
pub fn split(
    n: usize,
    meta: &LogMeta,
    cfg: &Config,
    warnings: &mut Vec<String>,
) -> Result<(Vec<usize>, Vec<usize>)> {
    if let Some(sets) = &meta.sets {
        if cfg.train.is_some() {
            warnings.push(format!(
                "--train is ignored: {} has a 'set' column, which decides the split",
                meta.source
            ));
        }
        let train: Vec<usize> = (0..n).filter(|&i| sets[i] == Split::Train).collect();
        let test: Vec<usize> = (0..n).filter(|&i| sets[i] == Split::Test).collect();
        if train.is_empty() {
            return Err(Error::input(
                Location::file(&meta.source),
                "the 'set' column marks no row as 'train'; mark the rows to fit as 'train'",
            ));
        }
        return Ok((train, test));
    }
    match cfg.train {
        None => Ok(((0..n).collect(), Vec::new())),
        Some(f) => {
            if !(f > 0.0 && f <= 1.0) {
                return Err(Error::Usage(format!(
                    "--train must be a fraction in (0, 1], found {f}"
                )));
            }
            let mut idx: Vec<usize> = (0..n).collect();
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(cfg.seed);
            idx.shuffle(&mut rng);
            let k = ((n as f64 * f).round() as usize).clamp(1, n);
            let mut train = idx[..k].to_vec();
            let mut test = idx[k..].to_vec();
            train.sort_unstable();
            test.sort_unstable();
            Ok((train, test))
        }
    }
}

/// Checks on the data that do not need a model.
fn check_data(data: &Measurements, meta: &LogMeta, rows: &[usize], robot: &Robot) -> Result<()> {
    for (k, _) in rows.iter().enumerate() {
        let ok = data.joints(k).iter().all(|v| v.is_finite())
            && data.position(k).iter().all(|v| v.is_finite());
        if !ok {
            return Err(Error::input(
                meta.at(rows[k]),
                "a joint or measured value is not a finite number",
            ));
        }
    }
    // Spread of the configurations: every joint within 1 degree (1 mm) over all rows.
    let kinds = robot.joint_quantities();
    let spread_ok = (0..robot.dof()).any(|j| {
        let (lo, hi) = (0..data.len()).fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), i| {
            let v = data.joints(i)[j];
            (lo.min(v), hi.max(v))
        });
        let tol = match kinds[j] {
            Quantity::Angle => 1f64.to_radians(),
            Quantity::Length => 1.0,
        };
        hi - lo > tol
    });
    if !spread_ok && data.len() > 1 {
        return Err(Error::input(
            Location::file(&meta.source),
            format!(
                "all {} training configurations are nearly the same (no joint varies by more than 1 {}); measure the robot in configurations spread over its workspace",
                data.len(),
                robot.units.angle.name()
            ),
        ));
    }
    Ok(())
}

/// The chain with its base set so that the nominal tool points fall on the measured ones.
/// Also checks the scale and reachability of the measurements.
pub(crate) fn place_base(
    robot: &Robot,
    data: &Measurements,
    meta: &LogMeta,
    rows: &[usize],
    mode: BaseMode,
) -> Result<(Robot, f64)> {
    let chain = robot.chain();
    let n = data.len();
    let mut model = model_points(&chain, data);
    // The measured points as held (no copy of a million of them).
    let meas = data.positions();
    let u = robot.units;
    let lu = u.length.name();
    // Scale: spread of the measured points against the spread of the model's.
    crate::measure::plausibility::check_scale(&model, meas, u, &meta.source)?;
    let (placed, t) = match mode {
        BaseMode::Fixed => (robot.clone(), Frame::identity()),
        BaseMode::Identify | BaseMode::Register => {
            let t = register::rigid(&model, meas).ok_or_else(|| {
                Error::input(
                    Location::file(&meta.source),
                    "the measured points are (nearly) collinear, so the measurement frame cannot be registered; measure points spread in three dimensions, or give --base fixed if the measurements are in the robot's base frame",
                )
            })?;
            let mut r = robot.clone();
            r.set_base_frame(&t.compose(&robot.base_frame()));
            (r, t)
        }
    };
    // The placed model's points: the registration applied to the nominal ones.
    for m in model.iter_mut() {
        *m = t.transform_point(m);
    }
    // Reachability: the worst measurement against the placed nominal model.
    let reach = robot.reach();
    let (worst, dist) = (0..n)
        .map(|i| (i, (model[i] - meas[i]).norm()))
        .fold((0, 0.0), |a, b| if b.1 > a.1 { b } else { a });
    if dist > 0.25 * reach {
        let how = if mode == BaseMode::Fixed {
            "from the robot's nominal tool point (the base is fixed)"
        } else {
            "from the nominal tool point after registering the measurement frame"
        };
        return Err(Error::input(
            meta.at(rows[worst]),
            format!(
                "this measurement is {:.4} {lu} {how}, more than a quarter of the robot's reach ({:.4} {lu}): no small parameter error explains it; check this row's joints and units{}",
                u.len_out(dist),
                u.len_out(reach),
                if mode == BaseMode::Fixed {
                    ", or drop --base fixed if the measurements are not in the robot's base frame"
                } else {
                    ""
                }
            ),
        ));
    }
    let ssr: f64 = (0..n).map(|i| (model[i] - meas[i]).norm_squared()).sum();
    Ok((placed, ssr))
}

/// The fit of one parameter set from a placed start robot.
pub(crate) struct FitResult {
    pub(crate) solution: Solution,
    /// Identified parameters (subset of the set).
    pub(crate) identified: ParamSet,
    pub(crate) unidentifiable: Vec<Unidentifiable>,
    pub(crate) chain: Chain,
    /// The fitted terms.
    pub(crate) model: Option<ErrorModel>,
    /// What a derivative-free search did.
    pub(crate) search: Option<crate::solve::metaheuristic::SearchRecord>,
    /// How the solver converged, in its own words.
    pub(crate) convergence: Convergence,
    /// Residual norm of every training measurement (mm) at the start and at the answer.
    pub(crate) norms_start: Vec<f64>,
    pub(crate) norms: Vec<f64>,
    /// The outliers ([`robust::find_outliers`]).
    pub(crate) outliers: Vec<robust::Outlier>,
    /// What a robust fit did.
    pub(crate) robust: Option<RobustFit>,
}

impl FitResult {
    /// The fitted chain with its terms.
    fn kinematics(&self) -> Kinematics {
        Kinematics {
            chain: self.chain.clone(),
            model: self.model.clone(),
        }
    }
}

/// The problem of `set` on `train`: the chain alone, or with the error model's terms and, when
/// `ridge` > 0, its prior rows on the map coefficients.
fn problem_of<'a>(
    train: &'a Measurements,
    chain: &'a Chain,
    model: Option<&'a ErrorModel>,
    set: &ParamSet,
    weight: f64,
    ridge: f64,
) -> Box<dyn Problem + 'a> {
    match model {
        Some(m) => Box::new(ModelProblem::new(chain, m, set, train, weight, ridge)),
        None => train.problem(chain, set.elements(), weight),
    }
}

/// Fit the parameters `set` on `train` from the placed robot `start`: the parameters the data
/// cannot identify are found first and held, then the configured solver runs.
pub(crate) fn fit(
    start: &Robot,
    set: &ParamSet,
    train: &Measurements,
    weight: f64,
    cfg: &Config,
    source: &str,
) -> Result<FitResult> {
    let chain0 = start.chain();
    let rows = train.len() * train.rows_per_measurement();
    if rows < set.len() {
        return Err(Error::input(
            Location::file(source),
            format!(
                "{} training measurements give {rows} equations for {} free parameters; measure at least {} configurations, or free fewer parameters with --params",
                train.len(),
                set.len(),
                set.len().div_ceil(train.rows_per_measurement())
            ),
        ));
    }
    let model = cfg.model.as_ref();
    if model.is_some() && !cfg.solver.fits_terms() {
        return Err(Error::Usage(format!(
            "--solver {} searches the geometric parameters only; fit a model with terms (--model) with lm or linear",
            cfg.solver.name()
        )));
    }
    let ridge = crate::model::ridge_weight(cfg.ridge_maps, start.reach());
    let all = problem_of(train, &chain0, model, set, weight, 0.0);
    let zero = vec![0.0; set.len()];
    let analysis = identifiability::rank_problem(all.as_ref(), &zero, &set.params, cfg.tolerance);
    if analysis.identifiable.is_empty() {
        return Err(Error::input(
            Location::file(source),
            "the measurements identify none of the chosen parameters; measure configurations spread over the workspace",
        ));
    }
    let identified = set.subset(&analysis.identifiable);
    let problem = problem_of(train, &chain0, model, &identified, weight, ridge);
    let x0 = vec![0.0; identified.len()];
    let solver = super::search::solver_for(
        cfg.solver,
        &chain0,
        &identified,
        train,
        &cfg.options,
        start.units,
    );
    let (solution, robust_fit) =
        robust::solve_with(problem.as_ref(), &x0, train.len(), &cfg.robust, &|p, x| {
            solver.solve(p, x)
        })?;
    let convergence = solver.convergence(&solution);
    let search = solution.search.clone();
    drop(solver);
    let (chain, model) = match model {
        Some(m) => {
            let p = ModelProblem::new(&chain0, m, &identified, train, weight, 0.0);
            let (chain, coef) = p.at(&solution.x);
            (chain, Some(ErrorModel { coef, ..m.clone() }))
        }
        None => (chain0.perturbed(&identified.elements(), &solution.x), None),
    };
    let norms_start = robust::block_norms(problem.as_ref(), &x0, train.len());
    // A plain least-squares LM answer's normal equations are at its x and kept the residual
    // norms of the same evaluation (the same bytes): no second pass over the data.
    let norms = match &solution.normal.norms {
        Some(v)
            if cfg.solver == SolverKind::Lm
                && robust_fit.is_none()
                && model.is_none()
                && v.len() >= train.len() =>
        {
            v[..train.len()].to_vec()
        }
        _ => robust::block_norms(problem.as_ref(), &solution.x, train.len()),
    };
    let outliers = robust::find_outliers(
        problem.as_ref(),
        &solution.x,
        train.len(),
        &norms,
        cfg.robust.loss,
    );
    Ok(FitResult {
        outliers,
        convergence,
        solution,
        identified,
        unidentifiable: analysis.unidentifiable,
        chain,
        model,
        search,
        norms_start,
        norms,
        robust: robust_fit,
    })
}

/// Singular-value diagnostics of the column-scaled `J^T J`: condition number and O1-O4 (see
/// [`identifiability`] for the definitions), `m` measurements.
pub fn diagnostics(n: &crate::solve::Normal, m: usize) -> (f64, Observability) {
    let d = column_scales(n);
    let k = d.len();
    let a = DMatrix::from_fn(k, k, |i, j| n.jtj[(i, j)] / (d[i] * d[j]));
    let mut sv: Vec<f64> = a
        .symmetric_eigenvalues()
        .iter()
        .map(|e| e.max(0.0).sqrt())
        .collect();
    sv.sort_by(|x, y| y.total_cmp(x));
    identifiability::observability(&sv, m)
}

/// The measurements of one identification, their kind a value: a point or pose log, or probe
/// touches on planes.
#[derive(Debug, Clone, Copy)]
pub enum Input<'a> {
    /// A point or pose log (one or several campaigns).
    Log {
        /// Its measurements.
        data: &'a Measurements,
        /// Its rows.
        meta: &'a LogMeta,
    },
    /// A touch log and its plane file.
    Touches {
        /// The planes.
        planes: &'a crate::measure::planes::Planes,
        /// The touches.
        touches: &'a crate::measure::planes::Touches,
    },
}

impl Input<'_> {
    /// What was measured.
    pub fn kind(&self) -> MeasureKind {
        match self {
            Input::Log { data, .. } => data.kind(),
            Input::Touches { .. } => MeasureKind::Planes,
        }
    }
}

/// Identify `robot`'s parameters `params` from any measurements: the one entry of `kincal
/// identify`. A log with several campaigns first has each campaign's measurement frame fitted
/// ([`super::campaigns::identify`]); every kind then runs the one `flow`.
pub fn run(robot: &Robot, params: &ParamSet, input: Input, cfg: &Config) -> Result<Identified> {
    match input {
        Input::Log { data, meta } => super::campaigns::identify(robot, params, data, meta, cfg),
        Input::Touches { planes, touches } => flow(
            robot,
            params,
            &super::touches::TouchInput { planes, touches },
            cfg,
        ),
    }
}

/// Identify `robot`'s parameters `params` from `data` (rows described by `meta`): the `flow`
/// of a point or pose log.
pub fn identify(
    robot: &Robot,
    params: &ParamSet,
    data: &Measurements,
    meta: &LogMeta,
    cfg: &Config,
) -> Result<Identified> {
    flow(robot, params, &LogInput { data, meta }, cfg)
}

/// The one identify flow, whatever was measured: read (the `input`, with the warnings of its
/// reading) -> split -> check -> frame strategy -> identifiability -> solver -> statistics ->
/// report. The split, the report and its ending ([`finish`]: judgement, summary, the
/// `[calibration]` record, the `--drop-outliers` refit through this same flow) are shared; the
/// kind's steps are the methods of its [`Front`].
pub(crate) fn flow<F: Front>(
    robot: &Robot,
    params: &ParamSet,
    input: &F,
    cfg: &Config,
) -> Result<Identified> {
    let meta = input.meta();
    let mut warnings = input.read_warnings();
    let (train, test) = split(input.rows(), meta, cfg, &mut warnings)?;
    let rows = input.take(&train, &test);
    input.check(&rows, robot, &train, &test)?;
    let placed = input.frame(&rows, robot, params, cfg, &train, &mut warnings)?;
    let from = Provenance {
        source: &meta.source,
        planes: input.planes_source(),
        split: SplitRecord {
            log_rows: input.rows(),
            set_column: meta.sets.is_some(),
            train: cfg.train,
            seed: cfg.seed,
        },
        train: &train,
        test: &test,
    };
    // Identifiability, solver and statistics; the fit goes to the shared back half.
    input.fit(
        &rows,
        placed,
        robot,
        params,
        cfg,
        &train,
        warnings,
        &mut |fitted, outliers, cfg| {
            finish(robot, fitted, &cfg.robust, &from, outliers, |keep, sets| {
                let again = Config {
                    train: None,
                    robust: RobustOptions {
                        drop_outliers: false,
                        ..cfg.robust
                    },
                    ..cfg.clone()
                };
                input.refit(robot, params, keep, sets, &again)
            })
        },
    )
}

/// Where a measurement kind's fit goes: the shared back half of [`flow`], given the fit, the
/// outliers found (block indices into the training rows) and the configuration a refit without
/// them starts from.
pub(crate) type Back<'b> =
    &'b mut dyn FnMut(Fitted, &[robust::Outlier], &Config) -> Result<Identified>;

/// One measurement kind's steps of the [`flow`]: a point or pose log ([`LogInput`]), probe touches
/// ([`super::touches::TouchInput`]). A new kind that is not a tool-frame quantity implements it.
pub(crate) trait Front {
    /// The training and the held-out measurements, after the split.
    type Rows<'s>
    where
        Self: 's;
    /// What the frame strategy placed: the start robot, the free parameters and the frame's
    /// unknowns.
    type Placed;
    /// Rows in the log.
    fn rows(&self) -> usize;
    /// Where they came from.
    fn meta(&self) -> &LogMeta;
    /// The plane file of a touch log.
    fn planes_source(&self) -> Option<&str> {
        None
    }
    /// Warnings of the reading (before the split's).
    fn read_warnings(&self) -> Vec<String> {
        Vec::new()
    }
    /// The training rows `train` and the held-out rows `test`.
    fn take<'s>(&'s self, train: &[usize], test: &[usize]) -> Self::Rows<'s>;
    /// Check the data before any model is fitted.
    fn check(
        &self,
        rows: &Self::Rows<'_>,
        robot: &Robot,
        train: &[usize],
        test: &[usize],
    ) -> Result<()>;
    /// The frame strategy: place the measurement frame and choose the free parameters.
    fn frame(
        &self,
        rows: &Self::Rows<'_>,
        robot: &Robot,
        params: &ParamSet,
        cfg: &Config,
        train: &[usize],
        warnings: &mut Vec<String>,
    ) -> Result<Self::Placed>;
    /// Identifiability, the solver and the statistics; the fit goes to `back`.
    #[allow(clippy::too_many_arguments)]
    fn fit(
        &self,
        rows: &Self::Rows<'_>,
        placed: Self::Placed,
        robot: &Robot,
        params: &ParamSet,
        cfg: &Config,
        train: &[usize],
        warnings: Vec<String>,
        back: Back<'_>,
    ) -> Result<Identified>;
    /// The same identification ([`flow`]) on the rows `keep` labelled `sets` (the refit without
    /// outliers).
    fn refit(
        &self,
        robot: &Robot,
        params: &ParamSet,
        keep: &[usize],
        sets: Vec<Split>,
        cfg: &Config,
    ) -> Result<Identified>;
}

/// A point or pose log as a [`Front`] of the [`flow`].
pub(crate) struct LogInput<'a> {
    /// Its measurements.
    pub(crate) data: &'a Measurements,
    /// Its rows.
    pub(crate) meta: &'a LogMeta,
}

/// A log's training rows (the log itself when every row trains) and held-out rows.
pub(crate) struct LogRows<'s> {
    train: std::borrow::Cow<'s, Measurements>,
    test: Option<Measurements>,
}

/// A log's placed frame: the start robot with its base placed, the start's sum of squared
/// position errors, and the free parameters of the base mode.
pub(crate) struct LogFrame {
    start: Robot,
    sp_start: f64,
    set: ParamSet,
}

impl Front for LogInput<'_> {
    type Rows<'s>
        = LogRows<'s>
    where
        Self: 's;
    type Placed = LogFrame;
    fn rows(&self) -> usize {
        self.data.len()
    }
    fn meta(&self) -> &LogMeta {
        self.meta
    }
    fn take<'s>(&'s self, train: &[usize], test: &[usize]) -> LogRows<'s> {
        let data = self.data;
        LogRows {
            train: if train.len() == data.len() {
                std::borrow::Cow::Borrowed(data)
            } else {
                std::borrow::Cow::Owned(data.subset(train))
            },
            test: (!test.is_empty()).then(|| data.subset(test)),
        }
    }
    fn check(
        &self,
        rows: &LogRows<'_>,
        robot: &Robot,
        train: &[usize],
        test: &[usize],
    ) -> Result<()> {
        let meta = self.meta;
        check_data(&rows.train, meta, train, robot)?;
        if let Some(t) = &rows.test {
            for (k, &i) in test.iter().enumerate() {
                if !(t.joints(k).iter().all(|v| v.is_finite())
                    && t.position(k).iter().all(|v| v.is_finite()))
                {
                    return Err(Error::input(
                        meta.at(i),
                        "a joint or measured value is not a finite number",
                    ));
                }
            }
        }
        Ok(())
    }
    fn frame(
        &self,
        rows: &LogRows<'_>,
        robot: &Robot,
        params: &ParamSet,
        cfg: &Config,
        train: &[usize],
        warnings: &mut Vec<String>,
    ) -> Result<LogFrame> {
        let (start, sp_start) = place_base(robot, &rows.train, self.meta, train, cfg.base)?;
        // The effective parameter set for the base mode.
        let (set, note) = cfg.base.free_parameters(robot, params);
        warnings.extend(note);
        if set.is_empty() {
            return Err(Error::Usage("no free parameters to identify".into()));
        }
        Ok(LogFrame {
            start,
            sp_start,
            set,
        })
    }
    fn refit(
        &self,
        robot: &Robot,
        params: &ParamSet,
        keep: &[usize],
        sets: Vec<Split>,
        cfg: &Config,
    ) -> Result<Identified> {
        let mut meta = self.meta.subset(keep);
        meta.sets = Some(sets);
        identify(robot, params, &self.data.subset(keep), &meta, cfg)
    }
    fn fit(
        &self,
        rows: &LogRows<'_>,
        placed: LogFrame,
        robot: &Robot,
        params: &ParamSet,
        cfg: &Config,
        train_idx: &[usize],
        mut warnings: Vec<String>,
        back: Back<'_>,
    ) -> Result<Identified> {
        let meta = self.meta;
        let train: &Measurements = &rows.train;
        let test = &rows.test;
        let LogFrame {
            start,
            sp_start,
            mut set,
        } = placed;
        let u = robot.units;
        let weight = cfg.orientation_weight.unwrap_or_else(|| robot.reach());
        let (_, all_params) = robot.compile();
        let ladder = if cfg.auto_model {
            let tmeta = meta.subset(train_idx);
            let none = |_: usize, _: usize, _: &str| {};
            let progress: super::ladder::Progress = match &cfg.progress {
                Some(p) => p.0.as_ref(),
                None => &none,
            };
            Some(super::ladder::climb(
                robot,
                &set,
                train,
                &tmeta,
                cfg.cv.unwrap_or(5),
                cfg,
                weight,
                progress,
            )?)
        } else {
            None
        };
        // With --model auto, the chosen rung's terms are fitted and written.
        let chosen_cfg;
        let cfg = match &ladder {
            Some((_, spec)) if !spec.is_geometric() => {
                let em = crate::model::ErrorModel::for_data(robot, spec, train)?;
                set.params
                    .retain(|p| !matches!(p.group, ParamGroup::Term(_)));
                set.params.extend(em.params());
                chosen_cfg = Config {
                    model: Some(em),
                    ..cfg.clone()
                };
                &chosen_cfg
            }
            _ => cfg,
        };
        let result = fit(&start, &set, train, weight, cfg, &meta.source)?;
        let cv = match cfg.cv {
            _ if ladder.is_some() => ladder.as_ref().map(|l| l.0.rungs[l.0.chosen].cv.clone()),
            Some(k) => {
                let spec = super::cv::ModelFitter {
                    robot,
                    set: &set,
                    cfg,
                    weight,
                    terms: cfg.model.as_ref().map(|m| m.spec.clone()),
                    keep: Some(result.identified.names()),
                    exclude: Vec::new(),
                };
                let tmeta = meta.subset(train_idx);
                Some(super::cv::cross_validate(
                    &spec, train, &tmeta, k, cfg, robot,
                )?)
            }
            None => None,
        };
        let sol = &result.solution;
        // Errors before and after.
        let m = train.len();
        let (sp0, sr0, sp1, sr1) = if train.has_orientation() {
            let (sp0, sr0) = error_sums(&start.chain(), train);
            let (sp1, sr1) = match result.model {
                Some(_) => error_sums_of(&result.kinematics(), train),
                None => error_sums(&result.chain, train),
            };
            (sp0, sr0, sp1, sr1)
        } else {
            // Without orientation rows the residuals are the position errors: the start's sum is the
            // registration's, and a plain fit's normal equations hold the answer's (a robust fit's
            // hold the weighted sum of squares).
            let sp1 = if result.model.is_some() {
                error_sums_of(&result.kinematics(), train).0
            } else if result.robust.is_none() {
                sol.normal.ssr
            } else {
                error_sums(&result.chain, train).0
            };
            (sp_start, 0.0, sp1, 0.0)
        };
        let rms = |s: f64| (s / m as f64).sqrt();
        let is_pose = train.has_orientation();
        let (cond, obs) = diagnostics(&sol.normal, m);
        // Standard deviations.
        let k = result.identified.len();
        // Residual rows and sum of squares of the measurements alone (without ridge prior rows).
        let (rows, ssr) = match &result.model {
            Some(_) => (
                m * train.rows_per_measurement(),
                sp1 + sr1 * weight * weight,
            ),
            None => (sol.normal.rows, sol.normal.ssr),
        };
        let sigma2 = if rows > k {
            ssr / (rows - k) as f64
        } else {
            f64::NAN
        };
        let inv = inverse_normal(&sol.normal);
        let calib_robot_vals = robot.with_chain_values(&result.chain);
        let (element_set, term_count) = match &result.model {
            Some(_) => {
                let (e, t) = crate::model::problem::split(&result.identified);
                (
                    result.identified.subset(&(0..e.len()).collect::<Vec<_>>()),
                    t.len(),
                )
            }
            None => (result.identified.clone(), 0),
        };
        let mut parameters =
            ParameterEstimate::list(robot, &calib_robot_vals, &element_set, inv.as_ref(), sigma2);
        if let Some(fitted) = &result.model {
            let ne = element_set.len();
            for (k, p) in result.identified.params[ne..ne + term_count]
                .iter()
                .enumerate()
            {
                let t = &fitted.terms[p.element];
                let start_coef = cfg.model.as_ref().map_or(0.0, |m| m.coef[p.element]);
                let std = inv
                    .as_ref()
                    .map_or(f64::NAN, |c| (sigma2 * c[(ne + k, ne + k)]).max(0.0).sqrt());
                parameters.push(ParameterEstimate {
                    name: t.name.clone(),
                    nominal: u.to_file(t.quantity, start_coef),
                    error: u.to_file(t.quantity, fitted.coef[p.element] - start_coef),
                    std: u.to_file(t.quantity, std),
                });
            }
        }
        let correlated: Vec<Correlation> = match &inv {
            Some(c) => identifiability::correlated_pairs(
                c,
                &result.identified.names(),
                cfg.correlation_threshold,
            )
            .into_iter()
            .map(|(a, b, r)| Correlation { a, b, r })
            .collect(),
            None => Vec::new(),
        };
        // Map coefficients trade off with their neighbours and with joint offsets by construction;
        // say so once, not pair by pair.
        let is_term = |n: &str| {
            result
                .identified
                .params
                .iter()
                .any(|p| p.name == n && matches!(p.group, ParamGroup::Term(_)))
        };
        let term_pairs = correlated
            .iter()
            .filter(|c| is_term(&c.a) || is_term(&c.b))
            .count();
        if term_pairs > 0 {
            warnings.push(format!(
            "{term_pairs} correlated pairs (above {}) involve term coefficients (listed in the report's 'correlated'): the model they form together is determined better than each coefficient",
            cfg.correlation_threshold
        ));
        }
        for c in correlated
            .iter()
            .filter(|c| !(is_term(&c.a) || is_term(&c.b)))
        {
            warnings.push(format!(
            "{} and {} are correlated ({:.4}): their estimates trade off against each other; add configurations that move them differently or hold one with --params",
            c.a, c.b, c.r
        ));
        }
        let start_chain = start.chain();
        let joints: Vec<&[f64]> = (0..m).map(|i| train.joints(i)).collect();
        // The chain's own parameters; error-model coefficients are not chain elements.
        let geometric = ParamSet {
            params: (result.identified.params.iter())
                .filter(|p| !matches!(p.group, crate::robot::ParamGroup::Term(_)))
                .cloned()
                .collect(),
        };
        // The outliers' rows only (not a copy of every training row's line and id).
        let outlier_meta = meta.subset(
            &result
                .outliers
                .iter()
                .map(|o| train_idx[o.block])
                .collect::<Vec<_>>(),
        );
        let renumbered: Vec<robust::Outlier> = result
            .outliers
            .iter()
            .enumerate()
            .map(|(k, o)| robust::Outlier { block: k, ..*o })
            .collect();
        let ending = Ending {
            stop: sol.stop,
            norms_start: &result.norms_start,
            norms: &result.norms,
            robust_fit: result.robust,
            rms: (rms(sp0), rms(sp1)),
            start: &start_chain,
            chain: &result.chain,
            elements: &geometric.elements(),
            names: &geometric.names(),
            joints: &joints,
            outliers: &renumbered,
            lines: &outlier_meta.lines,
            ids: outlier_meta.ids.as_ref(),
        };
        // Pushed after the judgement's warnings.
        let mut late_warnings = Vec::new();
        if let Some(s) = result.search.as_ref().filter(|s| !s.on_bound.is_empty()) {
            late_warnings.push(format!(
            "the search ended on the edge of its box for {}: the true values may lie outside; widen --bounds (now +-{} {}, +-{} {})",
            s.on_bound.join(", "),
            s.bounds[0],
            u.length.name(),
            s.bounds[1],
            u.angle.name()
        ));
        }
        // Held-out errors.
        let test_fit = test.as_ref().map(|t| {
            let (b, br) = rms_errors(&start.chain(), t);
            let (a, ar) = rms_errors_of(&result.kinematics(), t);
            TestFit {
                count: t.len(),
                rms_before: u.len_out(b),
                rms_after: u.len_out(a),
                rms_rotation_before: br.map(|v| u.ang_out(v)),
                rms_rotation_after: ar.map(|v| u.ang_out(v)),
            }
        });
        // Comparison with a fuller set.
        let comparison = match &cfg.compare_with {
            Some(full) if full.names() != params.names() => {
                let mut fset = full.clone();
                match cfg.base {
                    BaseMode::Identify => {
                        let names = fset.names();
                        fset = ParamSet {
                            params: all_params
                                .iter()
                                .filter(|p| names.contains(&p.name) || p.group == ParamGroup::Base)
                                .cloned()
                                .collect(),
                        };
                    }
                    _ => fset.params.retain(|p| p.group != ParamGroup::Base),
                }
                let fcfg = Config {
                    solver: cfg.solver.for_comparison(),
                    ..cfg.clone()
                };
                let fr = fit(&start, &fset, train, weight, &fcfg, &meta.source)?;
                let (fsp, _) = error_sums_of(&fr.kinematics(), train);
                Some(Comparison {
                    full_parameters: fr.identified.len(),
                    full_rms_after: u.len_out(rms(fsp)),
                    full_test_rms_after: test
                        .as_ref()
                        .map(|t| u.len_out(rms_errors_of(&fr.kinematics(), t).0)),
                    full_explained: if sp0 > 0.0 { 1.0 - fsp / sp0 } else { 1.0 },
                    explained: if sp0 > 0.0 { 1.0 - sp1 / sp0 } else { 1.0 },
                })
            }
            _ => None,
        };
        if result.model.is_none() && robot.model.as_ref().is_some_and(|m| m.ranges.is_some()) {
            late_warnings.push(format!(
            "{} carries fitted non-geometric terms; this geometric fit did not use them and the calibrated file leaves them out (give --model to refit them)",
            robot.path
        ));
        }
        let mut calibrated = calib_robot_vals;
        match &result.model {
            Some(fitted) => calibrated.model = Some(crate::model::record::record_of(robot, fitted)),
            None => {
                if robot.model.as_ref().is_some_and(|m| m.ranges.is_some()) {
                    calibrated.model =
                        robot
                            .model
                            .clone()
                            .map(|m| crate::model::record::ModelRecord {
                                ranges: None,
                                coefficients: Default::default(),
                                ..m
                            });
                }
            }
        }
        let fitted = Fitted {
            measure: train.kind(),
            solver: cfg.solver,
            frame: FrameStrategy::Base(cfg.base),
            ending,
            iterations: sol.iterations,
            parameters,
            unidentifiable: result.unidentifiable.clone(),
            fit: Fit {
                count: m,
                rms_before: u.len_out(rms(sp0)),
                rms_after: u.len_out(rms(sp1)),
                condition_number: cond,
                rms_rotation_before: is_pose.then(|| u.ang_out(rms(sr0))),
                rms_rotation_after: is_pose.then(|| u.ang_out(rms(sr1))),
                equations: rows,
                unknowns: k,
            },
            test: test_fit,
            orientation_weight: is_pose.then(|| u.len_out(weight)),
            convergence: result.convergence.clone(),
            observability: obs,
            correlated,
            warnings,
            late_warnings,
            comparison,
            planes: None,
            search: result.search.clone(),
            cv,
            ladder: ladder.map(|l| l.0),
            calibrated,
            chain: result.chain.clone(),
            model: result.model.clone(),
        };
        back(fitted, &result.outliers, cfg)
    }
}

/// One fit's ending, what [`judge`] reads: the same for every measurement kind.
pub(crate) struct Ending<'a> {
    /// Why the solver stopped.
    pub(crate) stop: Stop,
    /// Residual norm of every training measurement (mm) at the start.
    pub(crate) norms_start: &'a [f64],
    /// And at the answer.
    pub(crate) norms: &'a [f64],
    /// What a robust fit did.
    pub(crate) robust_fit: Option<RobustFit>,
    /// RMS error (mm) at the start and at the answer, for the worse-than-start warning.
    pub(crate) rms: (f64, f64),
    /// The start chain.
    pub(crate) start: &'a Chain,
    /// The calibrated chain.
    pub(crate) chain: &'a Chain,
    /// The chain elements fitted.
    pub(crate) elements: &'a [usize],
    /// Their names.
    pub(crate) names: &'a [String],
    /// The training joints.
    pub(crate) joints: &'a [&'a [f64]],
    /// The outliers found ([`robust::find_outliers`]).
    pub(crate) outliers: &'a [robust::Outlier],
    /// The training rows' lines in the log.
    pub(crate) lines: &'a [u64],
    /// And their ids.
    pub(crate) ids: Option<&'a crate::io::TextColumn>,
}

/// Judge a fit, the same for every measurement kind: the warning of a fit that did not
/// converge, the status (converged, worse than the start model by the objective the fit
/// minimised, implausible by [`crate::measure::plausibility::implausible_result`]) and the
/// outlier report, their warnings pushed in that order.
fn judge(
    e: &Ending,
    robot: &Robot,
    solver: SolverKind,
    robust: &RobustOptions,
    source: &str,
    warnings: &mut Vec<String>,
) -> (Status, OutlierReport) {
    let u = robot.units;
    if !e.stop.converged() {
        warnings.push(format!("did not converge: {}", e.stop.describe()));
    }
    // The objective the fit minimised, at the start and at the answer.
    let scale = e.robust_fit.map(|r| r.scale);
    let status = Status::of(
        e.stop,
        robust::objective(e.norms_start, robust.loss, scale),
        robust::objective(e.norms, robust.loss, scale),
    );
    if status == Status::WorseThanStart {
        warnings.push(worse_warning(
            solver,
            u.len_out(e.rms.0),
            u.len_out(e.rms.1),
            u.length.name(),
        ));
    }
    let status = match crate::measure::plausibility::implausible_result(
        e.start,
        e.chain,
        e.elements,
        e.names,
        e.joints,
        robot.reach(),
        u,
    ) {
        Some(w) if status != Status::WorseThanStart => {
            warnings.push(w);
            Status::Implausible
        }
        _ => status,
    };
    let outliers = OutlierReport::new(robust, e.robust_fit, e.outliers, e.lines, e.ids, |v| {
        u.len_out(v)
    });
    if let Some(w) = outliers.warning(source, u.length.name()) {
        warnings.push(w);
    }
    (status, outliers)
}

/// How a measurement kind places the measurement frame, the flow's frame-strategy step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameStrategy {
    /// A tool-frame log (points, poses): the base registered and identified, registered and
    /// held, or the robot file's ([`BaseMode`], the registration of `place_base`).
    Base(BaseMode),
    /// Probe touches: the plane unknowns of [`crate::measure::planes::problem::PlaneModel`] and
    /// the gauges of [`crate::measure::planes::observe`]; the robot's base is the file's.
    Planes,
}

impl FrameStrategy {
    /// The report's `base`: how the robot's base frame was handled (touches keep the file's).
    pub fn base(self) -> BaseMode {
        match self {
            FrameStrategy::Base(b) => b,
            FrameStrategy::Planes => BaseMode::Fixed,
        }
    }
}

/// What every measurement kind's front half hands the one back half ([`finish`]): the fit, its
/// statistics, and the parts of the report only some kinds have (`None` for the others).
pub(crate) struct Fitted<'a> {
    /// The measurement kind.
    pub(crate) measure: MeasureKind,
    /// The solver.
    pub(crate) solver: SolverKind,
    /// How the measurement frame was placed.
    pub(crate) frame: FrameStrategy,
    /// What [`judge`] reads.
    pub(crate) ending: Ending<'a>,
    /// Solver iterations.
    pub(crate) iterations: usize,
    /// The estimates.
    pub(crate) parameters: Vec<ParameterEstimate>,
    /// The parameters held.
    pub(crate) unidentifiable: Vec<Unidentifiable>,
    /// The training fit.
    pub(crate) fit: Fit,
    /// The held-out fit.
    pub(crate) test: Option<TestFit>,
    /// Pose logs: the orientation weight (file length unit per rad).
    pub(crate) orientation_weight: Option<f64>,
    /// The solver's convergence.
    pub(crate) convergence: Convergence,
    /// O1-O4 at the answer.
    pub(crate) observability: Observability,
    /// Strongly correlated pairs.
    pub(crate) correlated: Vec<Correlation>,
    /// Warnings so far, before the judgement's.
    pub(crate) warnings: Vec<String>,
    /// Warnings after the judgement's.
    pub(crate) late_warnings: Vec<String>,
    /// Tool logs: the comparison with a fuller set.
    pub(crate) comparison: Option<Comparison>,
    /// Touches: each plane.
    pub(crate) planes: Option<Vec<super::touches::PlaneReport>>,
    /// A derivative-free search's record.
    pub(crate) search: Option<crate::solve::metaheuristic::SearchRecord>,
    /// Cross-validation.
    pub(crate) cv: Option<super::cv::CvReport>,
    /// The model ladder.
    pub(crate) ladder: Option<super::ladder::LadderReport>,
    /// The calibrated robot (without its `[calibration]` record).
    pub(crate) calibrated: Robot,
    /// The calibrated chain.
    pub(crate) chain: Chain,
    /// The fitted terms.
    pub(crate) model: Option<ErrorModel>,
}

/// The back half of every run, whatever it measured: [`judge`] the fit, build the one
/// [`Report`], and [`conclude`] (summary, `[calibration]` record, the refit without outliers
/// through `refit`; `outliers` are block indices into the training rows).
pub(crate) fn finish(
    robot: &Robot,
    f: Fitted,
    robust: &RobustOptions,
    from: &Provenance,
    outliers: &[robust::Outlier],
    refit: impl FnOnce(&[usize], Vec<Split>) -> Result<Identified>,
) -> Result<Identified> {
    let mut warnings = f.warnings;
    let (status, outlier_report) = judge(
        &f.ending,
        robot,
        f.solver,
        robust,
        from.source,
        &mut warnings,
    );
    warnings.extend(f.late_warnings);
    let report = Report {
        robot: robot.name.clone(),
        units: robot.units,
        measure: f.measure,
        solver: f.solver,
        converged: f.ending.stop.converged(),
        iterations: f.iterations,
        parameters: f.parameters,
        unidentifiable: f.unidentifiable,
        fit: f.fit,
        test: f.test,
        base: f.frame.base(),
        orientation_weight: f.orientation_weight,
        convergence: f.convergence,
        observability: f.observability,
        correlated: f.correlated,
        comparison: f.comparison,
        warnings,
        planes: f.planes,
        search: f.search,
        status,
        outliers: outlier_report,
        cv: f.cv,
        campaigns: None,
        ladder: f.ladder,
    };
    let outcome = Identified {
        calibrated: f.calibrated,
        model: f.model,
        chain: f.chain,
        report,
        summary: String::new(),
    };
    conclude(robot, outcome, from, robust.drop_outliers, outliers, refit)
}

/// Where a run's rows came from: the `[calibration]` record's log, plane file and split, and the
/// training and held-out row indices a refit without outliers keeps.
pub(crate) struct Provenance<'a> {
    /// The log.
    pub(crate) source: &'a str,
    /// The plane file of a touch log.
    pub(crate) planes: Option<&'a str>,
    /// How the rows were split.
    pub(crate) split: SplitRecord,
    /// The training rows.
    pub(crate) train: &'a [usize],
    /// The held-out rows.
    pub(crate) test: &'a [usize],
}

/// The end of every run, whatever it measured: the summary ([`summary`]), the `[calibration]`
/// record on the calibrated robot (written only by [`CalibrationRecord::to_table`]) and, when
/// `drop_outliers` and there are `outliers`, the refit without them: `refit` runs the same
/// identification on the kept rows with the `set` labels that keep the split.
pub(crate) fn conclude(
    robot: &Robot,
    mut outcome: Identified,
    from: &Provenance,
    drop_outliers: bool,
    outliers: &[robust::Outlier],
    refit: impl FnOnce(&[usize], Vec<Split>) -> Result<Identified>,
) -> Result<Identified> {
    outcome.summary = summary(&outcome.report, robot);
    let info = CalibrationRecord::new(
        robot,
        &outcome.calibrated,
        from.source,
        &outcome.report,
        from.split,
        from.planes,
    )
    .to_table();
    outcome.calibrated.calibration = Some(info);
    if drop_outliers && !outliers.is_empty() {
        // Refit without them, on the same split.
        let (keep, sets) = without_outliers(from.train, from.test, outliers);
        let mut again = refit(&keep, sets)?;
        if let Some(info) = again.calibrated.calibration.as_mut() {
            from.split.write(info);
        }
        let r = &mut again.report;
        r.outliers.dropped = outcome.report.outliers.rows.clone();
        r.warnings
            .push(robust::dropped_warning(&r.outliers.dropped, from.source));
        again.summary = summary(r, robot);
        return Ok(again);
    }
    Ok(outcome)
}

/// The row indices of a refit without `outliers` (block indices into `train`): the training rows
/// that remain and the held-out ones, with the `set` labels that keep that split.
pub fn without_outliers(
    train: &[usize],
    test: &[usize],
    outliers: &[robust::Outlier],
) -> (Vec<usize>, Vec<Split>) {
    let out: std::collections::HashSet<usize> = outliers.iter().map(|o| train[o.block]).collect();
    let mut keep: Vec<(usize, Split)> = train
        .iter()
        .filter(|i| !out.contains(i))
        .map(|&i| (i, Split::Train))
        .chain(test.iter().map(|&i| (i, Split::Test)))
        .collect();
    keep.sort_unstable_by_key(|k| k.0);
    keep.into_iter().unzip()
}

/// The warning of a fit that ended worse than its start model.
pub fn worse_warning(solver: SolverKind, before: f64, after: f64, unit: &str) -> String {
    format!(
        "the {} fit ended worse than the start model (RMS {before:.6} -> {after:.6} {unit}): the calibrated robot is not better than the nominal one{}",
        solver.name(),
        solver.worse_advice()
    )
}

/// A few lines for a technician.
pub fn summary(r: &Report, robot: &Robot) -> String {
    let lu = robot.units.length.name();
    let au = robot.units.angle.name();
    let dl = robot.units.decimals(Quantity::Length, 6);
    let da = robot.units.decimals(Quantity::Angle, 6);
    let mut s = String::new();
    let kind = r.measure.name();
    s.push_str(&format!(
        "identify {}: {} {kind} for training{}, solver {}, base {}\n",
        r.robot,
        r.fit.count,
        r.test
            .as_ref()
            .map_or(String::new(), |t| format!(", {} held out", t.count)),
        r.solver.name(),
        match r.base {
            BaseMode::Identify => "identified (started from the rigid registration)",
            BaseMode::Register => "registered and held",
            BaseMode::Fixed => "fixed (robot file)",
        }
    ));
    s.push_str(&format!(
        "{} after {} iteration{}: {}\n",
        r.status.headline(),
        r.iterations,
        if r.iterations == 1 { "" } else { "s" },
        r.convergence.reason
    ));
    if let Some(m) = &r.search {
        s.push_str(&format!(
            "{}: {} cost evaluations in {} iterations, mean 3D error (Khanesar eq. 11) {:.dl$} -> {:.dl$} {lu}{}{}\n",
            r.solver.name(),
            m.evaluations,
            m.iterations,
            m.cost_start,
            m.cost,
            if m.registered {
                ", measurement frame registered at every evaluation (eq. 8)"
            } else {
                ""
            },
            m.polish
                .as_ref()
                .map_or(String::new(), |p| format!("; polished by lm: {:.dl$} {lu}", p.cost))
        ));
    }
    s.push_str(&format!(
        "{} ({lu}): train {:.dl$} -> {:.dl$}",
        if r.measure == MeasureKind::Planes {
            "RMS deviation from the planes"
        } else {
            "RMS 3D error"
        },
        r.fit.rms_before,
        r.fit.rms_after
    ));
    if let Some(t) = &r.test {
        s.push_str(&format!(
            "; test {:.dl$} -> {:.dl$}",
            t.rms_before, t.rms_after
        ));
    }
    s.push('\n');
    if let (Some(b), Some(a)) = (r.fit.rms_rotation_before, r.fit.rms_rotation_after) {
        s.push_str(&format!(
            "RMS orientation error ({au}): train {b:.da$} -> {a:.da$}"
        ));
        if let Some(t) = &r.test {
            if let (Some(tb), Some(ta)) = (t.rms_rotation_before, t.rms_rotation_after) {
                s.push_str(&format!("; test {tb:.da$} -> {ta:.da$}"));
            }
        }
        s.push('\n');
    }
    s.push_str(&format!(
        "identified {} parameters, condition number {:.4e}\n",
        r.parameters.len(),
        r.fit.condition_number
    ));
    if !r.unidentifiable.is_empty() {
        s.push_str("held at nominal (not identifiable from these measurements):\n");
        // Term coefficients folded per family and joint; the report lists each.
        let held: Vec<(&str, &str)> = r
            .unidentifiable
            .iter()
            .map(|u| (u.name.as_str(), u.why.as_str()))
            .collect();
        let identified: Vec<&str> = r.parameters.iter().map(|p| p.name.as_str()).collect();
        for line in crate::model::summary::held_lines(&held, &identified) {
            s.push_str(&line);
            s.push('\n');
        }
    }
    if let Some(c) = &r.comparison {
        s.push_str(&format!(
            "this set removes {:.4}% of the start model's mean squared error; the full set ({} parameters) removes {:.4}% (train RMS {:.dl$} {lu})\n",
            100.0 * c.explained,
            c.full_parameters,
            100.0 * c.full_explained,
            c.full_rms_after
        ));
    }
    if let Some(c) = &r.campaigns {
        s.push_str(&super::campaigns::summary_lines(c, robot));
    }
    if let Some(l) = &r.ladder {
        s.push_str(&super::ladder::summary_lines(l, robot));
    }
    if let Some(c) = &r.cv {
        s.push_str(&super::cv::summary_lines(c, robot));
    }
    for w in &r.warnings {
        s.push_str(&format!("warning: {w}\n"));
    }
    if r.planes.is_some() {
        s.push_str(&super::touches::plane_summary(r, robot));
    }
    s
}
