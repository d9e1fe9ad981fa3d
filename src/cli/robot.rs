//! `kincal robot show`: the parameter table, the tool pose at zero joints, and what point and
//! pose data can identify; `kincal robot import`: a URDF chain as a robot file; `kincal robot
//! export`: a robot file as URDF.

use crate::error::Result;
use crate::io::output::{check_distinct, PathArg};
use crate::io::{Output, OutputTarget};
use crate::measure::{PointProblem, Points, PoseProblem, Poses};
use crate::params;
use crate::robot::urdf;
use crate::robot::{Convention, JointType, Robot};
use crate::solve::identifiability::{analyse_problem, Analysis, DEFAULT_TOLERANCE};
use clap::{Args, Subcommand};
use rand::SeedableRng;
use std::fmt::Write;
use std::path::PathBuf;

/// Arguments of `kincal robot`.
#[derive(Debug, Args)]
pub struct RobotArgs {
    /// What to do with the robot file.
    #[command(subcommand)]
    pub action: RobotAction,
}

/// Subcommands of `kincal robot`.
#[derive(Debug, Subcommand)]
pub enum RobotAction {
    /// Print the parameter table, the tool pose at zero joints, and which parameters point and
    /// pose measurements can identify.
    Show(ShowArgs),
    /// Write the serial chain of a URDF file (base link to tip link) as a kincal robot file.
    Import(ImportArgs),
    /// Write a (calibrated) robot file as URDF (the kinematic chain, with the original names of
    /// an imported robot).
    Export(ExportArgs),
}

/// Arguments of `kincal robot import`.
#[derive(Debug, Args)]
pub struct ImportArgs {
    /// The URDF file (expanded XML, not xacro).
    pub urdf: PathBuf,
    /// The link the chain starts at: the robot's base (world) frame. Default: the root link.
    #[arg(long, value_name = "LINK")]
    pub base_link: Option<String>,
    /// The link the chain ends at: the tool frame. Default: the only leaf link below the base
    /// (several leaves: exit 2 listing them).
    #[arg(long, value_name = "LINK")]
    pub tip_link: Option<String>,
    /// Write the robot file here instead of standard output.
    #[arg(short = 'o', long = "output")]
    pub output: Option<PathBuf>,
}

/// What `robot export` writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ExportFormat {
    /// URDF XML: the kinematic chain (joints and their links).
    Urdf,
    /// The UR ROS description's kinematics_parameters_file (6-joint UR robot in dh convention).
    UrYaml,
}

/// Arguments of `kincal robot export`.
#[derive(Debug, Args)]
pub struct ExportArgs {
    /// The robot file (TOML, e.g. a calibrated one from `identify -o`, or a URDF).
    pub robot: PathBuf,
    /// The output format.
    #[arg(long, value_enum, default_value = "urdf")]
    pub format: ExportFormat,
    /// Write the file here instead of standard output.
    #[arg(short = 'o', long = "output")]
    pub output: Option<PathBuf>,
}

/// Arguments of `kincal robot show`.
#[derive(Debug, Args)]
pub struct ShowArgs {
    /// The robot description (TOML, or a URDF: MODEL.urdf, MODEL.urdf#TIP_LINK).
    #[arg(value_parser = super::file_arg)]
    pub robot: PathBuf,
    /// Parameters to analyse: names or patterns separated by commas (e.g. "alpha*,base.*",
    /// "default,-tool.*"). Defaults to the robot's [identify] table, or the complete default set.
    #[arg(long)]
    pub params: Option<String>,
    /// Number of random configurations (within the joint limits) the identifiability analysis
    /// uses.
    #[arg(long, default_value_t = 200)]
    pub configurations: usize,
    /// Seed of the random configurations.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

/// The most random configurations `robot show` analyses (the Jacobian grows with them).
const MAX_CONFIGURATIONS: usize = 100_000;

/// Settings of `robot show`, validated.
struct ShowConfig {
    robot: Robot,
    set: params::ParamSet,
    set_origin: String,
    configurations: usize,
    seed: u64,
}

pub fn run(args: RobotArgs) -> Result<()> {
    match args.action {
        RobotAction::Import(a) => {
            check_distinct(&[
                PathArg::Input("the URDF", &a.urdf),
                PathArg::Output("-o", a.output.as_deref()),
            ])?;
            let robot = urdf::import_file(&a.urdf, a.base_link.as_deref(), a.tip_link.as_deref())?;
            Output::write_all(
                OutputTarget::from_option(a.output.as_deref()),
                &robot.to_toml_string(),
            )
        }
        RobotAction::Export(a) => {
            check_distinct(&[
                PathArg::Input("the robot file", &a.robot),
                PathArg::Output("-o", a.output.as_deref()),
            ])?;
            let robot = Robot::from_file(&a.robot)?;
            let text = match a.format {
                ExportFormat::Urdf => {
                    let e = urdf::to_urdf(&robot)?;
                    for w in &e.warnings {
                        crate::io::diag::warn(w);
                    }
                    e.xml
                }
                ExportFormat::UrYaml => {
                    let e = crate::robot::ur_yaml::to_ur_yaml(&robot)?;
                    for w in &e.warnings {
                        crate::io::diag::warn(w);
                    }
                    e.yaml
                }
            };
            Output::write_all(OutputTarget::from_option(a.output.as_deref()), &text)
        }
        RobotAction::Show(a) => {
            let robot = Robot::from_file(&a.robot)?;
            let list = a.params.as_deref().map(super::split_list);
            let set = params::select(&robot, list.as_deref(), "--params")?;
            let set_origin = if list.is_some() {
                "--params".to_string()
            } else if robot.identify.is_some() {
                "[identify] table".to_string()
            } else {
                "complete default".to_string()
            };
            if a.configurations == 0 || a.configurations > MAX_CONFIGURATIONS {
                return Err(crate::Error::Usage(format!(
                    "--configurations {}: give 1 to {MAX_CONFIGURATIONS} (200, the default, is plenty for the analysis)",
                    a.configurations
                )));
            }
            let cfg = ShowConfig {
                robot,
                set,
                set_origin,
                configurations: a.configurations,
                seed: a.seed,
            };
            crate::io::Output::write_all(crate::io::OutputTarget::Stdout, &show(&cfg))
        }
    }
}

fn show(cfg: &ShowConfig) -> String {
    let r = &cfg.robot;
    let u = r.units;
    let (l, a) = (u.length.name(), u.angle.name());
    let mut s = String::new();
    let _ = writeln!(s, "{}", r.name);
    if let Some(src) = &r.source {
        let _ = writeln!(s, "source: {src}");
    }
    let _ = writeln!(s, "units: {l}, {a}; {} joints", r.dof());
    let _ = writeln!(s);
    let _ = writeln!(
        s,
        "{:<6} {:<4} {:<10} {:>12} {:>12} {:>12} {:>12} {:>10}  limits",
        "joint", "conv", "type", "theta", "d", "a", "alpha", "beta"
    );
    for (i, j) in r.joints.iter().enumerate() {
        let kind = if j.kind == JointType::Revolute {
            "revolute"
        } else {
            "prismatic"
        };
        let lim = j
            .limits
            .map_or("-".to_string(), |x| format!("[{}, {}]", x[0], x[1]));
        match j.convention {
            Convention::Ets => {
                let _ = writeln!(
                    s,
                    "{:<6} {:<4} {:<10} {}  {lim}",
                    i + 1,
                    "ets",
                    kind,
                    crate::robot::ets::format(&j.chain)
                );
            }
            c => {
                let _ = writeln!(
                    s,
                    "{:<6} {:<4} {:<10} {:>12} {:>12} {:>12} {:>12} {:>10}  {lim}",
                    i + 1,
                    c.name(),
                    kind,
                    j.theta,
                    j.d,
                    j.a,
                    j.alpha,
                    j.beta
                );
            }
        }
    }
    let _ = writeln!(
        s,
        "base: xyz {:?} {l}, rpy {:?} {a}",
        &r.base[..3],
        &r.base[3..]
    );
    let _ = writeln!(
        s,
        "tool: xyz {:?} {l}, rpy {:?} {a}",
        &r.tool[..3],
        &r.tool[3..]
    );
    let (chain, _) = r.compile();
    let pose = chain.fk(&vec![0.0; r.dof()]).to_pose();
    let dl = u.decimals(crate::units::Quantity::Length, 4);
    let da = u.decimals(crate::units::Quantity::Angle, 4);
    let _ = writeln!(
        s,
        "tool pose at zero joints: x {:.dl$} y {:.dl$} z {:.dl$} {l}, rx {:.da$} ry {:.da$} rz {:.da$} {a}",
        u.len_out(pose[0]),
        u.len_out(pose[1]),
        u.len_out(pose[2]),
        u.ang_out(pose[3]),
        u.ang_out(pose[4]),
        u.ang_out(pose[5])
    );
    let _ = writeln!(s);
    let _ = writeln!(
        s,
        "identification parameters ({}, {}): {}",
        cfg.set_origin,
        cfg.set.len(),
        cfg.set.names().join(" ")
    );

    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(cfg.seed);
    let configs = crate::simulate::random_configurations(r, cfg.configurations, &mut rng);
    let mut points = Points::new(r.dof());
    let mut poses = Poses::new(r.dof());
    for q in &configs {
        let f = chain.fk(q);
        points.push(q, f.p);
        poses.push(q, f.p, f.r);
    }
    let x = vec![0.0; cfg.set.len()];
    let pose_problem = PoseProblem {
        chain: &chain,
        params: cfg.set.elements(),
        data: &poses,
        weight: chain.translation_sum(),
    };
    let point_problem = PointProblem {
        chain: &chain,
        params: cfg.set.elements(),
        data: &points,
    };
    let pose = analyse_problem(&pose_problem, &x, &cfg.set.params, DEFAULT_TOLERANCE);
    let point = analyse_problem(&point_problem, &x, &cfg.set.params, DEFAULT_TOLERANCE);
    let _ = writeln!(
        s,
        "identifiability over {} random configurations within the joint limits (seed {}):",
        cfg.configurations, cfg.seed
    );
    describe(
        &mut s,
        "pose data (position and orientation)",
        &pose,
        cfg.set.len(),
    );
    describe(&mut s, "point data (position only)", &point, cfg.set.len());
    s
}

fn describe(s: &mut String, what: &str, a: &Analysis, total: usize) {
    let _ = writeln!(
        s,
        "  {what}: {} of {total} identifiable, condition number {:.4e}, O1 {:.4e}, O3 {:.4e}, O4 {:.4e}",
        a.identifiable.len(),
        a.condition_number,
        a.observability.o1,
        a.observability.o3,
        a.observability.o4
    );
    if a.unidentifiable.is_empty() {
        let _ = writeln!(s, "    every parameter is identifiable");
    }
    for u in &a.unidentifiable {
        let _ = writeln!(s, "    not identifiable: {:<10} {}", u.name, u.why);
    }
}
