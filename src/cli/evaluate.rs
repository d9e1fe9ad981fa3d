//! `kincal evaluate`: accuracy of the nominal and calibrated models on a log.

use super::logargs::LogArgs;
use crate::error::{Error, Result};
use crate::evaluate::{
    self, check_calibrated, plot, read_log, report, Evaluation, Measured, ModelSpec, Placement,
};
use crate::io::{Input, Output, OutputTarget};
use crate::measure::planes::{touches_from_table, Planes};
use crate::measure::MeasureKind;
use crate::robot::Robot;
use clap::Args;
use std::path::PathBuf;

/// Arguments of `kincal evaluate`.
#[derive(Debug, Args)]
#[command(
    about = "Report how accurate the nominal and the calibrated robot models are on a log of \
             measured points, poses or probe touches.",
    long_about = "Report how accurate the nominal and the calibrated robot models are on a log \
                  of measured points, poses or probe touches.\n\n\
                  For point and pose logs it prints, per axis, the mean absolute error, the root \
                  mean square (Khanesar et al. eq. 29) and the largest error, and for the 3D \
                  error length its mean, RMS, largest value and standard deviation (Motta et al. \
                  eq. 8); pose logs add the orientation error angle. For touch logs it prints, \
                  per plane, the mean, standard deviation and largest deviation of the touches \
                  from the plane (Zhong and Lewis Tables 3, 5 and 7). Tables are given for all \
                  rows, for the train and test rows of a 'set' column, and per label of a \
                  'region' column. Errors are model minus measured, in the robot file's units.\n\n\
                  The nominal model's base is first registered onto the measurements by least \
                  squares (unless --keep-base), fitted on the train rows when the log marks \
                  some, otherwise on all rows; the calibrated model is evaluated with its base \
                  as identified unless --refit-base."
)]
pub struct EvaluateArgs {
    /// The nominal robot description (TOML); the log is in its units.
    #[arg(long, value_parser = super::file_arg)]
    pub robot: PathBuf,
    /// A calibrated robot file (as written by `identify -o`) to evaluate beside the nominal one;
    /// it must have the same joints. Without it only the nominal model is evaluated.
    #[arg(long, value_parser = super::file_arg)]
    pub calibrated: Option<PathBuf>,
    /// The plane file (TOML) of a touch log: what it gives of each plane (normal, offset) is
    /// used as known, the rest is fitted to each model's touch points by least squares.
    /// Required for touch logs, refused for other logs.
    #[arg(long, value_name = "P.toml", value_parser = super::file_arg)]
    pub planes: Option<PathBuf>,
    /// Print the report as JSON (the shape of SPEC.md) instead of text tables.
    #[arg(long)]
    pub json: bool,
    /// Also draw the error of every row, before and after, and histograms of the error lengths,
    /// into this file: SVG or PNG by its extension (.svg, .png; "-": SVG on standard output,
    /// when nothing else goes there).
    #[arg(long, value_name = "FILE.svg|FILE.png")]
    pub plot: Option<PathBuf>,
    /// Add the ISO 9283:1998 pose accuracy AP and repeatability RP per pose and the distance
    /// accuracy AD and repeatability RD between consecutive poses to the report (text and
    /// JSON). The pose of a row is its 'id'; its cycle the 'cycle' column, or the count of that
    /// id so far. Point and pose logs only.
    #[arg(long)]
    pub iso9283: bool,
    /// Also write the error of every row to this CSV file ("-": standard output, when nothing
    /// else goes there).
    #[arg(long, value_name = "FILE.csv")]
    pub residuals: Option<PathBuf>,
    /// Register the calibrated model's base onto the measurements by least squares too, as the
    /// nominal one ("after base and robot calibration", Zhong and Lewis Table 8). Off by
    /// default: the calibrated base is used as identified. Point and pose logs only.
    #[arg(long)]
    pub refit_base: bool,
    /// Evaluate the nominal model with its base exactly as written in the robot file instead of
    /// registering it first (for a log already in the robot's base frame). Point and pose logs
    /// only.
    #[arg(long)]
    pub keep_base: bool,
    /// Split a log without a 'set' column into train and test rows exactly as `identify --train
    /// FRACTION --seed SEED` does, so that the report shows the rows identification held out.
    /// A log with a 'set' column is split by that column instead. Default: no split.
    #[arg(long, value_name = "FRACTION")]
    pub train: Option<f64>,
    /// Seed of the --train split (as identify's --seed). Default: 0, as identify.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Write the report (text or JSON) to this file instead of standard output.
    #[arg(short = 'o', long = "output")]
    pub output: Option<PathBuf>,
    /// CI gate: after writing every output, exit with status 3 if the mean error (3D position
    /// error length; touch logs: absolute deviation from the planes) of the calibrated model
    /// (else the nominal one) is above MEAN, in the robot file's length unit. On the test rows
    /// when the log has a split (a 'set' column or --train), else on all rows.
    #[arg(long, value_name = "MEAN")]
    pub fail_above: Option<f64>,
    /// CI gate as --fail-above, on the largest error instead of the mean.
    #[arg(long, value_name = "MAX")]
    pub fail_above_max: Option<f64>,
    /// The log (CSV): joints q1..qN with x, y, z (points), x, y, z, rx, ry, rz (poses) or a
    /// plane column (touches); optional id, set and region columns. `-` reads standard input.
    pub log: String,
    /// How the log is written.
    #[command(flatten)]
    pub format: LogArgs,
}

/// Apply `--train`/`--seed`, printing identify's warning when the log's `set` column wins.
fn split(
    a: &EvaluateArgs,
    calibrated: Option<&Robot>,
    meta: &mut crate::measure::logs::LogMeta,
) -> Result<()> {
    // The split identify recorded in the calibrated file, when it was random.
    let recorded = calibrated
        .and_then(|c| c.calibration.as_ref())
        .filter(|t| t.get("split").and_then(|v| v.as_str()) == Some("random"))
        // Only for the log it was identified from: same file name, same number of rows.
        .filter(|t| {
            let name = |s: &str| {
                std::path::Path::new(s)
                    .file_name()
                    .map(|n| n.to_os_string())
            };
            t.get("log").and_then(|v| v.as_str()).and_then(name) == name(&meta.source)
                && t.get("log_rows").and_then(|v| v.as_integer()) == Some(meta.lines.len() as i64)
        })
        .and_then(|t| {
            let f = t.get("train_fraction")?.as_float()?;
            let s = t.get("seed")?.as_integer()?;
            Some((f, s as u64))
        });
    let train = match (a.train, recorded) {
        (Some(f), Some((rf, rs))) if meta.sets.is_none() && (f != rf || a.seed != rs) => {
            crate::io::diag::note(&format!(
                "kincal: warning: the calibrated file was identified with --train {rf} --seed {rs}; with --train {f} --seed {} some rows it was fitted on are reported as test rows (give the same --train and --seed, or leave them out to use the recorded split)\n",
                a.seed
            ));
            Some((f, a.seed))
        }
        (Some(f), _) => Some((f, a.seed)),
        (None, Some(r)) if meta.sets.is_none() => {
            crate::io::diag::note(&format!(
                "kincal: note: train and test rows as identify split them (--train {} --seed {}, recorded in the calibrated file)\n",
                r.0, r.1
            ));
            Some(r)
        }
        (None, _) => None,
    };
    if let Some((f, seed)) = train {
        for w in evaluate::apply_split(meta, f, seed)? {
            crate::io::diag::warn(&w);
        }
    }
    Ok(())
}

/// The plausibility checks of a point or pose log against the nominal robot
/// ([`crate::measure::plausibility`]), as identify makes them.
/// The table's checks run before its numeric columns are converted (and freed), as identify reads
/// its logs: the range check, and the orientation columns of the rows the unit check samples
/// (the evenly spaced `sample_blocks(n, SAMPLE_ROWS)`, so the same rows and the same verdict as
/// a check of every row's columns).
fn measured_checked(
    table: &mut crate::io::Table,
    kind: MeasureKind,
    nominal: &Robot,
) -> Result<(Measured, Option<Vec<Vec<f64>>>)> {
    use crate::measure::plausibility;
    let reach = nominal.reach();
    Measured::consuming(table, kind, nominal, |table| {
        plausibility::check_table(table, nominal, reach)
    })
}

/// The checks of [`measured_checked`] that need the measurements: the unit check on the sampled
/// rows (`rot` their orientation columns) and the spread of every row's nominal tool point.
fn check_plausible(
    source: &str,
    data: &Measured,
    rot: Option<&[Vec<f64>]>,
    nominal: &Robot,
    format: &crate::io::LogFormat,
    fixed: bool,
) -> Result<()> {
    use crate::measure::plausibility;
    plausibility::check_units_sampled(nominal, &data.measurements, rot, format, source, fixed)?;
    let chain = nominal.chain();
    // Every row's forward kinematics on all cores, in row order (the same points on any number).
    let model: Vec<_> = evaluate::in_order_with(
        data.len(),
        || crate::kinematics::Compiled::new(&chain, &[]),
        |c, i| c.fk(data.joints(i)).p,
    );
    plausibility::check_scale(&model, data.positions(), nominal.units, source)
}

/// The models a point or pose log is evaluated with, the same for `kincal evaluate` and
/// `kincal report`: the nominal robot, its base registered unless `keep_base`, and the
/// calibrated one, its base as calibrated unless `refit_base`.
pub(super) fn log_models<'a>(
    nominal: &'a Robot,
    calibrated: Option<&'a Robot>,
    keep_base: bool,
    refit_base: bool,
) -> Vec<ModelSpec<'a>> {
    let mut models = vec![ModelSpec {
        label: "nominal",
        robot: nominal,
        base: if keep_base {
            Placement::AsGiven
        } else {
            Placement::Register
        },
    }];
    if let Some(c) = calibrated {
        models.push(ModelSpec {
            label: "calibrated",
            robot: c,
            base: if refit_base {
                Placement::Register
            } else {
                Placement::AsGiven
            },
        });
    }
    models
}

const GATE_FLAGS: [&str; 2] = ["--fail-above", "--fail-above-max"];

pub fn run(a: EvaluateArgs) -> Result<()> {
    let gate = crate::gate::Gate::new(a.fail_above, a.fail_above_max, GATE_FLAGS)?;
    use crate::io::output::{check_distinct, PathArg};
    let mut paths = vec![
        PathArg::Input("--robot", &a.robot),
        PathArg::Input("the log", a.log.as_ref()),
        PathArg::Output("-o", a.output.as_deref()),
    ];
    paths.extend(PathArg::given_input(
        "--calibrated",
        a.calibrated.as_deref(),
    ));
    paths.extend(PathArg::given_input("--planes", a.planes.as_deref()));
    let columns = super::logargs::format_file(a.format.columns.as_deref());
    paths.extend(PathArg::given_input("--columns", columns));
    paths.extend(PathArg::given_output("--plot", a.plot.as_deref()));
    paths.extend(PathArg::given_output("--residuals", a.residuals.as_deref()));
    check_distinct(&paths)?;
    let nominal = Robot::from_file(&a.robot)?;
    let calibrated = match &a.calibrated {
        Some(p) => {
            let c = Robot::from_file(p)?;
            check_calibrated(&nominal, &c)?;
            Some(c)
        }
        None => None,
    };
    let format = a.format.format()?;
    let input = Input::from_arg(&a.log);
    let (mut table, kind) = read_log(&input, &nominal, &format)?;
    let mut iso = None;
    let eval = match kind {
        MeasureKind::Points | MeasureKind::Poses => {
            if let Some(pf) = &a.planes {
                return Err(Error::Usage(format!(
                    "--planes {} is for touch logs, and {} has no 'plane' column",
                    pf.display(),
                    table.source
                )));
            }
            // The table's numeric columns are freed as they are converted (a million rows of a
            // pose log are about 100 MB); its source, lines and `cycle` column are read below.
            let (mut data, rot) = measured_checked(&mut table, kind, &nominal)?;
            check_plausible(
                &table.source,
                &data,
                rot.as_deref(),
                &nominal,
                &format,
                a.keep_base,
            )?;
            split(&a, calibrated.as_ref(), &mut data.meta)?;
            for robot in std::iter::once(&nominal).chain(calibrated.as_ref()) {
                let kin = crate::model::record::kinematics(robot);
                for w in
                    crate::model::record::range_warnings(robot, &kin, data.rows(), &table.source)
                {
                    crate::io::diag::warn(&w);
                }
            }
            let last = calibrated.as_ref().unwrap_or(&nominal);
            let kin = crate::model::record::kinematics(last);
            if let Some(w) = crate::model::compliance::unused_warning(
                data.measurements.has_payload(),
                kin.model.as_ref(),
                &table.source,
            ) {
                crate::io::diag::warn(&w);
            }
            let models = log_models(&nominal, calibrated.as_ref(), a.keep_base, a.refit_base);
            let r = evaluate::evaluate_points(&nominal, &models, &data, &table.source)?;
            if a.iso9283 {
                iso = Some(evaluate::iso9283::analyse(
                    &models,
                    &r.models,
                    &data,
                    table.text_col("cycle"),
                    nominal.units,
                )?);
            }
            Evaluation::Points(r)
        }
        MeasureKind::Planes => {
            let Some(pf) = &a.planes else {
                return Err(Error::Usage(format!(
                    "{} is a touch log (it has a 'plane' column): give the plane file with --planes",
                    table.source
                )));
            };
            for (on, flag) in [
                (a.refit_base, "--refit-base"),
                (a.keep_base, "--keep-base"),
                (a.iso9283, "--iso9283"),
            ] {
                if on {
                    return Err(Error::Usage(format!(
                        "{flag} applies to point and pose logs; {} is a touch log, whose \
                         models are compared with the planes, not registered",
                        table.source
                    )));
                }
            }
            let planes = Planes::from_file(pf, nominal.units)?;
            for w in &planes.warnings {
                crate::io::diag::warn(w);
            }
            let mut data = touches_from_table(&table, &nominal, &planes)?;
            if let Some(w) = data.payload_warning() {
                crate::io::diag::warn(&w);
            }
            split(&a, calibrated.as_ref(), &mut data.meta)?;
            let mut models = vec![ModelSpec {
                label: "nominal",
                robot: &nominal,
                base: Placement::AsGiven,
            }];
            if let Some(c) = &calibrated {
                models.push(ModelSpec {
                    label: "calibrated",
                    robot: c,
                    base: Placement::AsGiven,
                });
            }
            Evaluation::Touches(evaluate::touches::evaluate_touches(
                &nominal,
                &models,
                &data,
                &planes,
                &table.source,
            )?)
        }
    };
    // Everything is computed before any file is written: a failure leaves no output behind.
    let main_text = if a.json {
        report::json_with_iso(&eval, iso.as_ref())
    } else {
        let mut t = report::text(&eval);
        if let Some(i) = &iso {
            t.push_str(&evaluate::iso9283::text(i));
        }
        t
    };
    let residuals = a
        .residuals
        .as_ref()
        .map(|p| report::residuals_csv(&eval).map(|t| (p, t)))
        .transpose()?;
    let svg = a
        .plot
        .as_ref()
        .map(|p| plot::render(&eval, plot::Format::of(p)?).map(|t| (p, t)))
        .transpose()?;
    let mut outs = Vec::new();
    if let Some((p, t)) = &residuals {
        let mut o = Output::create(OutputTarget::from_option(Some(p)))?;
        o.write_str(t)?;
        outs.push(o);
    }
    if let Some((p, t)) = &svg {
        let mut o = Output::create(OutputTarget::from_option(Some(p)))?;
        let name = o.name();
        std::io::Write::write_all(o.writer(), t).map_err(|e| Error::Io {
            path: name,
            source: e,
        })?;
        outs.push(o);
    }
    let mut o = Output::create(OutputTarget::from_option(a.output.as_deref()))?;
    o.write_str(&main_text)?;
    outs.push(o);
    for o in outs {
        o.commit()?;
    }
    if gate.is_off() {
        return Ok(());
    }
    crate::gate::check(&gate, &crate::gate::evaluation_figures(&eval), GATE_FLAGS)
}
