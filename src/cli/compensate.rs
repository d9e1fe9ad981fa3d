//! `kincal compensate`: targets in, commands that make the real robot arrive out.

use crate::compensate::stream::{self, Kind, TargetReader};
use crate::compensate::{Compensator, Method, Redefinition};
use crate::error::{Error, Result};
use crate::io::{Input, Output, OutputTarget};
use crate::robot::Robot;
use clap::{Args, ValueEnum};
use std::io::Write;
use std::path::PathBuf;

/// `--method`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum MethodArg {
    /// Joints q1..qN for the calibrated model (Zhong and Lewis's iterative inverse Jacobian).
    Joint,
    /// Cartesian targets for a controller running the nominal model (Motta's pose redefinition).
    Pose,
}

/// `--redefinition`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum RedefinitionArg {
    /// The exact fixed point of Motta's Eq. (7), by iterated inverse kinematics.
    Exact,
    /// Motta's linearised one-step Eq. (7) as printed.
    Linear,
}

/// `--format`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum FormatArg {
    /// CSV: the commands with residual and status columns.
    Csv,
    /// A URScript program: movej([...], a, v) per row (joint method, radians) or movel(p[...],
    /// a, v) per row (pose method, metres, rotation vector); rows not ok are comments.
    Urscript,
}

/// Arguments of `kincal compensate`.
#[derive(Debug, Args)]
pub struct CompensateArgs {
    /// The calibrated robot (TOML, e.g. written by `identify -o`). Every number in the target
    /// file and in the output is in this file's units.
    #[arg(long, value_parser = super::file_arg)]
    pub robot: PathBuf,
    /// The nominal robot: the model the controller runs. Needed for `--method pose` and for joint
    /// programs (targets given as joints alone); with `--method joint` on pose targets it only
    /// guides the first row's search. Defaults to the nominal model recorded in the calibrated
    /// file by `identify -o` (its `[calibration.nominal]` table); a file without that record needs
    /// this flag for poses and programs, and otherwise uses the calibrated robot itself.
    #[arg(long, value_parser = super::file_arg)]
    pub nominal: Option<PathBuf>,
    /// `joint` writes the joints q1..qN that bring the calibrated robot to each target; `pose`
    /// writes the pose x,y,z,rx,ry,rz to send to a controller running the nominal model so that
    /// the real robot arrives (pose redefinition). Defaults to joint.
    #[arg(long, value_enum, default_value_t = MethodArg::Joint)]
    pub method: MethodArg,
    /// Form of pose redefinition for `--method pose`: `exact` (iterated to the fixed point) or
    /// `linear` (Motta's Eq. 7 as printed, one step). The output's `method` column says which was
    /// used. Defaults to exact.
    #[arg(long, value_enum)]
    pub redefinition: Option<RedefinitionArg>,
    /// Joint values Q1,...,QN (robot file units) to start the first row from when it gives no
    /// joints. Without it the first row's configuration is the solution closest to the zero
    /// position among those a 64-start search finds.
    #[arg(long, value_name = "Q1,...,QN")]
    pub start: Option<String>,
    /// Exit with status 1 (and write no output file) if any row is unreachable or beyond the
    /// joint limits. Without it such rows are written with their status and the run succeeds.
    #[arg(long)]
    pub strict: bool,
    /// What to write.
    #[arg(long, value_enum, default_value_t = FormatArg::Csv)]
    pub format: FormatArg,
    /// URScript: the acceleration of every move (rad/s^2 for movej, m/s^2 for movel). Default:
    /// 1.4 for movej, 1.2 for movel (URScript's own defaults).
    #[arg(long, value_name = "A")]
    pub ur_accel: Option<f64>,
    /// URScript: the speed of every move (rad/s for movej, m/s for movel). Default: 1.05 for
    /// movej, 0.25 for movel (URScript's own defaults).
    #[arg(long, value_name = "V")]
    pub ur_speed: Option<f64>,
    /// Write the output here instead of standard output. The file appears only if the run
    /// succeeds.
    #[arg(short = 'o', long = "output")]
    pub output: Option<PathBuf>,
    /// How the target log is written, when it is not plain kincal CSV. With any of these the log
    /// is read whole before the first row is compensated; without them it is streamed.
    #[command(flatten)]
    pub log: super::logargs::LogArgs,
    /// Target file (CSV): x,y,z,rx,ry,rz in the calibrated model's world frame, optionally with
    /// q1..qN as start guesses, or q1..qN alone (a nominal joint program); `id` is kept. `-`
    /// reads standard input; rows are processed and written one by one.
    pub targets: String,
}

/// Bytes of output held back from standard output until the input is known to be good.
const HOLD_BACK: usize = 16 << 20;

/// A writer that keeps the first `limit` bytes in memory and passes the rest through.
struct HoldBack<'a> {
    inner: &'a mut dyn Write,
    buf: Vec<u8>,
    limit: usize,
}

impl HoldBack<'_> {
    /// Write out what was held.
    fn release(mut self) -> std::io::Result<()> {
        let buf = std::mem::take(&mut self.buf);
        self.inner.write_all(&buf)
    }
}

impl Write for HoldBack<'_> {
    fn write(&mut self, data: &[u8]) -> std::io::Result<usize> {
        if self.buf.len() + data.len() <= self.limit {
            self.buf.extend_from_slice(data);
            return Ok(data.len());
        }
        if !self.buf.is_empty() {
            let buf = std::mem::take(&mut self.buf);
            self.inner.write_all(&buf)?;
            self.limit = 0;
        }
        self.inner.write(data)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

pub fn run(a: CompensateArgs) -> Result<()> {
    use crate::io::output::{check_distinct, PathArg};
    let mut paths = vec![
        PathArg::Input("--robot", &a.robot),
        PathArg::Input("the targets", a.targets.as_ref()),
        PathArg::Output("-o", a.output.as_deref()),
    ];
    paths.extend(PathArg::given_input("--nominal", a.nominal.as_deref()));
    let columns = super::logargs::format_file(a.log.columns.as_deref());
    paths.extend(PathArg::given_input("--columns", columns));
    check_distinct(&paths)?;
    let cal = Robot::from_file(&a.robot)?;
    let nominal = match &a.nominal {
        Some(p) => {
            let nom = Robot::from_file(p)?;
            if nom.dof() != cal.dof() {
                return Err(Error::input(
                    crate::error::Location::file(p.display().to_string()),
                    format!(
                        "the nominal robot '{}' has {} joints but the calibrated robot '{}' ({}) has {}: they must describe the same arm",
                        nom.name,
                        nom.dof(),
                        cal.name,
                        a.robot.display(),
                        cal.dof()
                    ),
                ));
            }
            Some(nom)
        }
        // A calibrated file written by `identify` records the nominal values it replaced.
        None => cal.nominal_from_record(),
    };
    if cal.calibration.is_none()
        && nominal.as_ref().map_or(true, |n| {
            n.base == cal.base && n.tool == cal.tool && n.joints == cal.joints
        })
    {
        crate::io::diag::warn(&format!(
            "'{}' has no [calibration] table and {}: the commands are plain inverse kinematics of that model, with no calibration in them; give the calibrated file written by `kincal identify -o` as --robot",
            a.robot.display(),
            if nominal.is_some() { "the same numbers as --nominal" } else { "no --nominal" }
        ));
    }
    let method = match a.method {
        MethodArg::Joint => {
            if a.redefinition.is_some() {
                return Err(Error::Usage(
                    "--redefinition is a form of --method pose; with --method joint it has no meaning".into(),
                ));
            }
            Method::Joint
        }
        MethodArg::Pose => Method::Pose(match a.redefinition.unwrap_or(RedefinitionArg::Exact) {
            RedefinitionArg::Exact => Redefinition::Exact,
            RedefinitionArg::Linear => Redefinition::Linear,
        }),
    };
    if nominal.is_none() && matches!(method, Method::Pose(_)) {
        return Err(Error::Usage(
            format!(
                "--method pose needs the model the controller runs: '{}' has no [calibration.nominal] record (it was not written by `kincal identify`), so give --nominal R.toml",
                a.robot.display()
            ),
        ));
    }
    let first = match &a.start {
        None => None,
        Some(s) => {
            let parts = super::split_list(s);
            let mut v = Vec::new();
            for p in &parts {
                v.push(
                    p.parse::<f64>()
                        .ok()
                        .filter(|x| x.is_finite())
                        .ok_or_else(|| Error::Usage(format!("--start: '{p}' is not a number")))?,
                );
            }
            if v.len() != cal.dof() {
                return Err(Error::Usage(format!(
                    "--start: the robot has {} joints but {} values were given",
                    cal.dof(),
                    v.len()
                )));
            }
            Some(cal.joints_in(&v))
        }
    };
    let mut script = match a.format {
        FormatArg::Csv => {
            if a.ur_accel.is_some() || a.ur_speed.is_some() {
                return Err(Error::Usage(
                    "--ur-accel and --ur-speed are for --format urscript".into(),
                ));
            }
            None
        }
        FormatArg::Urscript => {
            let pose = matches!(method, Method::Pose(_));
            let (a0, v0) = if pose { (1.2, 0.25) } else { (1.4, 1.05) };
            let pick = |v: Option<f64>, d: f64, flag: &str| match v {
                Some(x) if !(x.is_finite() && x > 0.0) => Err(Error::Usage(format!(
                    "{flag} must be a positive number, found {x}"
                ))),
                v => Ok(v.unwrap_or(d)),
            };
            Some(crate::compensate::urscript::UrScriptOptions {
                pose,
                accel: pick(a.ur_accel, a0, "--ur-accel")?,
                speed: pick(a.ur_speed, v0, "--ur-speed")?,
                rotvec: None,
            })
        }
    };
    let input = Input::from_arg(&a.targets);
    let source = input.name();
    let target = OutputTarget::from_option(a.output.as_deref());
    let to_stdout = target == OutputTarget::Stdout;
    let nom_or_cal = nominal.as_ref().unwrap_or(&cal);
    if log_format_given(&a.log) {
        // A log format: read the whole log through the shared reader, then compensate.
        let format = a.log.format()?;
        let table =
            crate::io::read_table(&input, &stream::table_spec(&cal).with_format(&format, &cal))?;
        if stream::table_kind(&table, &cal)? == Kind::Program && nominal.is_none() {
            return Err(stream::program_needs_nominal(&source));
        }
        payload_warning(&cal, table.get("payload").is_some(), &source);
        let mut comp = Compensator::new(&cal, nom_or_cal, method, first);
        let mut out = Output::create(target)?;
        let name = out.name();
        let mut buf: Vec<u8> = Vec::new();
        // Commands for a controller that writes rotation vectors go back as rotation vectors,
        // in the angle unit the targets came in.
        let rotvec = (format.orientation == crate::io::logformat::Orientation::RotVec)
            .then(|| format.angle_unit.unwrap_or(cal.units.angle));
        let summary = stream::run_table(&table, &cal, &mut comp, rotvec, &mut buf, &name)?;
        if let Some(s) = &mut script {
            s.rotvec = rotvec;
            buf = crate::compensate::urscript::from_csv(&buf, &cal, s, &name)?.into_bytes();
        }
        out.writer().write_all(&buf).map_err(|e| Error::Io {
            path: name.clone(),
            source: e,
        })?;
        return finish(&a, summary, out, comp.range_warnings(&cal, &source));
    }
    let reader: Box<dyn std::io::Read> = match &input {
        Input::Path(p) => Box::new(crate::io::csvlog::open_file(p)?),
        Input::Stdin => Box::new(std::io::stdin().lock()),
    };
    let reader = crate::io::csvlog::LfLines::new(reader);
    let mut targets = TargetReader::new(reader, &source, &cal)?;
    if targets.kind() == Kind::Program && nominal.is_none() {
        return Err(stream::program_needs_nominal(&source));
    }
    payload_warning(&cal, targets.has_payload(), &source);
    let mut comp = Compensator::new(&cal, nom_or_cal, method, first);
    let mut out = Output::create(target)?;
    let name = out.name();
    if let Some(s) = &script {
        // A program is made whole: the CSV first, then its moves.
        let mut csv = Vec::new();
        let summary = targets.run(&cal, &mut comp, &mut csv, &name)?;
        let text = crate::compensate::urscript::from_csv(&csv, &cal, s, &name)?;
        out.write_str(&text)?;
        return finish(&a, summary, out, comp.range_warnings(&cal, &source));
    }
    // Standard output cannot be taken back: hold the first HOLD_BACK bytes, so that bad input in
    // any but a very long stream leaves standard output empty.
    let mut held = HoldBack {
        inner: out.writer(),
        buf: Vec::new(),
        limit: if to_stdout { HOLD_BACK } else { 0 },
    };
    let summary = targets.run(&cal, &mut comp, &mut held, &name)?;
    held.release().map_err(|e| Error::Io {
        path: name.clone(),
        source: e,
    })?;
    finish(&a, summary, out, comp.range_warnings(&cal, &source))
}

/// The warning for a target file whose payload column the calibrated model does not use.
fn payload_warning(cal: &Robot, has_payload: bool, source: &str) {
    let kin = crate::model::record::kinematics(cal);
    if let Some(w) =
        crate::model::compliance::unused_warning(has_payload, kin.model.as_ref(), source)
    {
        crate::io::diag::warn(&w);
    }
}

/// Whether any log-format flag was given.
fn log_format_given(l: &super::logargs::LogArgs) -> bool {
    l.columns.is_some()
        || l.delimiter.is_some()
        || l.decimal.is_some()
        || l.joint_unit.is_some()
        || l.length_unit.is_some()
        || l.angle_unit.is_some()
        || l.orientation.is_some()
}

/// The summary on stderr, `--strict`, and the output committed.
fn finish(
    a: &CompensateArgs,
    summary: stream::Summary,
    out: Output,
    range_warnings: Vec<String>,
) -> Result<()> {
    for w in &range_warnings {
        crate::io::diag::warn(w);
    }
    crate::io::diag::note(&format!("kincal: {}", summary.render()));
    if a.strict && summary.any_problem() {
        return Err(Error::Failed(format!(
            "--strict: {} of {} targets are not ok (listed above){}",
            summary.beyond_limits + summary.unreachable,
            summary.rows,
            if a.output.is_some() {
                "; no output file written"
            } else {
                ""
            }
        )));
    }
    out.commit()
}
