//! `kincal report`: the one-file HTML calibration report.

use super::logargs::LogArgs;
use crate::error::{Error, Result};
use crate::evaluate::{self, check_calibrated, read_log, Measured};
use crate::io::{Input, Output, OutputTarget};
use crate::measure::MeasureKind;
use crate::report::{self, identification, Document, LogSection};
use crate::robot::Robot;
use clap::Args;
use std::path::{Path, PathBuf};

/// Arguments of `kincal report`.
#[derive(Debug, Args)]
#[command(
    about = "Write one self-contained HTML calibration report: robot, date, instrument, \
             before/after accuracy with plots, ISO 9283 figures, parameter changes, warnings.",
    long_about = "Write one self-contained HTML calibration report (inline CSS and SVG, no \
                  network, no scripts) that prints cleanly to PDF from a browser, one section \
                  per page: robot, date, instrument, units and logs; per log the before/after \
                  accuracy table as `evaluate` computes it, the per-row, per-axis and \
                  histogram plots, the error against reach and height, and the ISO 9283 pose \
                  and distance figures where the log measures a pose in several cycles; the \
                  parameter changes with their standard deviations and the parameters held at \
                  nominal with the reason, from the identify report; and every warning.\n\n\
                  As in `evaluate`, the nominal model's base is registered onto each log's \
                  measurements first (unless --keep-base) and the calibrated model is used with \
                  its base as identified."
)]
pub struct ReportArgs {
    /// The nominal robot description (TOML); the logs are in its units.
    #[arg(long)]
    pub robot: PathBuf,
    /// The calibrated robot file (as written by `identify -o`).
    #[arg(long)]
    pub calibrated: PathBuf,
    /// The JSON report of the identification (`identify --report`): parameter changes, their
    /// std, the parameters held at nominal and why, warnings.
    #[arg(long = "report", value_name = "IDENTIFY.json")]
    pub identify_report: PathBuf,
    /// The measuring instrument, printed in the report (e.g. "Leica AT960, 10 um").
    #[arg(long)]
    pub instrument: Option<String>,
    /// The date printed in the report, as given. Default: the time in SOURCE_DATE_EPOCH if set
    /// (for reproducible reports), else now, as YYYY-MM-DD HH:MM UTC.
    #[arg(long)]
    pub date: Option<String>,
    /// Evaluate the nominal model with its base as written in the robot file instead of
    /// registering it first (for logs already in the robot's base frame).
    #[arg(long)]
    pub keep_base: bool,
    /// Register the calibrated model's base onto each log too.
    #[arg(long)]
    pub refit_base: bool,
    /// Write the HTML here instead of standard output.
    #[arg(short = 'o', long = "output")]
    pub output: Option<PathBuf>,
    /// The point or pose logs (CSV) to evaluate, at least one; `-` reads standard input.
    #[arg(required = true)]
    pub logs: Vec<String>,
    /// How the logs are written.
    #[command(flatten)]
    pub format: LogArgs,
}

/// The date to print: --date, else SOURCE_DATE_EPOCH, else now.
fn date(a: &ReportArgs) -> Result<String> {
    if let Some(d) = &a.date {
        return Ok(d.clone());
    }
    if let Ok(s) = std::env::var("SOURCE_DATE_EPOCH") {
        let secs = s.trim().parse::<i64>().map_err(|_| {
            Error::Usage(format!(
                "SOURCE_DATE_EPOCH='{s}' is not a whole number of seconds since 1970; unset it \
                 or give --date"
            ))
        })?;
        return Ok(report::utc_date(secs));
    }
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs() as i64)
        .unwrap_or(0);
    Ok(report::utc_date(now))
}

/// Whether a log is an ISO 9283 test program: it has a cycle column or repeats an id.
fn repeats_poses(table: &crate::io::Table, data: &Measured) -> bool {
    if table.has("cycle") {
        return true;
    }
    let Some(ids) = &data.meta.ids else {
        return false;
    };
    let mut seen = std::collections::HashSet::new();
    ids.iter().any(|i| !seen.insert(i))
}

pub fn run(a: ReportArgs) -> Result<()> {
    use crate::io::output::{check_distinct, PathArg};
    let mut paths = vec![
        PathArg::Input("--robot", &a.robot),
        PathArg::Input("--calibrated", &a.calibrated),
        PathArg::Input("--report", &a.identify_report),
        PathArg::Output("-o", a.output.as_deref()),
    ];
    paths.extend(a.logs.iter().map(|l| PathArg::Input("a log", Path::new(l))));
    let columns = super::logargs::format_file(a.format.columns.as_deref());
    paths.extend(PathArg::given_input("--columns", columns));
    check_distinct(&paths)?;
    let nominal = Robot::from_file(&a.robot)?;
    let calibrated = Robot::from_file(&a.calibrated)?;
    check_calibrated(&nominal, &calibrated)?;
    let ident = identification::read(&a.identify_report)?;
    identification::check_units(&ident, &nominal.units, &nominal.path)?;
    let date = date(&a)?;
    let format = a.format.format()?;
    if a.logs.iter().filter(|l| l.as_str() == "-").count() > 1 {
        return Err(Error::Usage(
            "standard input (-) can be read only once".into(),
        ));
    }
    let base = calibrated.base_frame().inverse();
    let mut logs = Vec::new();
    for log in &a.logs {
        let (mut table, kind) = read_log(&Input::from_arg(log), &nominal, &format)?;
        if kind == MeasureKind::Planes {
            return Err(Error::Usage(format!(
                "{}: `kincal report` takes point and pose logs; evaluate touch logs with \
                 `kincal evaluate --planes`",
                table.source
            )));
        }
        let data = Measured::from_table(&mut table, kind, &nominal)?;
        let models =
            super::evaluate::log_models(&nominal, Some(&calibrated), a.keep_base, a.refit_base);
        let r = evaluate::evaluate_points(&nominal, &models, &data, &table.source)?;
        let iso = if repeats_poses(&table, &data) {
            Some(evaluate::iso9283::analyse(
                &models,
                &r.models,
                &data,
                table.text_col("cycle"),
                nominal.units,
            )?)
        } else {
            None
        };
        logs.push(LogSection {
            base_points: data
                .positions()
                .iter()
                .map(|p| base.transform_point(p))
                .collect(),
            report: r,
            iso,
        });
    }
    let html = report::html(&Document {
        nominal: &nominal,
        calibrated: &calibrated,
        identification: &ident,
        logs,
        date,
        instrument: a.instrument.clone(),
    })?;
    let mut o = Output::create(OutputTarget::from_option(a.output.as_deref()))?;
    o.write_str(&html)?;
    o.commit()
}
