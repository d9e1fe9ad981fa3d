//! Plausibility of a log against the robot, before anything is fitted: the checks every command
//! that reads measurements makes, so that a unit mix-up or an absurd number ends with exit
//! status 2 and the flag that fixes it instead of a confident wrong answer.
//!
//! - [`check_range`]: every number within a plausible bound of the robot's size (`1e6` times its
//!   reach for lengths, `1e4` turns for angles), so that `x = 1e308` is named by line and column
//!   instead of overflowing the statistics.
//! - [`check_scale`]: the spread of the measured points against the spread of the nominal tool
//!   points at the same joints (a log in m for a robot in mm is 1000 times too small).
//! - [`check_units`]: the nominal model's misfit after registering the measurement frame
//!   (Khanesar et al. eq. 8, [`register::rigid`]) is compared with the misfit under the
//!   readings a technician most often gets wrong: joint columns in radians for a robot in degrees
//!   (all of them, or one), orientation columns in radians, a rotation vector (Universal Robots)
//!   read as roll-pitch-yaw. A reading that fits five times better while the given one is far
//!   beyond any calibration error is named with the flag that selects it.

use crate::error::{Error, Location, Result};
use crate::io::{csvlog::joint_names, LogFormat, Table};
use crate::kinematics::{register, rotation_vector, rpy_matrix, Chain};
use crate::robot::{JointType, Robot};
use crate::units::{AngleUnit, Quantity, Units};
use nalgebra::{Matrix3, Rotation3, Vector3};

/// Lengths larger than this many robot reaches are not measurements of that robot.
pub const MAX_REACHES: f64 = 1e6;

/// Angles larger than this many turns are not joint readings or orientations.
pub const MAX_TURNS: f64 = 1e4;

/// Most rows the unit checks look at (evenly spaced).
pub const SAMPLE_ROWS: usize = 2000;

/// A misfit (position RMS after registration, mm) beyond this fraction of the reach is far
/// beyond any kinematic error.
pub const FAR_FRACTION: f64 = 0.02;

/// An alternative reading must fit this many times better to be named.
pub const BETTER: f64 = 5.0;

/// Orientation misfit (rad) beyond which the orientation reading is questioned: 5 degrees.
pub const FAR_ANGLE: f64 = 0.0873;

/// Check that every number of the log's columns `q1..qN, x, y, z, rx, ry, rz` (robot file units)
/// is within a plausible bound of the robot: lengths within [`MAX_REACHES`] reaches, angles
/// within [`MAX_TURNS`] turns.
pub fn check_range(table: &Table, robot: &Robot, reach: f64) -> Result<()> {
    let u = robot.units;
    let kinds = robot.joint_quantities();
    let max_len = MAX_REACHES * reach;
    let max_ang = MAX_TURNS * std::f64::consts::TAU;
    let mut cols: Vec<(String, Quantity)> =
        joint_names(robot.dof()).into_iter().zip(kinds).collect();
    for c in ["x", "y", "z"] {
        cols.push((c.to_string(), Quantity::Length));
    }
    for c in ["rx", "ry", "rz"] {
        cols.push((c.to_string(), Quantity::Angle));
    }
    for (name, q) in &cols {
        let Some(v) = table.get(name) else { continue };
        let (bound, what) = match q {
            Quantity::Length => (max_len, "lengths"),
            Quantity::Angle => (max_ang, "angles"),
        };
        let to_in = |x: f64| match q {
            Quantity::Length => u.len_in(x),
            Quantity::Angle => u.ang_in(x),
        };
        if let Some(i) = v
            .iter()
            .position(|&x| to_in(x).abs().is_nan() || to_in(x).abs() > bound)
        {
            let shown = match q {
                Quantity::Length => format!("{} {}", u.len_out(bound), u.length.name()),
                Quantity::Angle => format!("{} {}", u.ang_out(bound), u.angle.name()),
            };
            return Err(Error::input(
                table.at(i, name),
                format!(
                    "{} is not a plausible value for this robot (its {what} stay within {shown}); correct or remove this row, or check the column's unit",
                    if v[i].abs() < 1e12 { v[i].to_string() } else { format!("{:e}", v[i]) }
                ),
            ));
        }
    }
    Ok(())
}

/// Check that the measured points `meas` spread about as much as the nominal model's points
/// `model` at the same joints (within a factor of 3), naming the likely unit mix-up and the flag.
pub fn check_scale(
    model: &[Vector3<f64>],
    meas: &[Vector3<f64>],
    units: Units,
    source: &str,
) -> Result<()> {
    let n = meas.len().min(model.len());
    if n < 3 {
        return Ok(());
    }
    let (sm, sd) = (spread(&model[..n]), spread(&meas[..n]));
    if !(sm > 0.0 && sd > 0.0) {
        return Ok(());
    }
    let lu = units.length.name();
    let ratio = sd / sm;
    if (1.0 / 3.0..=3.0).contains(&ratio) {
        return Ok(());
    }
    let other = if lu == "mm" { "m" } else { "mm" };
    let hint = if (300.0..3000.0).contains(&ratio) {
        format!(" (about 1000 times: are the measurements in mm while the robot file says m? then give --length-unit {other})")
    } else if (1.0 / 3000.0..1.0 / 300.0).contains(&ratio) {
        format!(" (about 1/1000: are the measurements in m while the robot file says mm? then give --length-unit {other})")
    } else if (15.0..40.0).contains(&ratio) || (1.0 / 40.0..1.0 / 15.0).contains(&ratio) {
        " (about 25 times: inches?)".to_string()
    } else {
        String::new()
    };
    Err(Error::input(
        Location::file(source),
        format!(
            "the measured points spread over {:.4} {lu} but the robot's tool points at the same joints spread over {:.4} {lu}, {ratio:.4} times as much{hint}; write the log in the robot file's length unit ({lu}) or say which it uses with --length-unit, and check the joint columns (--joint-unit)",
            units.len_out(sd),
            units.len_out(sm)
        ),
    ))
}

/// RMS distance of points from their centroid (0 for none).
pub fn spread(v: &[Vector3<f64>]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    let n = v.len() as f64;
    let c = v.iter().sum::<Vector3<f64>>() / n;
    (v.iter().map(|p| (p - c).norm_squared()).sum::<f64>() / n).sqrt()
}

/// Check that a tracker stream `tracker` (mm) spreads about as much as the nominal tool points
/// `nominal` (mm) of the joint stream it is synchronised with: a factor near 1000 or 25 is a
/// length unit mix-up, named with the `length_unit` of `--tracker-format` that fixes it. The
/// streams need not cover the same time, so only a factor beyond 10 is questioned.
pub fn check_tracker_scale(
    nominal: &[Vector3<f64>],
    tracker: &[Vector3<f64>],
    units: Units,
    source: &str,
) -> Result<()> {
    let (sm, sd) = (spread(nominal), spread(tracker));
    if !(sm > 0.0 && sd > 0.0) || (0.1..=10.0).contains(&(sd / sm)) {
        return Ok(());
    }
    let ratio = sd / sm;
    let lu = units.length.name();
    let hint = if (1.0 / 3000.0..1.0 / 300.0).contains(&ratio) {
        " (about 1/1000: a tracker exporting m for a robot file in mm? give --tracker-format with length_unit = \"m\", e.g. a format file, see docs/logs.md)"
    } else if (300.0..3000.0).contains(&ratio) {
        " (about 1000 times: a tracker exporting mm for a robot file in m? give --tracker-format with length_unit = \"mm\")"
    } else if (15.0..40.0).contains(&ratio) || (1.0 / 40.0..1.0 / 15.0).contains(&ratio) {
        " (about 25 times: inches?)"
    } else {
        ""
    };
    Err(Error::input(
        Location::file(source),
        format!(
            "the tracker points spread over {:.4} {lu} but the robot's nominal tool points over the joint stream spread over {:.4} {lu}, {ratio:.4} times as much{hint}; the tracker stream must be in the robot file's length unit ({lu}) or say its unit",
            units.len_out(sd),
            units.len_out(sm)
        ),
    ))
}

/// Measurements to check: joints (internal units), measured points (mm), and for pose logs the
/// orientation columns as the log gave them (robot file angle unit, after the log format's
/// conversion).
pub struct Sample<'a> {
    /// Joints per row.
    pub joints: Vec<&'a [f64]>,
    /// Measured points.
    pub points: Vec<Vector3<f64>>,
    /// `rx, ry, rz` columns (pose logs).
    pub rot: Option<[&'a [f64]; 3]>,
}

/// The nominal model's misfit on a reading: position RMS (mm) and orientation RMS (rad) after
/// registering the measurement frame (or in the base frame when `fixed`). `None` when the points
/// cannot be registered.
fn misfit(
    chain: &Chain,
    joints: &[Vec<f64>],
    points: &[Vector3<f64>],
    rot: Option<&[Matrix3<f64>]>,
    fixed: bool,
) -> Option<(f64, f64)> {
    // Chain::fk's numbers from the compiled chain (see implausible_result).
    let mut fk = crate::kinematics::Compiled::new(chain, &[]);
    let mut frames = Vec::with_capacity(joints.len());
    fk.fk_each(joints.iter().map(|q| q.as_slice()), |f| frames.push(f));
    let model: Vec<Vector3<f64>> = frames.iter().map(|f| f.p).collect();
    let t = if fixed {
        crate::kinematics::Frame::identity()
    } else {
        register::rigid(&model, points)?
    };
    let n = points.len().max(1) as f64;
    let pos = (model
        .iter()
        .zip(points)
        .map(|(m, p)| (t.transform_point(m) - p).norm_squared())
        .sum::<f64>()
        / n)
        .sqrt();
    let ang = rot.map_or(0.0, |r| {
        (frames
            .iter()
            .zip(r)
            .map(|(f, rm)| rotation_vector(&(t.r * f.r * rm.transpose())).norm_squared())
            .sum::<f64>()
            / n)
            .sqrt()
    });
    Some((pos, ang))
}

/// Check the units and conventions of a point or pose log against the nominal robot (see the
/// module documentation). `fixed`: the measurements are in the robot's base frame.
pub fn check_units(
    robot: &Robot,
    sample: &Sample,
    format: &LogFormat,
    source: &str,
    fixed: bool,
) -> Result<()> {
    let n = sample.points.len();
    if n < 4 {
        return Ok(());
    }
    let idx = crate::solve::sample_blocks(n, SAMPLE_ROWS);
    let chain = robot.chain();
    let reach = robot.reach();
    let u = robot.units;
    let joints: Vec<Vec<f64>> = idx.iter().map(|&i| sample.joints[i].to_vec()).collect();
    let points: Vec<Vector3<f64>> = idx.iter().map(|&i| sample.points[i]).collect();
    let raw: Option<Vec<[f64; 3]>> = sample
        .rot
        .map(|c| idx.iter().map(|&i| [c[0][i], c[1][i], c[2][i]]).collect());
    let as_rpy = |f: &dyn Fn(f64) -> f64| -> Option<Vec<Matrix3<f64>>> {
        raw.as_ref().map(|r| {
            r.iter()
                .map(|a| rpy_matrix([f(a[0]), f(a[1]), f(a[2])]))
                .collect()
        })
    };
    let given_rot = as_rpy(&|v| u.ang_in(v));
    let cost = |(p, a): (f64, f64)| (p * p + (reach * a).powi(2)).sqrt();
    let Some(given) = misfit(&chain, &joints, &points, given_rot.as_deref(), fixed) else {
        return Ok(());
    };
    let lu = u.length.name();
    let far = FAR_FRACTION * reach;
    // Joint columns in the other angle unit.
    if format.joint_unit.is_none() && cost(given) > far {
        let types: Vec<JointType> = robot.joints.iter().map(|j| j.kind).collect();
        let factor = match u.angle {
            AngleUnit::Deg => 180.0 / std::f64::consts::PI,
            AngleUnit::Rad => std::f64::consts::PI / 180.0,
        };
        let other = match u.angle {
            AngleUnit::Deg => "rad",
            AngleUnit::Rad => "deg",
        };
        // Columns whose every value is a plausible reading in the other unit.
        let cand: Vec<usize> = (0..robot.dof())
            .filter(|&j| types[j] == JointType::Revolute)
            .filter(|&j| match u.angle {
                AngleUnit::Deg => joints.iter().all(|q| (q[j] * factor).abs() <= 6.3),
                AngleUnit::Rad => joints.iter().any(|q| q[j].abs() > 6.3),
            })
            .collect();
        let read = |cols: &[usize]| {
            let q: Vec<Vec<f64>> = joints
                .iter()
                .map(|q| {
                    let mut q = q.clone();
                    for &j in cols {
                        q[j] *= factor;
                    }
                    q
                })
                .collect();
            misfit(&chain, &q, &points, given_rot.as_deref(), fixed)
        };
        let mut tries: Vec<(Vec<usize>, String)> = Vec::new();
        let revolute = types.iter().filter(|t| **t == JointType::Revolute).count();
        if !cand.is_empty() && cand.len() == revolute {
            tries.push((
                cand.clone(),
                format!(
                    "the revolute joint columns are read in {other}: give --joint-unit {other}"
                ),
            ));
        }
        if cand.len() < revolute || cand.len() > 1 {
            for &j in &cand {
                let scale = if other == "rad" {
                    "57.29577951308232"
                } else {
                    "0.017453292519943295"
                };
                tries.push((
                    vec![j],
                    format!(
                        "only column q{} is read in {other}: convert that column (e.g. --columns q{}={scale}*q{}, or the log's own name for it) or fix the log",
                        j + 1,
                        j + 1,
                        j + 1
                    ),
                ));
            }
        }
        let best = tries
            .iter()
            .filter_map(|(cols, fix)| read(cols).map(|m| (cost(m), fix)))
            .min_by(|a, b| a.0.total_cmp(&b.0));
        if let Some((c, fix)) = best {
            if c * BETTER < cost(given) {
                return Err(Error::input(
                    Location::file(source),
                    format!(
                        "the nominal robot misses these measurements by {:.4} {lu} (RMS after registering the measurement frame, orientation counted at {:.4} {lu} per rad), far beyond any calibration error, but by {:.4} {lu} if {fix}",
                        u.len_out(cost(given)),
                        u.len_out(reach),
                        u.len_out(c)
                    ),
                ));
            }
        }
    }
    // Orientation columns.
    if raw.is_some() && given.1 > FAR_ANGLE {
        let mut tries: Vec<(Option<Vec<Matrix3<f64>>>, &str)> = Vec::new();
        let rotvec = |f: &dyn Fn(f64) -> f64| -> Option<Vec<Matrix3<f64>>> {
            raw.as_ref().map(|r| {
                r.iter()
                    .map(|a| *Rotation3::new(Vector3::new(f(a[0]), f(a[1]), f(a[2]))).matrix())
                    .collect()
            })
        };
        if format.angle_unit.is_none() && u.angle == AngleUnit::Deg {
            tries.push((
                as_rpy(&|v| v),
                "rx, ry, rz are radians: give --angle-unit rad",
            ));
        }
        if format.orientation == crate::io::logformat::Orientation::Rpy {
            tries.push((
                rotvec(&|v| u.ang_in(v)),
                "rx, ry, rz are a rotation vector (as Universal Robots report a TCP pose): give --orientation rotvec",
            ));
            if format.angle_unit.is_none() && u.angle == AngleUnit::Deg {
                tries.push((
                    rotvec(&|v| v),
                    "rx, ry, rz are a rotation vector in radians (a Universal Robots TCP pose): give --orientation rotvec --angle-unit rad",
                ));
            }
        }
        let best = tries
            .iter()
            .filter_map(|(r, fix)| {
                misfit(&chain, &joints, &points, r.as_deref(), fixed).map(|m| (m.1, *fix))
            })
            .min_by(|a, b| a.0.total_cmp(&b.0));
        let au = u.angle.name();
        match best {
            Some((a, fix)) if a * BETTER < given.1 => {
                return Err(Error::input(
                    Location::file(source),
                    format!(
                        "the measured orientations differ from the nominal robot's by {:.4} {au} (RMS after registering the measurement frame), far beyond any calibration error, but by {:.4} {au} if {fix}",
                        u.ang_out(given.1),
                        u.ang_out(a)
                    ),
                ));
            }
            _ if given.1 > 4.0 * FAR_ANGLE => {
                return Err(Error::input(
                    Location::file(source),
                    format!(
                        "the measured orientations differ from the nominal robot's by {:.4} {au} (RMS after registering the measurement frame), far beyond any calibration error; check what rx, ry, rz mean (--orientation rpy|rotvec, --angle-unit) and the joint columns, or fit the positions only with --measure points",
                        u.ang_out(given.1)
                    ),
                ));
            }
            _ => {}
        }
    }
    Ok(())
}

/// The checks of a point or pose log's table made before its numeric columns are converted
/// and freed (`measure::logs::measurements_consuming`), as identify and evaluate read their
/// logs: the range check ([`check_range`]), then the orientation columns `rx, ry, rz` of the rows
/// the unit check samples (`sample_blocks(n, SAMPLE_ROWS)`, so the same rows and verdict as a
/// check of the whole table's columns), handed to [`check_units_sampled`].
pub fn check_table(table: &Table, robot: &Robot, reach: f64) -> Result<Option<Vec<Vec<f64>>>> {
    check_range(table, robot, reach)?;
    let idx = crate::solve::sample_blocks(table.len(), SAMPLE_ROWS);
    Ok(["rx", "ry", "rz"]
        .iter()
        .map(|c| table.get(c).map(|v| idx.iter().map(|&i| v[i]).collect()))
        .collect::<Option<Vec<Vec<f64>>>>())
}

/// [`check_units`] on the rows [`check_table`] sampled, with the converted measurements `data`
/// and the sampled orientation columns `rot` (used when `data` has orientations).
pub fn check_units_sampled(
    robot: &Robot,
    data: &super::Measurements,
    rot: Option<&[Vec<f64>]>,
    format: &LogFormat,
    source: &str,
    fixed: bool,
) -> Result<()> {
    let idx = crate::solve::sample_blocks(data.len(), SAMPLE_ROWS);
    let sample = Sample {
        joints: idx.iter().map(|&i| data.joints(i)).collect(),
        points: idx.iter().map(|&i| data.position(i)).collect(),
        rot: match (rot, data.has_orientation()) {
            (Some(r), true) if r.len() == 3 => Some([&r[0][..], &r[1][..], &r[2][..]]),
            _ => None,
        },
    };
    check_units(robot, &sample, format, source, fixed)
}

/// Largest plausible change of one length parameter by calibration, as a fraction of the reach.
pub const MAX_LENGTH_CHANGE: f64 = 0.1;

/// Largest plausible change of one angle parameter by calibration (rad): 20 degrees.
pub const MAX_ANGLE_CHANGE: f64 = 0.349_065_850_398_865_9;

/// Why an identified model is implausible, if it is: a robot that collapsed or stretched (the
/// spread of its tool points at the training joints differs from the start model's by more than
/// 20%), or one parameter that moved by more than [`MAX_LENGTH_CHANGE`] of the reach or
/// [`MAX_ANGLE_CHANGE`]. `elements` are the identified chain elements, `names` their names.
pub fn implausible_result(
    start: &Chain,
    calibrated: &Chain,
    elements: &[usize],
    names: &[String],
    joints: &[&[f64]],
    reach: f64,
    units: Units,
) -> Option<String> {
    let idx = crate::solve::sample_blocks(joints.len(), SAMPLE_ROWS);
    // The compiled chain: Chain::fk's numbers (bit for bit), the constant rotations' sin_cos
    // taken once instead of at every row.
    let tool_spread = |c: &Chain| {
        let mut fk = crate::kinematics::Compiled::new(c, &[]);
        let mut p: Vec<Vector3<f64>> = Vec::with_capacity(idx.len());
        fk.fk_each(idx.iter().map(|&i| joints[i]), |f| p.push(f.p));
        spread(&p)
    };
    let (s0, s1) = (tool_spread(start), tool_spread(calibrated));
    let lu = units.length.name();
    if s0 > 0.0 && !(0.8..=1.25).contains(&(s1 / s0)) {
        return Some(format!(
            "the identified robot's tool points spread over {:.4} {lu} where the start model's spread over {:.4} {lu}: the fit {} the robot instead of correcting small errors (a degenerate solution, e.g. from mislabelled rows or a unit mix-up)",
            units.len_out(s1),
            units.len_out(s0),
            if s1 < s0 { "collapsed" } else { "stretched" }
        ));
    }
    for (k, &e) in elements.iter().enumerate() {
        let (a, b) = (&start.elements[e], &calibrated.elements[e]);
        let d = (b.value - a.value).abs();
        let rotation = a.op.is_rotation();
        let bad = if rotation {
            d.is_nan() || d > MAX_ANGLE_CHANGE
        } else {
            d.is_nan() || d > MAX_LENGTH_CHANGE * reach
        };
        if bad {
            let shown = if rotation {
                format!("{:.4} {}", units.ang_out(d), units.angle.name())
            } else {
                format!("{:.4} {lu}", units.len_out(d))
            };
            return Some(format!(
                "{} changed by {shown}, more than any calibration error of this robot (limits {:.4} {lu} and {:.4} {}): check the log's units and rows",
                names.get(k).map_or("a parameter", |s| s.as_str()),
                units.len_out(MAX_LENGTH_CHANGE * reach),
                units.ang_out(MAX_ANGLE_CHANGE),
                units.angle.name()
            ));
        }
    }
    None
}
