//! The `[model]` table of a robot file: the term families a robot carries and, in a calibrated
//! file, the joint ranges they were fitted on and their coefficients (docs/models.md).
//!
//! ```toml
//! [model]
//! terms = "geometric+compliance+spline:5@1-5"   # the --model grammar
//! gravity = [0.0, 0.0, -1.0]                    # optional, robot base frame
//! ranges = [[-24.4, 56.5], ...]                 # written by identify: fitted range per joint
//! [model.coefficients]                          # written by identify, robot file units
//! "q2.spline.7" = 0.00132
//! ```
//!
//! A map coefficient is in the file's angle unit (length for a prismatic joint); a compliance in
//! the angle unit per N m (length unit per N for a prismatic joint).

use super::{ErrorModel, Kinematics, ModelSpec};
use crate::error::{Error, Location, Result};
use crate::robot::{line_col, Robot};
use nalgebra::Vector3;
use serde::Deserialize;
use std::collections::BTreeMap;
use toml::Spanned;

pub use crate::robot::model_record::ModelRecord;

#[derive(Debug, Deserialize)]
struct FileToml {
    #[serde(default)]
    model: Option<ModelToml>,
    #[serde(default)]
    joint: Vec<JointMassToml>,
}

/// The mass fields of a `[[joint]]` table (the rest is read by `robot`).
#[derive(Debug, Deserialize)]
struct JointMassToml {
    #[serde(default)]
    mass: Option<Spanned<f64>>,
    #[serde(default)]
    com: Option<Spanned<Vec<f64>>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct PayloadToml {
    mass: Spanned<f64>,
    #[serde(default)]
    com: Option<Spanned<Vec<f64>>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ModelToml {
    terms: Spanned<String>,
    #[serde(default)]
    gravity: Option<Spanned<Vec<f64>>>,
    #[serde(default)]
    ranges: Option<Spanned<Vec<Vec<f64>>>>,
    #[serde(default)]
    coefficients: Option<BTreeMap<String, Spanned<f64>>>,
    #[serde(default)]
    payload: Option<PayloadToml>,
}

fn mass_of(
    path: &str,
    text: &str,
    what: &str,
    mass: &Spanned<f64>,
    com: &Option<Spanned<Vec<f64>>>,
    reach: f64,
    units: crate::units::Units,
) -> Result<(f64, [f64; 3])> {
    let m = *mass.get_ref();
    if !crate::measure::payload::mass_within(m) {
        return Err(at(
            path,
            text,
            mass.span(),
            format!(
                "{what} mass must be a number of kg from 0 to {}, found {}",
                super::compliance::MAX_MASS,
                crate::io::fmt_num(m)
            ),
        ));
    }
    let c = match com {
        Some(c) => {
            let v = c.get_ref();
            // The robot file's length unit, compared in mm as a log row's centre is.
            let in_mm = |k: usize| units.len_in(v[k]);
            if v.len() != 3
                || !v.iter().all(|x| x.is_finite())
                || !crate::measure::payload::centre_within(
                    &nalgebra::Vector3::new(in_mm(0), in_mm(1), in_mm(2)),
                    reach,
                )
            {
                return Err(at(
                    path,
                    text,
                    c.span(),
                    format!(
                        "{what} com must hold three finite numbers [x, y, z] (the robot file's length unit) within {} robot reaches",
                        crate::measure::plausibility::MAX_REACHES
                    ),
                ));
            }
            [v[0], v[1], v[2]]
        }
        None => [0.0; 3],
    };
    Ok((m, c))
}

fn at(path: &str, text: &str, span: std::ops::Range<usize>, msg: impl Into<String>) -> Error {
    let (l, c) = line_col(text, span.start);
    Error::input(Location::at(path, l, c.to_string()), msg)
}

impl Robot {
    /// Read and validate a robot file: kincal TOML (its geometry by
    /// [`Robot::geometry_from_toml_str`], then its `[model]` table by [`read`]), or a URDF file
    /// (`.urdf`, see [`Robot::from_urdf_arg`]). A robot file's reader sits here, above `robot/`
    /// and `model/`, so that `robot/` imports nothing from `model/`.
    pub fn from_file(path: &std::path::Path) -> Result<Robot> {
        if let Some(r) = Robot::from_urdf_arg(path) {
            return r;
        }
        let text = crate::io::csvlog::read_text_file(path)?;
        Robot::from_toml_str(&text, &path.display().to_string())
    }

    /// Parse and validate robot TOML text, its `[model]` table included; `path` names it in
    /// messages.
    pub fn from_toml_str(text: &str, path: &str) -> Result<Robot> {
        // Parsed once; the geometry and the [model] table each read their struct from it.
        let doc = crate::robot::TomlDoc::parse(text)
            .map_err(|e| crate::robot::toml_error(&e, text, path, ""))?;
        let mut robot = Robot::geometry_from_doc(&doc, text, path)?;
        robot.model = read(&robot, &doc, text, path)?;
        Ok(robot)
    }
}

/// Read and check the `[model]` table of robot file `text` (parsed as `doc`) for `robot` (already
/// read without it).
pub fn read(
    robot: &Robot,
    doc: &crate::robot::TomlDoc,
    text: &str,
    path: &str,
) -> Result<Option<ModelRecord>> {
    let raw: FileToml = doc
        .get()
        .map_err(|e| crate::robot::toml_error(&e, text, path, "[model]: "))?;
    let reach = robot.reach();
    let mut masses = Vec::new();
    for (i, j) in raw.joint.iter().enumerate() {
        let what = format!("joint {}", i + 1);
        masses.push(match (&j.mass, &j.com) {
            (Some(m), c) => Some(mass_of(path, text, &what, m, c, reach, robot.units)?),
            (None, Some(c)) => {
                return Err(at(
                    path,
                    text,
                    c.span(),
                    format!("{what}: com without mass; give the link's mass in kg too"),
                ))
            }
            (None, None) => None,
        });
    }
    let Some(m) = raw.model else {
        return Ok(masses.iter().any(|m| m.is_some()).then(|| ModelRecord {
            spec: ModelSpec::geometric(),
            gravity: None,
            ranges: None,
            coefficients: BTreeMap::new(),
            masses,
            payload: None,
        }));
    };
    let payload = match &m.payload {
        Some(p) => Some(mass_of(
            path,
            text,
            "[model.payload]",
            &p.mass,
            &p.com,
            reach,
            robot.units,
        )?),
        None => None,
    };
    let spec = ModelSpec::parse(m.terms.get_ref())
        .map_err(|e| at(path, text, m.terms.span(), format!("[model] terms: {e}")))?;
    let gravity = match &m.gravity {
        None => None,
        Some(g) => {
            let v = g.get_ref();
            let n = if v.len() == 3 {
                Vector3::new(v[0], v[1], v[2]).norm()
            } else {
                f64::NAN
            };
            if !(n.is_finite() && n > 0.0) {
                return Err(at(
                    path,
                    text,
                    g.span(),
                    "[model] gravity must be a non-zero direction [x, y, z] in the robot base frame",
                ));
            }
            Some([v[0], v[1], v[2]])
        }
    };
    let ranges = match &m.ranges {
        None => None,
        Some(r) => {
            let v = r.get_ref();
            if v.len() != robot.dof()
                || v.iter().any(|x| {
                    x.len() != 2 || !(x[0].is_finite() && x[1].is_finite() && x[0] <= x[1])
                })
            {
                return Err(at(
                    path,
                    text,
                    r.span(),
                    format!(
                        "[model] ranges must hold one [min, max] per joint ({}), min <= max",
                        robot.dof()
                    ),
                ));
            }
            Some(v.iter().map(|x| [x[0], x[1]]).collect::<Vec<[f64; 2]>>())
        }
    };
    let mut coefficients = BTreeMap::new();
    let raw_coef = m.coefficients.unwrap_or_default();
    if !raw_coef.is_empty() && ranges.is_none() {
        return Err(Error::input(
            Location::file(path),
            "[model] coefficients need the 'ranges' they were fitted on",
        ));
    }
    let record = ModelRecord {
        spec,
        gravity,
        ranges,
        coefficients: BTreeMap::new(),
        masses,
        payload,
    };
    let mut probe = robot.clone();
    probe.model = Some(record.clone());
    let built = match &record.ranges {
        Some(r) => Some(
            ErrorModel::build(&probe, &record.spec, &internal_ranges(robot, r))
                .map_err(|e| at(path, text, m.terms.span(), format!("[model] terms: {e}")))?,
        ),
        None => None,
    };
    for (name, v) in raw_coef {
        let x = *v.get_ref();
        if !x.is_finite() {
            return Err(at(
                path,
                text,
                v.span(),
                format!("[model.coefficients] {name} must be a finite number"),
            ));
        }
        let term = built
            .as_ref()
            .and_then(|b| b.terms.iter().find(|t| t.name == name));
        if let Some(t) = term {
            // A joint correction beyond 1e4 turns (or 1e6 reaches) per unit of its basis (a
            // torque in N m, a map's unit value) is a unit or copy mistake; it would make every
            // tool point infinite.
            let bound = match t.quantity {
                crate::units::Quantity::Angle => 1e4 * std::f64::consts::TAU,
                crate::units::Quantity::Length => {
                    crate::measure::plausibility::MAX_REACHES * reach.max(1.0)
                }
            };
            if robot.units.to_internal(t.quantity, x).abs() > bound {
                return Err(at(
                    path,
                    text,
                    v.span(),
                    format!(
                        "[model.coefficients] {name} = {} is beyond {} per unit of its basis: correct the value (file units: the angle or length unit, per N m for compliances and tilts)",
                        crate::io::fmt_num(x),
                        match t.quantity {
                            crate::units::Quantity::Angle => "1e4 turns".to_string(),
                            crate::units::Quantity::Length => format!(
                                "{} robot reaches",
                                crate::measure::plausibility::MAX_REACHES
                            ),
                        }
                    ),
                ));
            }
        }
        if term.is_none() {
            return Err(at(
                path,
                text,
                v.span(),
                format!(
                    "[model.coefficients] {name}: the terms '{}' have no such coefficient",
                    record.spec
                ),
            ));
        }
        coefficients.insert(name, x);
    }
    Ok(Some(ModelRecord {
        coefficients,
        ..record
    }))
}

/// File-unit ranges to internal units.
pub fn internal_ranges(robot: &Robot, ranges: &[[f64; 2]]) -> Vec<[f64; 2]> {
    robot
        .joint_quantities()
        .iter()
        .zip(ranges)
        .map(|(q, r)| {
            [
                robot.units.to_internal(*q, r[0]),
                robot.units.to_internal(*q, r[1]),
            ]
        })
        .collect()
}

/// Internal ranges to file units.
pub fn file_ranges(robot: &Robot, ranges: &[[f64; 2]]) -> Vec<[f64; 2]> {
    robot
        .joint_quantities()
        .iter()
        .zip(ranges)
        .map(|(q, r)| [robot.units.to_file(*q, r[0]), robot.units.to_file(*q, r[1])])
        .collect()
}

/// The `[model]` table of a record, as written to a robot file ([`ModelRecord::to_table`]).
pub fn table(_robot: &Robot, rec: &ModelRecord) -> toml::Table {
    rec.to_table()
}

/// The record of a fitted model (file units).
pub fn record_of(robot: &Robot, model: &ErrorModel) -> ModelRecord {
    ModelRecord {
        spec: model.spec.clone(),
        gravity: robot.model.as_ref().and_then(|m| m.gravity),
        ranges: Some(file_ranges(robot, &model.ranges)),
        coefficients: model
            .terms
            .iter()
            .zip(&model.coef)
            .filter(|(_, v)| **v != 0.0)
            .map(|(t, v)| (t.name.clone(), robot.units.to_file(t.quantity, *v)))
            .collect(),
        masses: robot
            .model
            .as_ref()
            .map_or_else(Vec::new, |m| m.masses.clone()),
        payload: robot.model.as_ref().and_then(|m| m.payload),
    }
}

/// What every command evaluates for `robot`: its chain and, when the file carries fitted terms,
/// its error model (compliance torques on the nominal chain of `[calibration.nominal]`).
pub fn kinematics(robot: &Robot) -> Kinematics {
    let chain = robot.chain();
    let Some(rec) = &robot.model else {
        return Kinematics::geometric(chain);
    };
    let Some(ranges) = &rec.ranges else {
        return Kinematics::geometric(chain);
    };
    let nominal = robot.nominal_from_record().unwrap_or_else(|| robot.clone());
    let nominal = Robot {
        model: robot.model.clone(),
        ..nominal
    };
    // Checked when the file was read.
    let Ok(mut model) = ErrorModel::build(&nominal, &rec.spec, &internal_ranges(robot, ranges))
    else {
        return Kinematics::geometric(chain);
    };
    for (t, c) in model.terms.iter().zip(model.coef.iter_mut()) {
        if let Some(v) = rec.coefficients.get(&t.name) {
            *c = robot.units.to_internal(t.quantity, *v);
        }
    }
    Kinematics {
        chain,
        model: Some(model),
    }
}

/// Warnings for configurations outside the joint ranges the maps of `kin` were fitted on, where
/// the maps fall back to zero: one line per joint naming the range and how many of the `q`
/// (internal units) lie outside it, with the first such row (1-based, in `source`).
pub fn range_warnings<Q: AsRef<[f64]>>(
    robot: &Robot,
    kin: &Kinematics,
    q: impl IntoIterator<Item = Q>,
    source: &str,
) -> Vec<String> {
    let Some(model) = &kin.model else {
        return Vec::new();
    };
    let mut count: BTreeMap<usize, (usize, usize, [f64; 2])> = BTreeMap::new();
    for (i, qi) in q.into_iter().enumerate() {
        for (j, r) in model.outside(qi.as_ref()) {
            count.entry(j).or_insert((0, i, r)).0 += 1;
        }
    }
    range_warning_lines(robot, &count, source)
}

/// The lines of [`range_warnings`] from per-joint counts `(rows outside, first such row
/// 0-based, fitted range)`.
pub fn range_warning_lines(
    robot: &Robot,
    count: &BTreeMap<usize, (usize, usize, [f64; 2])>,
    source: &str,
) -> Vec<String> {
    let quantities = robot.joint_quantities();
    count
        .iter()
        .map(|(&j, &(n, first, r))| {
            let unit = match quantities[j] {
                crate::units::Quantity::Angle => robot.units.angle.name(),
                crate::units::Quantity::Length => robot.units.length.name(),
            };
            format!(
                "{source}: {n} row{} (first: row {}) have joint {} outside the range [{}, {}] {unit} its error maps were fitted on; there the maps are left out (geometry, compliance and tilts stay)",
                if n == 1 { "" } else { "s" },
                first + 1,
                j + 1,
                crate::io::fmt_num(robot.units.to_file(quantities[j], r[0])),
                crate::io::fmt_num(robot.units.to_file(quantities[j], r[1])),
            )
        })
        .collect()
}
