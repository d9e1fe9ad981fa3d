//! Accuracy gates for CI jobs: `evaluate --fail-above MEAN --fail-above-max MAX` and `identify
//! --fail-above MEAN`. A run whose model is worse than its gate writes all its outputs and then
//! ends with [`crate::Error::Gate`] (exit status 3), so a CI job needs no JSON parsing to fail.
//!
//! The figures are those the reports print: the mean and the largest length of the 3D position
//! error (Motta et al. eq. 8's E and the maximum) for point and pose logs, the mean and largest
//! absolute deviation from the planes for touch logs, in the robot file's length unit.

use crate::error::{Error, Result};
use crate::evaluate::{Evaluation, GroupKey};
use crate::measure::logs::Split;
use crate::measure::Measurements;
use crate::model::Kinematics;
use crate::units::Units;

/// Thresholds in the robot file's length unit; `None` is no gate.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Gate {
    /// Fail when the mean error is above this.
    pub mean: Option<f64>,
    /// Fail when the largest error is above this.
    pub max: Option<f64>,
}

impl Gate {
    /// Validated thresholds (finite, positive); `flags` names the options in messages.
    pub fn new(mean: Option<f64>, max: Option<f64>, flags: [&str; 2]) -> Result<Gate> {
        for (v, flag) in [(mean, flags[0]), (max, flags[1])] {
            if let Some(v) = v {
                if !(v.is_finite() && v > 0.0) {
                    return Err(Error::Usage(format!(
                        "{flag} must be a positive length in the robot file's unit, found {v}"
                    )));
                }
            }
        }
        Ok(Gate { mean, max })
    }

    /// True when no threshold is set.
    pub fn is_off(&self) -> bool {
        self.mean.is_none() && self.max.is_none()
    }
}

/// The figures a gate is checked against.
#[derive(Debug, Clone, PartialEq)]
pub struct GateFigures {
    /// Which model on which rows, for the message (e.g. "calibrated model, 30 test rows").
    pub what: String,
    /// Mean error (file length unit).
    pub mean: f64,
    /// Largest error (file length unit).
    pub max: f64,
    /// The unit's name.
    pub unit: &'static str,
}

/// `Ok` when the figures pass the gate, else [`Error::Gate`] naming each threshold crossed.
pub fn check(gate: &Gate, f: &GateFigures, flags: [&str; 2]) -> Result<()> {
    let mut failed = Vec::new();
    if let Some(m) = gate.mean.filter(|m| f.mean > *m) {
        failed.push(format!(
            "mean error {:.6} {u} > {} {m} {u}",
            f.mean,
            flags[0],
            u = f.unit
        ));
    }
    if let Some(m) = gate.max.filter(|m| f.max > *m) {
        failed.push(format!(
            "largest error {:.6} {u} > {} {m} {u}",
            f.max,
            flags[1],
            u = f.unit
        ));
    }
    if failed.is_empty() {
        Ok(())
    } else {
        Err(Error::Gate(format!(
            "accuracy gate failed ({}): {}",
            f.what,
            failed.join("; ")
        )))
    }
}

/// The figures of an evaluation for a gate: the last model (the calibrated one when given, else
/// the nominal one) on the test rows when the log marks some (a `set` column or `--train`),
/// else on all rows.
pub fn evaluation_figures(eval: &Evaluation) -> GateFigures {
    let (groups, units, label, sets) = match eval {
        Evaluation::Points(r) => (
            &r.groups,
            r.units,
            r.models.last().map_or("", |m| m.label.as_str()),
            &r.meta.sets,
        ),
        Evaluation::Touches(r) => (
            &r.groups,
            r.units,
            r.models.last().map_or("", |m| m.label.as_str()),
            &r.meta.sets,
        ),
    };
    let group = groups
        .iter()
        .find(|g| g.key == GroupKey::Set(Split::Test))
        .filter(|_| sets.is_some())
        .unwrap_or(&groups[0]);
    let rows = &group.rows;
    let what = format!(
        "{label} model, {} {}",
        rows.len(),
        if group.key == GroupKey::All {
            "rows"
        } else {
            "test rows"
        }
    );
    let lengths: Vec<f64> = match eval {
        Evaluation::Points(r) => {
            let m = r.models.last().expect("a model");
            rows.iter().map(|&i| m.dp[i].norm()).collect()
        }
        Evaluation::Touches(r) => {
            let m = r.models.last().expect("a model");
            rows.iter().map(|&i| m.dev[i].abs()).collect()
        }
    };
    figures(what, &lengths, &units)
}

/// The figures of a calibrated model (chain and error-model terms) on held-out measurements
/// (`identify --fail-above`).
pub fn held_out_figures(kin: &Kinematics, data: &Measurements, units: &Units) -> GateFigures {
    let lengths: Vec<f64> = (0..data.len())
        .map(|i| (kin.fk_with(data.joints(i), data.payload(i)).p - data.position(i)).norm())
        .collect();
    figures(
        format!("calibrated model, {} held-out rows", data.len()),
        &lengths,
        units,
    )
}

/// Mean and largest of error lengths (mm), in file units.
fn figures(what: String, lengths_mm: &[f64], units: &Units) -> GateFigures {
    let n = lengths_mm.len().max(1) as f64;
    GateFigures {
        what,
        mean: units.len_out(lengths_mm.iter().sum::<f64>() / n),
        max: units.len_out(lengths_mm.iter().fold(0.0, |a: f64, b| a.max(*b))),
        unit: units.length.name(),
    }
}
