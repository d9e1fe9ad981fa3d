//! `kincal evaluate`: how far off the robot model is, before and after calibration.
//!
//! A log of joint readings with measurements is run through the nominal model and, where given,
//! the calibrated one. For point and pose logs every row gets its position error (model minus
//! measured, in the measurement frame) and for poses its orientation error angle; for touch logs
//! every row gets its signed deviation from its plane. [`stats`] turns lists of those into the
//! papers' statistics, over all rows and broken down by the log's `set` and `region` columns.
//!
//! Anything evaluation itself fits (the nominal model's base registration, an unknown plane) is
//! fitted on the rows marked `train` when the log has a `set` column with train rows, otherwise on
//! all rows, so that test rows stay unseen. See `docs/evaluate.md`.

pub mod iso9283;
pub mod plot;
pub mod report;
pub mod stats;
pub mod touches;

use crate::error::{Error, Location, Result};
use crate::io::{csvlog::joint_names, read_table, Input, LogFormat, Table, TableSpec};
use crate::kinematics::{register, rotation_vector, Frame};
use crate::measure::logs::{check_joints, measurements_consuming, LogMeta, Split};
#[cfg(doc)]
use crate::measure::logs::{points_taking_text, poses_taking_text};
use crate::measure::{MeasureKind, Measurements};
use crate::robot::Robot;
use crate::units::Units;
use nalgebra::{Matrix3, Vector3};
use stats::{AxisStats, LengthStats, PooledStats};

/// Read an evaluation log: the joint columns must match the robot; the kind is decided by the
/// columns present (`plane` makes a touch log; otherwise `x, y, z` are required, with all of
/// `rx, ry, rz` for a pose log).
/// `format` says how the log is written (column map, separators, units; see `docs/logs.md`).
pub fn read_log(input: &Input, robot: &Robot, format: &LogFormat) -> Result<(Table, MeasureKind)> {
    let mut numeric = joint_names(robot.dof());
    numeric.extend(MeasureKind::log_columns().into_iter().map(String::from));
    numeric.extend(crate::measure::payload::PAYLOAD_COLUMNS.map(String::from));
    let spec = TableSpec::default()
        .optional(&numeric)
        .text(&["id", "set", "region", "plane", "cycle"])
        .with_format(format, robot);
    let table = read_table(input, &spec)?;
    check_joints(&table, robot)?;
    let header = Location::line(&table.source, 1);
    let kind = if table.has("plane") {
        MeasureKind::Planes
    } else {
        for c in ["x", "y", "z"] {
            if !table.has(c) {
                return Err(Error::input(
                    header,
                    format!(
                        "missing column '{c}': a point or pose log needs x, y, z (rx, ry, rz for \
                         poses) and a touch log needs a 'plane' column; the header has {}",
                        table.headers.join(",")
                    ),
                ));
            }
        }
        crate::measure::logs::log_kind(&table)?
    };
    if table.is_empty() {
        return Err(Error::input(
            Location::file(&table.source),
            "the log has a header but no rows: nothing to evaluate",
        ));
    }
    Ok((table, kind))
}

/// Check that a calibrated robot can be compared with the nominal one on the same log.
pub fn check_calibrated(nominal: &Robot, calibrated: &Robot) -> Result<()> {
    if calibrated.dof() != nominal.dof() {
        return Err(Error::input(
            Location::file(&calibrated.path),
            format!(
                "the calibrated robot '{}' has {} joints but the nominal robot '{}' ({}) has {}; \
                 --calibrated must be a calibration of the --robot file",
                calibrated.name,
                calibrated.dof(),
                nominal.name,
                nominal.path,
                nominal.dof()
            ),
        ));
    }
    Ok(())
}

/// Mark the rows of a log without a `set` column as train or test exactly as `identify --train
/// FRACTION --seed SEED` splits it (the same [`crate::identify::pipeline::split`]), so that evaluation
/// reports the rows that identification held out. A log with a `set` column keeps it; the
/// returned warnings say that `--train` was ignored.
pub fn apply_split(meta: &mut LogMeta, train: f64, seed: u64) -> Result<Vec<String>> {
    let cfg = crate::identify::pipeline::Config {
        train: Some(train),
        seed,
        ..Default::default()
    };
    if !(train > 0.0 && train <= 1.0) {
        return Err(Error::Usage(format!(
            "--train must be a fraction in (0, 1], found {train}"
        )));
    }
    let mut warnings = Vec::new();
    let n = meta.lines.len();
    let (tr, _) = crate::identify::pipeline::split(n, meta, &cfg, &mut warnings)?;
    if meta.sets.is_none() {
        let mut sets = vec![Split::Test; n];
        for i in tr {
            sets[i] = Split::Train;
        }
        meta.sets = Some(sets);
    }
    Ok(warnings)
}

/// Which rows evaluation fits on (base registration, unknown planes).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FitRows {
    /// The rows.
    pub rows: Vec<usize>,
    /// True when they are the log's train rows, false for all rows.
    pub train_only: bool,
}

impl FitRows {
    /// The train rows where the log marks some, else all rows.
    pub fn of(meta: &LogMeta) -> FitRows {
        let n = meta.lines.len();
        if let Some(sets) = &meta.sets {
            let train: Vec<usize> = (0..n).filter(|&i| sets[i] == Split::Train).collect();
            if !train.is_empty() {
                return FitRows {
                    rows: train,
                    train_only: true,
                };
            }
        }
        FitRows {
            rows: (0..n).collect(),
            train_only: false,
        }
    }
    /// "the 146 train rows" / "all 209 rows".
    pub fn describe(&self) -> String {
        if self.train_only {
            format!("the {} train rows", self.rows.len())
        } else {
            format!("all {} rows", self.rows.len())
        }
    }
}

/// A set of rows that a report breaks down by.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum GroupKey {
    /// Every row.
    All,
    /// The rows of one `set`.
    Set(Split),
    /// The rows of one `region` label.
    Region(String),
}

impl GroupKey {
    /// The label used in text reports.
    pub fn label(&self) -> String {
        match self {
            GroupKey::All => "all rows".into(),
            GroupKey::Set(Split::Train) => "train".into(),
            GroupKey::Set(Split::Test) => "test".into(),
            GroupKey::Region(r) => format!("region {r}"),
        }
    }
}

/// The rows of one breakdown.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Group {
    /// Which rows.
    pub key: GroupKey,
    /// Their indices.
    pub rows: Vec<usize>,
}

/// All rows, then train and test (where the log has a `set` column and rows of that set), then
/// each region in order of first appearance.
pub fn groups(meta: &LogMeta) -> Vec<Group> {
    let n = meta.lines.len();
    let mut out = vec![Group {
        key: GroupKey::All,
        rows: (0..n).collect(),
    }];
    if let Some(sets) = &meta.sets {
        for s in [Split::Train, Split::Test] {
            let rows: Vec<usize> = (0..n).filter(|&i| sets[i] == s).collect();
            if !rows.is_empty() {
                out.push(Group {
                    key: GroupKey::Set(s),
                    rows,
                });
            }
        }
    }
    if let Some(regions) = &meta.regions {
        let mut labels: Vec<&String> = Vec::new();
        for r in regions {
            if !labels.contains(&r) {
                labels.push(r);
            }
        }
        for l in labels {
            out.push(Group {
                key: GroupKey::Region(l.clone()),
                rows: (0..n).filter(|&i| &regions[i] == l).collect(),
            });
        }
    }
    out
}

/// Where an evaluated model's base is placed (identify's measurement-frame choice is
/// [`crate::identify::pipeline::BaseMode`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Placement {
    /// As in the robot file.
    AsGiven,
    /// Registered to the measurements by least squares before evaluating.
    Register,
}

/// One model to evaluate.
#[derive(Debug, Clone, Copy)]
pub struct ModelSpec<'a> {
    /// `nominal` or `calibrated`.
    pub label: &'static str,
    /// The robot.
    pub robot: &'a Robot,
    /// Whether its base is registered first.
    pub base: Placement,
}

/// The least-squares base registration applied to a model: measured ~ `frame * model`.
#[derive(Debug, Clone, PartialEq)]
pub struct Registration {
    /// The correction applied on the world side of the model's base.
    pub frame: Frame,
    /// How many rows it was fitted on.
    pub rows: usize,
    /// Whether those were the train rows.
    pub train_only: bool,
}

/// The errors of one model on every row of a point or pose log (internal units).
#[derive(Debug, Clone, PartialEq)]
pub struct PointErrors {
    /// `nominal` or `calibrated`.
    pub label: String,
    /// The robot file.
    pub file: String,
    /// The registration applied, if any.
    pub registration: Option<Registration>,
    /// Position error `model - measured` per row (mm).
    pub dp: Vec<Vector3<f64>>,
    /// Orientation error angle per row (rad): the angle of `R_model R_measured^T`; pose logs only.
    pub angle: Option<Vec<f64>>,
}

/// The statistics of one model over one group of rows, in the robot file's units.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PointSummary {
    /// Rows.
    pub count: usize,
    /// x component of the position error.
    pub x: AxisStats,
    /// y component.
    pub y: AxisStats,
    /// z component.
    pub z: AxisStats,
    /// Length of the position error (Motta et al. eq. 8).
    #[serde(rename = "3d")]
    pub d3: LengthStats,
    /// Khanesar et al. Table 4's "3D" rows: the three axes pooled.
    pub pooled: PooledStats,
    /// Orientation error angle (pose logs).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub orientation: Option<LengthStats>,
}

impl PointErrors {
    /// The statistics over `rows` (non-empty), converted to the file units `u`.
    pub fn summary(&self, rows: &[usize], u: &Units) -> PointSummary {
        let k = u.len_out(1.0);
        let ax = |a: usize| {
            AxisStats::of(rows.iter().map(|&i| self.dp[i][a]))
                .expect("non-empty group")
                .scaled(k)
        };
        let (x, y, z) = (ax(0), ax(1), ax(2));
        PointSummary {
            count: rows.len(),
            d3: LengthStats::of(rows.iter().map(|&i| self.dp[i].norm()))
                .expect("non-empty group")
                .scaled(k),
            pooled: PooledStats::of(&x, &y, &z),
            x,
            y,
            z,
            orientation: self.angle.as_ref().map(|a| {
                LengthStats::of(rows.iter().map(|&i| a[i]))
                    .expect("non-empty group")
                    .scaled(u.ang_out(1.0))
            }),
        }
    }
}

/// A point or pose log to evaluate: its measurements (internal units) and its rows.
#[derive(Debug, Clone, PartialEq)]
pub struct Measured {
    /// The measurements.
    pub measurements: Measurements,
    /// Row metadata.
    pub meta: LogMeta,
}

impl Measured {
    /// Number of rows.
    pub fn len(&self) -> usize {
        self.measurements.len()
    }
    /// True when there are no rows.
    pub fn is_empty(&self) -> bool {
        self.measurements.is_empty()
    }
    /// The joints of row `i`.
    pub fn joints(&self, i: usize) -> &[f64] {
        self.measurements.joints(i)
    }
    /// The joints of every row, in row order.
    pub fn rows(&self) -> impl Iterator<Item = &[f64]> + '_ {
        (0..self.len()).map(|i| self.joints(i))
    }
    /// The measured positions (mm).
    pub fn positions(&self) -> &[Vector3<f64>] {
        self.measurements.positions()
    }
    /// The measured orientations (pose logs).
    pub fn orientations(&self) -> Option<&[Matrix3<f64>]> {
        self.measurements.orientations()
    }
    /// The measurements of a table read by [`read_log`] (kind points or poses), converted with the
    /// nominal robot's units. The `id`, `region` and `campaign` columns move into the metadata
    /// (they are gone from `table`) instead of being copied, and the numeric columns are freed
    /// once converted ([`Measured::consuming`]).
    pub fn from_table(table: &mut Table, kind: MeasureKind, robot: &Robot) -> Result<Measured> {
        Self::consuming(table, kind, robot, |_| Ok(())).map(|(m, ())| m)
    }
    /// [`Measured::from_table`] with a check of the whole table before its numeric columns are
    /// taken ([`measurements_consuming`]: after the payload and `set` columns are read, so the
    /// errors come in the order of a conversion followed by the check); what the check returns
    /// is handed back. The values are those of the copying conversion ([`points_taking_text`],
    /// [`poses_taking_text`]), bit for bit.
    pub fn consuming<T>(
        table: &mut Table,
        kind: MeasureKind,
        robot: &Robot,
        check: impl FnOnce(&Table) -> Result<T>,
    ) -> Result<(Measured, T)> {
        if kind == MeasureKind::Planes {
            return Err(Error::Failed(
                "internal: a touch log is not a point log".into(),
            ));
        }
        let (measurements, meta, checked) = measurements_consuming(table, robot, kind, check)?;
        Ok((Measured { measurements, meta }, checked))
    }
}

/// The errors of one model on a point or pose log.
///
/// With [`Placement::Register`] the model's tool points on the fit rows are first registered onto
/// the measured points by the least-squares rigid transform (Kabsch; Khanesar et al. eq. 8), which
/// is then applied to positions and orientations alike: this is Zhong and Lewis's "base
/// calibration" of Table 8, done by "minimising the total inaccuracy ... in the least square sense".
pub fn point_errors(model: &ModelSpec, data: &Measured, fit: &FitRows) -> Result<PointErrors> {
    let kin = crate::model::record::kinematics(model.robot);
    // A point log needs the tool points alone (a quarter of the frames' memory).
    match data.orientations() {
        None => errors_of(model, data, fit, &tool_map(&kin, data, |f| f.p)),
        Some(_) => errors_of(model, data, fit, &tool_map(&kin, data, |f| f)),
    }
}

/// What [`point_errors`] reads of a row's model tool frame: its point, and its rotation where
/// the value holds one (a pose log's).
trait Tool: Send + Sync + Clone {
    fn point(&self) -> Vector3<f64>;
    fn rotation(&self) -> Matrix3<f64>;
}

impl Tool for Vector3<f64> {
    fn point(&self) -> Vector3<f64> {
        *self
    }
    /// Not read: a point log has no measured orientations.
    fn rotation(&self) -> Matrix3<f64> {
        Matrix3::identity()
    }
}

impl Tool for Frame {
    fn point(&self) -> Vector3<f64> {
        self.p
    }
    fn rotation(&self) -> Matrix3<f64> {
        self.r
    }
}

/// [`point_errors`] from the model's tool values of every row.
fn errors_of<T: Tool>(
    model: &ModelSpec,
    data: &Measured,
    fit: &FitRows,
    frames: &[T],
) -> Result<PointErrors> {
    let registration = match model.base {
        Placement::AsGiven => None,
        Placement::Register => {
            let from: Vec<Vector3<f64>> = fit.rows.iter().map(|&i| frames[i].point()).collect();
            let to: Vec<Vector3<f64>> = fit.rows.iter().map(|&i| data.positions()[i]).collect();
            let frame = register::rigid(&from, &to).ok_or_else(|| {
                Error::BadData(format!(
                    "{}: cannot register the {} model's base on {}: least-squares registration \
                     needs at least 3 measured points that are not on one line; give more rows \
                     or use --keep-base to evaluate the nominal model's base as written",
                    data.meta.source,
                    model.label,
                    fit.describe()
                ))
            })?;
            Some(Registration {
                frame,
                rows: fit.rows.len(),
                train_only: fit.train_only,
            })
        }
    };
    let t = registration
        .as_ref()
        .map(|r| r.frame)
        .unwrap_or_else(Frame::identity);
    let dp = in_order(frames.len(), |i| {
        t.transform_point(&frames[i].point()) - data.positions()[i]
    });
    let angle = data.orientations().map(|rs| {
        in_order(frames.len(), |i| {
            rotation_vector(&(t.r * frames[i].rotation() * rs[i].transpose())).norm()
        })
    });
    Ok(PointErrors {
        label: model.label.to_string(),
        file: model.robot.path.clone(),
        registration,
        dp,
        angle,
    })
}

/// `g` of the tool frame of every row of `data` under `kin`, on all cores in row order: a
/// geometric model through its chain compiled once per thread ([`crate::kinematics::Compiled`],
/// the numbers of [`crate::kinematics::Chain::fk`]), a model with terms row by row with the row's
/// payload ([`crate::model::Kinematics::fk_with`]).
pub fn tool_map<T: Send + Clone>(
    kin: &crate::model::Kinematics,
    data: &Measured,
    g: impl Fn(Frame) -> T + Sync,
) -> Vec<T> {
    match &kin.model {
        None => in_order_with(
            data.len(),
            || crate::kinematics::Compiled::new(&kin.chain, &[]),
            |c, i| g(c.fk(data.joints(i))),
        ),
        Some(_) => in_order(data.len(), |i| {
            g(kin.fk_with(data.joints(i), data.measurements.payload(i)))
        }),
    }
}

/// Rows below which [`in_order`] stays on one thread.
const PARALLEL_ROWS: usize = 8192;

/// `(0..n).map(f).collect()`, computed in contiguous pieces on all cores ([`crate::solve::threads`])
/// written in place in row order: each element is computed exactly as on one thread, so the
/// result is the same on any number of cores, and no second copy of the rows is held.
pub(crate) fn in_order<T: Send + Clone>(n: usize, f: impl Fn(usize) -> T + Sync) -> Vec<T> {
    in_order_with(n, || (), |_, i| f(i))
}

/// [`in_order`] where each thread has its own work space, made by `make`: element `i` is
/// `f(&mut space, i)` (each element must not depend on what the space held before, so that the
/// result is the same on any number of cores).
pub(crate) fn in_order_with<S, T: Send + Clone>(
    n: usize,
    make: impl Fn() -> S + Sync,
    f: impl Fn(&mut S, usize) -> T + Sync,
) -> Vec<T> {
    let threads = crate::solve::threads();
    if threads < 2 || n < PARALLEL_ROWS {
        let mut space = make();
        return (0..n).map(|i| f(&mut space, i)).collect();
    }
    let mut out = vec![f(&mut make(), 0); n];
    let step = n.div_ceil(threads);
    let (make, f) = (&make, &f);
    std::thread::scope(|s| {
        for (k, piece) in out.chunks_mut(step).enumerate() {
            s.spawn(move || {
                let mut space = make();
                for (j, v) in piece.iter_mut().enumerate() {
                    *v = f(&mut space, k * step + j);
                }
            });
        }
    });
    out
}

/// Everything `evaluate` found on a point or pose log.
#[derive(Debug, Clone, PartialEq)]
pub struct PointReport {
    /// The nominal robot's name.
    pub robot: String,
    /// The log's name.
    pub log: String,
    /// Points or poses.
    pub kind: MeasureKind,
    /// Units of the nominal robot file (and so of the log and the report).
    pub units: Units,
    /// Row metadata.
    pub meta: LogMeta,
    /// The rows fitted on.
    pub fit: FitRows,
    /// Nominal first, then calibrated.
    pub models: Vec<PointErrors>,
    /// The breakdowns.
    pub groups: Vec<Group>,
}

/// Evaluate the models on a point or pose log.
pub fn evaluate_points(
    nominal: &Robot,
    models: &[ModelSpec],
    data: &Measured,
    log: &str,
) -> Result<PointReport> {
    let fit = FitRows::of(&data.meta);
    let errs = models
        .iter()
        .map(|m| point_errors(m, data, &fit))
        .collect::<Result<Vec<_>>>()?;
    Ok(PointReport {
        robot: nominal.name.clone(),
        log: log.to_string(),
        kind: data.measurements.kind(),
        units: nominal.units,
        meta: data.meta.clone(),
        groups: groups(&data.meta),
        fit,
        models: errs,
    })
}

/// What `evaluate` found, for any log kind.
#[derive(Debug, Clone, PartialEq)]
pub enum Evaluation {
    /// A point or pose log.
    Points(PointReport),
    /// A touch log.
    Touches(touches::TouchReport),
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::rpy_matrix;

    fn meta(n: usize, sets: Option<Vec<Split>>, regions: Option<Vec<&str>>) -> LogMeta {
        LogMeta {
            source: "t.csv".into(),
            lines: (2..2 + n as u64).collect(),
            ids: None,
            sets,
            regions: regions.map(|r| r.into_iter().map(String::from).collect()),
            ..Default::default()
        }
    }

    #[test]
    fn split_is_identifys() {
        let mut m = meta(10, None, None);
        apply_split(&mut m, 0.7, 3).unwrap();
        let cfg = crate::identify::pipeline::Config {
            train: Some(0.7),
            seed: 3,
            ..Default::default()
        };
        let (tr, te) =
            crate::identify::pipeline::split(10, &meta(10, None, None), &cfg, &mut Vec::new())
                .unwrap();
        let sets = m.sets.unwrap();
        assert_eq!((tr.len(), te.len()), (7, 3));
        assert!(tr.iter().all(|&i| sets[i] == Split::Train));
        assert!(te.iter().all(|&i| sets[i] == Split::Test));
        // A set column wins, with a warning.
        let mut m = meta(2, Some(vec![Split::Test, Split::Train]), None);
        let w = apply_split(&mut m, 0.5, 1).unwrap();
        assert_eq!(m.sets.unwrap(), vec![Split::Test, Split::Train]);
        assert!(w[0].contains("--train is ignored"), "{w:?}");
        assert!(apply_split(&mut meta(2, None, None), 1.5, 1).is_err());
    }

    #[test]
    fn groups_follow_sets_and_regions() {
        use Split::*;
        let m = meta(
            4,
            Some(vec![Train, Test, Train, Train]),
            Some(vec!["b", "a", "b", "c"]),
        );
        let g = groups(&m);
        let keys: Vec<String> = g.iter().map(|g| g.key.label()).collect();
        assert_eq!(
            keys,
            ["all rows", "train", "test", "region b", "region a", "region c"]
        );
        assert_eq!(g[1].rows, vec![0, 2, 3]);
        assert_eq!(g[3].rows, vec![0, 2]);
        let f = FitRows::of(&m);
        assert!(f.train_only);
        assert_eq!(f.rows, vec![0, 2, 3]);
        let f = FitRows::of(&meta(3, Some(vec![Test, Test, Test]), None));
        assert!(!f.train_only);
        assert_eq!(f.rows.len(), 3);
    }

    fn two_link() -> Robot {
        Robot::from_toml_str(
            "name = \"two\"\n[[joint]]\na = 300.0\nd = 0.0\nalpha = 90.0\n[[joint]]\na = 200.0\nd = 50.0\nalpha = 0.0\n",
            "two.toml",
        )
        .unwrap()
    }

    #[test]
    fn rows_computed_on_all_cores_come_back_in_row_order() {
        let n = 3 * PARALLEL_ROWS + 17;
        let f = |i: usize| Vector3::new((i as f64).sin(), i as f64, (i as f64 * 0.3).cos());
        let one: Vec<Vector3<f64>> = (0..n).map(f).collect();
        assert_eq!(in_order(n, f), one);
        assert_eq!(in_order(5, f), one[..5].to_vec());
        assert!(in_order(0, f).is_empty());
    }

    #[test]
    fn registration_removes_a_pure_base_offset() {
        // Measurements of the nominal robot seen from a frame moved and turned: the registered
        // nominal model has zero error, the unregistered one the offset.
        let robot = two_link();
        let chain = robot.chain();
        let world = Frame::from_pose([100.0, -20.0, 5.0], [0.1, -0.05, 0.3]);
        let qs: Vec<Vec<f64>> = (0..6)
            .map(|i| vec![0.3 * i as f64, 0.5 - 0.2 * i as f64])
            .collect();
        let p = qs
            .iter()
            .map(|q| world.transform_point(&chain.fk(q).p))
            .collect();
        let r = qs.iter().map(|q| world.r * chain.fk(q).r).collect();
        let data = Measured {
            measurements: Measurements::Poses(crate::measure::Poses {
                dof: 2,
                q: qs.concat(),
                p,
                r,
                payload: Vec::new(),
            }),
            meta: meta(6, None, None),
        };
        let fit = FitRows::of(&data.meta);
        let reg = ModelSpec {
            label: "nominal",
            robot: &robot,
            base: Placement::Register,
        };
        let e = point_errors(&reg, &data, &fit).unwrap();
        assert!(e.dp.iter().all(|d| d.norm() < 1e-9));
        assert!(e.angle.as_ref().unwrap().iter().all(|a| *a < 1e-9));
        let f = e.registration.unwrap().frame;
        assert!((f.p - world.p).norm() < 1e-9 && (f.r - world.r).norm() < 1e-12);
        let raw = point_errors(
            &ModelSpec {
                base: Placement::AsGiven,
                ..reg
            },
            &data,
            &fit,
        )
        .unwrap();
        assert!(raw.dp.iter().all(|d| d.norm() > 1.0));
        // Angle of Rz(0.3) Ry(-0.05) Rx(0.1) against identity.
        let expect = rotation_vector(&rpy_matrix([0.1, -0.05, 0.3])).norm();
        assert!((raw.angle.unwrap()[0] - expect).abs() < 1e-12);
        // Collinear data cannot be registered.
        let line = Measured {
            measurements: Measurements::Points(crate::measure::Points {
                dof: 2,
                q: vec![0.0; 6],
                p: vec![Vector3::zeros(); 3],
                payload: Vec::new(),
            }),
            meta: meta(3, None, None),
        };
        let err = point_errors(&reg, &line, &FitRows::of(&line.meta)).unwrap_err();
        assert!(err.to_string().contains("--keep-base"), "{err}");
    }
}
