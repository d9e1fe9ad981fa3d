//! Non-geometric error-model terms through the binary: a robot that has joint maps and gravity
//! compliance is measured (by `kincal fk` on a truth file), identified with `--model`, read back
//! by `fk`, and compensated; terms the data cannot see are named.

mod common;

use common::model_truth::*;
use common::*;
use kincal::model::record;
use kincal::robot::Robot;
use std::path::Path;

const SPEC: &str = "geometric+compliance@2-3+harmonics:1,3@2+spline:25@1-5";

/// The UR5 robot file with a `[model]` table of `terms` fitted over `ranges` (the same for every
/// joint, deg) and the `coefficients` given, written to `dir/name`.
fn ur5_with_model(
    dir: &Path,
    name: &str,
    terms: &str,
    ranges: [[f64; 2]; 6],
    coefficients: &[(&str, f64)],
) -> String {
    let mut text = std::fs::read_to_string(robot_path("ur5-gts3800.toml")).unwrap();
    let r: Vec<String> = ranges
        .iter()
        .map(|r| format!("[{:?}, {:?}]", r[0], r[1]))
        .collect();
    text.push_str(&format!(
        "\n[model]\nterms = \"{terms}\"\nranges = [{}]\n[model.coefficients]\n",
        r.join(", ")
    ));
    for (n, v) in coefficients {
        text.push_str(&format!("\"{n}\" = {v:?}\n"));
    }
    write(dir, name, &text)
}

/// `kincal identify --robot ur5-gts3800.toml ARGS -o DIR/cal.toml --report DIR/report.json LOG`,
/// which must succeed: the report and the summary.
fn identify_ur5(dir: &Path, log: &str, args: &[&str]) -> (serde_json::Value, String) {
    let report = dir.join("report.json").display().to_string();
    let cal = dir.join("cal.toml").display().to_string();
    let robot = robot_arg("ur5-gts3800.toml");
    let mut all = vec![
        "identify", "--robot", &robot, "-o", &cal, "--report", &report,
    ];
    all.extend_from_slice(args);
    all.push(log);
    let (code, _, err) = run_kincal(&all);
    assert_eq!(code, 0, "{err}");
    (read_json(&report), err)
}

#[test]
fn a_robot_with_maps_and_compliance_is_recovered_read_back_and_compensated() {
    let dir = tempfile::tempdir().unwrap();
    let q = configs(400, 1);
    let truth_path = write(dir.path(), "truth.toml", &truth(&q, SPEC).to_toml_string());
    let joints = write(dir.path(), "joints.csv", &joints_csv(&q));
    // The truth file's own forward kinematics measures the robot (noise-free).
    let log_text = stdout_of(&["fk", "--robot", &truth_path, &joints]);
    let log = write(dir.path(), "log.csv", &log_text);
    let cal = dir.path().join("cal.toml").display().to_string();
    let (rep, err) = identify_ur5(
        dir.path(),
        &log,
        &["--model", SPEC, "--ridge-maps", "0", "--params", "default"],
    );
    let after = rep["fit"]["rms_after"].as_f64().unwrap();
    assert!(after < 1e-6, "train RMS {after} mm\n{err}");
    let names: Vec<&str> = rep["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["name"].as_str().unwrap())
        .collect();
    for n in ["q2.s1", "q2.c3", "q1.spline.0", "c2.m3", "c3.m3"] {
        assert!(names.contains(&n), "{n} not among {names:?}");
    }
    // Read back: the calibrated file's forward kinematics is the truth's, on the fitted
    // configurations and on fresh ones inside the fitted ranges.
    let back = stdout_of(&["fk", "--robot", &cal, &joints]);
    let d = max_distance(&xyz(&back), &xyz(&log_text));
    assert!(d < 1e-6, "read-back fk differs from the truth by {d} mm");
    let fresh: Vec<Vec<f64>> = inside_ranges(configs(50, 2), &q);
    assert!(fresh.len() > 30);
    let fresh_joints = write(dir.path(), "fresh.csv", &joints_csv(&fresh));
    let truth_fresh = stdout_of(&["fk", "--robot", &truth_path, &fresh_joints]);
    let cal_fresh = stdout_of(&["fk", "--robot", &cal, &fresh_joints]);
    let d = max_distance(&xyz(&cal_fresh), &xyz(&truth_fresh));
    assert!(d < 1e-5, "held-out fk differs from the truth by {d} mm");

    // Compensate: targets the truth reaches at `fresh`; the commands must bring the truth robot
    // (its own fk, with maps and deflection) onto them.
    let mut targets = String::from("x,y,z,rx,ry,rz,q1,q2,q3,q4,q5,q6\n");
    let poses = stdout_of(&["fk", "--robot", &truth_path, &fresh_joints]);
    for (line, r) in poses.lines().skip(1).zip(&fresh) {
        let f: Vec<&str> = line.split(',').collect();
        // fk appends x..rz after q1..q6; start guesses 2 degrees off.
        let start: Vec<String> = r.iter().map(|v| format!("{}", v + 2.0)).collect();
        targets.push_str(&format!("{},{}\n", f[6..12].join(","), start.join(",")));
    }
    let targets = write(dir.path(), "targets.csv", &targets);
    let commands = stdout_of(&["compensate", "--robot", &cal, &targets]);
    let cmd_joints: Vec<Vec<f64>> = {
        let mut lines = commands.lines();
        let head: Vec<&str> = lines.next().unwrap().split(',').collect();
        let cols: Vec<usize> = (1..=6)
            .map(|j| head.iter().position(|h| *h == format!("q{j}")).unwrap())
            .collect();
        lines
            .map(|l| {
                let f: Vec<&str> = l.split(',').collect();
                cols.iter().map(|&c| f[c].parse().unwrap()).collect()
            })
            .collect()
    };
    let cmd_csv = write(dir.path(), "commands.csv", &joints_csv(&cmd_joints));
    let arrived = stdout_of(&["fk", "--robot", &truth_path, &cmd_csv]);
    let d = max_distance(&xyz(&arrived), &xyz(&poses));
    assert!(
        d < 1e-5,
        "compensated commands land {d} mm from the targets"
    );
    // The commands are the joints that made the targets (the inverse is exact) ...
    let off = cmd_joints
        .iter()
        .zip(&fresh)
        .map(|(a, b)| {
            a.iter()
                .zip(b)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f64::max)
        })
        .fold(0.0, f64::max);
    assert!(
        off < 1e-6,
        "commands differ from the truth's joints by {off} deg"
    );
    // ... and not what the calibrated chain alone would need: the terms move the joints.
    let robot = Robot::from_file(Path::new(&cal)).unwrap();
    let kin = record::kinematics(&robot);
    let moved = fresh
        .iter()
        .map(|r| {
            let q = robot.joints_in(r);
            kin.effective(&q)
                .iter()
                .zip(&q)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max)
        })
        .fold(0.0, f64::max);
    assert!(
        moved > 1e-4,
        "the terms move the joints by only {moved} rad"
    );
}

#[test]
fn terms_the_measurements_cannot_see_are_named() {
    // The UR5's first axis is vertical: gravity has no torque about it, so its compliance
    // coefficients do not affect the measurements; with the reflector on the flange axis a
    // joint-6 map does not move the measured point either.
    let dir = tempfile::tempdir().unwrap();
    let q = configs(200, 3);
    let joints = write(dir.path(), "joints.csv", &joints_csv(&q));
    let log = write(
        dir.path(),
        "log.csv",
        &stdout_of(&["fk", "--robot", &robot_arg("ur5-gts3800.toml"), &joints]),
    );
    let (rep, err) = identify_ur5(
        dir.path(),
        &log,
        &[
            "--model",
            "compliance@1-2+harmonics:1@6",
            "--measure",
            "points",
        ],
    );
    let held: Vec<(String, String)> = rep["unidentifiable"]
        .as_array()
        .unwrap()
        .iter()
        .map(|u| {
            (
                u["name"].as_str().unwrap().to_string(),
                u["why"].as_str().unwrap().to_string(),
            )
        })
        .collect();
    for n in ["c1.m1", "c1.m2", "c1.tool", "q6.s1", "q6.c1"] {
        let h = held.iter().find(|h| h.0 == n);
        assert!(
            h.is_some_and(|h| h.1.contains("does not affect")),
            "{n}: {held:?}"
        );
    }
    assert!(
        err.contains("c1.tool"),
        "summary names the held terms:\n{err}"
    );
}

#[test]
fn bad_model_specs_and_records_exit_2_naming_the_fault() {
    let (code, _, err) = run_kincal(&[
        "identify",
        "--robot",
        &robot_arg("ur5-gts3800.toml"),
        "--model",
        "spline",
        &data_arg("eval_points.csv"),
    ]);
    assert_eq!(code, 2);
    assert!(err.contains("knot spacing"), "{err}");
    let dir = tempfile::tempdir().unwrap();
    let bad = ur5_with_model(
        dir.path(),
        "bad.toml",
        "harmonics:1@2",
        [[-90.0, 90.0]; 6],
        &[("q2.s1", 0.001), ("q3.s1", 0.001)],
    );
    let joints = write(dir.path(), "j.csv", &joints_csv(&configs(2, 1)));
    let (code, _, err) = run_kincal(&["fk", "--robot", &bad, &joints]);
    assert_eq!(code, 2);
    assert!(
        err.contains("q3.s1") && err.contains(&format!("{bad}:")),
        "{err}"
    );
}

#[test]
fn fk_warns_outside_the_fitted_ranges_and_drops_the_maps_there() {
    let dir = tempfile::tempdir().unwrap();
    let mut ranges = [[-90.0, 90.0]; 6];
    ranges[1] = [-90.0, 0.0];
    let with = ur5_with_model(
        dir.path(),
        "with.toml",
        "harmonics:1@2",
        ranges,
        &[("q2.s1", 0.01)],
    );
    let joints = write(
        dir.path(),
        "j.csv",
        "q1,q2,q3,q4,q5,q6\n0,-45,30,0,10,0\n0,45,30,0,10,0\n",
    );
    let out = kincal()
        .args(["fk", "--robot", &with, &joints])
        .output()
        .unwrap();
    let err = String::from_utf8(out.stderr).unwrap();
    let inside_outside = xyz(&String::from_utf8(out.stdout).unwrap());
    let plain = xyz(&stdout_of(&[
        "fk",
        "--robot",
        &robot_arg("ur5-gts3800.toml"),
        &joints,
    ]));
    assert!(err.contains("joint 2 outside the range [-90, 0]"), "{err}");
    // Inside: the map moves the tool; outside: the geometric model exactly.
    assert!(max_distance(&inside_outside[..1], &plain[..1]) > 1e-3);
    assert_eq!(max_distance(&inside_outside[1..], &plain[1..]), 0.0);
}

#[test]
fn simulate_measures_a_robot_file_with_terms_and_identify_recovers_them() {
    let dir = tempfile::tempdir().unwrap();
    let truth = ur5_with_model(
        dir.path(),
        "truth.toml",
        "compliance@2-3+harmonics:1,2@2-3",
        [[-360.0, 360.0]; 6],
        &[
            ("q2.s1", 0.01),
            ("q2.c2", -0.005),
            ("q3.s2", 0.004),
            ("c2.m3", 0.0003),
            ("c3.tool", -0.0002),
        ],
    );
    let log = dir.path().join("log.csv").display().to_string();
    let (code, _, err) = run_kincal(&[
        "simulate",
        "--robot",
        &truth,
        "--measure",
        "points",
        "--count",
        "300",
        "--seed",
        "4",
        "-o",
        &log,
    ]);
    assert_eq!(code, 0, "{err}");
    // The log is the truth's own forward kinematics, terms included.
    let logged = std::fs::read_to_string(&log).unwrap();
    let again = stdout_of(&["fk", "--robot", &truth, &log]);
    assert!(max_distance(&xyz(&again), &xyz(&logged)) < 1e-6);
    let plain = stdout_of(&["fk", "--robot", &robot_arg("ur5-gts3800.toml"), &log]);
    assert!(max_distance(&xyz(&plain), &xyz(&logged)) > 0.05);
    // A geometric fit cannot explain it; the same terms do, to rounding.
    let fit = |model: &str| {
        let (rep, _) = identify_ur5(dir.path(), &log, &["--model", model, "--ridge-maps", "0"]);
        rep["fit"]["rms_after"].as_f64().unwrap()
    };
    assert!(fit("geometric") > 0.01);
    assert!(fit("geometric+compliance@2-3+harmonics:1,2@2-3") < 1e-6);
}

#[test]
fn urdf_export_names_the_terms_it_cannot_carry() {
    let dir = tempfile::tempdir().unwrap();
    let robot = ur5_with_model(
        dir.path(),
        "maps.toml",
        "harmonics:1@2",
        [[-180.0, 180.0]; 6],
        &[("q2.s1", 0.01), ("q2.c1", -0.02)],
    );
    let (code, xml, err) = run_kincal(&["robot", "export", "--format", "urdf", &robot]);
    assert_eq!(code, 0, "{err}");
    assert!(
        err.contains("URDF cannot express the non-geometric error model"),
        "{err}"
    );
    assert!(err.contains("2 non-zero coefficients"), "{err}");
    assert!(xml.contains("<!-- warning: URDF cannot express"), "{xml}");
    // A geometric robot exports without such a warning.
    let (code, _, err) = run_kincal(&[
        "robot",
        "export",
        "--format",
        "urdf",
        &robot_arg("ur5-gts3800.toml"),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(!err.contains("cannot express"), "{err}");
}

#[test]
fn params_patterns_reach_the_coefficients() {
    let dir = tempfile::tempdir().unwrap();
    let joints = write(dir.path(), "joints.csv", &joints_csv(&configs(60, 9)));
    let log = write(
        dir.path(),
        "log.csv",
        &stdout_of(&["fk", "--robot", &robot_arg("ur5-gts3800.toml"), &joints]),
    );
    let (rep, _) = identify_ur5(
        dir.path(),
        &log,
        &[
            "--model",
            "spline:20@2+harmonics:1@3",
            "--measure",
            "points",
            "--params",
            "theta*,q2.spline.*,-q2.spline.1",
        ],
    );
    let names: Vec<&str> = rep["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["name"].as_str().unwrap())
        .collect();
    assert!(
        names.contains(&"q2.spline.0") && names.contains(&"q2.spline.2"),
        "{names:?}"
    );
    assert!(
        !names
            .iter()
            .any(|n| *n == "q2.spline.1" || n.starts_with("q3.")),
        "{names:?}"
    );
}
