//! Logs as devices write them (docs/logs.md): column maps (inline and in a format file), `;` and
//! tab separators, decimal commas, unit overrides and derived columns, run through the real
//! binary; bad formats exit 2 naming the file and line and leave no output file.

mod common;

use common::kincal;
use predicates::prelude::*;
use std::collections::HashMap;

const UR5: &str = "robots/ur5.toml";
const MAP: &str = "id=name,q1=shoulder_pan_joint,q2=shoulder_lift_joint,q3=elbow_joint,\
q4=wrist_1_joint,q5=wrist_2_joint,q6=wrist_3_joint";

/// The rows of a comma-separated output as maps from column name to field.
fn rows(out: &[u8]) -> Vec<HashMap<String, String>> {
    let mut r = csv::Reader::from_reader(out);
    let h = r.headers().unwrap().clone();
    r.records()
        .map(|rec| {
            let rec = rec.unwrap();
            h.iter()
                .zip(rec.iter())
                .map(|(a, b)| (a.to_string(), b.to_string()))
                .collect()
        })
        .collect()
}

fn fk(args: &[&str]) -> Vec<HashMap<String, String>> {
    let out = kincal()
        .arg("fk")
        .args(["--robot", UR5])
        .args(args)
        .assert()
        .success()
        .get_output()
        .stdout
        .clone();
    rows(&out)
}

/// The x, y, z, rx, ry, rz of each row.
fn poses(rows: &[HashMap<String, String>]) -> Vec<[f64; 6]> {
    rows.iter()
        .map(|r| {
            let mut p = [0.0; 6];
            for (k, c) in ["x", "y", "z", "rx", "ry", "rz"].iter().enumerate() {
                p[k] = r[*c].parse().unwrap();
            }
            p
        })
        .collect()
}

fn assert_same_poses(a: &[[f64; 6]], b: &[[f64; 6]]) {
    assert_eq!(a.len(), b.len());
    assert!(!a.is_empty());
    for (p, q) in a.iter().zip(b) {
        for k in 0..6 {
            assert!((p[k] - q[k]).abs() < 1e-9, "{p:?} vs {q:?}");
        }
    }
}

#[test]
fn ros_log_with_semicolons_decimal_commas_and_radians_matches_the_plain_log() {
    let plain = poses(&fk(&["tests/data/logs_joints_deg.csv"]));
    // Inline map, everything else detected or given by flags.
    let ros = fk(&[
        "--columns",
        MAP,
        "--joint-unit",
        "rad",
        "tests/data/logs_ros.csv",
    ]);
    assert_same_poses(&plain, &poses(&ros));
    // The rows keep their own fields (decimal commas) and the id.
    assert_eq!(ros[0]["name"], "p0");
    assert_eq!(ros[0]["shoulder_pan_joint"], "0,17453292519943295");
    // The same through a format file.
    let file = fk(&[
        "--columns",
        "tests/data/logs_ros.toml",
        "tests/data/logs_ros.csv",
    ]);
    assert_same_poses(&plain, &poses(&file));
    // Explicit delimiter and decimal flags give the same.
    let explicit = fk(&[
        "--columns",
        MAP,
        "--joint-unit",
        "rad",
        "--delimiter",
        ";",
        "--decimal",
        "comma",
        "tests/data/logs_ros.csv",
    ]);
    assert_same_poses(&plain, &poses(&explicit));
}

#[test]
fn rotation_vectors_as_a_ur_controller_reports_them() {
    // A pose log in kincal's roll-pitch-yaw degrees, and the same log as a UR controller writes
    // a TCP pose: rx, ry, rz a rotation vector in radians. Read with --orientation rotvec
    // --angle-unit rad, identify and evaluate give the same numbers.
    let dir = tempfile::tempdir().unwrap();
    let plain = dir.path().join("poses.csv");
    let out = kincal()
        .args([
            "simulate",
            "--robot",
            UR5,
            "--measure",
            "poses",
            "--count",
            "60",
        ])
        .args(["--error-scale", "0.2,0.02", "--seed", "9", "-o"])
        .arg(&plain)
        .output()
        .unwrap();
    assert!(out.status.success());
    let text = std::fs::read_to_string(&plain).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap();
    let col = |c: &str| header.split(',').position(|h| h == c).unwrap();
    let (a, b, c) = (col("rx"), col("ry"), col("rz"));
    let mut ur = format!("{header}\n");
    for l in lines {
        let mut f: Vec<String> = l.split(',').map(String::from).collect();
        let rpy = [a, b, c].map(|i| f[i].parse::<f64>().unwrap().to_radians());
        let v = kincal::kinematics::rotation_vector(&kincal::kinematics::rpy_matrix(rpy));
        for (i, x) in [a, b, c].into_iter().zip(v.iter()) {
            f[i] = format!("{x}");
        }
        ur.push_str(&f.join(","));
        ur.push('\n');
    }
    let rotvec = dir.path().join("ur.csv");
    std::fs::write(&rotvec, ur).unwrap();
    let json = |args: &[&str], log: &std::path::Path| -> serde_json::Value {
        let out = kincal().args(args).arg(log).output().unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_slice(&out.stdout).unwrap()
    };
    let flags = ["--orientation", "rotvec", "--angle-unit", "rad"];
    let cal = dir.path().join("cal.toml");
    let cal = cal.to_str().unwrap();
    let id = ["identify", "--robot", UR5, "-o", cal, "--report", "-"];
    let want = json(&id, &plain);
    let got = json(&[&id[..], &flags[..]].concat(), &rotvec);
    let (pw, pg) = (
        want["parameters"].as_array().unwrap(),
        got["parameters"].as_array().unwrap(),
    );
    assert_eq!(pw.len(), pg.len());
    for (x, y) in pw.iter().zip(pg) {
        let (ex, ey) = (x["error"].as_f64().unwrap(), y["error"].as_f64().unwrap());
        assert!((ex - ey).abs() < 1e-6, "{}: {ex} vs {ey}", x["name"]);
    }
    let ev = ["evaluate", "--robot", UR5, "--json"];
    let want = json(&ev, &plain);
    let got = json(&[&ev[..], &flags[..]].concat(), &rotvec);
    let w = want["nominal"]["3d"]["rms"].as_f64().unwrap();
    let g = got["nominal"]["3d"]["rms"].as_f64().unwrap();
    assert!((w - g).abs() < 1e-9 && w > 0.1, "{w} vs {g}");
    let orientation = |v: &serde_json::Value| v["nominal"]["orientation"]["rms"].as_f64().unwrap();
    assert!((orientation(&want) - orientation(&got)).abs() < 1e-9);
    // Read as roll-pitch-yaw, the same file has orientations degrees off: the flag matters, and
    // the plausibility check (src/measure/plausibility.rs) names it instead of printing tables.
    let wrong = kincal().args(ev).arg(&rotvec).output().unwrap();
    let err = String::from_utf8_lossy(&wrong.stderr);
    assert_eq!(wrong.status.code(), Some(2), "{err}");
    assert!(
        err.contains("--orientation rotvec --angle-unit rad"),
        "{err}"
    );
}

#[test]
fn tab_separated_log_is_detected() {
    let plain = poses(&fk(&["tests/data/logs_joints_deg.csv"]));
    let tab = fk(&[
        "--columns",
        MAP,
        "--joint-unit",
        "rad",
        "tests/data/logs_ros_tab.tsv",
    ]);
    assert_same_poses(&plain, &poses(&tab));
}

#[test]
fn flags_override_the_format_file() {
    // The file says radians; a log in degrees read with the same map and --joint-unit deg.
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("deg.csv");
    let text = std::fs::read_to_string("tests/data/logs_joints_deg.csv")
        .unwrap()
        .replacen(
            "id,q1,q2,q3,q4,q5,q6",
            "name;shoulder_pan_joint;shoulder_lift_joint;elbow_joint;wrist_1_joint;wrist_2_joint;wrist_3_joint",
            1,
        )
        .replace(',', ";")
        .replace('.', ",");
    std::fs::write(&log, text).unwrap();
    let plain = poses(&fk(&["tests/data/logs_joints_deg.csv"]));
    let over = fk(&[
        "--columns",
        "tests/data/logs_ros.toml",
        "--joint-unit",
        "deg",
        log.to_str().unwrap(),
    ]);
    assert_same_poses(&plain, &poses(&over));
}

#[test]
fn derived_and_scaled_columns() {
    // q1 stored as two halves, q2 with the opposite sign, q3 with an offset.
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("derived.csv");
    std::fs::write(
        &log,
        "a,b,neg2,q3raw,q4,q5,q6\n5,5,45,70,-30,90,15\n0,0,90,10,-90,0,0\n",
    )
    .unwrap();
    let plain = dir.path().join("plain.csv");
    std::fs::write(
        &plain,
        "q1,q2,q3,q4,q5,q6\n10,-45,60,-30,90,15\n0,-90,0,-90,0,0\n",
    )
    .unwrap();
    let want = poses(&fk(&[plain.to_str().unwrap()]));
    let got = poses(&fk(&[
        "--columns",
        "q1=a+b,q2=-neg2,q3=q3raw - 10",
        log.to_str().unwrap(),
    ]));
    assert_same_poses(&want, &got);
}

/// Run fk with an output file and check it fails with status 2, a message naming `place`, and
/// leaves no output file.
fn fails(args: &[&str], place: &str, what: &str) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out.csv");
    kincal()
        .arg("fk")
        .args(["--robot", UR5, "-o", out.to_str().unwrap()])
        .args(args)
        .assert()
        .code(2)
        .stderr(predicate::str::contains(place).and(predicate::str::contains(what)));
    assert!(!out.exists(), "partial output left behind");
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}

#[test]
fn unknown_column_in_the_map_names_file_line_and_column() {
    fails(
        &[
            "--columns",
            &MAP.replace("elbow_joint", "elbow"),
            "--joint-unit",
            "rad",
            "tests/data/logs_ros.csv",
        ],
        "tests/data/logs_ros.csv:2",
        "reads column 'elbow', which the header lacks",
    );
}

#[test]
fn unknown_kincal_name_in_the_map_is_a_usage_error() {
    fails(
        &[
            "--columns",
            "joint1=shoulder_pan_joint",
            "tests/data/logs_ros.csv",
        ],
        "--columns",
        "'joint1' is not one of kincal's log columns",
    );
}

#[test]
fn malformed_expression_is_reported() {
    fails(
        &["--columns", "q1=a+", "tests/data/logs_ros.csv"],
        "--columns: 'q1=a+'",
        "expected a column name or a number",
    );
    fails(
        &["--columns", "q1=a*b", "tests/data/logs_ros.csv"],
        "--columns",
        "products of columns",
    );
    // In a format file: file, line and column of the entry.
    fails(
        &[
            "--columns",
            "tests/data/logs_bad_expr.toml",
            "tests/data/logs_ros.csv",
        ],
        "tests/data/logs_bad_expr.toml:5:1",
        "columns.q2",
    );
}

#[test]
fn mixed_decimal_marks_name_both_places() {
    fails(
        &[
            "--columns",
            MAP,
            "--joint-unit",
            "rad",
            "tests/data/logs_mixed_decimal.csv",
        ],
        "tests/data/logs_mixed_decimal.csv:4 (column 'elbow_joint')",
        "uses a decimal point but tests/data/logs_mixed_decimal.csv:3 (column 'shoulder_pan_joint') used a decimal comma",
    );
    // With --decimal comma the point alone is the error.
    fails(
        &[
            "--columns",
            MAP,
            "--decimal",
            "comma",
            "tests/data/logs_mixed_decimal.csv",
        ],
        "tests/data/logs_mixed_decimal.csv:4 (column 'elbow_joint')",
        "expected a number with a decimal comma",
    );
}

#[test]
fn decimal_commas_need_another_separator() {
    fails(
        &["--decimal", "comma", "tests/data/logs_joints_deg.csv"],
        "tests/data/logs_joints_deg.csv",
        "decimal commas need a ';' or tab separator",
    );
    // A semicolon log forced to comma-separated: its decimal commas split the first row.
    fails(
        &["--delimiter", "comma", "tests/data/logs_ros.csv"],
        "tests/data/logs_ros.csv:3",
        "expected 1 fields as in the header, found 7",
    );
}

#[test]
fn bad_flag_values_are_usage_errors() {
    for (flag, value, what) in [
        ("--joint-unit", "grad", "unknown angle unit 'grad'"),
        ("--length-unit", "inch", "unknown length unit 'inch'"),
        ("--decimal", "dot", "unknown decimal mark 'dot'"),
        ("--delimiter", "pipe", "unknown delimiter 'pipe'"),
        (
            "--orientation",
            "quaternion",
            "unknown orientation 'quaternion'",
        ),
    ] {
        fails(&[flag, value, "tests/data/logs_joints_deg.csv"], flag, what);
    }
}

/// A log with some but not all of a pose log's orientation columns is refused at its header,
/// by identify's reader and by evaluate's alike (`measure::logs::log_kind`), with what to add.
#[test]
fn some_orientation_columns_are_refused_by_identify_and_evaluate_alike() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("partial.csv");
    let mut text = String::from("q1,q2,q3,q4,q5,q6,x,y,z,rx,rz\n");
    for i in 0..30 {
        let a = i as f64 * 0.05;
        text += &format!("{a},-1,1.2,{a},0.5,0.1,400,{},300,0.1,0.2\n", 100.0 + a);
    }
    std::fs::write(&log, text).unwrap();
    let log = log.to_str().unwrap();
    let out = dir.path().join("cal.toml");
    for args in [
        vec!["identify", "--robot", UR5, "-o", out.to_str().unwrap(), log],
        vec!["evaluate", "--robot", UR5, log],
    ] {
        kincal()
            .args(&args)
            .assert()
            .code(2)
            .stderr(predicate::str::contains(format!(
                "{log}:1: a pose log needs all of rx, ry, rz; the header has only some of them"
            )));
    }
    assert!(!out.exists());
}
