//! `kincal identify`: a log of joint readings and measurements in, the calibrated robot file, a
//! JSON report and a summary on stderr out.

use super::logargs::LogArgs;
use crate::error::{Error, Result};
use crate::identify::pipeline::{self, BaseMode, Config};
use crate::identify::report::Status;
use crate::io::{Input, Output, OutputTarget};
use crate::measure::logs::{measurements_consuming, read_log_table_with, LogMeta};
use crate::measure::planes::{read_touches_with, Planes};
use crate::measure::plausibility;
use crate::measure::{MeasureKind, Measurements};
use crate::params;
use crate::robot::Robot;
use crate::solve::lm::Damping;
use crate::solve::robust::{Loss, RobustOptions};
use crate::solve::solver::{Observer, SharedObserver, SolverKind};
use clap::{Args, ValueEnum};
use std::io::IsTerminal;
use std::path::PathBuf;

/// Solver names on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SolverArg {
    /// Levenberg-Marquardt with the analytic Jacobian.
    Lm,
    /// One linearised least-squares step (Zhong and Lewis eq. 4; eq. 17 with --ridge); with
    /// --planes, Zhong and Lewis's plane models (eq. 12, 14-16) iterated until the discrepancy
    /// stops falling.
    Linear,
    /// Differential evolution (Khanesar et al. eq. 12-14).
    De,
    /// Particle swarm optimisation (Khanesar et al. eq. 15-18).
    Pso,
    /// Artificial bee colony (Khanesar et al. section 2.4.3).
    Abc,
    /// Gravitational search (Khanesar et al. eq. 19-27).
    Gsa,
}

/// Measurement-frame handling on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum BaseArg {
    /// Unknown frame: register the nominal model onto the measurements, then identify the base
    /// with the kinematic errors.
    Identify,
    /// Unknown frame: register the nominal model once and hold the base there.
    Register,
    /// Known frame: the measurements are in the robot file's base frame (e.g. the controller's
    /// reported TCP).
    Fixed,
}

/// Damping laws on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum DampingArg {
    /// Marquardt's diagonal scaling with a gain-ratio (trust-region) update.
    Marquardt,
    /// Motta et al.'s eq. 6: identity damping multiplied or divided by --motta-lambda.
    Motta,
}

/// Losses on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum LossArg {
    /// Least squares (the default).
    #[value(name = "ls")]
    LeastSquares,
    /// Huber: quadratic up to --loss-scale, linear beyond.
    Huber,
    /// Cauchy: logarithmic beyond --loss-scale; gross outliers get almost no weight.
    Cauchy,
    /// Soft L1: a smooth absolute value beyond --loss-scale.
    SoftL1,
}

/// Arguments of `kincal identify`.
#[derive(Debug, Args)]
pub struct IdentifyArgs {
    /// The nominal robot description (TOML).
    #[arg(long, value_parser = super::file_arg)]
    pub robot: PathBuf,
    /// The solver: lm (Levenberg-Marquardt, the default), linear (one linearised least-squares
    /// step), or a derivative-free search of the mean 3D error within --bounds: de (differential
    /// evolution), pso (particle swarm), abc (artificial bee colony), gsa (gravitational search).
    #[arg(long, value_enum, default_value = "lm")]
    pub solver: SolverArg,
    /// The parameters to identify, comma-separated names or patterns (e.g. "d1,a2,alpha*,-tool.*",
    /// "default" for the complete default set). Default: the robot file's [identify] table, or
    /// else the complete default set. Parameters the data cannot identify are held at nominal and
    /// reported.
    #[arg(long)]
    pub params: Option<String>,
    /// Fraction of the measurements to fit (the rest are held out and reported as test errors),
    /// chosen at random with --seed. A log with a 'set' column is split by that column instead.
    /// Default: fit all measurements.
    #[arg(long, value_name = "FRACTION")]
    pub train: Option<f64>,
    /// Seed of the random train/test split; the same seed gives the same split and output.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// CI gate: after writing every output, exit with status 3 if the calibrated model's mean 3D
    /// error on the held-out rows (--train or a 'set' column; required) is above MEAN, in the
    /// robot file's length unit. Point and pose logs.
    #[arg(long, value_name = "MEAN")]
    pub fail_above: Option<f64>,
    /// How the measurement frame is handled: identify (the default: unknown frame, registered and
    /// then identified with the kinematic errors), register (registered once and held), or fixed
    /// (the measurements are in the robot file's base frame, as the controller's reported TCP is).
    #[arg(long, value_enum, default_value = "identify")]
    pub base: BaseArg,
    /// Read the log as points or poses. Default: poses when it has columns rx, ry, rz, else
    /// points.
    #[arg(long, value_parser = super::measure_kinds())]
    pub measure: Option<MeasureKind>,
    /// For pose logs, how many of the robot's length units one radian of orientation error
    /// counts as. Default: the robot's reach (the sum of its link and tool lengths).
    #[arg(long, value_name = "LENGTH_PER_RAD")]
    pub orientation_weight: Option<f64>,
    /// Damping law of lm: marquardt (the default: Marquardt scaling with a gain-ratio update) or
    /// motta (Motta et al. eq. 6).
    #[arg(long, value_enum, default_value = "marquardt")]
    pub damping: DampingArg,
    /// The factor of Motta's damping law (2.5 < lambda < 10). Default: 5.
    #[arg(long, default_value_t = 5.0, value_name = "LAMBDA")]
    pub motta_lambda: f64,
    /// Most lm iterations before giving up (exit status 1). Default: 200.
    #[arg(long, default_value_t = 200)]
    pub max_iterations: usize,
    /// With --solver linear, the regularisation coefficient alpha of Zhong and Lewis eq. 17 on the
    /// column-scaled step (dimensionless; e.g. 1e-6). Default: none.
    #[arg(long, value_name = "ALPHA")]
    pub ridge: Option<f64>,
    /// Non-geometric terms to identify with the chain, joined by '+': compliance (gravity-torque
    /// joint compliance), harmonics:ORDERS (sin/cos of k q), spline:SPACING (cubic B-splines with
    /// knots SPACING apart in the robot's angle unit), each optionally @JOINTS (e.g. @1-5); e.g.
    /// geometric+compliance+spline:5@1-5 (docs/models.md). Or auto: climb the model ladder
    /// (geometric, +compliance, +searched harmonics, +splines at 10, 5, 3, 2 deg), judge every
    /// rung by its --cv K-fold held-out error (K = 5 unless given), or by its leave-campaign-out
    /// error where the logs hold campaigns, set aside rungs worse than geometric on any held-out
    /// estimate, and fit the simplest within one standard error of the best. Default: the robot file's [model] terms, else geometric.
    #[arg(long, value_name = "TERMS")]
    pub model: Option<String>,
    /// Ridge strength on the joint-angle map coefficients (harmonics, splines) and the compliance
    /// coefficients: each is pulled towards zero as by this many extra measurements with the
    /// robot's reach as lever (for a compliance, at the largest torque it sees); 0 turns the
    /// ridge off.
    #[arg(long, value_name = "LAMBDA", default_value_t = crate::model::DEFAULT_RIDGE_MAPS)]
    pub ridge_maps: f64,
    /// A plane file (TOML: [[plane]] label, optional normal and offset, optional [[distance]]):
    /// the log is then a touch log (column 'plane' with the label, joints q1..qN) and the robot is
    /// identified from the touches lying on their planes, which are in the robot's base frame
    /// (--base, --measure and --orientation-weight do not apply). Default: a point or pose log.
    #[arg(long, value_name = "P.toml", value_parser = super::file_arg)]
    pub planes: Option<PathBuf>,
    /// For de, pso, abc and gsa: the half-widths of the search box around the start values,
    /// LEN for lengths and ANG for angles in the robot file's units. Default: 1 mm and 0.1 deg.
    #[arg(long, value_name = "LEN,ANG")]
    pub bounds: Option<String>,
    /// For de, pso and gsa the number of individuals, for abc the number of food sources and of
    /// onlookers. Default: 150 (Khanesar et al. Table 3).
    #[arg(long, value_name = "N")]
    pub population: Option<usize>,
    /// Iterations (generations) of de, pso, abc and gsa. Default: 300 (Khanesar et al. Table 3).
    #[arg(long, value_name = "N")]
    pub iterations: Option<usize>,
    /// Scale factor F of de (eq. 12). Default: 0.55.
    #[arg(long, value_name = "F")]
    pub de_f: Option<f64>,
    /// Crossover rate CR of de (eq. 13); 1 or more takes every component from the mutant.
    /// Default: 2 (Khanesar et al. Table 3).
    #[arg(long, value_name = "CR")]
    pub de_cr: Option<f64>,
    /// Inertia weight w of pso (eq. 16). Default: 0.2.
    #[arg(long, value_name = "W")]
    pub pso_w: Option<f64>,
    /// Personal-best coefficient c1 of pso (eq. 16). Default: 1.
    #[arg(long, value_name = "C1")]
    pub pso_c1: Option<f64>,
    /// Global-best coefficient c2 of pso (eq. 16). w, c1 and c2 must satisfy the stability
    /// condition of eq. 18. Default: 1.
    #[arg(long, value_name = "C2")]
    pub pso_c2: Option<f64>,
    /// Trials without improvement after which abc abandons a food source to a scout.
    /// Default: 100.
    #[arg(long, value_name = "N")]
    pub abc_limit: Option<usize>,
    /// Initial gravitational constant G0 of gsa (eq. 25), for a search in the unit cube of the
    /// bounds. Default: 100.
    #[arg(long, value_name = "G0")]
    pub gsa_g0: Option<f64>,
    /// Decay beta of gsa's gravitational constant (eq. 25). Default: 20.
    #[arg(long, value_name = "BETA")]
    pub gsa_beta: Option<f64>,
    /// Distance power r_p of gsa (eq. 24). Default: 1.
    #[arg(long, value_name = "RP")]
    pub gsa_rp: Option<f64>,
    /// Number k_b of best objects that attract in gsa (eq. 24). Default: 2.
    #[arg(long, value_name = "KB")]
    pub gsa_kb: Option<usize>,
    /// After de, pso, abc or gsa, refine the answer with Levenberg-Marquardt.
    #[arg(long)]
    pub polish: bool,
    /// The loss the fit minimises over each measurement's residual norm (lm and linear; with
    /// --planes lm): ls (least squares), or a robust loss that discounts rows beyond --loss-scale:
    /// huber, cauchy, soft-l1, solved by iteratively reweighted least squares.
    #[arg(long, value_enum, default_value = "ls")]
    pub loss: LossArg,
    /// The scale of a robust loss, in the log's length unit. Default: the median plus three times
    /// 1.4826 MAD of the residual norms, re-estimated at each reweighting round.
    #[arg(long, value_name = "LENGTH")]
    pub loss_scale: Option<f64>,
    /// Refit without the outliers of the first fit (measurements whose residual norm has a robust
    /// z-score above 7, see the report's outliers.rule); the report lists them under outliers.dropped.
    #[arg(long)]
    pub drop_outliers: bool,
    /// Write the calibrated robot even when the fit ends worse than the start model, or with an
    /// implausible result (a collapsed or stretched robot, a parameter moved far beyond any
    /// calibration error). Otherwise such a run exits with status 2 and writes only the report.
    #[arg(long)]
    pub allow_worse: bool,
    /// Write the calibrated robot file (nominal plus identified errors) here instead of
    /// standard output.
    #[arg(short = 'o', long = "output", value_name = "CALIBRATED.toml")]
    pub output: Option<PathBuf>,
    /// Write the JSON report here ("-" for standard output).
    #[arg(long, value_name = "REPORT.json")]
    pub report: Option<PathBuf>,
    /// Report the K-fold cross-validated held-out error (mean 3D error and RMS, with their
    /// standard errors over the folds) of the model on the training measurements, folds drawn
    /// with --seed; when the log has campaigns (a 'campaign' column, or several logs) also the
    /// error with each campaign held out whole. Default: no cross-validation.
    #[arg(long, value_name = "K")]
    pub cv: Option<usize>,
    /// How the log is written, when it is not plain kincal CSV.
    #[command(flatten)]
    pub format: LogArgs,
    /// The log: joints q1..qN with measured x, y, z (and rx, ry, rz for poses) in the robot
    /// file's units; "-" reads standard input.
    pub log: String,
    /// Further logs of the same robot in the same format and measurement frame, fitted together
    /// with the first; each is a campaign for --cv (unless the logs have a 'campaign' column).
    #[arg(value_name = "MORE_LOGS")]
    pub more_logs: Vec<String>,
}

/// Turn the arguments into a validated configuration.
fn config(a: &IdentifyArgs, robot: &Robot) -> Result<Config> {
    let mut cfg = Config {
        solver: match a.solver {
            SolverArg::Lm => SolverKind::Lm,
            SolverArg::Linear => SolverKind::Linear,
            SolverArg::De => SolverKind::De,
            SolverArg::Pso => SolverKind::Pso,
            SolverArg::Abc => SolverKind::Abc,
            SolverArg::Gsa => SolverKind::Gsa,
        },
        base: match a.base {
            BaseArg::Identify => BaseMode::Identify,
            BaseArg::Register => BaseMode::Register,
            BaseArg::Fixed => BaseMode::Fixed,
        },
        train: a.train,
        seed: a.seed,
        cv: a.cv,
        ridge_maps: a.ridge_maps,
        ..Config::default()
    };
    if let Some(k) = a.cv {
        if k < 2 {
            return Err(Error::Usage(format!(
                "--cv must be at least 2 folds, found {k}"
            )));
        }
    }
    if !(a.ridge_maps.is_finite() && a.ridge_maps >= 0.0) {
        return Err(Error::Usage(format!(
            "--ridge-maps must be a number >= 0, found {}",
            a.ridge_maps
        )));
    }
    if let Some(f) = a.train {
        if !(f > 0.0 && f <= 1.0) {
            return Err(Error::Usage(format!(
                "--train must be a fraction in (0, 1], found {f}"
            )));
        }
    }
    if let Some(w) = a.orientation_weight {
        if !(w.is_finite() && w > 0.0) {
            return Err(Error::Usage(format!(
                "--orientation-weight must be a positive number, found {w}"
            )));
        }
        cfg.orientation_weight = Some(robot.units.len_in(w));
    }
    cfg.options.lm.damping = match a.damping {
        DampingArg::Marquardt => Damping::Marquardt,
        DampingArg::Motta => {
            if !(a.motta_lambda > 1.0 && a.motta_lambda.is_finite()) {
                return Err(Error::Usage(format!(
                    "--motta-lambda must be greater than 1 (Motta et al. use 2.5 to 10), found {}",
                    a.motta_lambda
                )));
            }
            Damping::Motta {
                lambda: a.motta_lambda,
            }
        }
    };
    if a.max_iterations == 0 {
        return Err(Error::Usage("--max-iterations must be at least 1".into()));
    }
    cfg.options.lm.max_iterations = a.max_iterations;
    if let Some(r) = a.ridge {
        if a.solver != SolverArg::Linear {
            return Err(Error::Usage(
                "--ridge applies to --solver linear (Zhong and Lewis eq. 17)".into(),
            ));
        }
        if !(r.is_finite() && r >= 0.0) {
            return Err(Error::Usage(format!(
                "--ridge must be a non-negative number, found {r}"
            )));
        }
        cfg.options.linear.ridge = Some(r);
    }
    search_config(a, robot, &mut cfg)?;
    cfg.robust = RobustOptions {
        loss: match a.loss {
            LossArg::LeastSquares => Loss::LeastSquares,
            LossArg::Huber => Loss::Huber,
            LossArg::Cauchy => Loss::Cauchy,
            LossArg::SoftL1 => Loss::SoftL1,
        },
        scale: match a.loss_scale {
            None => None,
            Some(c) if c.is_finite() && c > 0.0 => Some(robot.units.len_in(c)),
            Some(c) => {
                return Err(Error::Usage(format!(
                    "--loss-scale must be a positive length, found {c}"
                )))
            }
        },
        drop_outliers: a.drop_outliers,
    };
    if a.loss_scale.is_some() && a.loss == LossArg::LeastSquares {
        return Err(Error::Usage(
            "--loss-scale applies to a robust --loss (huber, cauchy or soft-l1)".into(),
        ));
    }
    if a.loss != LossArg::LeastSquares && cfg.solver.is_metaheuristic() {
        return Err(Error::Usage(format!(
            "--loss applies to --solver lm or linear; {} minimises the mean 3D error, which outliers already pull less than squares",
            cfg.solver.name()
        )));
    }
    Ok(cfg)
}

/// The largest population of the derivative-free solvers (each individual costs a pass over
/// the log per iteration).
const MAX_POPULATION: usize = 100_000;

/// The flags of the derivative-free solvers.
fn search_config(a: &IdentifyArgs, robot: &Robot, cfg: &mut Config) -> Result<()> {
    let meta = matches!(
        a.solver,
        SolverArg::De | SolverArg::Pso | SolverArg::Abc | SolverArg::Gsa
    );
    let given: Vec<&str> = [
        ("--bounds", a.bounds.is_some()),
        ("--population", a.population.is_some()),
        ("--iterations", a.iterations.is_some()),
        ("--de-f", a.de_f.is_some()),
        ("--de-cr", a.de_cr.is_some()),
        ("--pso-w", a.pso_w.is_some()),
        ("--pso-c1", a.pso_c1.is_some()),
        ("--pso-c2", a.pso_c2.is_some()),
        ("--abc-limit", a.abc_limit.is_some()),
        ("--gsa-g0", a.gsa_g0.is_some()),
        ("--gsa-beta", a.gsa_beta.is_some()),
        ("--gsa-rp", a.gsa_rp.is_some()),
        ("--gsa-kb", a.gsa_kb.is_some()),
        ("--polish", a.polish),
    ]
    .iter()
    .filter(|f| f.1)
    .map(|f| f.0)
    .collect();
    if !meta {
        if !given.is_empty() {
            return Err(Error::Usage(format!(
                "{} apply to --solver de, pso, abc or gsa",
                given.join(", ")
            )));
        }
        return Ok(());
    }
    if !crate::io::diag::quiet() && std::io::stderr().is_terminal() {
        cfg.options.observer = SharedObserver(std::sync::Arc::new(SearchBar::default()));
    }
    let m = &mut cfg.options.meta;
    m.seed = a.seed;
    m.polish = a.polish;
    if let Some(b) = &a.bounds {
        let parts: Vec<&str> = b.split(',').map(|s| s.trim()).collect();
        let vals: Vec<f64> = parts.iter().filter_map(|s| s.parse().ok()).collect();
        if parts.len() != 2 || vals.len() != 2 || vals.iter().any(|v| !v.is_finite()) {
            return Err(Error::Usage(format!(
                "--bounds must be LEN,ANG (two numbers in the robot file's units, e.g. 1,0.1), found '{b}'"
            )));
        }
        if vals[0] <= 0.0 || vals[1] <= 0.0 {
            return Err(Error::Usage(format!(
                "--bounds {b}: a search box of zero or negative width finds nothing; give positive half-widths LEN,ANG"
            )));
        }
        m.length = robot.units.len_in(vals[0]);
        m.angle = robot.units.ang_in(vals[1]);
    }
    let positive = |name: &str, v: Option<f64>| -> Result<Option<f64>> {
        match v {
            Some(x) if !(x.is_finite() && x > 0.0) => Err(Error::Usage(format!(
                "{name} must be a positive number, found {x}"
            ))),
            o => Ok(o),
        }
    };
    if let Some(n) = a.population {
        if n < 4 {
            let why = match a.solver {
                SolverArg::De => "de draws three distinct others for each individual",
                SolverArg::Abc => "abc: food sources and onlookers",
                SolverArg::Pso => "pso: particles in the swarm",
                _ => "gsa: masses",
            };
            return Err(Error::Usage(format!(
                "--population must be at least 4 ({why}), found {n}"
            )));
        }
        if n > MAX_POPULATION {
            return Err(Error::Usage(format!(
                "--population {n}: at most {MAX_POPULATION} (Khanesar et al. use 150)"
            )));
        }
        m.de.population = n;
        m.pso.population = n;
        m.abc.sources = n;
        m.abc.onlookers = n;
        m.gsa.population = n;
    }
    if let Some(n) = a.iterations {
        if n == 0 {
            return Err(Error::Usage("--iterations must be at least 1".into()));
        }
        m.de.iterations = n;
        m.pso.iterations = n;
        m.abc.iterations = n;
        m.gsa.iterations = n;
    }
    if let Some(v) = positive("--de-f", a.de_f)? {
        m.de.f = v;
    }
    if let Some(v) = positive("--de-cr", a.de_cr)? {
        m.de.cr = v;
    }
    if let Some(v) = a.pso_w {
        m.pso.w = v;
    }
    if let Some(v) = a.pso_c1 {
        m.pso.c1 = v;
    }
    if let Some(v) = a.pso_c2 {
        m.pso.c2 = v;
    }
    if a.solver == SolverArg::Pso {
        m.pso.check()?;
    }
    if let Some(n) = a.abc_limit {
        m.abc.limit = n;
    }
    if let Some(v) = positive("--gsa-g0", a.gsa_g0)? {
        m.gsa.g0 = v;
    }
    if let Some(v) = a.gsa_beta {
        if !(v.is_finite() && v >= 0.0) {
            return Err(Error::Usage(format!(
                "--gsa-beta must be a non-negative number, found {v}"
            )));
        }
        m.gsa.beta = v;
    }
    if let Some(v) = a.gsa_rp {
        if !(v.is_finite() && v >= 0.0) {
            return Err(Error::Usage(format!(
                "--gsa-rp must be a non-negative number, found {v}"
            )));
        }
        m.gsa.rp = v;
    }
    if let Some(n) = a.gsa_kb {
        if n == 0 {
            return Err(Error::Usage("--gsa-kb must be at least 1".into()));
        }
        m.gsa.kb = n;
    }
    Ok(())
}

/// Run `kincal identify`.
pub fn run(a: IdentifyArgs) -> Result<()> {
    let to_stdout = |p: &Option<PathBuf>| p.as_ref().map_or(true, |p| p.as_os_str() == "-");
    if a.report.is_some() && to_stdout(&a.report) && to_stdout(&a.output) {
        return Err(Error::Usage(
            "--report - and the calibrated robot cannot both go to standard output; give -o CALIBRATED.toml".into(),
        ));
    }
    let gate = crate::gate::Gate::new(a.fail_above, None, ["--fail-above", ""])?;
    if !gate.is_off() && a.planes.is_some() {
        return Err(Error::Usage(
            "identify --fail-above is for point and pose logs; gate a touch log with \
             `evaluate --planes P.toml --calibrated C.toml --fail-above MEAN`"
                .into(),
        ));
    }
    use crate::io::output::{check_distinct, PathArg};
    let mut paths = vec![
        PathArg::Input("--robot", &a.robot),
        PathArg::Input("the log", a.log.as_ref()),
        PathArg::Output("-o", a.output.as_deref()),
    ];
    paths.extend(PathArg::given_input("--planes", a.planes.as_deref()));
    let columns = super::logargs::format_file(a.format.columns.as_deref());
    paths.extend(PathArg::given_input("--columns", columns));
    paths.extend(PathArg::given_output("--report", a.report.as_deref()));
    check_distinct(&paths)?;
    let robot = Robot::from_file(&a.robot)?;
    let mut cfg = config(&a, &robot)?;
    let spec = match a.model.as_deref() {
        Some("auto") => {
            cfg.auto_model = true;
            if std::io::stderr().is_terminal() {
                cfg.progress = Some(ladder_bar());
            }
            crate::model::ModelSpec::geometric()
        }
        Some(m) => crate::model::ModelSpec::parse(m)?,
        None => robot
            .model
            .as_ref()
            .map_or_else(crate::model::ModelSpec::geometric, |m| m.spec.clone()),
    };
    let list = a.params.as_deref().map(super::split_list);
    // With terms, --params may name their coefficients: selected once the model is built below.
    let set = if spec.is_geometric() {
        params::select(&robot, list.as_deref(), "--params")?
    } else {
        params::ParamSet { params: Vec::new() }
    };
    if a.params.is_some() {
        cfg.compare_with = Some(params::select(&robot, None, &robot.path)?);
    }
    let format = a.format.format()?;
    let input = Input::from_arg(&a.log);
    if a.planes.is_some() && (!a.more_logs.is_empty() || a.cv.is_some()) {
        return Err(Error::Usage(
            "--planes reads one touch log and has no cross-validation; give one log without --cv"
                .into(),
        ));
    }
    if let Some(pf) = &a.planes {
        if !spec.is_geometric() || cfg.auto_model {
            return Err(Error::Usage(format!(
                "non-geometric terms ({}, from --model or the robot file's [model]) are fitted from point and pose logs, not from touches (--planes); give --model geometric",
                a.model.as_deref().map_or_else(|| spec.to_string(), String::from)
            )));
        }
        let planes = Planes::from_file(pf, robot.units)?;
        let touches = read_touches_with(&input, &robot, &planes, &format)?;
        let input = pipeline::Input::Touches {
            planes: &planes,
            touches: &touches,
        };
        let outcome = pipeline::run(&robot, &set, input, &cfg)?;
        return write_outcome(&a, outcome);
    }
    let (data, meta) = read_logs(&a, &robot, &format, cfg.base == BaseMode::Fixed)?;
    let mut set = set;
    if !spec.is_geometric() {
        // The maps cover the joint ranges of the training rows.
        let (train, _) = pipeline::split(data.len(), &meta, &cfg, &mut Vec::new())?;
        let model = crate::model::ErrorModel::for_data(&robot, &spec, &data.subset(&train))?;
        set = params::select_with_terms(&robot, &model.params(), list.as_deref(), "--params")?;
        cfg.model = Some(model);
    }
    let held_out = if gate.is_off() {
        None
    } else {
        let (_, test) = pipeline::split(data.len(), &meta, &cfg, &mut Vec::new())?;
        if test.is_empty() {
            return Err(Error::Usage(format!(
                "--fail-above gates the held-out rows, and {} has none: give --train FRACTION \
                 or a 'set' column with 'test' rows",
                meta.source
            )));
        }
        Some(data.subset(&test))
    };
    let input = pipeline::Input::Log {
        data: &data,
        meta: &meta,
    };
    let outcome = pipeline::run(&robot, &set, input, &cfg)?;
    if let Some(w) = crate::model::compliance::unused_warning(
        data.has_payload(),
        outcome.model.as_ref(),
        &meta.source,
    ) {
        crate::io::diag::warn(&w);
    }
    let figures = held_out.map(|t| {
        crate::gate::held_out_figures(
            &crate::model::record::kinematics(&outcome.calibrated),
            &t,
            &robot.units,
        )
    });
    write_outcome(&a, outcome)?;
    match figures {
        Some(f) => crate::gate::check(&gate, &f, ["--fail-above", ""]),
        None => Ok(()),
    }
}

/// Read the log and all further logs, one after the other; all must be points or all poses.
fn read_logs(
    a: &IdentifyArgs,
    robot: &Robot,
    format: &crate::io::LogFormat,
    fixed_base: bool,
) -> Result<(Measurements, LogMeta)> {
    let names: Vec<&String> = std::iter::once(&a.log).chain(&a.more_logs).collect();
    if names.len() > 1 && names.iter().any(|n| n.as_str() == "-") {
        return Err(Error::Usage(
            "several logs must be files: standard input ('-') cannot be one of them".into(),
        ));
    }
    let mut parts = Vec::new();
    for n in &names {
        parts.push(read_measurements(
            a,
            &Input::from_arg(n),
            robot,
            format,
            fixed_base,
        )?);
    }
    if parts.len() == 1 {
        // One log: its rows as read (no copy of a million measurements and their ids).
        return Ok(parts.pop().expect("one log"));
    }
    let metas: Vec<LogMeta> = parts.iter().map(|p| p.1.clone()).collect();
    let meta = LogMeta::concat(&metas)?;
    let all: Vec<Measurements> = parts.into_iter().map(|p| p.0).collect();
    let data = Measurements::concat(&all).ok_or_else(|| {
        Error::Usage(format!(
            "the logs {} mix points and poses; give --measure points to read them all as points",
            names
                .iter()
                .map(|s| s.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        ))
    })?;
    Ok((data, meta))
}

/// Read one point or pose log.
fn read_measurements(
    a: &IdentifyArgs,
    input: &Input,
    robot: &Robot,
    format: &crate::io::LogFormat,
    fixed_base: bool,
) -> Result<(Measurements, LogMeta)> {
    let (mut table, kind) = read_log_table_with(input, robot, format)?;
    let read_as = match a.measure {
        Some(want) => {
            kind.read_as(want).map_err(|lacks| {
                Error::input(
                    crate::Location::line(&table.source, 1),
                    format!("--measure {} needs {lacks}", want.value()),
                )
            })?;
            want
        }
        None => kind,
    };
    // The table is consumed: its text columns move into the metadata and each numeric column
    // is freed once converted. The range check and the orientation sample of check_units (the
    // evenly spaced sample_blocks(n, SAMPLE_ROWS) rows, the same rows, so the same verdict)
    // read the table before that.
    let reach = robot.reach();
    let (data, meta, rot) = measurements_consuming(&mut table, robot, read_as, |table| {
        plausibility::check_table(table, robot, reach)
    })?;
    plausibility::check_units_sampled(
        robot,
        &data,
        rot.as_deref(),
        format,
        &table.source,
        fixed_base,
    )?;
    Ok((data, meta))
}

/// The progress bar of a derivative-free search (de, pso, abc, gsa): iterations and the best
/// cost, on standard error; made only when it is a terminal and `--quiet` is not given.
#[derive(Default)]
struct SearchBar(std::sync::Mutex<Option<indicatif::ProgressBar>>);

impl Observer for SearchBar {
    fn iteration(&self, name: &str, iteration: usize, total: usize, best: f64) {
        let Ok(mut bar) = self.0.lock() else { return };
        let bar = bar.get_or_insert_with(|| {
            let b = indicatif::ProgressBar::new(total as u64);
            b.set_style(
                indicatif::ProgressStyle::with_template(
                    "{prefix} [{bar:30}] {pos}/{len} iterations, best cost {msg} ({elapsed})",
                )
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
                .progress_chars("=> "),
            );
            b.set_prefix(name.to_string());
            b
        });
        bar.set_position(iteration as u64);
        bar.set_message(format!("{best:.6}"));
    }
    fn finish(&self, _: &str) {
        if let Ok(mut bar) = self.0.lock() {
            if let Some(b) = bar.take() {
                b.finish_and_clear();
            }
        }
    }
}

/// A progress bar on stderr for the model ladder.
fn ladder_bar() -> crate::identify::ladder::ProgressFn {
    let bar = indicatif::ProgressBar::new(0).with_style(
        indicatif::ProgressStyle::with_template("model ladder [{bar:20}] {pos}/{len} {wide_msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    crate::identify::ladder::ProgressFn(std::sync::Arc::new(move |i, n, name: &str| {
        if i >= n {
            bar.finish_and_clear();
            return;
        }
        bar.set_length(n as u64);
        bar.set_position(i as u64);
        bar.set_message(name.to_string());
    }))
}

/// Print the summary, write the report and the calibrated robot (the robot only on convergence).
fn write_outcome(a: &IdentifyArgs, outcome: pipeline::Identified) -> Result<()> {
    crate::io::diag::note(&outcome.summary);
    let report_out = match &a.report {
        Some(p) => {
            let mut o = Output::create(OutputTarget::from_option(Some(p)))?;
            let text = serde_json::to_string_pretty(&outcome.report)
                .map_err(|e| Error::Failed(format!("writing the report: {e}")))?;
            o.write_str(&text)?;
            o.write_str("\n")?;
            Some(o)
        }
        None => None,
    };
    if outcome.report.status == Status::Implausible && !a.allow_worse {
        if let Some(o) = report_out {
            o.commit()?;
            crate::io::output::commit_staged()?;
        }
        let why = outcome
            .report
            .warnings
            .iter()
            .find(|w| w.contains("than any calibration error") || w.contains("spread over"));
        return Err(Error::input(
            crate::Location::file(&a.log),
            format!(
                "implausible result, so the calibrated robot was not written{}: {}; check the log{}, or give --allow-worse to write it anyway",
                if a.report.is_some() { " (the report was)" } else { "" },
                why.map_or("see the warnings", |w| w.as_str()),
                if outcome.report.outliers.rows.is_empty() {
                    " for mislabelled or wrong rows"
                } else {
                    " (see the outliers in the summary)"
                }
            ),
        ));
    }
    if outcome.report.status == Status::WorseThanStart && !a.allow_worse {
        if let Some(o) = report_out {
            o.commit()?;
            crate::io::output::commit_staged()?;
        }
        return Err(Error::input(
            crate::Location::file(&a.log),
            format!(
                "the fit ended worse than the start model (RMS {:.6} -> {:.6} {}), so the calibrated robot was not written{}; use --solver lm (or check the log for outliers), or give --allow-worse to write it anyway",
                outcome.report.fit.rms_before,
                outcome.report.fit.rms_after,
                outcome.report.units.length.name(),
                if a.report.is_some() { " (the report was)" } else { "" }
            ),
        ));
    }
    if !outcome.converged() {
        if let Some(o) = report_out {
            o.commit()?;
            crate::io::output::commit_staged()?;
        }
        return Err(Error::Failed(format!(
            "identification did not converge ({}); the calibrated robot was not written{}",
            outcome.report.convergence.reason,
            if a.report.is_some() {
                ", the report was"
            } else {
                ""
            }
        )));
    }
    // Both are synced together (the report's on a thread of its own) and renamed together at
    // the run's end.
    if let Some(o) = report_out {
        o.commit()?;
    }
    let mut out = Output::create(OutputTarget::from_option(a.output.as_deref()))?;
    out.write_str(&outcome.calibrated.to_toml_string())?;
    out.commit()
}
