//! The `identify --report` JSON (SPEC.md "Reports"), with the fields SPEC.md shows first and in
//! its order, and what else a technician needs after them. Numbers are in the robot file's units.

use super::identifiability::{Observability, Unidentifiable};
use super::lm::Damping;
use super::run::{BaseMode, MeasureKind};
use super::solver::{SolverKind, Stop};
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
    pub search: Option<super::metaheuristic::SearchRecord>,
    /// How the run ended: converged, stopped at an iteration limit, not converged, or worse than
    /// the start model (then the calibrated robot is not presented as better).
    pub status: Status,
    /// The loss the fit minimised and the measurements whose residual is far beyond the rest.
    pub outliers: super::robust::OutlierReport,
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
                let nominal = robot.get_param(&p.name).expect("own parameter");
                let value = calibrated.get_param(&p.name).expect("own parameter");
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

/// The convergence criteria in force and the one that stopped the solver.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Convergence {
    /// Which criterion stopped the solver.
    pub stop: Stop,
    /// The same in words.
    pub reason: String,
    /// The criteria, in words.
    pub criteria: String,
    /// Damping law (lm).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub damping: Option<Damping>,
    /// Ridge coefficient (linear).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ridge: Option<f64>,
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
