//! Link tilts and the commands that invert a model with terms, through the binary: a UR5 with
//! geometric errors, joint maps, gravity compliance and link tilts is measured (by `kincal fk` on a
//! truth file), identified with `--model`, read back, and compensated by `--method joint` and
//! `--method pose`: the truth robot at the commands lands on the targets.

mod common;

use common::model_truth::*;
use common::*;
use std::path::Path;

const SPEC: &str = "geometric+compliance@2-3+tilt@2-3+spline:25@1-5";

/// Pose targets (x..rz, and start joints 2 deg off) that `robot` reaches at `q`, written to `dir`.
fn targets(dir: &Path, robot: &str, q: &[Vec<f64>]) -> (String, String) {
    let joints = write(dir, "target_joints.csv", &joints_csv(q));
    let poses = stdout_of(&["fk", "--robot", robot, &joints]);
    let mut t = String::from("x,y,z,rx,ry,rz,q1,q2,q3,q4,q5,q6\n");
    for (line, r) in poses.lines().skip(1).zip(q) {
        let f: Vec<&str> = line.split(',').collect();
        let start: Vec<String> = r.iter().map(|v| format!("{}", v + 2.0)).collect();
        t.push_str(&format!("{},{}\n", f[6..12].join(","), start.join(",")));
    }
    (write(dir, "targets.csv", &t), poses)
}

/// Compensate `targets` for `cal` with `method_args`; the truth's fk at the commanded joints
/// against the `poses` the targets came from: (max position distance mm, max orientation
/// difference deg, stderr).
fn landing(
    dir: &Path,
    cal: &str,
    truth: &str,
    targets: &str,
    poses: &str,
    method_args: &[&str],
) -> (f64, f64, String) {
    let mut args = vec!["compensate", "--robot", cal];
    args.extend_from_slice(method_args);
    args.push(targets);
    let (code, out, err) = run_kincal(&args);
    assert_eq!(code, 0, "{err}");
    let q = columns(&out, &["q1", "q2", "q3", "q4", "q5", "q6"]);
    let status = columns(&out.replace(",ok\n", ",0\n"), &["status"]);
    assert!(
        status.iter().all(|s| s[0] == 0.0),
        "not every target ok:\n{out}"
    );
    let cmd = write(dir, "commands.csv", &joints_csv(&q));
    let arrived = stdout_of(&["fk", "--robot", truth, &cmd]);
    let rot = |t: &str| columns(t, &["rx", "ry", "rz"]);
    let (a, b) = (rot(&arrived), rot(poses));
    let dr = a
        .iter()
        .zip(&b)
        .map(|(x, y)| (0..3).map(|k| (x[k] - y[k]).abs()).fold(0.0, f64::max))
        .fold(0.0, f64::max);
    (max_distance(&xyz(&arrived), &xyz(poses)), dr, err)
}

#[test]
fn tilts_are_identified_read_back_and_compensated_by_both_methods() {
    let dir = tempfile::tempdir().unwrap();
    let q = configs(400, 1);
    let truth_path = write(dir.path(), "truth.toml", &truth(&q, SPEC).to_toml_string());
    let joints = write(dir.path(), "joints.csv", &joints_csv(&q));
    let log_text = stdout_of(&["fk", "--robot", &truth_path, &joints]);
    let log = write(dir.path(), "log.csv", &log_text);
    let cal = dir.path().join("cal.toml").display().to_string();
    let report = dir.path().join("report.json").display().to_string();
    let robot = robot_arg("ur5-gts3800.toml");
    let (code, _, err) = run_kincal(&[
        "identify",
        "--robot",
        &robot,
        "-o",
        &cal,
        "--report",
        &report,
        "--model",
        SPEC,
        "--ridge-maps",
        "0",
        "--params",
        "default",
        &log,
    ]);
    assert_eq!(code, 0, "{err}");
    let rep = read_json(&report);
    let after = rep["fit"]["rms_after"].as_f64().unwrap();
    assert!(after < 1e-6, "train RMS {after} mm\n{err}");
    let names: Vec<&str> = rep["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["name"].as_str().unwrap())
        .collect();
    for n in ["t2x.m6", "t3x.m4", "t3y.m6", "c2.m3"] {
        assert!(names.contains(&n), "{n} not among {names:?}");
    }
    // Read back on fresh configurations inside the fitted ranges.
    let fresh: Vec<Vec<f64>> = inside_ranges(configs(40, 2), &q);
    assert!(fresh.len() > 20);
    let fresh_joints = write(dir.path(), "fresh.csv", &joints_csv(&fresh));
    let d = max_distance(
        &xyz(&stdout_of(&["fk", "--robot", &cal, &fresh_joints])),
        &xyz(&stdout_of(&["fk", "--robot", &truth_path, &fresh_joints])),
    );
    assert!(d < 1e-5, "held-out fk differs from the truth by {d} mm");

    // Compensate targets the truth reaches at `fresh`, with the calibrated file.
    let (targets, poses) = targets(dir.path(), &truth_path, &fresh);
    for method in [
        &["--method", "joint"][..],
        &["--method", "pose"],
        &["--method", "pose", "--redefinition", "exact"],
    ] {
        let (d, dr, err) = landing(dir.path(), &cal, &truth_path, &targets, &poses, method);
        assert!(
            d < 1e-5,
            "{method:?}: commands land {d} mm from the targets\n{err}"
        );
        assert!(dr < 1e-6, "{method:?}: and {dr} deg off in orientation");
    }
    // The linear redefinition (Motta Eq. 7, first order) through the full model: far closer
    // than the uncompensated nominal commands, not exact.
    let (d, _, _) = landing(
        dir.path(),
        &cal,
        &truth_path,
        &targets,
        &poses,
        &["--method", "pose", "--redefinition", "linear"],
    );
    assert!(d < 1e-2, "linear redefinition lands {d} mm off");
}

#[test]
fn compensate_a_truth_with_maps_and_compliance_by_pose_redefinition() {
    // The truth file itself as the calibrated robot: its [calibration.nominal] is the
    // controller's model, its [model] the maps and the deflection.
    let dir = tempfile::tempdir().unwrap();
    let q = configs(200, 3);
    let spec = "geometric+compliance+harmonics:1,3@2+spline:25@1-5";
    let truth_path = write(dir.path(), "truth.toml", &truth(&q, spec).to_toml_string());
    let inside: Vec<Vec<f64>> = inside_ranges(configs(30, 4), &q);
    assert!(inside.len() > 10);
    let (targets, poses) = targets(dir.path(), &truth_path, &inside);
    let (d, dr, err) = landing(
        dir.path(),
        &truth_path,
        &truth_path,
        &targets,
        &poses,
        &["--method", "pose"],
    );
    assert!(d < 1e-5 && dr < 1e-6, "lands {d} mm / {dr} deg off\n{err}");
    assert!(!err.contains("outside the range"), "{err}");
    // The nominal controller alone would miss by the terms' effect: the test can fail.
    let nominal = stdout_of(&[
        "fk",
        "--robot",
        &robot_arg("ur5-gts3800.toml"),
        &write(dir.path(), "inside.csv", &joints_csv(&inside)),
    ]);
    assert!(max_distance(&xyz(&nominal), &xyz(&poses)) > 0.1);
}

#[test]
fn compensate_warns_outside_the_fitted_ranges_and_still_lands() {
    // Maps fitted on a narrow range of joint 2; targets beyond it: the maps are left out there
    // (the truth's too), compensation lands, and a warning names the joint and the range.
    let dir = tempfile::tempdir().unwrap();
    let q: Vec<Vec<f64>> = configs(200, 5)
        .into_iter()
        .filter(|r| r[1] > -90.0)
        .collect();
    let spec = "geometric+compliance@2-3+tilt@2+spline:25@2-3";
    let truth_path = write(dir.path(), "truth.toml", &truth(&q, spec).to_toml_string());
    let beyond: Vec<Vec<f64>> = configs(40, 6)
        .into_iter()
        .filter(|r| r[1] < -100.0)
        .collect();
    assert!(beyond.len() > 5);
    let (targets, poses) = targets(dir.path(), &truth_path, &beyond);
    for method in [&["--method", "joint"][..], &["--method", "pose"]] {
        let (d, _, err) = landing(
            dir.path(),
            &truth_path,
            &truth_path,
            &targets,
            &poses,
            method,
        );
        assert!(d < 1e-5, "{method:?}: lands {d} mm off\n{err}");
        assert!(
            err.contains(&format!(
                "{} rows (first: row 1) have joint 2 outside the range",
                beyond.len()
            )),
            "{method:?}: {err}"
        );
    }
}

#[test]
fn simulate_measures_tilts_and_urdf_export_names_them() {
    let dir = tempfile::tempdir().unwrap();
    let mut text = std::fs::read_to_string(robot_path("ur5-gts3800.toml")).unwrap();
    text.push_str(
        "\n[model]\nterms = \"geometric+tilt@2-3\"\nranges = [[-360.0, 360.0], [-360.0, 360.0], [-360.0, 360.0], [-360.0, 360.0], [-360.0, 360.0], [-360.0, 360.0]]\n[model.coefficients]\n\"t2x.m6\" = 0.0004\n\"t3x.m4\" = -0.0003\n\"t3y.m6\" = 0.0002\n",
    );
    let truth = write(dir.path(), "truth.toml", &text);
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
    let logged = std::fs::read_to_string(&log).unwrap();
    let again = stdout_of(&["fk", "--robot", &truth, &log]);
    assert!(max_distance(&xyz(&again), &xyz(&logged)) < 1e-6);
    let plain = stdout_of(&["fk", "--robot", &robot_arg("ur5-gts3800.toml"), &log]);
    assert!(max_distance(&xyz(&plain), &xyz(&logged)) > 0.01);
    let fit = |model: &str| {
        let report = dir.path().join("r.json").display().to_string();
        let (code, _, err) = run_kincal(&[
            "identify",
            "--robot",
            &robot_arg("ur5-gts3800.toml"),
            "--model",
            model,
            // Noise-free recovery: no ridge prior (compliance and tilt coefficients carry one by
            // default, which biases an exact fit by design).
            "--ridge-maps",
            "0",
            "--report",
            &report,
            &log,
        ]);
        assert_eq!(code, 0, "{err}");
        read_json(&report)["fit"]["rms_after"].as_f64().unwrap()
    };
    assert!(fit("geometric") > 1e-3);
    assert!(fit("geometric+tilt@2-3") < 1e-6);
    let (code, _, err) = run_kincal(&["robot", "export", "--format", "urdf", &truth]);
    assert_eq!(code, 0, "{err}");
    assert!(
        err.contains("'geometric+tilt@2-3'") && err.contains("link tilts"),
        "{err}"
    );
}
