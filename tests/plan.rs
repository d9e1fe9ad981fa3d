//! `kincal plan`: the simulation experiments of issue #13 through the library (planned against
//! random configurations, exact and unmodelled-compliance truth robots, predicted against
//! simulated accuracy), and the command line's flags and errors.
//!
//! Every experiment is seeded. Run with `--nocapture` to print the tables of docs/plan.md.

mod common;

use common::*;
use kincal::identify::run::{identify, Config as IdentifyConfig};
use kincal::kinematics::Chain;
use kincal::measure::logs::LogMeta;
use kincal::measure::Measurements;
use kincal::measure::Points;
use kincal::plan::{self, Config, Criterion};
use kincal::robot::Robot;
use kincal::simulate;
use nalgebra::Vector3;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// Noise of the simulated laser tracker, mm per coordinate.
const SIGMA: f64 = 0.02;
/// Truth robots and noise draws per robot.
const ROBOTS: u64 = 3;
const DRAWS: u64 = 10;

/// A truth robot: the nominal UR5 with uniform errors (+-0.5 mm, +-0.05 deg) on the identify set,
/// placed 2 m from the tracker.
fn truth(robot: &Robot, seed: u64) -> Chain {
    let set = kincal::params::select(robot, None, "test").unwrap();
    let mut rng = simulate::rng(seed, simulate::Stream::Errors);
    let errors = simulate::random_errors(robot, &set, 0.5, 0.05, &mut rng);
    let (t, _) = simulate::true_robot(
        robot,
        &errors,
        Some([1800.0, -600.0, 250.0, 3.0, -2.0, 40.0]),
    )
    .unwrap();
    t.chain()
}

/// Joint deflection of an unmodelled compliance: joints 2 and 3 deflect by `c` times the gravity
/// torque of lumped masses at the elbow (1), the wrist (0.6) and the tool (0.4), computed on the
/// nominal model (robot base upright, gravity along -z).
fn deflected(nominal: &Chain, q: &[f64], c: f64) -> Vec<f64> {
    let frames = nominal.frames(q);
    let before = |e: usize| {
        if e == 0 {
            kincal::kinematics::Frame::identity()
        } else {
            frames[e - 1]
        }
    };
    let origin = |j: usize| before(nominal.joint_elements[j]).p;
    let masses = [
        (origin(2), 1.0),
        (origin(4), 0.6),
        (frames.last().unwrap().p, 0.4),
    ];
    let g = Vector3::new(0.0, 0.0, -1.0);
    let mut out = q.to_vec();
    for j in [1, 2] {
        let e = nominal.joint_elements[j];
        let f = before(e);
        let axis = f.r.column(nominal.elements[e].op.axis()).into_owned();
        let tau: f64 = masses
            .iter()
            .map(|(p, m)| axis.dot(&((p - f.p).cross(&(g * *m)))))
            .sum();
        out[j] += c * tau;
    }
    out
}

/// Held-out RMS 3D error (mm) of the model identified from measurements at `configs` against the
/// truth at `test`: the prediction error, not measured minus predicted.
fn held_out_rms(
    robot: &Robot,
    truth: &Chain,
    configs: &[Vec<f64>],
    test: &[Vec<f64>],
    compliance: f64,
    rng: &mut ChaCha8Rng,
) -> f64 {
    let nominal = robot.chain();
    let seen = |q: &[f64]| {
        if compliance == 0.0 {
            truth.fk(q).p
        } else {
            truth.fk(&deflected(&nominal, q, compliance)).p
        }
    };
    let mut pts = Points::new(robot.dof());
    for q in configs {
        let n = Vector3::from_fn(|_, _| SIGMA * rng.sample::<f64, _>(StandardNormal));
        pts.push(q, seen(q) + n);
    }
    let meta = LogMeta {
        source: "simulated".into(),
        lines: (2..2 + configs.len() as u64).collect(),
        ..LogMeta::default()
    };
    let params = kincal::params::select(robot, None, "test").unwrap();
    let out = identify(
        robot,
        &params,
        &Measurements::Points(pts),
        &meta,
        &IdentifyConfig::default(),
    )
    .unwrap();
    rms(&test
        .iter()
        .map(|q| (out.chain.fk(q).p - seen(q)).norm())
        .collect::<Vec<_>>())
}

struct Bench {
    robot: Robot,
    pool: Vec<Vec<f64>>,
    test: Vec<Vec<f64>>,
}

fn bench() -> Bench {
    let robot = library_robot("ur5.toml");
    let mut rng = simulate::rng(7, simulate::Stream::Configurations);
    let pool = simulate::random_configurations(&robot, 5000, &mut rng);
    let test = simulate::random_configurations(&robot, 500, &mut rng);
    Bench { robot, pool, test }
}

/// The planned configurations for `count` measurements (no validation rows).
fn planned(b: &Bench, criterion: Criterion, count: usize) -> (Vec<Vec<f64>>, f64) {
    let params = kincal::params::select(&b.robot, None, "test").unwrap();
    let mut cfg = Config::new(count, params);
    cfg.criterion = criterion;
    cfg.validation = 0;
    cfg.ladder = vec![];
    cfg.random_designs = 0;
    cfg.sigma = SIGMA;
    let p = plan::plan(&b.robot, &cfg).unwrap();
    (p.configs, p.report.predicted_rms.unwrap())
}

/// Mean held-out RMS over the truth robots and noise draws, for the planned configurations
/// (`Some`) or for fresh random ones of `count` per draw.
fn mean_rms(b: &Bench, configs: Option<&[Vec<f64>]>, count: usize, compliance: f64) -> f64 {
    let mut sum = 0.0;
    for r in 0..ROBOTS {
        let t = truth(&b.robot, 100 + r);
        for d in 0..DRAWS {
            let mut rng = simulate::rng(1000 * r + d, simulate::Stream::Noise);
            let random;
            let c = match configs {
                Some(c) => c,
                None => {
                    let mut cr = simulate::rng(1000 * r + d, simulate::Stream::Configurations);
                    random = simulate::random_configurations(&b.robot, count, &mut cr);
                    &random
                }
            };
            sum += held_out_rms(&b.robot, &t, c, &b.test, compliance, &mut rng);
        }
    }
    sum / (ROBOTS * DRAWS) as f64
}

#[test]
fn with_an_exact_model_planned_configurations_beat_random_ones() {
    let b = bench();
    let criterion = plan::DEFAULT_CRITERION;
    let (p15, _) = planned(&b, criterion, 15);
    let (p20, pred20) = planned(&b, criterion, 20);
    let (p50, _) = planned(&b, criterion, 50);
    let planned15 = mean_rms(&b, Some(&p15), 15, 0.0);
    let planned20 = mean_rms(&b, Some(&p20), 20, 0.0);
    let planned50 = mean_rms(&b, Some(&p50), 50, 0.0);
    let random20 = mean_rms(&b, None, 20, 0.0);
    let random22 = mean_rms(&b, None, 22, 0.0);
    let random50 = mean_rms(&b, None, 50, 0.0);
    println!(
        "exact model, {}: planned 15 {planned15:.5}, 20 {planned20:.5} (predicted {pred20:.5}), 50 {planned50:.5}; random 20 {random20:.5}, 22 {random22:.5}, 50 {random50:.5}; ratios 20: {:.3}, 50: {:.3}",
        criterion.name(),
        planned20 / random20,
        planned50 / random50
    );
    assert!(planned20 <= 0.78 * random20, "{planned20} vs {random20}");
    assert!(planned15 <= random22, "{planned15} vs {random22}");
    assert!(planned50 <= 0.92 * random50, "{planned50} vs {random50}");
}

#[test]
fn predicted_accuracy_is_within_ten_percent_of_the_simulated_one() {
    let b = bench();
    for (criterion, n) in [(plan::DEFAULT_CRITERION, 20), (Criterion::D, 30)] {
        let (configs, predicted) = planned(&b, criterion, n);
        // Root of the mean squared error over draws: what sigma^2 trace(W M^-1) predicts.
        let mut ms = 0.0;
        for r in 0..ROBOTS {
            let t = truth(&b.robot, 200 + r);
            for d in 0..DRAWS {
                let mut rng = simulate::rng(5000 + 1000 * r + d, simulate::Stream::Noise);
                ms += held_out_rms(&b.robot, &t, &configs, &b.test, 0.0, &mut rng).powi(2);
            }
        }
        let simulated = (ms / (ROBOTS * DRAWS) as f64).sqrt();
        println!(
            "{} {n}: predicted {predicted:.5} mm, simulated {simulated:.5} mm",
            criterion.name()
        );
        assert!(
            (predicted / simulated - 1.0).abs() <= 0.10,
            "{predicted} vs {simulated}"
        );
    }
}

#[test]
fn with_unmodelled_compliance_the_default_is_not_worse_than_random() {
    let b = bench();
    // Joints 2 and 3 deflect up to about 0.3 mrad (0.2 mm at the tool).
    let c = 2.5e-7;
    let dq = b
        .pool
        .iter()
        .take(500)
        .map(|q| {
            let d = deflected(&b.robot.chain(), q, c);
            (d[1] - q[1]).abs().max((d[2] - q[2]).abs())
        })
        .fold(0.0, f64::max);
    println!("compliance: largest deflection {dq:.2e} rad");
    for n in [30, 50] {
        let (p, _) = planned(&b, plan::DEFAULT_CRITERION, n);
        let planned_rms = mean_rms(&b, Some(&p), n, c);
        let random_rms = mean_rms(&b, None, n, c);
        println!(
            "compliance, {} {n}: planned {planned_rms:.5}, random {random_rms:.5}, ratio {:.3}",
            plan::DEFAULT_CRITERION.name(),
            planned_rms / random_rms
        );
        assert!(
            planned_rms <= 1.05 * random_rms,
            "{planned_rms} vs {random_rms}"
        );
    }
}

// ---- The command line ----

fn plan_args<'a>(robot: &'a str, out: &'a str, extra: &[&'a str]) -> Vec<&'a str> {
    let mut v = vec![
        "plan", "--robot", robot, "--pool", "300", "--seed", "3", "-o", out,
    ];
    v.extend_from_slice(extra);
    v
}

#[test]
fn plan_writes_train_and_validation_rows_the_same_bytes_for_a_seed() {
    let dir = tempfile::tempdir().unwrap();
    let robot = robot_arg("ur5.toml");
    let a = dir.path().join("a.csv").display().to_string();
    let b = dir.path().join("b.csv").display().to_string();
    let report = dir.path().join("plan.json").display().to_string();
    let extra = ["--count", "12", "--validation", "5", "--report", &report];
    let (code, _, err) = run_kincal(&plan_args(&robot, &a, &extra));
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("a lower bound"), "{err}");
    let (code, _, _) = run_kincal(&plan_args(
        &robot,
        &b,
        &["--count", "12", "--validation", "5"],
    ));
    assert_eq!(code, 0);
    let text = std::fs::read_to_string(&a).unwrap();
    assert_eq!(text, std::fs::read_to_string(&b).unwrap());
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines[0], "id,q1,q2,q3,q4,q5,q6,set");
    assert_eq!(lines.iter().filter(|l| l.ends_with(",train")).count(), 12);
    assert_eq!(
        lines.iter().filter(|l| l.ends_with(",validation")).count(),
        5
    );
    let r = read_json(&report);
    assert_eq!(r["count"], 12);
    assert_eq!(r["pool"], 300);
    let planned = r["predicted_rms"].as_f64().unwrap();
    let random = r["random_rms"].as_f64().unwrap();
    assert!(planned > 0.0 && planned < random, "{planned} {random}");
    assert!(r["condition_number"].as_f64().unwrap() >= 1.0);
    let ladder = r["ladder"].as_array().unwrap();
    assert!(ladder.iter().any(|l| l["count"] == 12));
    // Within the joint limits of the robot file (+-360 deg).
    for l in &lines[1..] {
        for v in l.split(',').skip(1).take(6) {
            assert!(v.parse::<f64>().unwrap().abs() <= 360.0);
        }
    }
    for criterion in ["d", "hybrid"] {
        let c = dir
            .path()
            .join(format!("{criterion}.csv"))
            .display()
            .to_string();
        let (code, _, err) = run_kincal(&plan_args(
            &robot,
            &c,
            &[
                "--count",
                "12",
                "--criterion",
                criterion,
                "--measure",
                "poses",
            ],
        ));
        assert_eq!(code, 0, "{criterion}: {err}");
    }
}

#[test]
fn a_pool_the_constraints_leave_too_small_names_the_constraint_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let robot = robot_arg("ur5.toml");
    let out = dir.path().join("p.csv");
    let o = out.display().to_string();
    let (code, _, err) = run_kincal(&plan_args(
        &robot,
        &o,
        &["--count", "12", "--sphere", "0,0,0,100", "--floor", "-2000"],
    ));
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("the constraint that rejected most is --sphere"),
        "{err}"
    );
    assert!(err.contains("--sphere rejected"), "{err}");
    assert!(!out.exists());
    // Too few configurations for the parameters.
    let (code, _, err) = run_kincal(&plan_args(&robot, &o, &["--count", "3"]));
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("plan at least"), "{err}");
    // A bad --limits list.
    let (code, _, err) = run_kincal(&plan_args(
        &robot,
        &o,
        &["--count", "12", "--limits", "1,2"],
    ));
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--limits"), "{err}");
    // A tracker that cannot see any reflector.
    let (code, _, err) = run_kincal(&plan_args(
        &robot,
        &o,
        &["--count", "12", "--tracker", "0,0,5000", "--range", "100"],
    ));
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("is --range"), "{err}");
    assert!(!out.exists());
}

#[test]
fn simulate_measures_the_plan_and_identify_holds_out_its_validation_rows() {
    let dir = tempfile::tempdir().unwrap();
    let robot = robot_arg("ur5.toml");
    let plan_csv = dir.path().join("p.csv").display().to_string();
    let (code, _, err) = run_kincal(&plan_args(
        &robot,
        &plan_csv,
        &["--count", "30", "--validation", "8"],
    ));
    assert_eq!(code, 0, "{err}");
    let log = dir.path().join("log.csv").display().to_string();
    let (code, _, err) = run_kincal(&[
        "simulate",
        "--robot",
        &robot,
        "--measure",
        "points",
        "--configurations",
        &plan_csv,
        "--error-scale",
        "0.3,0.03",
        "--noise",
        "0.01",
        "-o",
        &log,
    ]);
    assert_eq!(code, 0, "{err}");
    let p = std::fs::read_to_string(&plan_csv).unwrap();
    let l = std::fs::read_to_string(&log).unwrap();
    assert_eq!(l.lines().next().unwrap(), "id,q1,q2,q3,q4,q5,q6,x,y,z,set");
    for (pl, ll) in p.lines().skip(1).zip(l.lines().skip(1)) {
        let pf: Vec<&str> = pl.split(',').collect();
        let lf: Vec<&str> = ll.split(',').collect();
        assert_eq!(pf[..7], lf[..7], "same id and joints");
        let want = if pf[7] == "validation" {
            "test"
        } else {
            "train"
        };
        assert_eq!(lf[10], want);
    }
    assert_eq!(l.lines().count(), p.lines().count());
    let report = dir.path().join("r.json").display().to_string();
    let cal = dir.path().join("c.toml").display().to_string();
    let (code, _, err) = run_kincal(&[
        "identify", "--robot", &robot, "-o", &cal, "--report", &report, &log,
    ]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(read_json(&report)["test"]["count"], 8);
    // --configurations is for points and poses, and replaces --count.
    let (code, _, _) = run_kincal(&[
        "simulate",
        "--robot",
        &robot,
        "--measure",
        "points",
        "--configurations",
        &plan_csv,
        "--count",
        "5",
    ]);
    assert_eq!(code, 2);
}

#[test]
fn augment_tops_up_configurations_already_measured() {
    let dir = tempfile::tempdir().unwrap();
    let robot = robot_arg("ur5.toml");
    let measured = dir.path().join("m.csv");
    std::fs::write(
        &measured,
        "q1,q2,q3,q4,q5,q6\n\
         10,-80,70,-30,60,10\n20,-100,90,-60,-70,40\n-40,-60,110,20,80,-90\n\
         90,-120,40,-100,30,120\n-120,-30,-80,50,-50,-20\n150,-150,130,70,100,60\n\
         -70,-90,-40,-140,-110,170\n60,-20,20,110,40,-150\n",
    )
    .unwrap();
    let m = measured.display().to_string();
    let (a, b) = (dir.path().join("a.csv"), dir.path().join("b.csv"));
    let (ra, rb) = (dir.path().join("a.json"), dir.path().join("b.json"));
    let (code, _, err) = run_kincal(&plan_args(
        &robot,
        &a.display().to_string(),
        &[
            "--count",
            "10",
            "--validation",
            "0",
            "--report",
            &ra.display().to_string(),
        ],
    ));
    assert_eq!(code, 0, "{err}");
    let (code, _, err) = run_kincal(&plan_args(
        &robot,
        &b.display().to_string(),
        &[
            "--count",
            "10",
            "--validation",
            "0",
            "--augment",
            &m,
            "--report",
            &rb.display().to_string(),
        ],
    ));
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("topping up 8 measured"), "{err}");
    let rows = std::fs::read_to_string(&b).unwrap().lines().count() - 1;
    assert_eq!(rows, 10, "only the new configurations are written");
    let alone = read_json(&ra)["predicted_rms"].as_f64().unwrap();
    let topped = read_json(&rb)["predicted_rms"].as_f64().unwrap();
    assert!(topped < alone, "{topped} vs {alone}");
    // A configuration outside the joint limits is refused with its line and column.
    std::fs::write(&measured, "q1,q2,q3,q4,q5,q6\n0,0,0,0,0,0\n0,400,0,0,0,0\n").unwrap();
    let (code, _, err) = run_kincal(&plan_args(
        &robot,
        &a.display().to_string(),
        &["--count", "10", "--augment", &m],
    ));
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("m.csv:3 (column 'q2')"), "{err}");
}

/// The table of docs/plan.md: every criterion against random configurations, exact model and
/// unmodelled compliance. Minutes at the test profile's optimisation; run it with
/// `cargo test --release --test plan -- --ignored --nocapture`.
#[test]
#[ignore]
fn table_of_criteria_for_docs() {
    let b = bench();
    let c = 2.5e-7;
    println!("| truth | N | random | d | i | hybrid |");
    println!("|---|---|---|---|---|---|");
    for (label, compliance) in [("exact", 0.0), ("compliance", c)] {
        for n in [15, 20, 30, 50] {
            let random = mean_rms(&b, None, n, compliance);
            let cells: Vec<String> = [Criterion::D, Criterion::I, Criterion::Hybrid]
                .iter()
                .map(|&k| {
                    let (p, _) = planned(&b, k, n);
                    let v = mean_rms(&b, Some(&p), n, compliance);
                    format!("{:.1} ({:.2})", 1000.0 * v, v / random)
                })
                .collect();
            println!(
                "| {label} | {n} | {:.1} | {} |",
                1000.0 * random,
                cells.join(" | ")
            );
        }
    }
}

#[test]
fn a_task_region_is_what_the_prediction_is_over() {
    let dir = tempfile::tempdir().unwrap();
    let robot = robot_arg("ur5.toml");
    let out = dir.path().join("p.csv").display().to_string();
    let (pool_json, region_json) = (dir.path().join("a.json"), dir.path().join("b.json"));
    for (json, extra) in [
        (&pool_json, vec![]),
        (&region_json, vec!["--region", "cube:-400,-200,300,200"]),
    ] {
        let j = json.display().to_string();
        let mut args = vec!["--count", "15", "--validation", "0", "--report", &j];
        args.extend(extra);
        let (code, _, err) = run_kincal(&plan_args(&robot, &out, &args));
        assert_eq!(code, 0, "{err}");
    }
    let a = read_json(&pool_json);
    let b = read_json(&region_json);
    assert!(b["prediction_basis"].as_str().unwrap().contains("--region"));
    assert_ne!(a["predicted_rms"], b["predicted_rms"]);
}
