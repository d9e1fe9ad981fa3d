//! The command line: clap types live here and never leave this module. Each subcommand file turns
//! its arguments into a validated configuration, calls the library, and writes the output.

mod compensate;
mod evaluate;
mod fk;
mod identify;
pub mod logargs;
mod plan;
mod report;
mod robot;
mod shell;
mod simulate;
mod sync;

use crate::error::{Error, Result};
use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};
use std::ffi::OsString;

/// Robot kinematic calibration: identify the errors in a robot's kinematic parameters from joint
/// readings paired with measurements, report its accuracy, and compensate targets.
#[derive(Debug, Parser)]
#[command(
    name = "kincal",
    version = env!("KINCAL_VERSION"),
    about,
    long_about = None,
    propagate_version = true
)]
pub struct Cli {
    /// No summary, warning or progress on standard error (errors are still printed).
    #[arg(short, long, global = true)]
    pub quiet: bool,
    /// The subcommand to run.
    #[command(subcommand)]
    pub command: Command,
}

/// The clap command of kincal with every command's examples: what parses the arguments and
/// what completions and man pages are generated from.
pub fn command() -> clap::Command {
    shell::with_examples(Cli::command())
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Inspect robot description files.
    Robot(robot::RobotArgs),
    /// Append the tool pose (x, y, z, rx, ry, rz) computed by forward kinematics to each row of a
    /// joint log.
    Fk(fk::FkArgs),
    /// Synchronise a joint stream with a laser-tracker stream and write the near-static samples
    /// as a point log.
    Sync(sync::SyncArgs),
    /// Write a synthetic calibration log: a robot with known induced errors, measured at random
    /// configurations or inside a region, with Gaussian noise.
    Simulate(Box<simulate::SimulateArgs>),
    /// Identify a robot's kinematic parameter errors from joint readings paired with measured tool
    /// points or poses; write the calibrated robot file, a JSON report and a summary.
    Identify(Box<identify::IdentifyArgs>),
    /// Report the accuracy of the nominal and calibrated models on a log of measured points,
    /// poses or probe touches.
    Evaluate(evaluate::EvaluateArgs),
    /// Turn target poses (or a nominal joint program) into joints for the calibrated robot, or
    /// into poses for a controller running the nominal model, so that the real robot arrives.
    Compensate(compensate::CompensateArgs),
    /// Plan the measurement: which joint configurations to measure (D- or I-optimal over a pool
    /// of admissible ones) and the accuracy to expect from them.
    Plan(Box<plan::PlanArgs>),
    /// Print a shell completion script (bash, zsh, fish, powershell, elvish) to standard output.
    Completions(shell::CompletionsArgs),
    /// Print the man page (roff) of kincal, or of one subcommand, to standard output.
    Man(shell::ManArgs),
    /// Write one self-contained HTML calibration report: before/after accuracy with plots, ISO
    /// 9283 figures, parameter changes and warnings, ready to print to PDF.
    Report(Box<report::ReportArgs>),
}

/// Parse the arguments and run the subcommand. Usage errors come back as [`Error::Usage`] (exit
/// status 2); `--help` and `--version` print and return `Ok`.
pub fn run<I, T>(args: I) -> Result<()>
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    let cli = match command()
        .try_get_matches_from(args)
        .and_then(|m| Cli::from_arg_matches(&m))
    {
        Ok(c) => c,
        Err(e) => {
            use clap::error::ErrorKind;
            match e.kind() {
                ErrorKind::DisplayHelp | ErrorKind::DisplayVersion => {
                    let _ = e.print();
                    return Ok(());
                }
                _ => {
                    return Err(Error::Usage(
                        e.render()
                            .to_string()
                            .trim_end()
                            .trim_start_matches("error: ")
                            .to_string(),
                    ))
                }
            }
        }
    };
    crate::io::diag::set_quiet(cli.quiet);
    // Every output of the run is staged and committed together at the end: all or none.
    let staging = crate::io::output::Staging::begin();
    let result = match cli.command {
        Command::Completions(a) => shell::completions(a, command()),
        Command::Man(a) => shell::man(a, command()),
        Command::Robot(a) => robot::run(a),
        Command::Fk(a) => fk::run(a),
        Command::Sync(a) => sync::run(a),
        Command::Simulate(a) => simulate::run(*a),
        Command::Identify(a) => identify::run(*a),
        Command::Evaluate(a) => evaluate::run(a),
        Command::Compensate(a) => compensate::run(a),
        Command::Plan(a) => plan::run(*a),
        Command::Report(a) => report::run(*a),
    };
    match result {
        Ok(()) => staging.commit(),
        // An accuracy gate that failed is a finished run: its outputs are written, then the
        // gate's exit status (3) is returned.
        Err(e @ Error::Gate(_)) => staging.commit().and(Err(e)),
        Err(e) => Err(e),
    }
}

/// Parse a file argument that must name a file: `-` (standard input or output) is refused by
/// name, for the flags where it is not supported.
pub(crate) fn file_arg(s: &str) -> std::result::Result<std::path::PathBuf, String> {
    if s == "-" {
        Err("'-' (standard input) is not read here: give a file path; only the log argument reads standard input".into())
    } else {
        Ok(std::path::PathBuf::from(s))
    }
}

/// The `--measure` values: the library's [`crate::measure::MeasureKind::LOGS`], each with its
/// help ([`crate::measure::MeasureKind::about`]), so a new kind needs no value here.
pub(crate) fn measure_kinds(
) -> impl clap::builder::TypedValueParser<Value = crate::measure::MeasureKind> {
    use crate::measure::MeasureKind;
    use clap::builder::TypedValueParser;
    clap::builder::PossibleValuesParser::new(
        MeasureKind::LOGS.map(|k| clap::builder::PossibleValue::new(k.value()).help(k.about())),
    )
    .try_map(|s| s.parse::<MeasureKind>())
}

/// Split a comma-separated list, dropping empty entries.
pub(crate) fn split_list(s: &str) -> Vec<String> {
    s.split(',')
        .map(|p| p.trim().to_string())
        .filter(|p| !p.is_empty())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cli_is_well_formed() {
        command().debug_assert();
    }
}
