//! `kincal plan`: which configurations to measure, and the accuracy to expect.

use super::identify::BaseArg;
use super::simulate::parse_numbers;
use crate::error::{Error, Result};
use crate::identify::pipeline::BaseMode;
use crate::io::{Input, Output, OutputTarget};
use crate::measure::MeasureKind;
use crate::plan::{self, admissible::Constraints, Config, Criterion};
use crate::robot::Robot;
use crate::simulate::{Region, Stream};
use clap::{Args, ValueEnum};
use nalgebra::Vector3;
use std::path::PathBuf;

/// Design criteria on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum CriterionArg {
    /// D-optimal: the largest determinant of the information matrix.
    D,
    /// I-optimal: the smallest mean predicted error over the pool (or --region).
    I,
    /// Half maximin-spread in joint space, half D-optimal top-up.
    Hybrid,
}

/// Arguments of `kincal plan`.
#[derive(Debug, Args)]
pub struct PlanArgs {
    /// The nominal robot description (TOML). Joints are written in its units.
    #[arg(long)]
    pub robot: PathBuf,
    /// Number of configurations to plan for training (besides --augment and --validation).
    #[arg(long)]
    pub count: usize,
    /// Write the plan (id, q1..qN, set) here instead of standard output.
    #[arg(short = 'o', long = "output")]
    pub output: Option<PathBuf>,
    /// How configurations are chosen: i (minimum mean predicted error; docs/plan.md measures
    /// why it is the default), d (maximum determinant) or hybrid (half spread, half d).
    #[arg(long, value_enum, default_value = "i")]
    pub criterion: CriterionArg,
    /// What the instrument will measure: points (x, y, z) or poses (x, y, z, rx, ry, rz).
    #[arg(long, value_parser = super::measure_kinds(), default_value = "points")]
    pub measure: MeasureKind,
    /// The parameters identify will free, as for `kincal identify --params`. Defaults to the
    /// robot's [identify] table, or the complete default set.
    #[arg(long)]
    pub params: Option<String>,
    /// How identify will treat the measurement frame (as `kincal identify --base`): identify
    /// frees the six base parameters too.
    #[arg(long, value_enum, default_value = "identify")]
    pub base: BaseArg,
    /// For poses, how many of the robot's length units one radian of orientation error counts
    /// as (as `kincal identify --orientation-weight`). Default: the robot's reach.
    #[arg(long, value_name = "LENGTH_PER_RAD")]
    pub orientation_weight: Option<f64>,
    /// Admissible random configurations to choose from.
    #[arg(long, default_value_t = 5000)]
    pub pool: usize,
    /// Seed of every random choice (pool, validation, random comparison). The same arguments
    /// and seed give the same bytes.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Instrument noise, standard deviation per coordinate in the robot file's length unit,
    /// for the predicted accuracy. Default: 0.02 mm (a laser tracker).
    #[arg(long, value_name = "LEN")]
    pub sigma: Option<f64>,
    /// Write the report (predictions, ladder, condition number, O1-O4) here as JSON.
    #[arg(long, value_name = "PLAN.json")]
    pub report: Option<PathBuf>,
    /// Predict (and for --criterion i, optimise) the error over a task region instead of the
    /// pool: cube:X,Y,Z,SIZE (centre and edge in the robot file's length unit, measurement
    /// frame).
    #[arg(long, value_name = "cube:X,Y,Z,SIZE")]
    pub region: Option<String>,
    /// Joint limits replacing the robot file's: LO,HI for every joint in turn, in the robot
    /// file's units.
    #[arg(long, value_name = "LO,HI,...", allow_hyphen_values = true)]
    pub limits: Option<String>,
    /// The tool point must be in this box of the measurement frame (robot file's length unit).
    #[arg(
        long = "box",
        value_name = "XMIN,XMAX,YMIN,YMAX,ZMIN,ZMAX",
        allow_hyphen_values = true
    )]
    pub workspace_box: Option<String>,
    /// The tool point must be in this sphere of the measurement frame: centre and radius.
    #[arg(long, value_name = "X,Y,Z,R", allow_hyphen_values = true)]
    pub sphere: Option<String>,
    /// Laser tracker position in the measurement frame, for --range and --cone.
    #[arg(long, value_name = "X,Y,Z", allow_hyphen_values = true)]
    pub tracker: Option<String>,
    /// Largest distance from the tracker to the tool point (robot file's length unit).
    #[arg(long, requires = "tracker")]
    pub range: Option<f64>,
    /// Line of sight: largest angle between the tool z axis (the reflector's axis) and the
    /// direction to the tracker, in degrees.
    #[arg(long, value_name = "DEG", requires = "tracker")]
    pub cone: Option<f64>,
    /// Distance from singularities: smallest singular value of the joint Jacobian with
    /// position rows divided by the robot's reach (dimensionless; 0 at a singularity).
    #[arg(long)]
    pub min_sigma: Option<f64>,
    /// A floor at this height (z, measurement frame, robot file's length unit): the tool point
    /// and every joint frame must be above it.
    #[arg(long, value_name = "Z", allow_hyphen_values = true)]
    pub floor: Option<f64>,
    /// Joint log of configurations already measured (q1..qN, robot file's units): they are in
    /// the design and the plan tops them up with --count more.
    #[arg(long, value_name = "MEASURED.csv")]
    pub augment: Option<PathBuf>,
    /// Random admissible configurations to add as set=validation (0: none), to detect errors
    /// the model does not contain.
    #[arg(long, default_value_t = 20)]
    pub validation: usize,
}

fn positive(name: &str, v: f64) -> Result<f64> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(Error::Usage(format!(
            "{name} must be a positive number, found {v}"
        )))
    }
}

/// Replace the robot's joint limits by `--limits`.
fn set_limits(robot: &mut Robot, s: &str) -> Result<()> {
    let n = robot.dof();
    let v = parse_numbers(s, "--limits", &[2 * n])?;
    for (j, joint) in robot.joints.iter_mut().enumerate() {
        let (lo, hi) = (v[2 * j], v[2 * j + 1]);
        if lo >= hi {
            return Err(Error::Usage(format!(
                "--limits: joint {} has LO {lo} not below HI {hi}; give LO,HI for each joint in turn",
                j + 1
            )));
        }
        joint.limits = Some([lo, hi]);
    }
    Ok(())
}

fn constraints(a: &PlanArgs, robot: &Robot) -> Result<Constraints> {
    let u = robot.units;
    let mut c = Constraints::default();
    if let Some(s) = &a.workspace_box {
        let v = parse_numbers(s, "--box", &[6])?;
        for k in 0..3 {
            if v[2 * k] >= v[2 * k + 1] {
                return Err(Error::Usage(format!(
                    "--box {s}: each minimum must be below its maximum (XMIN,XMAX,YMIN,YMAX,ZMIN,ZMAX)"
                )));
            }
        }
        let mut b = [0.0; 6];
        for k in 0..6 {
            b[k] = u.len_in(v[k]);
        }
        c.workspace_box = Some(b);
    }
    if let Some(s) = &a.sphere {
        let v = parse_numbers(s, "--sphere", &[4])?;
        positive("--sphere radius", v[3])?;
        c.sphere = Some([
            u.len_in(v[0]),
            u.len_in(v[1]),
            u.len_in(v[2]),
            u.len_in(v[3]),
        ]);
    }
    if let Some(s) = &a.tracker {
        let v = parse_numbers(s, "--tracker", &[3])?;
        c.tracker = Some(Vector3::new(u.len_in(v[0]), u.len_in(v[1]), u.len_in(v[2])));
        if a.range.is_none() && a.cone.is_none() {
            return Err(Error::Usage(
                "--tracker needs --range R and/or --cone DEG to constrain anything".into(),
            ));
        }
    }
    if let Some(r) = a.range {
        c.range = Some(u.len_in(positive("--range", r)?));
    }
    if let Some(d) = a.cone {
        if !(d > 0.0 && d <= 180.0) {
            return Err(Error::Usage(format!(
                "--cone must be an angle in (0, 180] degrees, found {d}"
            )));
        }
        c.cone = Some(d.to_radians());
    }
    if let Some(m) = a.min_sigma {
        if !(m.is_finite() && m >= 0.0) {
            return Err(Error::Usage(format!(
                "--min-sigma must be zero or a positive number, found {m}"
            )));
        }
        c.min_sigma = Some(m);
    }
    if let Some(z) = a.floor {
        if !z.is_finite() {
            return Err(Error::Usage("--floor must be a finite number".into()));
        }
        c.floor = Some(u.len_in(z));
    }
    Ok(c)
}

/// Turn the arguments into a validated configuration (and the robot with any --limits).
fn config(a: &PlanArgs) -> Result<(Robot, Config)> {
    let mut robot = Robot::from_file(&a.robot)?;
    if let Some(s) = &a.limits {
        set_limits(&mut robot, s)?;
    }
    let list = a.params.as_deref().map(super::split_list);
    let params = crate::params::select(&robot, list.as_deref(), "--params")?;
    let mut cfg = Config::new(a.count, params);
    cfg.criterion = match a.criterion {
        CriterionArg::D => Criterion::D,
        CriterionArg::I => Criterion::I,
        CriterionArg::Hybrid => Criterion::Hybrid,
    };
    cfg.measure = a.measure;
    cfg.base = match a.base {
        BaseArg::Identify => BaseMode::Identify,
        BaseArg::Register => BaseMode::Register,
        BaseArg::Fixed => BaseMode::Fixed,
    };
    if let Some(w) = a.orientation_weight {
        cfg.orientation_weight = Some(robot.units.len_in(positive("--orientation-weight", w)?));
    }
    if a.pool == 0 {
        return Err(Error::Usage("--pool must be at least 1".into()));
    }
    cfg.pool = a.pool;
    cfg.max_draws = a.pool.saturating_mul(20);
    cfg.seed = a.seed;
    cfg.validation = a.validation;
    cfg.sigma = match a.sigma {
        Some(s) => robot.units.len_in(positive("--sigma", s)?),
        None => 0.02,
    };
    cfg.constraints = constraints(a, &robot)?;
    if let Some(p) = &a.augment {
        cfg.augment = plan::read_configurations(&Input::Path(p.clone()), &robot)?.configs;
    }
    if let Some(s) = &a.region {
        let region = Region::parse(s, &robot)?;
        let mut rng = crate::simulate::rng(a.seed, Stream::Errors);
        cfg.region = Some(crate::simulate::region_configurations(
            &robot, &region, 200, &mut rng,
        )?);
    }
    Ok((robot, cfg))
}

pub fn run(a: PlanArgs) -> Result<()> {
    use crate::io::output::{check_distinct, PathArg};
    let mut paths = vec![
        PathArg::Input("--robot", &a.robot),
        PathArg::Output("-o", a.output.as_deref()),
    ];
    paths.extend(PathArg::given_input("--augment", a.augment.as_deref()));
    paths.extend(PathArg::given_output("--report", a.report.as_deref()));
    check_distinct(&paths)?;
    let (robot, cfg) = config(&a)?;
    let p = plan::plan(&robot, &cfg)?;
    let text = plan::csv(&robot, &p);
    let mut outs = vec![(OutputTarget::from_option(a.output.as_deref()), text)];
    if let Some(r) = &a.report {
        let json = serde_json::to_string_pretty(&p.report)
            .map_err(|e| Error::Failed(format!("cannot write the report: {e}")))?;
        outs.push((OutputTarget::File(r.clone()), json + "\n"));
    }
    let mut opened = Vec::new();
    for (t, s) in &outs {
        let mut o = Output::create(t.clone())?;
        o.write_str(s)?;
        opened.push(o);
    }
    for o in opened {
        o.commit()?;
    }
    crate::io::diag::note(&plan::summary(&p.report));
    Ok(())
}
