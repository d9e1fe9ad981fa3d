//! The `identify --report` JSON (SPEC.md "Reports"), with the fields SPEC.md shows first and in
//! its order, and what else a technician needs after them. Numbers are in the robot file's units.

use super::run::BaseMode;
use crate::measure::MeasureKind;
use crate::solve::identifiability::{Observability, Unidentifiable};
pub use crate::solve::solver::Convergence;
use crate::solve::solver::{SolverKind, Stop};
use crate::units::Units;
use serde::Serialize;

/// The whole report.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// Robot name.
    pub robot: String,
    /// Units of every number below.
    pub units: Units,
    /// What the log measured.
    pub measure: MeasureKind,
    /// The solver used.
    pub solver: SolverKind,
    /// Whether the solver met a convergence criterion.
    pub converged: bool,
    /// Iterations taken.
    pub iterations: usize,
    /// The identified parameters: file value, error (identified minus file value), standard
    /// deviation.
    pub parameters: Vec<ParameterEstimate>,
    /// Parameters held at their start value because the data cannot identify them.
    pub unidentifiable: Vec<Unidentifiable>,
    /// The fit on the training measurements.
    pub fit: Fit,
    /// The same errors on the held-out measurements, when there are any.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub test: Option<TestFit>,
    /// How the measurement frame was handled.
    pub base: BaseMode,
    /// Length units per radian that orientation residuals were weighted with (pose logs).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub orientation_weight: Option<f64>,
    /// The convergence criteria and which one stopped the solver.
    pub convergence: Convergence,
    /// Observability indices O1-O4 of the column-scaled Jacobian at the answer.
    pub observability: Observability,
    /// Pairs of identified parameters whose estimates are correlated above 0.95.
    pub correlated: Vec<Correlation>,
    /// The same data fitted with the full parameter set, when a smaller set was asked for.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub comparison: Option<Comparison>,
    /// Everything the summary warned about.
    pub warnings: Vec<String>,
    /// Touch logs: each plane, what was known and identified, and its deviations before and after.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub planes: Option<Vec<crate::identify::touches::PlaneReport>>,
    /// The derivative-free search (de, pso, abc, gsa): settings, bounds, cost of eq. 11 and its
    /// convergence history.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub search: Option<crate::solve::metaheuristic::SearchRecord>,
    /// How the run ended: converged, stopped at an iteration limit, not converged, or worse than
    /// the start model (then the calibrated robot is not presented as better).
    pub status: Status,
    /// The loss the fit minimised and the measurements whose residual is far beyond the rest.
    pub outliers: crate::solve::robust::OutlierReport,
    /// Cross-validated held-out error on the training measurements (`--cv K`): K-fold, and
    /// leave-campaign-out when the log has campaigns.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cv: Option<super::cv::CvReport>,
    /// Several campaigns: each one's measurement frame.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub campaigns: Option<super::campaigns::CampaignReport>,
    /// `--model auto`: the model ladder, each rung's cross-validated error, and the choice.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ladder: Option<super::ladder::LadderReport>,
}

/// How an identification ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// A convergence criterion held and the fit is no worse than the start.
    Converged,
    /// A derivative-free search ran its fixed number of iterations (no convergence test).
    IterationLimit,
    /// The solver stopped without meeting a convergence criterion.
    NotConverged,
    /// The fit's objective is higher than the start model's: the start is the better robot.
    WorseThanStart,
    /// The identified model is implausible: collapsed, stretched, or a parameter moved far
    /// beyond any calibration error ([`crate::measure::plausibility::implausible_result`]).
    Implausible,
}

impl Status {
    /// The status of a solver that stopped on `stop`, whose objective went from `before` to
    /// `after` (within 1e-9 of the start counts as not worse).
    pub fn of(stop: Stop, before: f64, after: f64) -> Status {
        if after.is_nan() || after > before * (1.0 + 1e-9) + f64::MIN_POSITIVE {
            Status::WorseThanStart
        } else if !stop.converged() {
            Status::NotConverged
        } else if stop == Stop::Budget {
            Status::IterationLimit
        } else {
            Status::Converged
        }
    }
    /// A few words for the summary's first lines.
    pub fn headline(self) -> &'static str {
        match self {
            Status::Converged => "converged",
            Status::IterationLimit => "stopped at the iteration limit",
            Status::NotConverged => "NOT CONVERGED",
            Status::WorseThanStart => "WORSE THAN THE START MODEL",
            Status::Implausible => "IMPLAUSIBLE RESULT",
        }
    }
}

/// One identified parameter.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ParameterEstimate {
    /// Name (SPEC.md naming).
    pub name: String,
    /// The robot file's value.
    pub nominal: f64,
    /// Identified value minus the file's value.
    pub error: f64,
    /// Standard deviation of the estimate, from the residual variance and `(J^T J)^-1`.
    pub std: f64,
}

impl ParameterEstimate {
    /// One estimate per free parameter: nominal and identified values in file units (from the
    /// nominal and the calibrated robot files) and the standard deviation
    /// `sqrt(sigma2 * (J^T J)^-1_ii)`, NaN where the inverse is missing.
    pub fn list(
        robot: &crate::robot::Robot,
        calibrated: &crate::robot::Robot,
        params: &crate::params::ParamSet,
        inverse: Option<&nalgebra::DMatrix<f64>>,
        sigma2: f64,
    ) -> Vec<ParameterEstimate> {
        params
            .params
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let nominal = robot.value(p.id).unwrap_or(f64::NAN);
                let value = calibrated.value(p.id).unwrap_or(f64::NAN);
                let std = inverse.map_or(f64::NAN, |c| (sigma2 * c[(i, i)]).max(0.0).sqrt());
                ParameterEstimate {
                    name: p.name.clone(),
                    nominal,
                    error: value - nominal,
                    std: robot.units.to_file(p.quantity, std),
                }
            })
            .collect()
    }
}

/// Errors before and after on the training measurements.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Fit {
    /// Measurements fitted.
    pub count: usize,
    /// RMS of the 3D position error of the start model (nominal, base registered where it is
    /// unknown).
    pub rms_before: f64,
    /// RMS of the 3D position error of the calibrated model.
    pub rms_after: f64,
    /// Condition number of the column-scaled identification Jacobian (`null` if singular).
    pub condition_number: f64,
    /// RMS orientation error before (pose logs), in the file's angle unit.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rms_rotation_before: Option<f64>,
    /// RMS orientation error after (pose logs).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rms_rotation_after: Option<f64>,
    /// Equations (residual rows) used.
    pub equations: usize,
    /// Free parameters solved for.
    pub unknowns: usize,
}

/// Errors before and after on the held-out measurements.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TestFit {
    /// Held-out measurements.
    pub count: usize,
    /// RMS 3D error of the start model.
    pub rms_before: f64,
    /// RMS 3D error of the calibrated model.
    pub rms_after: f64,
    /// RMS orientation error before (pose logs).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rms_rotation_before: Option<f64>,
    /// RMS orientation error after (pose logs).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rms_rotation_after: Option<f64>,
}

/// A pair of strongly correlated estimates.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Correlation {
    /// First parameter.
    pub a: String,
    /// Second parameter.
    pub b: String,
    /// Correlation coefficient.
    pub r: f64,
}

/// The chosen set against the full set on the same training and test measurements.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Comparison {
    /// Parameters of the full set (identified ones).
    pub full_parameters: usize,
    /// Training RMS with the full set.
    pub full_rms_after: f64,
    /// Held-out RMS with the full set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub full_test_rms_after: Option<f64>,
    /// Fraction of the start model's mean squared training error the full set removes.
    pub full_explained: f64,
    /// Fraction the chosen set removes.
    pub explained: f64,
}

/// How the log was split, as the `[calibration]` table records it so that `evaluate` can report
/// the held-out rows identify used (and warn when asked for another split).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SplitRecord {
    /// Rows of the whole log (`log_rows`).
    pub log_rows: usize,
    /// The log's `set` column chose the split (`split = "set column"`).
    pub set_column: bool,
    /// `--train` fraction without a `set` column (`split = "random"` with `train_fraction` and
    /// `seed`); `None`: every row fitted (`split = "all"`).
    pub train: Option<f64>,
    /// `--seed` of a random split.
    pub seed: u64,
}

impl SplitRecord {
    /// Write (or overwrite) the split keys of a `[calibration]` table.
    pub fn write(&self, info: &mut toml::Table) {
        info.insert("log_rows".into(), (self.log_rows as i64).into());
        let split = match (self.set_column, self.train) {
            (true, _) => "set column",
            (false, None) => "all",
            (false, Some(f)) => {
                info.insert("train_fraction".into(), f.into());
                info.insert("seed".into(), (self.seed as i64).into());
                "random"
            }
        };
        info.insert("split".into(), split.into());
    }
}

/// The `[calibration]` table of a calibrated robot file, typed: where it came from (nominal
/// robot file, log, measurement kind, solver), the training and held-out fit, the split, a touch
/// log's planes, and the nominal value of every parameter the calibration changed
/// (`[calibration.nominal]`, which lets `compensate` rebuild the controller's nominal model
/// without `--nominal`). Written only by [`CalibrationRecord::to_table`].
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationRecord {
    /// The nominal robot file (`robot`).
    pub robot: String,
    /// The log (`log`).
    pub log: String,
    /// The measurement kind (`measure`).
    pub measure: MeasureKind,
    /// The solver (`solver`).
    pub solver: SolverKind,
    /// The training fit (`count`, `rms_before`, `rms_after`).
    pub fit: Fit,
    /// The held-out fit (`test_count`, `test_rms_before`, `test_rms_after`).
    pub test: Option<TestFit>,
    /// The split.
    pub split: SplitRecord,
    /// A touch log's plane file (`plane_file`) and identified planes (`[calibration.planes]`,
    /// per label `normal` and `offset`).
    pub planes: Option<(String, Vec<crate::identify::touches::PlaneReport>)>,
    /// The nominal value of every parameter the calibration changed (`[calibration.nominal]`).
    pub nominal: toml::Table,
}

impl CalibrationRecord {
    /// The record of `report`, fitted on `log` from the nominal robot `nominal` to `calibrated`,
    /// split as `split`, with the plane file of a touch log.
    pub fn new(
        nominal: &crate::robot::Robot,
        calibrated: &crate::robot::Robot,
        log: &str,
        report: &Report,
        split: SplitRecord,
        plane_file: Option<&str>,
    ) -> CalibrationRecord {
        CalibrationRecord {
            robot: nominal.path.clone(),
            log: log.to_string(),
            measure: report.measure,
            solver: report.solver,
            fit: report.fit.clone(),
            test: report.test.clone(),
            split,
            planes: plane_file.map(|f| (f.to_string(), report.planes.clone().unwrap_or_default())),
            nominal: crate::robot::Robot::nominal_record(nominal, calibrated),
        }
    }

    /// The `[calibration]` table.
    pub fn to_table(&self) -> toml::Table {
        let mut info = toml::Table::new();
        info.insert("robot".into(), self.robot.clone().into());
        info.insert("log".into(), self.log.clone().into());
        info.insert(
            "measure".into(),
            format!("{:?}", self.measure).to_lowercase().into(),
        );
        info.insert("solver".into(), self.solver.name().into());
        info.insert("count".into(), (self.fit.count as i64).into());
        info.insert("rms_before".into(), self.fit.rms_before.into());
        info.insert("rms_after".into(), self.fit.rms_after.into());
        info.insert("nominal".into(), self.nominal.clone().into());
        if let Some(t) = &self.test {
            info.insert("test_count".into(), (t.count as i64).into());
            info.insert("test_rms_before".into(), t.rms_before.into());
            info.insert("test_rms_after".into(), t.rms_after.into());
        }
        if let Some((file, planes)) = &self.planes {
            info.insert("plane_file".into(), file.clone().into());
            let mut pt = toml::Table::new();
            for p in planes {
                let mut t = toml::Table::new();
                t.insert(
                    "normal".into(),
                    toml::Value::Array(p.normal.iter().map(|v| (*v).into()).collect()),
                );
                t.insert("offset".into(), p.offset.into());
                pt.insert(p.label.clone(), t.into());
            }
            info.insert("planes".into(), pt.into());
        }
        self.split.write(&mut info);
        info
    }
}
