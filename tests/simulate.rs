//! `kincal simulate` on the real binary: logs that are the true robot's physics, truth files that
//! reproduce it, determinism, and bad input refused with exit status 2 and no output file.

mod common;

use common::{data_arg, kincal, load_robot, robot_arg, stdout_of, sync_ok};
use kincal::io::csvlog::{joint_names, parse_table};
use kincal::io::TableSpec;
use kincal::robot::Robot;
use kincal::simulate;

/// Exit status 2, and the message contains every `needle`.
fn run_bad(args: &[&str], needles: &[&str]) {
    let out = kincal().args(args).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
    for n in needles {
        assert!(err.contains(n), "{args:?}: '{n}' not in: {err}");
    }
}

/// The arguments `simulate --robot ROBOT --measure MEASURE` followed by `extra`.
fn simulate_args<'a>(robot: &'a str, measure: &'a str, extra: &[&'a str]) -> Vec<&'a str> {
    ["simulate", "--robot", robot, "--measure", measure]
        .into_iter()
        .chain(extra.iter().copied())
        .collect()
}

/// Runs `kincal simulate --robot ROBOT --measure MEASURE` with `extra`, asserts that it succeeds
/// and returns its stdout.
fn simulate_ok(robot: &str, measure: &str, extra: &[&str]) -> String {
    stdout_of(&simulate_args(robot, measure, extra))
}

/// Runs `kincal simulate --robot ROBOT --measure MEASURE` with `extra` and asserts exit status 2
/// with every `needle` in the message.
fn simulate_fails(robot: &str, measure: &str, extra: &[&str], needles: &[&str]) {
    run_bad(&simulate_args(robot, measure, extra), needles)
}

/// Rows of a log: joints (internal units) and x, y, z (mm).
fn read_points(robot: &Robot, text: &str, pose: bool) -> (Vec<Vec<f64>>, Vec<[f64; 6]>) {
    let mut cols = joint_names(robot.dof());
    cols.extend(["x", "y", "z"].map(String::from));
    if pose {
        cols.extend(["rx", "ry", "rz"].map(String::from));
    }
    let t = parse_table(text, "log", &TableSpec::required(&cols)).unwrap();
    let qn = joint_names(robot.dof());
    (0..t.len())
        .map(|i| {
            let q: Vec<f64> = qn.iter().map(|n| t.col(n)[i]).collect();
            let mut m = [0.0; 6];
            for (k, c) in ["x", "y", "z", "rx", "ry", "rz"].iter().enumerate() {
                if k < 3 || pose {
                    m[k] = t.col(c)[i];
                }
            }
            (robot.joints_in(&q), m)
        })
        .unzip()
}

#[test]
fn noise_free_points_are_the_true_robots_fk_and_the_truth_file_reproduces_it() {
    let dir = tempfile::tempdir().unwrap();
    let truth = dir.path().join("truth.json");
    let log = dir.path().join("log.csv");
    let ur5 = robot_arg("ur5.toml");
    simulate_ok(
        &ur5,
        "points",
        &[
            "--error-scale",
            "0.2,0.02",
            "--base",
            "2800,-100,300,0,0,180",
            "--count",
            "40",
            "--seed",
            "5",
            "--truth",
            truth.to_str().unwrap(),
            "-o",
            log.to_str().unwrap(),
        ],
    );
    let text = std::fs::read_to_string(&log).unwrap();
    assert!(text.starts_with("id,q1,q2,q3,q4,q5,q6,x,y,z\n"), "{text}");
    let nominal = load_robot(&ur5);
    let errs = simulate::read_errors_json(&truth, &nominal).unwrap();
    // Every identification parameter was perturbed, plus the base placement.
    let set = kincal::params::select(&nominal, None, "t").unwrap();
    for n in set.names() {
        assert!(errs.iter().any(|e| e.name == n), "{n} missing from truth");
    }
    let bx = errs.iter().find(|e| e.name == "base.x").unwrap().error;
    assert!((bx - 2800.0).abs() <= 0.2, "{bx}");
    let t = simulate::apply_errors(&nominal, &errs).unwrap();
    let (tc, nc) = (t.chain(), nominal.chain());
    let (q, m) = read_points(&nominal, &text, false);
    assert_eq!(q.len(), 40);
    let mut worst_nominal: f64 = 0.0;
    for (qi, mi) in q.iter().zip(&m) {
        let p = tc.fk(qi).p;
        for a in 0..3 {
            // Exact up to the 12 significant digits of the CSV (joints in degrees: 1e-9 deg,
            // about 2e-8 mm at a metre; x near 2800 mm: 1e-8 mm).
            assert!((p[a] - mi[a]).abs() < 2e-7, "{} vs {}", p[a], mi[a]);
        }
        // The nominal model does not know where the tracker is: metres off.
        worst_nominal = worst_nominal.max((nc.fk(qi).p - p).norm());
    }
    assert!(worst_nominal > 1000.0);
}

#[test]
fn noisy_points_scatter_with_the_stated_sigma() {
    let irb = robot_arg("irb2000.toml");
    let clean = simulate_ok(&irb, "points", &["--count", "3000", "--seed", "2"]);
    let noisy = simulate_ok(
        &irb,
        "points",
        &["--count", "3000", "--seed", "2", "--noise", "0.087"],
    );
    let r = load_robot(&irb);
    let (qa, a) = read_points(&r, &clean, false);
    let (qb, b) = read_points(&r, &noisy, false);
    assert_eq!(qa, qb, "noise must not move the configurations");
    let d: Vec<f64> = a
        .iter()
        .zip(&b)
        .flat_map(|(x, y)| (0..3).map(move |k| y[k] - x[k]))
        .collect();
    let n = d.len() as f64;
    let mean = d.iter().sum::<f64>() / n;
    let sd = (d.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    assert!(mean.abs() < 5.0 * 0.087 / n.sqrt(), "mean {mean}");
    assert!(
        (sd - 0.087).abs() < 5.0 * 0.087 / (2.0 * n).sqrt(),
        "sd {sd}"
    );
}

#[test]
fn poses_in_a_cube_with_errors_from_a_file() {
    let ur5 = robot_arg("ur5.toml");
    let text = simulate_ok(
        &ur5,
        "poses",
        &[
            "--errors",
            &data_arg("simulate_errors_ur5.json"),
            "--region",
            "cube:-400,-300,300,200",
            "--count",
            "12",
            "--region-label",
            "inner A",
        ],
    );
    let nominal = load_robot(&ur5);
    let t = nominal
        .with_errors([
            ("a2", 0.131),
            ("alpha3", 0.02),
            ("theta4", -0.015),
            ("tool.z", 0.25),
        ])
        .unwrap();
    let (q, m) = read_points(&nominal, &text, true);
    assert_eq!(q.len(), 12);
    assert!(text.lines().nth(1).unwrap().ends_with(",inner A"));
    let (tc, nc) = (t.chain(), nominal.chain());
    for (qi, mi) in q.iter().zip(&m) {
        let f = tc.fk(qi);
        let pose = f.to_pose();
        for a in 0..3 {
            assert!((pose[a] - mi[a]).abs() < 2e-7);
        }
        let r = kincal::kinematics::rpy_matrix([
            mi[3].to_radians(),
            mi[4].to_radians(),
            mi[5].to_radians(),
        ]);
        assert!(kincal::kinematics::rotation_vector(&(r * f.r.transpose())).norm() < 1e-10);
        // The controller was commanded to an edge midpoint of the cube with the nominal model.
        let p = nc.fk(qi).p - nalgebra::Vector3::new(-400.0, -300.0, 300.0);
        let on_edge = p.iter().filter(|v| (v.abs() - 100.0).abs() < 1e-6).count();
        let mid = p.iter().filter(|v| v.abs() < 1e-6).count();
        assert_eq!(mid, 1, "{p:?}");
        assert_eq!(on_edge, 2, "{p:?}");
    }
}

#[test]
fn same_seed_same_bytes_other_seed_other_data() {
    let puma = robot_arg("puma560.toml");
    let args = |seed: &'static str| {
        vec![
            "simulate".to_string(),
            "--robot".into(),
            puma.clone(),
            "--measure".into(),
            "poses".into(),
            "--error-scale".into(),
            "2,1".into(),
            "--noise".into(),
            "0.01,0.001".into(),
            "--joint-noise".into(),
            "0.001".into(),
            "--seed".into(),
            seed.into(),
        ]
    };
    let a = kincal().args(args("11")).output().unwrap().stdout;
    let b = kincal().args(args("11")).output().unwrap().stdout;
    let c = kincal().args(args("12")).output().unwrap().stdout;
    assert!(!a.is_empty());
    assert_eq!(a, b);
    assert_ne!(a, c);
}

#[test]
fn bad_input_exits_2_and_leaves_no_file() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("log.csv");
    let truth = dir.path().join("truth.json");
    let o = out.to_str().unwrap();
    let t = truth.to_str().unwrap();
    let irb = robot_arg("irb2000.toml");
    let base = ["simulate", "--robot", irb.as_str(), "--measure", "points"];
    let with = |extra: &[&'static str]| -> Vec<String> {
        base.iter()
            .copied()
            .chain(["-o", o, "--truth", t])
            .chain(extra.iter().copied())
            .map(String::from)
            .collect()
    };
    let cases: Vec<(Vec<String>, Vec<&str>)> = vec![
        (with(&["--count", "0"]), vec!["--count 0"]),
        (with(&["--noise", "-0.1"]), vec!["--noise -0.1", "negative"]),
        (with(&["--noise", "0.1,0.2"]), vec!["--noise", "expected 1"]),
        (
            with(&["--joint-noise", "-1"]),
            vec!["--joint-noise", "negative"],
        ),
        (with(&["--error-scale", "0.1"]), vec!["--error-scale", "2"]),
        (
            with(&["--base", "1,2,3"]),
            vec!["--base", "expected 6", "found 3"],
        ),
        (
            with(&["--region", "cube:5000,0,0,200", "--count", "8"]),
            vec!["point 1 of 8", "not reachable", "200 tries"],
        ),
        (
            with(&["--region", "sphere:1,2,3"]),
            vec!["--region", "cube:X,Y,Z,SIZE"],
        ),
    ];
    for (args, needles) in cases {
        let a: Vec<&str> = args.iter().map(String::as_str).collect();
        run_bad(&a, &needles);
        assert!(!out.exists() && !truth.exists(), "{args:?} left a file");
        assert_eq!(
            std::fs::read_dir(dir.path()).unwrap().count(),
            0,
            "{args:?}"
        );
    }
    // An errors file naming a parameter the robot does not have: file, line and name.
    let ur5 = robot_arg("ur5.toml");
    let bad = data_arg("simulate_unknown_param.json");
    simulate_fails(
        &ur5,
        "points",
        &["--errors", &bad, "-o", o],
        &["simulate_unknown_param.json:3", "unknown parameter 'a7'"],
    );
    assert!(!out.exists());
}

#[test]
fn help_names_the_defaults() {
    let h = stdout_of(&["simulate", "--help"]);
    for n in [
        "--error-scale",
        "--region",
        "Defaults to 1",
        "Defaults to 100",
    ] {
        assert!(h.contains(n), "{n} not in help");
    }
}

#[test]
fn streams_feed_sync_which_finds_the_clock_offset_and_the_dwells() {
    let dir = tempfile::tempdir().unwrap();
    let j = dir.path().join("j.csv");
    let t = dir.path().join("t.csv");
    let truth = dir.path().join("truth.json");
    let ur5 = robot_arg("ur5.toml");
    simulate_ok(
        &ur5,
        "stream",
        &[
            "--count",
            "6",
            "--duration",
            "40",
            "--clock-offset",
            "-1.3",
            "--noise",
            "0.01",
            "--error-scale",
            "0.1,0.01",
            "--base",
            "2800,0,0,0,0,180",
            "--joints-out",
            j.to_str().unwrap(),
            "--tracker-out",
            t.to_str().unwrap(),
            "--truth",
            truth.to_str().unwrap(),
        ],
    );
    let jt = std::fs::read_to_string(&j).unwrap();
    let tt = std::fs::read_to_string(&t).unwrap();
    assert!(jt.starts_with("t,q1,q2,q3,q4,q5,q6\n0,"));
    assert_eq!(jt.lines().count(), 1 + 40 * 125 + 1);
    assert!(tt.starts_with("t,x,y,z\n-1.3,"), "{}", &tt[..40]);
    let truth_text = std::fs::read_to_string(&truth).unwrap();
    assert!(truth_text.contains("\"clock_offset\": -1.3"));
    let (log, err) = sync_ok(&ur5, &j, &t, None);
    assert!(err.contains("clock offset -1.3"), "{err}");
    assert!(err.contains("in 6 dwells"), "{err}");
    // The kept samples are the true robot's points (within the tracker noise) at the joints.
    let nominal = load_robot(&ur5);
    let errs = simulate::read_errors_json(&truth, &nominal).unwrap();
    let tc = simulate::apply_errors(&nominal, &errs).unwrap().chain();
    let (q, m) = read_points(&nominal, &log, false);
    assert!(q.len() >= 6 * 4, "{} kept", q.len());
    for (qi, mi) in q.iter().zip(&m) {
        let d = tc.fk(qi).p - nalgebra::Vector3::new(mi[0], mi[1], mi[2]);
        assert!(d.norm() < 0.1, "{d:?}");
    }
}

#[test]
fn stream_needs_both_files_and_leaves_none_on_error() {
    let dir = tempfile::tempdir().unwrap();
    let j = dir.path().join("j.csv");
    let ur5 = robot_arg("ur5.toml");
    simulate_fails(
        &ur5,
        "stream",
        &["--joints-out", j.to_str().unwrap()],
        &["--tracker-out"],
    );
    let t = dir.path().join("t.csv");
    simulate_fails(
        &ur5,
        "stream",
        &[
            "--joints-out",
            j.to_str().unwrap(),
            "--tracker-out",
            t.to_str().unwrap(),
            "--duration",
            "10",
        ],
        &["--duration 10", "too short", "38 waypoints"],
    );
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}

#[test]
fn touches_on_the_default_planes_with_table_4_errors() {
    let dir = tempfile::tempdir().unwrap();
    let truth = dir.path().join("truth.json");
    let puma = robot_arg("puma560.toml");
    let text = simulate_ok(
        &puma,
        "planes",
        &[
            "--errors",
            &data_arg("simulate_puma_table4.json"),
            "--count",
            "8",
            "--truth",
            truth.to_str().unwrap(),
        ],
    );
    assert!(text.starts_with("id,plane,q1,q2,q3,q4,q5,q6,x,y,z\n"));
    let nominal = load_robot(&puma);
    let errs = simulate::read_errors_json(&truth, &nominal).unwrap();
    assert_eq!(errs.len(), 23);
    let truth_text = std::fs::read_to_string(&truth).unwrap();
    assert!(truth_text.contains("\"planes\"") && truth_text.contains("-550"));
    let tc = simulate::apply_errors(&nominal, &errs).unwrap().chain();
    let nc = nominal.chain();
    let t = parse_table(
        &text,
        "log",
        &TableSpec::required(&["q1", "q2", "q3", "q4", "q5", "q6", "x", "y", "z"]).text(&["plane"]),
    )
    .unwrap();
    let labels = t.text_col("plane").unwrap();
    assert_eq!(labels.len(), 24);
    let (q, m) = read_points(&nominal, &text, false);
    for (i, (qi, mi)) in q.iter().zip(&m).enumerate() {
        let (axis, offset) = match &labels[i] {
            "x" => (0, -550.0),
            "y" => (1, 300.0),
            "z" => (2, -450.0),
            l => panic!("label {l}"),
        };
        assert_eq!(&labels[i], ["x", "y", "z"][i / 8]);
        // On the plane under the true robot (to the CSV's 12 digits), and x, y, z is the
        // controller's nominal TCP, which is not.
        assert!((tc.fk(qi).p[axis] - offset).abs() < 1e-6);
        let p = nc.fk(qi).p;
        for a in 0..3 {
            assert!((p[a] - mi[a]).abs() < 1e-6);
        }
        assert!((p[axis] - offset).abs() > 1e-3);
    }
}

#[test]
fn an_unreachable_plane_exits_2_naming_it_and_leaves_no_file() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("touches.csv");
    let puma = robot_arg("puma560.toml");
    simulate_fails(
        &puma,
        "planes",
        &[
            "--planes",
            &data_arg("simulate_far_plane.toml"),
            "--count",
            "4",
            "-o",
            out.to_str().unwrap(),
        ],
        &["plane 'far'", "touch 1 of 4", "2000 tries"],
    );
    simulate_fails(
        &puma,
        "planes",
        &[
            "--planes",
            &data_arg("simulate_plane_no_offset.toml"),
            "-o",
            out.to_str().unwrap(),
        ],
        &["simulate_plane_no_offset.toml:6", "plane 'z'", "offset"],
    );
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}
