//! Induced parameter errors: drawn at random, read from JSON, applied to a robot, written back as
//! the truth of a simulated experiment.
//!
//! The JSON shape is the `parameters` list of an `identify --report` (SPEC.md "Reports"):
//! `[{"name": "a2", "nominal": -425.0, "error": 0.131, "std": 0.004}]`, numbers in the robot
//! file's units, `actual = nominal + error`. A file may hold that list alone or an object with a
//! `parameters` key (a whole report, or a truth file written by [`write_truth_json`]).

use crate::error::{Error, Location, Result};
use crate::params::ParamSet;
use crate::robot::Robot;
use crate::units::Quantity;
use rand::Rng;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// One parameter error in the robot file's units.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParamError {
    /// Parameter name as in SPEC.md (`a2`, `link3.e2`, `base.x`...).
    pub name: String,
    /// The nominal value (file units), when known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub nominal: Option<f64>,
    /// The error: actual = nominal + error.
    pub error: f64,
    /// Standard deviation of an identified error (kept when read, never written by simulate).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub std: Option<f64>,
}

/// Errors drawn uniformly in `[-len, len]` for every length parameter of `set` and in
/// `[-ang, ang]` for every angle parameter (both in the robot file's units), in the set's order.
///
/// This is the induced-error model of Zhong and Lewis, Section 4.1 (uniform in +-0.15 mm /
/// +-0.015 rad for their Table 2, +-2 mm / +-0.02 rad for their Table 4).
pub fn random_errors<R: Rng>(
    robot: &Robot,
    set: &ParamSet,
    len: f64,
    ang: f64,
    rng: &mut R,
) -> Vec<ParamError> {
    set.params
        .iter()
        .map(|p| {
            let s = match p.quantity {
                Quantity::Length => len,
                Quantity::Angle => ang,
            };
            let e = if s > 0.0 { rng.gen_range(-s..=s) } else { 0.0 };
            ParamError {
                name: p.name.clone(),
                nominal: robot.value(p.id),
                error: e,
                std: None,
            }
        })
        .collect()
}

#[derive(Deserialize)]
struct ErrorsReport {
    parameters: Vec<ParamError>,
}

const SHAPE: &str = "expected a list of {\"name\", \"error\"[, \"nominal\", \"std\"]} (numbers in \
                     the robot file's units) or an object with such a \"parameters\" list";

/// The 1-based line of the first occurrence of `"needle"` in `text` (1 if absent).
fn line_of(text: &str, needle: &str) -> u64 {
    let quoted = format!("\"{needle}\"");
    text.find(&quoted)
        .map_or(1, |off| text[..off].matches('\n').count() as u64 + 1)
}

/// Parse an errors file (see the module documentation) and check it against `robot`: every name
/// must be one of the robot's parameters, appear once, have a finite error, and, where a nominal
/// value is given, match the robot's nominal value. `source` names the text in messages.
pub fn parse_errors_json(text: &str, source: &str, robot: &Robot) -> Result<Vec<ParamError>> {
    let json_err = |e: serde_json::Error| {
        let what = if e.is_data() {
            format!("{e}; {SHAPE}")
        } else {
            e.to_string()
        };
        Error::input(
            Location::at(source, e.line() as u64, e.column().to_string()),
            what,
        )
    };
    let value: serde_json::Value = serde_json::from_str(text).map_err(json_err)?;
    let list: Vec<ParamError> = match &value {
        serde_json::Value::Array(_) => serde_json::from_str(text).map_err(json_err)?,
        serde_json::Value::Object(o) if o.contains_key("parameters") => {
            serde_json::from_str::<ErrorsReport>(text)
                .map_err(json_err)?
                .parameters
        }
        _ => return Err(Error::input(Location::line(source, 1), SHAPE)),
    };
    let names = robot.param_names();
    let mut seen: Vec<&str> = Vec::new();
    for p in &list {
        let at = Location::line(source, line_of(text, &p.name));
        if !names.contains(&p.name) {
            return Err(Error::input(
                at,
                format!(
                    "unknown parameter '{}' for robot '{}'; {}",
                    p.name,
                    robot.name,
                    crate::params::naming_hint(robot)
                ),
            ));
        }
        if seen.contains(&p.name.as_str()) {
            return Err(Error::input(
                at,
                format!("parameter '{}' is listed twice", p.name),
            ));
        }
        seen.push(&p.name);
        if !p.error.is_finite() {
            return Err(Error::input(
                at,
                format!("parameter '{}': the error must be a finite number", p.name),
            ));
        }
        if let (Some(n), Some(own)) = (p.nominal, robot.get_param(&p.name)) {
            if (n - own).abs() > 1e-9 * own.abs().max(1.0) {
                return Err(Error::input(
                    at,
                    format!(
                        "parameter '{}': nominal {} differs from the robot file's {} ({}); \
                         were these errors made for another robot file?",
                        p.name, n, own, robot.path
                    ),
                ));
            }
        }
    }
    Ok(list)
}

/// Read an errors file from disk; see [`parse_errors_json`].
pub fn read_errors_json(path: &Path, robot: &Robot) -> Result<Vec<ParamError>> {
    let text = crate::io::csvlog::read_text_file(path)?;
    parse_errors_json(&text, &path.display().to_string(), robot)
}

/// The errors that place the robot's base at `base` (file units) in the measurement frame, on top
/// of the base errors already in `errors`: the returned list has every parameter of `errors`, and
/// every `base.*` entry becomes `(base + error) - nominal`, so that the true base is `base` plus
/// any induced base error.
pub fn with_base(robot: &Robot, errors: &[ParamError], base: [f64; 6]) -> Vec<ParamError> {
    const NAMES: [&str; 6] = [
        "base.x", "base.y", "base.z", "base.rx", "base.ry", "base.rz",
    ];
    let mut out: Vec<ParamError> = errors
        .iter()
        .filter(|e| !NAMES.contains(&e.name.as_str()))
        .cloned()
        .collect();
    let mut base_entries = Vec::new();
    for (k, n) in NAMES.iter().enumerate() {
        let induced = errors
            .iter()
            .find(|e| e.name == *n)
            .map_or(0.0, |e| e.error);
        let nominal = robot.base[k];
        base_entries.push(ParamError {
            name: n.to_string(),
            nominal: Some(nominal),
            error: (base[k] + induced) - nominal,
            std: None,
        });
    }
    base_entries.append(&mut out);
    base_entries
}

/// The true robot: `robot` with `errors` added (actual = nominal + error).
pub fn apply_errors(robot: &Robot, errors: &[ParamError]) -> Result<Robot> {
    robot.with_errors(errors.iter().map(|e| (e.name.as_str(), e.error)))
}

/// The truth file of a simulation: robot name, units, seed and the induced `parameters` (every
/// entry with its nominal value), as pretty JSON ending in a newline.
pub fn write_truth_json(robot: &Robot, errors: &[ParamError], seed: Option<u64>) -> String {
    write_truth_json_with(robot, errors, seed, &[])
}

/// [`write_truth_json`] with further top-level entries (e.g. a stream's `clock_offset`), written
/// after `seed` and before `parameters`.
pub fn write_truth_json_with(
    robot: &Robot,
    errors: &[ParamError],
    seed: Option<u64>,
    extra: &[(&str, serde_json::Value)],
) -> String {
    #[derive(Serialize)]
    struct Units<'a> {
        length: &'a str,
        angle: &'a str,
    }
    #[derive(Serialize)]
    struct Truth<'a> {
        robot: &'a str,
        units: Units<'a>,
        #[serde(skip_serializing_if = "Option::is_none")]
        seed: Option<u64>,
        #[serde(flatten)]
        extra: std::collections::BTreeMap<String, serde_json::Value>,
        parameters: Vec<ParamError>,
    }
    let t = Truth {
        robot: &robot.name,
        units: Units {
            length: robot.units.length.name(),
            angle: robot.units.angle.name(),
        },
        seed,
        extra: extra
            .iter()
            .map(|(k, v)| (k.to_string(), v.clone()))
            .collect(),
        parameters: errors
            .iter()
            .map(|e| ParamError {
                name: e.name.clone(),
                nominal: e.nominal.or_else(|| robot.get_param(&e.name)),
                error: e.error,
                std: None,
            })
            .collect(),
    };
    let mut s = serde_json::to_string_pretty(&t).expect("truth serialises");
    s.push('\n');
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn ur5() -> Robot {
        Robot::from_file(Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/robots/ur5.toml"
        )))
        .unwrap()
    }

    #[test]
    fn random_errors_are_within_bounds_and_cover_the_set() {
        let r = ur5();
        let set = crate::params::select(&r, None, "test").unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let e = random_errors(&r, &set, 0.15, 0.5, &mut rng);
        assert_eq!(e.len(), set.len());
        for (p, e) in set.params.iter().zip(&e) {
            assert_eq!(p.name, e.name);
            let bound = if p.quantity == Quantity::Length {
                0.15
            } else {
                0.5
            };
            assert!(e.error.abs() <= bound && e.error != 0.0, "{e:?}");
        }
    }

    #[test]
    fn truth_round_trips_to_the_same_true_robot() {
        let r = ur5();
        let set = crate::params::select(&r, None, "test").unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let e = random_errors(&r, &set, 0.2, 0.02, &mut rng);
        let e = with_base(&r, &e, [2800.0, -10.0, 300.0, 0.5, -1.0, 170.0]);
        let text = write_truth_json(&r, &e, Some(4));
        let back = parse_errors_json(&text, "truth.json", &r).unwrap();
        assert_eq!(
            apply_errors(&r, &back).unwrap(),
            apply_errors(&r, &e).unwrap()
        );
        let t = apply_errors(&r, &back).unwrap();
        let bx = e.iter().find(|p| p.name == "base.x").unwrap().error;
        assert_eq!(t.base[0], bx);
        assert!((t.base[0] - 2800.0).abs() <= 0.2);
    }

    #[test]
    fn unknown_names_and_bad_nominals_are_rejected_with_a_line() {
        let r = ur5();
        let text = "[\n {\"name\": \"a2\", \"error\": 0.1},\n {\"name\": \"zz9\", \"error\": 1}\n]";
        let e = parse_errors_json(text, "e.json", &r)
            .unwrap_err()
            .to_string();
        assert!(e.contains("e.json:3") && e.contains("'zz9'"), "{e}");
        let text = "{\"parameters\": [{\"name\": \"a2\", \"nominal\": -400, \"error\": 0.1}]}";
        let e = parse_errors_json(text, "e.json", &r)
            .unwrap_err()
            .to_string();
        assert!(e.contains("nominal -400") && e.contains("-425"), "{e}");
        let e = parse_errors_json("{\"x\": 1}", "e.json", &r)
            .unwrap_err()
            .to_string();
        assert!(e.contains("e.json:1") && e.contains("parameters"), "{e}");
    }
}
