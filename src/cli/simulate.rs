//! `kincal simulate`: synthetic calibration logs from a robot with known, induced errors.

use crate::error::{Error, Result};
use crate::io::{Output, OutputTarget};
use crate::robot::Robot;
use crate::simulate::{self, csv::Labels, Noise, ParamError, Region, Stream};
use clap::{Args, ValueEnum};
use std::path::PathBuf;

/// What the simulated instrument measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Measure {
    /// Tool points x, y, z (laser tracker, measurement arm).
    Points,
    /// Tool poses x, y, z, rx, ry, rz (CMM cube, 6-DOF tracker).
    Poses,
    /// Probe touches on constraint planes (--planes, default x = -550, y = 300, z = -450 mm):
    /// plane label, joints and the controller's reported TCP.
    Planes,
    /// A laser-tracker campaign: a joint stream and a tracker stream (--joints-out,
    /// --tracker-out) of a waypoint program with dwells, for `kincal sync`.
    Stream,
}

/// Arguments of `kincal simulate`.
#[derive(Debug, Args)]
pub struct SimulateArgs {
    /// The nominal robot description (TOML): the model the controller runs. Joints and
    /// measurements are written in its units.
    #[arg(long, value_parser = super::file_arg)]
    pub robot: PathBuf,
    /// What is measured: `points` (x, y, z of the true tool point), `poses` (x, y, z, rx, ry,
    /// rz of the true tool frame), `planes` (probe touches) or `stream` (joint and tracker
    /// streams).
    #[arg(long, value_enum)]
    pub measure: Measure,
    /// Planes: the true constraint planes (TOML, [[plane]] with label, normal and offset in the
    /// robot file's length unit). Defaults to Zhong and Lewis's x = -550, y = 300, z = -450 mm,
    /// labelled x, y, z.
    #[arg(long, value_parser = super::file_arg)]
    pub planes: Option<PathBuf>,
    /// Planes: the largest height above the plane of the random configuration each touch starts
    /// from, in the robot file's length unit. Defaults to 300 mm.
    #[arg(long)]
    pub approach: Option<f64>,
    /// Induced errors: a JSON list of {"name", "error"} in the robot file's units (the
    /// `parameters` of an identify report, or a truth file written by --truth).
    #[arg(long, conflicts_with = "error_scale", value_parser = super::file_arg)]
    pub errors: Option<PathBuf>,
    /// Induce errors drawn uniformly in +-LEN on every length parameter and +-ANG on every angle
    /// parameter of the identification set (--params, else the robot's [identify] table, else
    /// the complete default set), in the robot file's units. Without --errors or --error-scale
    /// the true robot is the nominal one.
    #[arg(long, value_name = "LEN,ANG", allow_hyphen_values = true)]
    pub error_scale: Option<String>,
    /// The parameters --error-scale perturbs: names or patterns separated by commas (e.g.
    /// "default,-tool.*"). Defaults to the robot's [identify] table, or the complete default set.
    #[arg(long, requires = "error_scale")]
    pub params: Option<String>,
    /// The true robot's base pose in the measurement frame, x, y, z, rx, ry, rz in the robot
    /// file's units (for example a laser tracker 2.8 m away). Base errors from --errors or
    /// --error-scale add to it. Defaults to the robot file's base.
    #[arg(long, value_name = "X,Y,Z,RX,RY,RZ", allow_hyphen_values = true)]
    pub base: Option<String>,
    /// Number of measurements. Defaults to 100, or with --region cube to 27 (a 3 x 3 x 3 grid;
    /// 12 gives the edge midpoints, 8 the corners, other counts random points on the faces). For
    /// streams, the number of waypoints; defaults to 38. For planes, touches per plane; defaults
    /// to 60.
    #[arg(long)]
    pub count: Option<usize>,
    /// Gaussian measurement noise: standard deviation per axis of a position (robot file's length
    /// unit) and, for poses, per axis of the orientation (angle unit); for planes, the probe's
    /// trigger repeatability along the normal. Defaults to 0,0.
    #[arg(long, value_name = "LEN[,ANG]", allow_hyphen_values = true)]
    pub noise: Option<String>,
    /// Gaussian noise of the joint readings the controller reports (robot file's angle unit, or
    /// length unit for prismatic joints), standard deviation per joint. Defaults to 0.
    #[arg(long, value_name = "SIGMA", allow_hyphen_values = true)]
    pub joint_noise: Option<f64>,
    /// Seed of every random choice (errors, configurations, noise). The same arguments and seed
    /// give the same bytes. Defaults to 1.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Measure inside a region instead of at random configurations within the joint limits:
    /// `cube:X,Y,Z,SIZE` (centre and edge length in the robot file's length unit, in the nominal
    /// robot's base frame). The controller is commanded there with the nominal model.
    #[arg(long, value_name = "cube:X,Y,Z,SIZE")]
    pub region: Option<String>,
    /// Measure exactly the joint configurations of this CSV file (columns q1..qN in the robot
    /// file's units, such as a `kincal plan` output) instead of random ones; its `id` and `set`
    /// columns are kept, `set=validation` written as `set=test` (the rows identify holds out).
    /// Points and poses only.
    #[arg(long, value_name = "POSES.csv", conflicts_with_all = ["region", "count"])]
    pub configurations: Option<PathBuf>,
    /// The label written in the `region` column with --region. Defaults to cube(X Y Z SIZE).
    #[arg(long, requires = "region")]
    pub region_label: Option<String>,
    /// Write the ISO 9283 test program instead of random measurements: the standard's five poses
    /// P1..P5 (section 6.2: P1 the cube's centre, P2..P5 on a diagonal plane at 10 % of the
    /// diagonal from the corners) with one orientation, --cycles times, as `id,cycle,q1..qN`
    /// (joints of the nominal model by inverse kinematics). With --noise the true robot's points
    /// (--measure points) or poses (--measure poses) are measured too, ready for `evaluate
    /// --iso9283`.
    #[arg(long, conflicts_with_all = ["region", "count"])]
    pub iso_cube: bool,
    /// The --iso-cube cube: centre X,Y,Z and edge SIZE in the robot file's length unit, in the
    /// nominal robot's world frame. Default: an edge a fifth of the summed link lengths, in front
    /// of the base, where all five poses are reachable.
    #[arg(
        long,
        value_name = "X,Y,Z,SIZE",
        requires = "iso_cube",
        allow_hyphen_values = true
    )]
    pub cube: Option<String>,
    /// Cycles of the --iso-cube program (ISO 9283 section 6.6: 30 for pose accuracy and
    /// repeatability).
    #[arg(long, default_value_t = 30, requires = "iso_cube")]
    pub cycles: usize,
    /// Write the induced errors (base included) here, as JSON in the shape of the `parameters`
    /// of an identify report ("-": standard output, when nothing else goes there).
    #[arg(long)]
    pub truth: Option<PathBuf>,
    /// Write the log here instead of standard output.
    #[arg(short = 'o', long = "output")]
    pub output: Option<PathBuf>,
    /// Streams: write the joint stream (t, q1..qN) here ("-": standard output).
    #[arg(long)]
    pub joints_out: Option<PathBuf>,
    /// Streams: write the tracker stream (t, x, y, z) here ("-": standard output).
    #[arg(long)]
    pub tracker_out: Option<PathBuf>,
    /// Streams: length of the program in seconds. Defaults to 600.
    #[arg(long, default_value_t = 600.0)]
    pub duration: f64,
    /// Streams: dwell at each waypoint in seconds. Defaults to 0.5.
    #[arg(long, default_value_t = 0.5)]
    pub dwell: f64,
    /// Streams: joint stream rate in hertz. Defaults to 125.
    #[arg(long, default_value_t = 125.0)]
    pub joint_rate: f64,
    /// Streams: tracker rate in hertz. Defaults to 10.
    #[arg(long, default_value_t = 10.0)]
    pub tracker_rate: f64,
    /// Streams: what the tracker clock reads minus what the joint clock reads at the same
    /// instant, in seconds (the sign of `kincal sync --offset`). Defaults to 0.35.
    #[arg(long, default_value_t = 0.35, allow_hyphen_values = true)]
    pub clock_offset: f64,
}

/// The most measurements (or touches per plane, or waypoints) one `simulate` run writes.
const MAX_COUNT: usize = 10_000_000;

/// The most samples in one simulated stream (at 125 Hz, 22 hours).
const MAX_STREAM_SAMPLES: f64 = 1e7;

/// Parse a comma-separated list of `n` finite numbers.
pub(crate) fn parse_numbers(s: &str, what: &str, counts: &[usize]) -> Result<Vec<f64>> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    let vals: Vec<f64> = parts
        .iter()
        .map(|p| {
            p.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| Error::Usage(format!("{what}: '{p}' is not a finite number")))
        })
        .collect::<Result<_>>()?;
    if !counts.contains(&vals.len()) {
        let want = counts
            .iter()
            .map(|c| c.to_string())
            .collect::<Vec<_>>()
            .join(" or ");
        return Err(Error::Usage(format!(
            "{what}: expected {want} comma-separated numbers, found {}",
            vals.len()
        )));
    }
    Ok(vals)
}

/// The induced errors and the true robot, from --errors / --error-scale / --base.
pub(crate) struct Truth {
    pub robot: Robot,
    pub induced: Vec<ParamError>,
}

pub(crate) fn truth_from_args(
    robot: &Robot,
    errors: Option<&PathBuf>,
    error_scale: Option<&str>,
    params: Option<&str>,
    base: Option<&str>,
    seed: u64,
) -> Result<Truth> {
    let induced = match (errors, error_scale) {
        (Some(p), _) => simulate::read_errors_json(p, robot)?,
        (None, Some(s)) => {
            let v = parse_numbers(s, "--error-scale", &[2])?;
            if v[0] < 0.0 || v[1] < 0.0 {
                return Err(Error::Usage(format!(
                    "--error-scale {s}: the bounds must not be negative"
                )));
            }
            let list = params.map(super::split_list);
            let set = crate::params::select(robot, list.as_deref(), "--params")?;
            let mut rng = simulate::rng(seed, Stream::Errors);
            simulate::random_errors(robot, &set, v[0], v[1], &mut rng)
        }
        (None, None) => Vec::new(),
    };
    let base = match base {
        None => None,
        Some(s) => {
            let v = parse_numbers(s, "--base", &[6])?;
            Some([v[0], v[1], v[2], v[3], v[4], v[5]])
        }
    };
    let (truth, induced) = simulate::true_robot(robot, &induced, base)?;
    Ok(Truth {
        robot: truth,
        induced,
    })
}

/// Parse `--noise LEN[,ANG]` (file units) to internal units; `allow_angle` says whether ANG may
/// be given.
pub(crate) fn parse_noise(
    robot: &Robot,
    s: Option<&str>,
    joint: Option<f64>,
    allow_angle: bool,
) -> Result<Noise> {
    let u = robot.units;
    let mut n = Noise::none();
    if let Some(s) = s {
        let v = parse_numbers(s, "--noise", if allow_angle { &[1, 2] } else { &[1] })?;
        if v.iter().any(|x| *x < 0.0) {
            return Err(Error::Usage(format!(
                "--noise {s}: a standard deviation must not be negative"
            )));
        }
        n.position = u.len_in(v[0]);
        if let Some(a) = v.get(1) {
            n.orientation = u.ang_in(*a);
        }
    }
    if let Some(j) = joint {
        if !(j >= 0.0 && j.is_finite()) {
            return Err(Error::Usage(format!(
                "--joint-noise {j}: a standard deviation must be a finite number, not negative"
            )));
        }
        n = n.with_joint_sigma(robot, j);
    }
    Ok(n)
}

pub fn run(a: SimulateArgs) -> Result<()> {
    use crate::io::output::{check_distinct, PathArg};
    let mut paths = vec![PathArg::Input("--robot", &a.robot)];
    paths.extend(PathArg::given_input("--planes", a.planes.as_deref()));
    paths.extend(PathArg::given_input("--errors", a.errors.as_deref()));
    if a.measure != Measure::Stream {
        paths.push(PathArg::Output("-o", a.output.as_deref()));
    }
    paths.extend(PathArg::given_output("--truth", a.truth.as_deref()));
    paths.extend(PathArg::given_output(
        "--joints-out",
        a.joints_out.as_deref(),
    ));
    paths.extend(PathArg::given_output(
        "--tracker-out",
        a.tracker_out.as_deref(),
    ));
    check_distinct(&paths)?;
    let robot = Robot::from_file(&a.robot)?;
    let truth = truth_from_args(
        &robot,
        a.errors.as_ref(),
        a.error_scale.as_deref(),
        a.params.as_deref(),
        a.base.as_deref(),
        a.seed,
    )?;
    let region = a
        .region
        .as_deref()
        .map(|s| Region::parse(s, &robot))
        .transpose()?;
    let stream = a.measure == Measure::Stream;
    let count = a.count.unwrap_or(if stream {
        38
    } else if a.measure == Measure::Planes {
        60
    } else if region.is_some() {
        27
    } else {
        100
    });
    if count == 0 {
        return Err(Error::Usage(
            "--count 0: at least one measurement is needed".into(),
        ));
    }
    if count > MAX_COUNT {
        return Err(Error::Usage(format!(
            "--count {count}: at most {MAX_COUNT} measurements (a calibration needs hundreds; {MAX_COUNT} already write about a gigabyte)"
        )));
    }
    let noise = parse_noise(
        &robot,
        a.noise.as_deref(),
        a.joint_noise,
        a.measure == Measure::Poses,
    )?;
    if a.configurations.is_some() && matches!(a.measure, Measure::Stream | Measure::Planes) {
        return Err(Error::Usage(
            "--configurations is for --measure points or poses".into(),
        ));
    }
    if a.iso_cube {
        return run_iso_cube(&a, &robot, &truth, noise);
    }
    if (stream || a.measure == Measure::Planes)
        && crate::model::record::kinematics(&truth.robot)
            .model
            .is_some()
    {
        return Err(Error::Usage(format!(
            "{} carries non-geometric terms ([model] with coefficients), which --measure stream and planes do not simulate yet; use --measure points or poses",
            robot.path
        )));
    }
    if stream {
        return run_stream(&a, &robot, &truth, region.as_ref(), count, noise);
    }
    if a.planes.is_some() && a.measure != Measure::Planes {
        return Err(Error::Usage("--planes is for --measure planes".into()));
    }
    if a.measure == Measure::Planes {
        return run_planes(&a, &robot, &truth, count, noise);
    }
    for (given, name) in [
        (a.joints_out.is_some(), "--joints-out"),
        (a.tracker_out.is_some(), "--tracker-out"),
    ] {
        if given {
            return Err(Error::Usage(format!(
                "{name} is for --measure stream; this log goes to -o (or standard output)"
            )));
        }
    }
    let mut cfg_rng = simulate::rng(a.seed, Stream::Configurations);
    let planned = a
        .configurations
        .as_ref()
        .map(|p| crate::plan::read_configurations(&crate::io::Input::Path(p.clone()), &robot))
        .transpose()?;
    // The true robot with its non-geometric terms, when the robot file carries fitted ones.
    let kin = crate::model::record::kinematics(&truth.robot);
    let mut noise_rng = simulate::rng(a.seed, Stream::Noise);
    let Some(planned) = planned else {
        let region_configs = match &region {
            Some(r) => Some(simulate::region_configurations(
                &robot,
                r,
                count,
                &mut cfg_rng,
            )?),
            None => None,
        };
        let label = region
            .as_ref()
            .map(|r| a.region_label.clone().unwrap_or_else(|| r.label(&robot)));
        let count = region_configs.as_ref().map_or(count, Vec::len);
        return stream_log(
            &a,
            &robot,
            &truth,
            count,
            label.as_deref(),
            |from, n| match &region_configs {
                Some(c) => c[from..from + n].to_vec(),
                None => simulate::random_configurations(&robot, n, &mut cfg_rng),
            },
            |configs, labels| match a.measure {
                Measure::Poses => {
                    let poses = simulate::poses_of(&kin, configs, &noise, &mut noise_rng);
                    simulate::csv::poses_rows(&robot, &poses, labels)
                }
                _ => {
                    let pts = simulate::points_of(&kin, configs, &noise, &mut noise_rng);
                    simulate::csv::points_rows(&robot, &pts, labels)
                }
            },
        );
    };
    let configs = planned.configs.clone();
    let labels_vec: Option<Vec<String>> = region
        .as_ref()
        .map(|r| vec![a.region_label.clone().unwrap_or_else(|| r.label(&robot)); configs.len()]);
    let labels = Labels {
        first_id: 1,
        regions: labels_vec.as_deref(),
    };
    if let Some(w) = crate::model::compliance::unused_warning(
        !planned.payload.is_empty(),
        kin.model.as_ref(),
        &planned.source,
    ) {
        crate::io::diag::warn(&w);
    }
    let load = &planned.payload;
    let text = match a.measure {
        Measure::Points => {
            let pts = simulate::points_with(&kin, &configs, load, &noise, &mut noise_rng);
            simulate::csv::points_csv(&robot, &pts, &labels)
        }
        Measure::Poses => {
            let poses = simulate::poses_with(&kin, &configs, load, &noise, &mut noise_rng);
            simulate::csv::poses_csv(&robot, &poses, &labels)
        }
        Measure::Stream | Measure::Planes => unreachable!("handled by run_stream, run_planes"),
    };
    let text = crate::plan::file::label_log(&text, &planned);
    write_log_and_truth(&a, &robot, &truth, &text)
}

/// Rows a streamed log is simulated and written in: a block of configurations is drawn, measured
/// and formatted (on all cores), written, and dropped before the next, so memory does not grow
/// with `--count`. The random streams are drawn in the same order as for the whole log at once,
/// so the bytes do not depend on the block size.
const STREAM_BLOCK: usize = 1 << 16;

/// Write a point or pose log of `count` rows block by block to -o (or stdout), and with --truth
/// the induced errors; `configs(from, n)` gives the next `n` configurations, `rows` measures
/// and formats them (numbered and labelled by the `Labels` it is given). Nothing is left behind
/// on failure (the outputs are staged as [`write_outputs`] stages them).
fn stream_log(
    a: &SimulateArgs,
    robot: &Robot,
    truth: &Truth,
    count: usize,
    label: Option<&str>,
    mut configs: impl FnMut(usize, usize) -> Vec<Vec<f64>>,
    mut rows: impl FnMut(&[Vec<f64>], &Labels) -> String,
) -> Result<()> {
    let mut log = Output::create(OutputTarget::from_option(a.output.as_deref()))?;
    let header = match a.measure {
        Measure::Poses => simulate::csv::poses_header(robot, label.is_some()),
        _ => simulate::csv::points_header(robot, label.is_some()),
    };
    log.write_str(&header)?;
    let labels_block: Option<Vec<String>> =
        label.map(|l| vec![l.to_string(); count.min(STREAM_BLOCK)]);
    // A block's text is written by a second thread while the next block is simulated (at most
    // one block waits), in order.
    let sink = &mut log;
    std::thread::scope(|s| -> Result<()> {
        let (tx, rx) = std::sync::mpsc::sync_channel::<String>(1);
        let writer = s.spawn(move || -> Result<()> {
            for text in rx {
                sink.write_str(&text)?;
            }
            Ok(())
        });
        let mut from = 0;
        while from < count {
            let n = STREAM_BLOCK.min(count - from);
            let block = configs(from, n);
            let labels = Labels {
                first_id: from + 1,
                regions: labels_block.as_deref().map(|l| &l[..n]),
            };
            // A send fails only when the writer stopped on an error, which its join returns.
            if tx.send(rows(&block, &labels)).is_err() {
                break;
            }
            from += n;
        }
        drop(tx);
        writer.join().expect("log writer thread")
    })?;
    let truth_out = match a.truth.as_deref() {
        Some(p) => {
            let mut o = Output::create(OutputTarget::from_option(Some(p)))?;
            o.write_str(&simulate::write_truth_json(
                robot,
                &truth.induced,
                Some(a.seed),
            ))?;
            Some(o)
        }
        None => None,
    };
    log.commit()?;
    if let Some(o) = truth_out {
        o.commit()?;
    }
    Ok(())
}

/// Write the log to -o (or stdout) and, with --truth, the induced errors.
fn write_log_and_truth(a: &SimulateArgs, robot: &Robot, truth: &Truth, text: &str) -> Result<()> {
    write_outputs(
        &[(OutputTarget::from_option(a.output.as_deref()), text)],
        a.truth.as_deref().map(|p| {
            (
                OutputTarget::from_option(Some(p)),
                simulate::write_truth_json(robot, &truth.induced, Some(a.seed)),
            )
        }),
    )
}

fn run_iso_cube(a: &SimulateArgs, robot: &Robot, truth: &Truth, noise: Noise) -> Result<()> {
    use simulate::iso_cube;
    if !matches!(a.measure, Measure::Points | Measure::Poses) {
        return Err(Error::Usage(
            "--iso-cube writes a point or pose program: use --measure points or --measure poses"
                .into(),
        ));
    }
    if a.cycles == 0 {
        return Err(Error::Usage(
            "--cycles 0: at least one cycle is needed".into(),
        ));
    }
    let mut cfg_rng = simulate::rng(a.seed, Stream::Configurations);
    let (centre, size) = match &a.cube {
        Some(s) => {
            let v = parse_numbers(s, "--cube", &[4])?;
            if v[3] <= 0.0 {
                return Err(Error::Usage(format!(
                    "--cube {s}: the edge length must be positive"
                )));
            }
            let u = robot.units;
            (
                nalgebra::Vector3::new(u.len_in(v[0]), u.len_in(v[1]), u.len_in(v[2])),
                u.len_in(v[3]),
            )
        }
        None => iso_cube::default_cube(robot, &mut cfg_rng)?,
    };
    let poses = iso_cube::cube_joints(robot, centre, size, 20, &mut cfg_rng).ok_or_else(|| {
        let u = robot.units;
        Error::BadData(format!(
            "--iso-cube: the nominal robot '{}' does not reach all five ISO 9283 poses of the \
             cube centred at ({}, {}, {}) {} with edge {} with one orientation within its joint \
             limits; give a smaller cube or another centre with --cube X,Y,Z,SIZE",
            robot.name,
            crate::io::fmt_num(u.len_out(centre.x)),
            crate::io::fmt_num(u.len_out(centre.y)),
            crate::io::fmt_num(u.len_out(centre.z)),
            u.length.name(),
            crate::io::fmt_num(u.len_out(size))
        ))
    })?;
    let u = robot.units;
    crate::io::diag::note(&format!(
        "kincal: ISO 9283 cube: centre ({}, {}, {}) {}, edge {}; poses P1..P5, {} cycles\n",
        crate::io::fmt_num(u.len_out(centre.x)),
        crate::io::fmt_num(u.len_out(centre.y)),
        crate::io::fmt_num(u.len_out(centre.z)),
        u.length.name(),
        crate::io::fmt_num(u.len_out(size)),
        a.cycles
    ));
    let configs: Vec<Vec<f64>> = (0..a.cycles).flat_map(|_| poses.iter().cloned()).collect();
    let chain = truth.robot.chain();
    let mut noise_rng = simulate::rng(a.seed, Stream::Noise);
    let text = match (a.noise.is_some(), a.measure) {
        (false, _) => iso_cube::program_csv(robot, &configs, &iso_cube::Measured::None),
        (true, Measure::Points) => {
            let pts = simulate::points(&chain, &configs, &noise, &mut noise_rng);
            let q: Vec<Vec<f64>> = (0..pts.len()).map(|i| pts.joints(i).to_vec()).collect();
            iso_cube::program_csv(robot, &q, &iso_cube::Measured::Points(&pts.p))
        }
        (true, _) => {
            let ps = simulate::poses(&chain, &configs, &noise, &mut noise_rng);
            let q: Vec<Vec<f64>> = (0..ps.len()).map(|i| ps.joints(i).to_vec()).collect();
            iso_cube::program_csv(robot, &q, &iso_cube::Measured::Poses(&ps.p, &ps.r))
        }
    };
    write_log_and_truth(a, robot, truth, &text)
}

fn run_planes(
    a: &SimulateArgs,
    robot: &Robot,
    truth: &Truth,
    count: usize,
    noise: Noise,
) -> Result<()> {
    if a.region.is_some() {
        return Err(Error::Usage(
            "--region is for points, poses and streams; touches are placed on the --planes".into(),
        ));
    }
    let planes = match &a.planes {
        Some(p) => simulate::planes::true_planes(&crate::measure::planes::Planes::from_file(
            p,
            robot.units,
        )?)?,
        None => simulate::default_planes(),
    };
    let approach = match a.approach {
        None => 300.0,
        Some(v) if v.is_finite() && v > 0.0 => robot.units.len_in(v),
        Some(v) => {
            return Err(Error::Usage(format!(
                "--approach must be a positive length, found {v}"
            )))
        }
    };
    let opt = simulate::TouchOptions {
        per_plane: count,
        approach,
        max_tilt: simulate::TouchOptions::default().max_tilt,
        trigger_sigma: noise.position,
        joint_sigma: noise.joints.clone(),
    };
    let mut cfg_rng = simulate::rng(a.seed, Stream::Configurations);
    let mut noise_rng = simulate::rng(a.seed, Stream::Noise);
    let t = simulate::touches(
        robot,
        &truth.robot.chain(),
        &planes,
        &opt,
        &mut cfg_rng,
        &mut noise_rng,
    )?;
    let text = simulate::planes::touches_csv(robot, &t, &planes);
    write_outputs(
        &[(
            OutputTarget::from_option(a.output.as_deref()),
            text.as_str(),
        )],
        a.truth.as_deref().map(|p| {
            (
                OutputTarget::from_option(Some(p)),
                simulate::errors::write_truth_json_with(
                    robot,
                    &truth.induced,
                    Some(a.seed),
                    &[("planes", simulate::planes::planes_json(robot, &planes))],
                ),
            )
        }),
    )
}

fn run_stream(
    a: &SimulateArgs,
    robot: &Robot,
    truth: &Truth,
    region: Option<&Region>,
    count: usize,
    noise: Noise,
) -> Result<()> {
    let (jo, to) = match (&a.joints_out, &a.tracker_out) {
        (Some(j), Some(t)) => (j, t),
        _ => {
            return Err(Error::Usage(
                "--measure stream writes two files: give both --joints-out J.csv and \
                 --tracker-out T.csv"
                    .into(),
            ))
        }
    };
    if a.output.is_some() {
        return Err(Error::Usage(
            "--measure stream writes --joints-out and --tracker-out, not -o".into(),
        ));
    }
    let positive = |name: &str, v: f64| -> Result<()> {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(Error::Usage(format!(
                "{name} must be a positive number, found {v}"
            )))
        }
    };
    positive("--duration", a.duration)?;
    positive("--joint-rate", a.joint_rate)?;
    positive("--tracker-rate", a.tracker_rate)?;
    for (flag, rate) in [
        ("--joint-rate", a.joint_rate),
        ("--tracker-rate", a.tracker_rate),
    ] {
        let samples = a.duration * rate;
        if samples > MAX_STREAM_SAMPLES {
            return Err(Error::Usage(format!(
                "--duration {} s at {flag} {rate} Hz gives {samples:.3e} samples: at most {MAX_STREAM_SAMPLES:e} per stream (--duration {:.0} or less at this rate)",
                a.duration,
                MAX_STREAM_SAMPLES / rate
            )));
        }
    }
    if !(a.dwell.is_finite() && a.dwell >= 0.0) {
        return Err(Error::Usage(format!(
            "--dwell must be zero or a positive number of seconds, found {}",
            a.dwell
        )));
    }
    if !a.clock_offset.is_finite() {
        return Err(Error::Usage(
            "--clock-offset must be a finite number".into(),
        ));
    }
    let opt = simulate::StreamOptions {
        duration: a.duration,
        dwell: a.dwell,
        joint_rate: a.joint_rate,
        tracker_rate: a.tracker_rate,
        clock_offset: a.clock_offset,
    };
    let mut cfg_rng = simulate::rng(a.seed, Stream::Configurations);
    let waypoints = match region {
        Some(r) => simulate::region_configurations(robot, r, count, &mut cfg_rng)?,
        None => simulate::random_configurations(robot, count, &mut cfg_rng),
    };
    let program = simulate::Program::new(waypoints, &opt)?;
    let chain = truth.robot.chain();
    let mut noise_rng = simulate::rng(a.seed, Stream::Noise);
    let s = simulate::stream::streams(&program, &chain, &opt, &noise, &mut noise_rng);
    let jtext = simulate::csv::joint_stream_csv(robot, &s.joint_t, &s.joints);
    let ttext = simulate::csv::tracker_stream_csv(robot, &s.tracker_t, &s.tracker_p);
    write_outputs(
        &[
            (OutputTarget::from_option(Some(jo)), jtext.as_str()),
            (OutputTarget::from_option(Some(to)), ttext.as_str()),
        ],
        a.truth.as_deref().map(|p| {
            (
                OutputTarget::from_option(Some(p)),
                simulate::errors::write_truth_json_with(
                    robot,
                    &truth.induced,
                    Some(a.seed),
                    &[("clock_offset", serde_json::json!(a.clock_offset))],
                ),
            )
        }),
    )
}

/// Write every output to its temporary file first, then commit them all: a failure before the
/// commits leaves no file behind.
pub(crate) fn write_outputs(
    logs: &[(OutputTarget, &str)],
    truth: Option<(OutputTarget, String)>,
) -> Result<()> {
    let mut opened = Vec::new();
    for (t, text) in logs {
        let mut o = Output::create(t.clone())?;
        o.write_str(text)?;
        opened.push(o);
    }
    if let Some((t, text)) = truth {
        let mut o = Output::create(t)?;
        o.write_str(&text)?;
        opened.push(o);
    }
    for o in opened {
        o.commit()?;
    }
    Ok(())
}
