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
    let args: Vec<OsString> = args.into_iter().map(Into::into).collect();
    // A run that parses is parsed by the command of its own subcommand alone; anything else
    // (help, version, a usage error) by the whole command, so that every message is its own.
    let quick = subcommand_of(&args)
        .and_then(command_for)
        .and_then(|c| c.try_get_matches_from(&args).ok())
        .and_then(|m| Cli::from_arg_matches(&m).ok());
    let parsed = match quick {
        Some(c) => Ok(c),
        None => command()
            .try_get_matches_from(&args)
            .and_then(|m| Cli::from_arg_matches(&m)),
    };
    let cli = match parsed {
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

/// The subcommand `args` name (after the program name and any `-q`/`--quiet`), when the
/// arguments ask for no help and no version: a run [`command_for`] may parse.
fn subcommand_of(args: &[OsString]) -> Option<&str> {
    let rest = args.get(1..)?;
    if rest.iter().any(|a| {
        matches!(
            a.to_str(),
            None | Some("-h" | "--help" | "-V" | "--version" | "help")
        )
    }) {
        return None;
    }
    rest.iter()
        .filter_map(|a| a.to_str())
        .find(|a| !matches!(*a, "-q" | "--quiet"))
        .filter(|a| !a.starts_with('-'))
}

/// [`command`] with the one subcommand `name` (its arguments as [`Cli`] declares them, without
/// the help texts of the others, which cost more to build than the whole run parses): what a
/// run of `name` is parsed with. `None` for a name that is not a subcommand.
fn command_for(name: &str) -> Option<clap::Command> {
    use clap::Args;
    type Augment = fn(clap::Command) -> clap::Command;
    let (name, augment): (&'static str, Augment) = match name {
        "robot" => ("robot", robot::RobotArgs::augment_args),
        "fk" => ("fk", fk::FkArgs::augment_args),
        "sync" => ("sync", sync::SyncArgs::augment_args),
        "simulate" => ("simulate", simulate::SimulateArgs::augment_args),
        "identify" => ("identify", identify::IdentifyArgs::augment_args),
        "evaluate" => ("evaluate", evaluate::EvaluateArgs::augment_args),
        "compensate" => ("compensate", compensate::CompensateArgs::augment_args),
        "plan" => ("plan", plan::PlanArgs::augment_args),
        "completions" => ("completions", shell::CompletionsArgs::augment_args),
        "man" => ("man", shell::ManArgs::augment_args),
        "report" => ("report", report::ReportArgs::augment_args),
        _ => return None,
    };
    let sub = augment(clap::Command::new(name));
    // Cli's own argument and settings, as its derive declares them (the test
    // `one_subcommand_parses_as_the_whole_command` compares them).
    let top = clap::Command::new("kincal")
        .version(env!("KINCAL_VERSION"))
        .propagate_version(true)
        .subcommand_required(true)
        .arg_required_else_help(true)
        .arg(
            clap::Arg::new("quiet")
                .short('q')
                .long("quiet")
                .value_name("QUIET")
                .global(true)
                .action(clap::ArgAction::SetTrue),
        );
    Some(top.subcommand(sub))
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

    /// Every argument of `c` and its subcommands: (path, the argument's settings), help texts
    /// left out (the one-subcommand command has none of them).
    fn arguments(c: &clap::Command, path: &str, out: &mut Vec<(String, String)>) {
        for a in c.get_arguments() {
            let a = a.clone().help(None::<&str>).long_help(None::<&str>);
            let a = a.help_heading(None::<&str>);
            out.push((path.to_string(), format!("{a:?}")));
        }
        for s in c.get_subcommands() {
            arguments(s, &format!("{path} {}", s.get_name()), out);
        }
    }

    #[test]
    fn one_subcommand_parses_as_the_whole_command() {
        let mut full = command();
        full.build();
        let names: Vec<String> = full
            .get_subcommands()
            .map(|s| s.get_name().to_string())
            .filter(|n| n != "help")
            .collect();
        assert_eq!(names.len(), 11);
        for name in &names {
            let mut one = command_for(name).expect("every subcommand");
            one.build();
            let (mut a, mut b) = (Vec::new(), Vec::new());
            let fs = full.find_subcommand(name).expect("listed");
            let os = one.find_subcommand(name).expect("its one");
            arguments(fs, name, &mut a);
            arguments(os, name, &mut b);
            // with_examples moves the positionals last (mut_arg), which changes no parse.
            a.sort();
            b.sort();
            assert_eq!(a.len(), b.len(), "{name}");
            for (x, y) in a.iter().zip(&b) {
                assert_eq!(x, y, "{name}");
            }
            assert_eq!(
                full.get_arguments().count(),
                one.get_arguments().count(),
                "{name}"
            );
            assert_eq!(
                fs.is_subcommand_required_set(),
                os.is_subcommand_required_set()
            );
            let subs = |c: &clap::Command| {
                (c.get_subcommands().map(|s| s.get_name().to_string())).collect::<Vec<_>>()
            };
            assert_eq!(subs(fs), subs(os), "{name}");
        }
        assert_eq!(
            full.is_subcommand_required_set(),
            command_for("fk").expect("fk").is_subcommand_required_set()
        );
        // The same values from both, and the same refusals.
        let runs: [&[&str]; 8] = [
            &[
                "identify", "--robot", "r.toml", "--train", "0.7", "--report", "x.json", "-o",
                "c.toml", "p.csv",
            ],
            &[
                "-q", "identify", "--robot", "r.toml", "p.csv", "--seed", "4", "--quiet",
            ],
            &[
                "identify", "--robot", "r.toml", "--solver", "de", "--bounds", "1,0.1", "p.csv",
                "q.csv",
            ],
            &[
                "evaluate",
                "--robot",
                "r.toml",
                "--calibrated",
                "c.toml",
                "p.csv",
            ],
            &[
                "simulate",
                "--robot",
                "r.toml",
                "--measure",
                "points",
                "--count",
                "10",
            ],
            &["robot", "show", "r.toml"],
            &["identify", "--robot", "r.toml", "--train", "x", "p.csv"],
            &["identify", "--robot", "-", "p.csv"],
        ];
        for run in runs {
            let args: Vec<OsString> = std::iter::once("kincal")
                .chain(run.iter().copied())
                .map(OsString::from)
                .collect();
            let name = subcommand_of(&args).expect("a subcommand");
            let whole = command()
                .try_get_matches_from(&args)
                .and_then(|m| Cli::from_arg_matches(&m))
                .map(|c| format!("{c:?}"));
            let one = command_for(name)
                .expect("listed")
                .try_get_matches_from(&args)
                .and_then(|m| Cli::from_arg_matches(&m))
                .map(|c| format!("{c:?}"));
            match (whole, one) {
                (Ok(w), Ok(o)) => assert_eq!(w, o),
                (Err(_), Err(_)) => {}
                (w, o) => panic!("{run:?}: {w:?} against {o:?}"),
            }
        }
        for help in [
            &["identify", "--help"][..],
            &["--version"],
            &["help", "identify"],
            &[],
        ] {
            let args: Vec<OsString> = std::iter::once("kincal")
                .chain(help.iter().copied())
                .map(OsString::from)
                .collect();
            assert_eq!(subcommand_of(&args), None, "{help:?}");
        }
    }
}
