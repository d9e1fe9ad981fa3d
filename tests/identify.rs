//! `kincal identify`: recovery of simulated errors (library pipeline) and the real binary on logs.

mod common;

use assert_cmd::Command;
use common::{
    data_path, kincal, library_robot, load_robot, read_json, robot_path, stderr_text, stdout_text,
};
use kincal::identify::run::{self, BaseMode, Config};
use kincal::measure::logs::{LogMeta, Split};
use kincal::measure::Measurements;
use kincal::measure::{Points, Poses};
use kincal::params;
use kincal::robot::Robot;
use kincal::solve::lm::Damping;
use kincal::solve::solver::SolverKind;
use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// A tracker frame far from the robot, in file units (mm, deg).
const TRACKER: [f64; 6] = [2800.0, -450.0, 320.0, 1.5, -2.0, 147.0];

/// Errors (file units) on parameters of `names` that exist in `robot`: lengths 0.1-0.6 mm,
/// angles 0.01-0.06 deg, deterministic.
fn errors_for(robot: &Robot, names: &[String]) -> Vec<(String, f64)> {
    let (_, all) = robot.compile();
    names
        .iter()
        .enumerate()
        .filter(|(_, n)| !n.starts_with("base."))
        .map(|(i, n)| {
            let p = all.iter().find(|p| &p.name == n).unwrap();
            let s = [0.3, -0.5, 0.2, -0.1, 0.6, -0.4][i % 6];
            let e = match p.quantity {
                kincal::units::Quantity::Length => s,
                kincal::units::Quantity::Angle => s / 10.0,
            };
            (n.clone(), e)
        })
        .collect()
}

/// The true robot: errors applied and the base moved to the tracker frame.
fn truth(robot: &Robot, errors: &[(String, f64)], base: Option<[f64; 6]>) -> Robot {
    let mut t = robot
        .with_errors(errors.iter().map(|(n, e)| (n.as_str(), *e)))
        .unwrap();
    if let Some(b) = base {
        t.base = b;
    }
    t
}

fn configurations(robot: &Robot, n: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    kincal::simulate::random_configurations(robot, n, &mut rng)
}

fn points(truth: &Robot, qs: &[Vec<f64>], noise: f64, seed: u64) -> Points {
    let chain = truth.chain();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let nd = Normal::new(0.0, 1.0).unwrap();
    let mut p = Points::new(truth.dof());
    for q in qs {
        let mut x = chain.fk(q).p;
        if noise > 0.0 {
            x += Vector3::new(
                nd.sample(&mut rng),
                nd.sample(&mut rng),
                nd.sample(&mut rng),
            ) * noise;
        }
        p.push(q, x);
    }
    p
}

fn poses(truth: &Robot, qs: &[Vec<f64>]) -> Poses {
    let chain = truth.chain();
    let mut p = Poses::new(truth.dof());
    for q in qs {
        let f = chain.fk(q);
        p.push(q, f.p, f.r);
    }
    p
}

fn meta(n: usize) -> LogMeta {
    LogMeta {
        source: "sim.csv".into(),
        lines: (2..n as u64 + 2).collect(),
        ..Default::default()
    }
}

/// Worst distance between the calibrated and the true tool points on fresh configurations.
fn held_out_error(calibrated: &Robot, truth: &Robot, seed: u64) -> f64 {
    let (c, t) = (calibrated.chain(), truth.chain());
    configurations(truth, 200, seed)
        .iter()
        .map(|q| (c.fk(q).p - t.fk(q).p).norm())
        .fold(0.0, f64::max)
}

fn check_recovery(file: &str, measure_poses: bool) {
    let nominal = library_robot(file);
    let set = params::select(&nominal, None, "test").unwrap();
    let cfg = Config::default();
    let qs = configurations(&nominal, 60, 1);
    let simulate = |truth: &Robot| {
        if measure_poses {
            Measurements::Poses(poses(truth, &qs))
        } else {
            Measurements::Points(points(truth, &qs, 0.0, 0))
        }
    };
    // Which parameters these configurations identify: a run on error-free data.
    let probe = run::identify(
        &nominal,
        &set,
        &simulate(&truth(&nominal, &[], Some(TRACKER))),
        &meta(qs.len()),
        &cfg,
    )
    .unwrap();
    // Error-free data: LM stops within a few iterations at the rounding floor of the residuals
    // (not after dozens of steps that fit rounding errors), and the report says so.
    assert!(probe.converged(), "{file}: {}", probe.summary);
    assert!(
        probe.report.iterations <= 6,
        "{file}: {} iterations on error-free data\n{}",
        probe.report.iterations,
        probe.summary
    );
    assert!(
        matches!(
            probe.report.convergence.stop,
            kincal::solve::solver::Stop::Rounding | kincal::solve::solver::Stop::ZeroResidual
        ),
        "{file}: {:?}",
        probe.report.convergence.stop
    );
    let held: Vec<String> = probe
        .report
        .unidentifiable
        .iter()
        .map(|u| u.name.clone())
        .collect();
    let free: Vec<String> = set
        .names()
        .into_iter()
        .filter(|n| !held.contains(n))
        .collect();
    // Errors on every identifiable parameter.
    let errors = errors_for(&nominal, &free);
    let truth = truth(&nominal, &errors, Some(TRACKER));
    let out = run::identify(&nominal, &set, &simulate(&truth), &meta(qs.len()), &cfg).unwrap();
    assert!(out.converged(), "{}", out.summary);
    let worst = held_out_error(&out.calibrated, &truth, 99);
    assert!(
        worst < 1e-6,
        "{file}: held-out error {worst} mm\n{}",
        out.summary
    );
    // Every parameter the analysis kept and on which an error was induced is recovered.
    let unident: Vec<&str> = out
        .report
        .unidentifiable
        .iter()
        .map(|u| u.name.as_str())
        .collect();
    for (name, _) in &errors {
        if unident.contains(&name.as_str()) {
            continue;
        }
        let got = out.calibrated.get_param(name).unwrap();
        let want = truth.get_param(name).unwrap();
        assert!(
            (got - want).abs() < 1e-6,
            "{file} {name}: {got} vs {want}\n{}",
            out.summary
        );
    }
    for k in 0..6 {
        let name = [
            "base.x", "base.y", "base.z", "base.rx", "base.ry", "base.rz",
        ][k];
        if unident.contains(&name) {
            continue;
        }
        let got = out.calibrated.get_param(name).unwrap();
        assert!(
            (got - TRACKER[k]).abs() < 1e-6,
            "{file} {name}: {got}\n{}",
            out.summary
        );
    }
}

#[test]
fn recovers_ur5_from_points() {
    check_recovery("ur5.toml", false);
}

#[test]
fn recovers_irb2000_from_points() {
    check_recovery("irb2000.toml", false);
}

#[test]
fn recovers_puma560_from_points() {
    check_recovery("puma560.toml", false);
}

#[test]
fn recovers_ur5_from_poses() {
    check_recovery("ur5.toml", true);
}

#[test]
fn recovers_irb2000_from_poses() {
    check_recovery("irb2000.toml", true);
}

#[test]
fn recovers_puma560_from_poses() {
    check_recovery("puma560.toml", true);
}

/// With 10 um noise per axis and 146 training points, the calibrated model's RMS on held-out
/// measurements is within 10% of the true model's RMS on the same measurements.
fn check_noise(file: &str) {
    let nominal = library_robot(file);
    let set = params::select(&nominal, None, "test").unwrap();
    let errors = errors_for(&nominal, &set.names());
    let truth = truth(&nominal, &errors, Some(TRACKER));
    let qs = configurations(&nominal, 146 + 400, 3);
    let all = points(&truth, &qs, 0.01, 4);
    let mut m = meta(qs.len());
    m.sets = Some(
        (0..qs.len())
            .map(|i| if i < 146 { Split::Train } else { Split::Test })
            .collect(),
    );
    let data = Measurements::Points(all.clone());
    let out = run::identify(&nominal, &set, &data, &m, &Config::default()).unwrap();
    assert!(out.converged());
    let test = Measurements::Points(all.subset(&(146..qs.len()).collect::<Vec<_>>()));
    let floor = run::rms_errors(&truth.chain(), &test).0;
    let got = run::rms_errors(&out.chain, &test).0;
    assert!(
        got < 1.1 * floor,
        "{file}: held-out RMS {got} mm, noise floor {floor} mm\n{}",
        out.summary
    );
    let t = out.report.test.as_ref().unwrap();
    assert_eq!(t.count, 400);
    assert!((t.rms_after - got).abs() < 1e-12);
}

#[test]
fn noisy_ur5_reaches_the_noise_floor() {
    check_noise("ur5.toml");
}

#[test]
fn noisy_irb2000_reaches_the_noise_floor() {
    check_noise("irb2000.toml");
}

#[test]
fn noisy_puma560_reaches_the_noise_floor() {
    check_noise("puma560.toml");
}

/// Motta's control-unit model identification: the controller's reported TCP is in the robot's
/// base frame, so the base is fixed and the joint and tool errors are found exactly.
#[test]
fn fixed_base_identifies_the_controller_model() {
    let nominal = library_robot("irb2000.toml");
    let set = params::select(&nominal, None, "test").unwrap();
    let free: Vec<String> = set
        .names()
        .into_iter()
        .filter(|n| !n.starts_with("base."))
        .collect();
    let errors = errors_for(&nominal, &free);
    let truth = truth(&nominal, &errors, None);
    let qs = configurations(&nominal, 50, 8);
    let data = Measurements::Points(points(&truth, &qs, 0.0, 0));
    let cfg = Config {
        base: BaseMode::Fixed,
        ..Config::default()
    };
    let out = run::identify(&nominal, &set, &data, &meta(qs.len()), &cfg).unwrap();
    assert!(out.converged());
    assert!(out
        .report
        .parameters
        .iter()
        .all(|p| !p.name.starts_with("base.")));
    assert!(out
        .report
        .warnings
        .iter()
        .any(|w| w.contains("--base fixed")));
    let held: Vec<&str> = out
        .report
        .unidentifiable
        .iter()
        .map(|u| u.name.as_str())
        .collect();
    assert!(held.is_empty(), "{held:?}");
    for (name, _) in &errors {
        let (got, want) = (
            out.calibrated.get_param(name).unwrap(),
            truth.get_param(name).unwrap(),
        );
        assert!((got - want).abs() < 1e-6, "{name}: {got} vs {want}");
    }
    assert_eq!(out.calibrated.base, nominal.base);
}

/// Zhong and Lewis eq. 4 (one linearised step) gets close, not exact; eq. 17's ridge shrinks the
/// step; Levenberg-Marquardt with either damping law is exact.
#[test]
fn linear_ridge_and_both_damping_laws() {
    let nominal = library_robot("ur5.toml");
    let set = params::select(
        &nominal,
        Some(&[
            "d4".into(),
            "d5".into(),
            "a2".into(),
            "a3".into(),
            "tool.z".into(),
        ]),
        "test",
    )
    .unwrap();
    let errors: Vec<(String, f64)> =
        vec![("a2".into(), 0.4), ("a3".into(), -0.3), ("d4".into(), 0.2)];
    let truth = truth(&nominal, &errors, None);
    let qs = configurations(&nominal, 40, 9);
    let data = Measurements::Points(points(&truth, &qs, 0.0, 0));
    let run_with =
        |cfg: Config| run::identify(&nominal, &set, &data, &meta(qs.len()), &cfg).unwrap();
    let fixed = Config {
        base: BaseMode::Fixed,
        ..Config::default()
    };
    let mut lin = fixed.clone();
    lin.solver = SolverKind::Linear;
    let one = run_with(lin.clone());
    assert!(one.converged() && one.report.iterations == 1);
    // The model is linear in these lengths except through nothing: one step is exact here.
    assert!(one.report.fit.rms_after < 1e-9, "{}", one.summary);
    let mut ridge = lin.clone();
    ridge.options.linear.ridge = Some(1.0);
    let shrunk = run_with(ridge);
    let step = |o: &run::Outcome| {
        o.report
            .parameters
            .iter()
            .map(|p| p.error.powi(2))
            .sum::<f64>()
    };
    assert!(step(&shrunk) < step(&one));
    assert!(shrunk.report.fit.rms_after > one.report.fit.rms_after);
    for damping in [Damping::Marquardt, Damping::Motta { lambda: 5.0 }] {
        let mut c = fixed.clone();
        c.options.lm.damping = damping;
        let o = run_with(c);
        assert!(
            o.converged() && o.report.fit.rms_after < 1e-9,
            "{damping:?}"
        );
        assert!(held_out_error(&o.calibrated, &truth, 10) < 1e-6);
    }
}

/// Angles too: with errors on twists and offsets a single linear step is not exact, LM is.
#[test]
fn linear_step_is_approximate_on_angles() {
    let nominal = library_robot("puma560.toml");
    let set = params::select(&nominal, None, "test").unwrap();
    let errors: Vec<(String, f64)> = vec![
        ("alpha2".into(), 0.3),
        ("theta3".into(), -0.4),
        ("a2".into(), 1.0),
    ];
    let truth = truth(&nominal, &errors, None);
    let qs = configurations(&nominal, 60, 12);
    let data = Measurements::Points(points(&truth, &qs, 0.0, 0));
    let mut cfg = Config {
        base: BaseMode::Fixed,
        ..Config::default()
    };
    let lm = run::identify(&nominal, &set, &data, &meta(qs.len()), &cfg).unwrap();
    cfg.solver = SolverKind::Linear;
    let lin = run::identify(&nominal, &set, &data, &meta(qs.len()), &cfg).unwrap();
    assert!(lm.report.fit.rms_after < 1e-9);
    assert!(lin.report.fit.rms_after < 0.05 * lin.report.fit.rms_before);
    assert!(lin.report.fit.rms_after > 1e-9);
}

// ---------------------------------------------------------------------------------------------
// The binary.

/// `kincal identify --robot robots/ur5.toml`, ready for more arguments.
fn identify_ur5() -> Command {
    let mut c = kincal();
    c.arg("identify").arg("--robot").arg(robot_path("ur5.toml"));
    c
}

#[test]
fn cli_identifies_a_point_log_and_writes_a_robot_that_reads_back() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("cal.toml");
    let rep = dir.path().join("report.json");
    let a = identify_ur5()
        .arg("-o")
        .arg(&out)
        .arg("--report")
        .arg(&rep)
        .arg(data_path("ur5_points.csv"))
        .assert()
        .success();
    let stderr = stderr_text(&a);
    assert!(
        stderr.contains("train") && stderr.contains("test"),
        "{stderr}"
    );
    let report = read_json(&rep);
    for key in [
        "robot",
        "units",
        "measure",
        "solver",
        "converged",
        "iterations",
        "parameters",
        "unidentifiable",
        "fit",
    ] {
        assert!(report.get(key).is_some(), "missing {key}");
    }
    assert_eq!(report["measure"], "points");
    assert_eq!(report["solver"], "lm");
    assert_eq!(report["converged"], true);
    assert_eq!(report["fit"]["count"], 60);
    assert_eq!(report["test"]["count"], 20);
    // 10 um noise per axis: the fit and the held-out error sit at the 3D noise floor (17 um).
    let after = report["fit"]["rms_after"].as_f64().unwrap();
    let test_after = report["test"]["rms_after"].as_f64().unwrap();
    assert!(after < 0.03 && test_after < 0.03, "{after} {test_after}");
    assert!(report["fit"]["rms_before"].as_f64().unwrap() > 0.5);
    let p0 = &report["parameters"][0];
    for key in ["name", "nominal", "error", "std"] {
        assert!(p0.get(key).is_some(), "parameter lacks {key}");
    }
    // The calibrated file reads back, and its tool points match the true robot's.
    let cal = load_robot(&out);
    let truth = load_robot(data_path("ur5_truth.toml"));
    let worst = held_out_error(&cal, &truth, 5);
    assert!(worst < 0.1, "calibrated vs truth: {worst} mm");
    // Same inputs, same bytes.
    let again = dir.path().join("again.toml");
    identify_ur5()
        .arg("-o")
        .arg(&again)
        .arg(data_path("ur5_points.csv"))
        .assert()
        .success();
    assert_eq!(std::fs::read(&out).unwrap(), std::fs::read(&again).unwrap());
}

#[test]
fn cli_identifies_a_pose_log_exactly_and_writes_to_stdout() {
    let a = identify_ur5()
        .arg(data_path("ur5_poses.csv"))
        .assert()
        .success();
    let text = stdout_text(&a);
    let cal = Robot::from_toml_str(&text, "stdout").unwrap();
    let truth = load_robot(data_path("ur5_truth.toml"));
    // The log's numbers are printed to ~1e-13 relative: the fit is exact to that.
    let worst = held_out_error(&cal, &truth, 6);
    assert!(worst < 1e-6, "{worst}");
    let (c, t) = (cal.chain(), truth.chain());
    let q = [0.3, -1.0, 0.7, 0.2, 1.1, -0.4];
    let dr = kincal::kinematics::rotation_vector(&(c.fk(&q).r * t.fk(&q).r.transpose()));
    assert!(dr.norm() < 1e-9);
}

#[test]
fn cli_rejects_bad_logs_with_file_line_and_advice() {
    let cases = [
        (
            "ur5_points_in_m.csv",
            vec!["ur5_points_in_m.csv", "in m while the robot file says mm"],
        ),
        (
            "ur5_points_outlier.csv",
            vec!["ur5_points_outlier.csv:9", "units"],
        ),
        (
            "ur5_points_few.csv",
            vec!["ur5_points_few.csv", "15 equations for 27"],
        ),
        (
            "ur5_points_same.csv",
            vec!["ur5_points_same.csv", "nearly the same"],
        ),
    ];
    for (file, needles) in cases {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("cal.toml");
        let a = identify_ur5()
            .arg("-o")
            .arg(&out)
            .arg(data_path(file))
            .assert()
            .code(2);
        let err = stderr_text(&a);
        for n in needles {
            assert!(err.contains(n), "{file}: {err}");
        }
        assert!(!out.exists(), "{file}: partial output");
    }
    // Joint count mismatch and non-finite numbers.
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.csv");
    std::fs::write(&bad, "q1,q2,q3,q4,q5,x,y,z\n0,0,0,0,0,1,2,3\n").unwrap();
    let a = identify_ur5().arg(&bad).assert().code(2);
    let err = stderr_text(&a);
    assert!(err.contains("bad.csv") && err.contains("q6"), "{err}");
    std::fs::write(&bad, "q1,q2,q3,q4,q5,q6,x,y,z\n0,0,0,0,0,0,1,inf,3\n").unwrap();
    let a = identify_ur5().arg(&bad).assert().code(2);
    let err = stderr_text(&a);
    assert!(err.contains("bad.csv:2") && err.contains("finite"), "{err}");
}

#[test]
fn cli_non_convergence_says_so_exits_1_and_writes_no_robot() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("cal.toml");
    let rep = dir.path().join("r.json");
    let a = identify_ur5()
        .arg("--max-iterations")
        .arg("1")
        .arg("--report")
        .arg(&rep)
        .arg("-o")
        .arg(&out)
        .arg(data_path("ur5_points.csv"))
        .assert()
        .code(1);
    let err = stderr_text(&a);
    assert!(err.contains("did not converge"), "{err}");
    assert!(!out.exists());
    let report = read_json(&rep);
    assert_eq!(report["converged"], false);
    assert_eq!(report["convergence"]["stop"], "max_iterations");
}

/// Khanesar et al.'s six parameters (d1, a2, a3, d4, d5, d6): with the measurement frame
/// identified d1 moves with base.z and is held; registered once and held (their procedure) all
/// six are identified; either way the report says how much less the set explains than the full
/// set on the same measurements.
#[test]
fn cli_khanesar_six_parameters_against_the_full_set() {
    for (base, expect) in [
        ("identify", vec!["a2", "a3", "d4", "d5", "d6"]),
        ("register", vec!["d1", "a2", "a3", "d4", "d5", "d6"]),
    ] {
        let a = identify_ur5()
            .arg("--params")
            .arg("d1,a2,a3,d4,d5,d6")
            .arg("--base")
            .arg(base)
            .arg("--report")
            .arg("-")
            .arg("-o")
            .arg(tempfile::tempdir().unwrap().path().join("c.toml"))
            .arg(data_path("ur5_points.csv"))
            .assert()
            .success();
        let report: serde_json::Value = serde_json::from_slice(&a.get_output().stdout).unwrap();
        let names: Vec<&str> = report["parameters"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| p["name"].as_str().unwrap())
            .filter(|n| !n.starts_with("base."))
            .collect();
        assert_eq!(names, expect, "--base {base}");
        if base == "identify" {
            assert_eq!(report["unidentifiable"][0]["name"], "d1");
            assert_eq!(report["unidentifiable"][0]["why"], "moves with base.z");
        }
        let c = &report["comparison"];
        let (part, full) = (
            c["explained"].as_f64().unwrap(),
            c["full_explained"].as_f64().unwrap(),
        );
        assert!(part < full && full > 0.95, "{part} {full}");
        assert!(
            c["full_rms_after"].as_f64().unwrap() < report["fit"]["rms_after"].as_f64().unwrap()
        );
        let stderr = stderr_text(&a);
        assert!(stderr.contains("the full set"), "{stderr}");
    }
}

/// The residual Jacobians the solvers use against central differences, at the start (non-zero
/// residuals) for points and at the answer for poses (the orientation residual's derivative is
/// exact where the residual vanishes).
#[test]
fn problem_jacobians_match_central_differences() {
    use kincal::solve::Problem;
    let nominal = library_robot("irb2000.toml");
    let set = params::select(&nominal, Some(&["default".to_string()]), "t").unwrap();
    let errors = errors_for(&nominal, &set.names());
    let truth = truth(&nominal, &errors, Some(TRACKER));
    let qs = configurations(&nominal, 5, 21);
    let chain = nominal.chain();
    let pts = points(&truth, &qs, 0.0, 0);
    let pose_data = poses(&nominal, &qs);
    let pp = kincal::measure::PointProblem {
        chain: &chain,
        params: set.elements(),
        data: &pts,
    };
    let pq = kincal::measure::PoseProblem {
        chain: &chain,
        params: set.elements(),
        data: &pose_data,
        weight: 700.0,
    };
    for prob in [&pp as &dyn Problem, &pq as &dyn Problem] {
        let n = prob.dim();
        let x = vec![0.0; n];
        let (jac, _) = kincal::solve::stacked(prob, &x, None);
        for k in 0..n {
            let h = 1e-6;
            let mut xp = x.clone();
            let mut xm = x.clone();
            xp[k] += h;
            xm[k] -= h;
            let (_, rp) = kincal::solve::stacked(prob, &xp, None);
            let (_, rm) = kincal::solve::stacked(prob, &xm, None);
            let fd = (rp - rm) / (2.0 * h);
            let err = (fd - jac.column(k)).amax();
            assert!(
                err < 1e-5 * (1.0 + jac.column(k).amax()),
                "{}: {err}",
                set.names()[k]
            );
        }
    }
}

/// The UR5's [identify] set without a5 and alpha5, which move with theta5 and d5 for points on the
/// flange axis: every parameter identifiable from points, so every induced error comes back.
const SIX_DOF_SET: &str = "base.*,a1,alpha1,theta2,a2,alpha2,beta2,theta3,a3,alpha3,beta3,theta4,d4,a4,alpha4,theta5,d5,tool.x,tool.y,tool.z";

/// `kincal simulate` writes a log `identify` reads; the identified errors match the truth file.
#[test]
fn cli_recovers_what_simulate_induced() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("sim.csv");
    let truth_json = dir.path().join("truth.json");
    let rep = dir.path().join("rep.json");
    kincal()
        .args([
            "simulate",
            "--measure",
            "points",
            "--error-scale",
            "0.5,0.05",
            "--count",
            "80",
            "--seed",
            "4",
        ])
        .args([
            "--base",
            "2800,-450,320,1.5,-2,147",
            "--params",
            SIX_DOF_SET,
        ])
        .arg("--robot")
        .arg(robot_path("ur5.toml"))
        .arg("--truth")
        .arg(&truth_json)
        .arg("-o")
        .arg(&log)
        .assert()
        .success();
    identify_ur5()
        .arg("--params")
        .arg(SIX_DOF_SET)
        .arg("--report")
        .arg(&rep)
        .arg("-o")
        .arg(dir.path().join("cal.toml"))
        .arg(&log)
        .assert()
        .success();
    let truth = read_json(&truth_json);
    let report = read_json(&rep);
    let held: Vec<&str> = report["unidentifiable"]
        .as_array()
        .unwrap()
        .iter()
        .map(|u| u["name"].as_str().unwrap())
        .collect();
    let mut checked = 0;
    for t in truth["parameters"].as_array().unwrap() {
        let name = t["name"].as_str().unwrap();
        if held.contains(&name) {
            continue;
        }
        let got = report["parameters"]
            .as_array()
            .unwrap()
            .iter()
            .find(|p| p["name"] == name);
        let got = got.unwrap_or_else(|| panic!("{name} not identified"))["error"]
            .as_f64()
            .unwrap();
        // The log's numbers carry 12 significant digits.
        assert!(
            (got - t["error"].as_f64().unwrap()).abs() < 1e-5,
            "{name}: {got} vs {}",
            t["error"]
        );
        checked += 1;
    }
    assert!(checked > 15, "{checked}");
}

/// The same robot written in m and rad: the identified model is the same (column scaling makes
/// damping and convergence independent of units), and the report is in the file's units.
#[test]
fn results_do_not_depend_on_units() {
    use kincal::units::{AngleUnit, LengthUnit, Quantity};
    let mm = library_robot("irb2000.toml");
    let mut m = mm.clone();
    m.units.length = LengthUnit::M;
    m.units.angle = AngleUnit::Rad;
    let (_, params) = mm.compile();
    for p in &params {
        let v = mm.get_param(&p.name).unwrap();
        let conv = match p.quantity {
            Quantity::Length => v / 1000.0,
            Quantity::Angle => v.to_radians(),
        };
        m.set_param(&p.name, conv).unwrap();
    }
    for j in m.joints.iter_mut() {
        j.limits = j.limits.map(|l| [l[0].to_radians(), l[1].to_radians()]);
    }
    let cm = mm.chain();
    let cmeters = m.chain();
    for (a, b) in cm.elements.iter().zip(&cmeters.elements) {
        assert!((a.value - b.value).abs() < 1e-9);
    }
    let set = params::select(&mm, None, "t").unwrap();
    let set_m = params::select(&m, None, "t").unwrap();
    let errors = errors_for(&mm, &set.names());
    let truth = truth(&mm, &errors, Some(TRACKER));
    let qs = configurations(&mm, 80, 31);
    let data = Measurements::Points(points(&truth, &qs, 0.02, 2));
    let a = run::identify(&mm, &set, &data, &meta(qs.len()), &Config::default()).unwrap();
    let b = run::identify(&m, &set_m, &data, &meta(qs.len()), &Config::default()).unwrap();
    assert_eq!(a.report.iterations, b.report.iterations);
    for (x, y) in a.chain.elements.iter().zip(&b.chain.elements) {
        assert!(
            (x.value - y.value).abs() < 1e-9,
            "{} vs {}",
            x.value,
            y.value
        );
    }
    assert!((a.report.fit.rms_after - 1000.0 * b.report.fit.rms_after).abs() < 1e-9);
    for (p, q) in a.report.parameters.iter().zip(&b.report.parameters) {
        let quantity = params.iter().find(|x| x.name == p.name).unwrap().quantity;
        let k = match quantity {
            Quantity::Angle => q.std.to_degrees(),
            Quantity::Length => q.std * 1000.0,
        };
        assert!(
            (p.std - k).abs() < 1e-6 * p.std.abs().max(1e-9),
            "{}: {} vs {k}",
            p.name,
            p.std
        );
    }
}

#[test]
fn cli_random_split_is_seeded_and_linear_ridge_runs() {
    let run = |args: &[&str]| {
        let a = identify_ur5()
            .args(args)
            .arg("--report")
            .arg("-")
            .arg("-o")
            .arg(tempfile::tempdir().unwrap().path().join("c.toml"))
            .arg(data_path("ur5_poses.csv"))
            .assert()
            .success();
        a.get_output().stdout.clone()
    };
    let a = run(&["--train", "0.7", "--seed", "3"]);
    let b = run(&["--train", "0.7", "--seed", "3"]);
    let c = run(&["--train", "0.7", "--seed", "4"]);
    assert_eq!(a, b);
    assert_ne!(a, c);
    let r: serde_json::Value = serde_json::from_slice(&a).unwrap();
    assert_eq!(r["fit"]["count"], 28);
    assert_eq!(r["test"]["count"], 12);
    assert_eq!(r["measure"], "poses");
    assert!(r["test"]["rms_after"].as_f64().unwrap() < 1e-6);
    let l: serde_json::Value =
        serde_json::from_slice(&run(&["--solver", "linear", "--ridge", "1e-9"])).unwrap();
    assert_eq!(l["solver"], "linear");
    assert_eq!(l["iterations"], 1);
    assert_eq!(l["convergence"]["ridge"], 1e-9);
    assert!(l["fit"]["rms_after"].as_f64().unwrap() < 0.01);
    // --ridge belongs to the linear solver.
    identify_ur5()
        .args(["--ridge", "0.1"])
        .arg(data_path("ur5_poses.csv"))
        .assert()
        .code(2)
        .stderr(predicates::str::contains("--solver linear"));
}
