//! `kincal compensate` on the real binary: outputs, statuses, bad input, and the closed loop of
//! simulate -> identify -> compensate -> move the true robot.

mod common;

use assert_cmd::Command;
use common::{kincal, load_robot, read_json, rms, stdout_of, stdout_text};
use kincal::io::csvlog::parse_table;
use kincal::io::TableSpec;
use kincal::kinematics::{ik, Frame, Twist};
use kincal::measure::{PointProblem, Points};
use kincal::robot::Robot;
use kincal::solve::normal_equations;
use kincal::units::Units;
use nalgebra::{DMatrix, Vector3};
use predicates::prelude::*;
use rand::{Rng, SeedableRng};
use std::path::Path;

const CAL: &str = "tests/data/compensate_irb2000_calibrated.toml";
const NOM: &str = "robots/irb2000.toml";
const TARGETS: &str = "tests/data/compensate_targets.csv";

/// `kincal compensate --robot CAL` (the calibrated IRB 2000), ready for more arguments.
fn compensate_cal() -> Command {
    let mut c = kincal();
    c.args(["compensate", "--robot", CAL]);
    c
}

/// Runs `kincal compensate --robot CAL` with `args`, asserts that it succeeds and returns its
/// stdout.
fn compensate_cal_stdout(args: &[&str]) -> String {
    stdout_of(&[&["compensate", "--robot", CAL][..], args].concat())
}

fn table(text: &str, cols: &[&str]) -> kincal::io::Table {
    parse_table(
        text,
        "out.csv",
        &TableSpec::required(cols)
            .optional(&["residual", "residual_angle"])
            .text(&["id", "status", "method"]),
    )
    .unwrap()
}

fn pose_frame(r: &Robot, p: [f64; 6]) -> Frame {
    let u = r.units;
    Frame::from_pose(
        [u.len_in(p[0]), u.len_in(p[1]), u.len_in(p[2])],
        [u.ang_in(p[3]), u.ang_in(p[4]), u.ang_in(p[5])],
    )
}

const Q: [&str; 6] = ["q1", "q2", "q3", "q4", "q5", "q6"];
const P: [&str; 6] = ["x", "y", "z", "rx", "ry", "rz"];

fn row_of(t: &kincal::io::Table, cols: &[&str], i: usize) -> Vec<f64> {
    cols.iter().map(|c| t.col(c)[i]).collect()
}

#[test]
fn joint_compensation_writes_joints_that_reach_the_targets() {
    let text = compensate_cal_stdout(&[TARGETS]);
    assert!(text.starts_with("id,q1,q2,q3,q4,q5,q6,residual,residual_angle,status\n"));
    let out = table(&text, &Q);
    let targets = table(&std::fs::read_to_string(TARGETS).unwrap(), &P);
    let cal = load_robot(CAL);
    let chain = cal.chain();
    assert_eq!(out.len(), 6);
    assert_eq!(out.text_col("id").unwrap(), targets.text_col("id").unwrap());
    for i in 0..out.len() {
        assert_eq!(&out.text_col("status").unwrap()[i], "ok");
        assert!(out.col("residual")[i] < 1e-6);
        let f = chain.fk(&cal.joints_in(&row_of(&out, &Q, i)));
        let want = pose_frame(&cal, row_of(&targets, &P, i).try_into().unwrap());
        assert!((f.p - want.p).norm() < 1e-6);
    }
}

#[test]
fn log_format_flags_read_foreign_target_files_to_the_same_answer() {
    let plain = compensate_cal_stdout(&[TARGETS]);
    let foreign = compensate_cal_stdout(&[
        "--columns",
        "id=name,x=X [m],y=Y [m],z=Z [m],rx=A,ry=B,rz=C",
        "--decimal",
        "comma",
        "--length-unit",
        "m",
        "tests/data/compensate_targets_semicolon.csv",
    ]);
    let (a, b) = (table(&plain, &Q), table(&foreign, &Q));
    assert_eq!(a.text_col("id"), b.text_col("id"));
    for c in Q {
        for (x, y) in a.col(c).iter().zip(b.col(c)) {
            assert!((x - y).abs() < 1e-9, "{c}: {x} vs {y}");
        }
    }
    // Bad input through the log format path names the line too.
    compensate_cal()
        .args([
            "--delimiter",
            "comma",
            "tests/data/compensate_bad_orientation.csv",
        ])
        .assert()
        .code(2)
        .stderr(predicate::str::contains(
            "compensate_bad_orientation.csv:3 (column 'ry'): orientation ry = 97.5 deg",
        ));
}

#[test]
fn start_joints_may_be_given_on_some_rows_only() {
    let text = compensate_cal_stdout(&["tests/data/compensate_some_joints.csv"]);
    let t = table(&text, &Q);
    assert_eq!(t.text_col("status").unwrap(), &["ok", "ok"]);
    // The same answers as without any start joints.
    let plain = table(&compensate_cal_stdout(&[TARGETS]), &Q);
    for c in Q {
        for i in 0..2 {
            assert!((t.col(c)[i] - plain.col(c)[i]).abs() < 1e-6);
        }
    }
}

#[test]
fn pose_redefinition_says_which_form_and_reads_stdin() {
    let input = std::fs::read_to_string(TARGETS).unwrap();
    for (form, name) in [("exact", "pose-exact"), ("linear", "pose-linear")] {
        let out = compensate_cal()
            .args([
                "--nominal",
                NOM,
                "--method",
                "pose",
                "--redefinition",
                form,
                "-",
            ])
            .write_stdin(input.clone())
            .assert()
            .success()
            .stderr(predicate::str::contains(format!(
                "compensate ({name}): 6 targets: 6 ok"
            )));
        let text = stdout_text(&out);
        assert!(text.starts_with(
            "id,x,y,z,rx,ry,rz,method,q1,q2,q3,q4,q5,q6,residual,residual_angle,status\n"
        ));
        let t = table(&text, &P);
        assert!(t.text_col("method").unwrap().iter().all(|m| m == name));
        let worst = t.col("residual").iter().cloned().fold(0.0, f64::max);
        if form == "exact" {
            assert!(worst < 1e-6, "{worst}");
        } else {
            assert!(worst > 1e-6 && worst < 0.01, "{worst}");
        }
    }
}

#[test]
fn joint_programs_need_the_nominal_model_and_are_compensated_with_it() {
    compensate_cal()
        .arg("tests/data/compensate_program.csv")
        .assert()
        .code(2)
        .stderr(
            predicate::str::contains("compensate_program.csv:1")
                .and(predicate::str::contains("--nominal")),
        );
    let text = compensate_cal_stdout(&["--nominal", NOM, "tests/data/compensate_program.csv"]);
    let out = table(&text, &Q);
    let (cal, nom) = (load_robot(CAL), load_robot(NOM));
    let prog = table(
        &std::fs::read_to_string("tests/data/compensate_program.csv").unwrap(),
        &Q,
    );
    let base = |r: &Robot| r.base_frame();
    for i in 0..out.len() {
        let want = base(&nom)
            .inverse()
            .compose(&nom.chain().fk(&nom.joints_in(&row_of(&prog, &Q, i))));
        let got = base(&cal)
            .inverse()
            .compose(&cal.chain().fk(&cal.joints_in(&row_of(&out, &Q, i))));
        assert!((got.p - want.p).norm() < 1e-6);
    }
}

#[test]
fn a_file_written_by_identify_carries_its_nominal_model() {
    // identify -o records the nominal values it replaced; compensate then needs no --nominal,
    // and gives the same bytes as with it, for pose redefinition and for joint programs.
    let dir = tempfile::tempdir().unwrap();
    let cal = dir.path().join("irb2000-calibrated.toml");
    let cal = cal.to_str().unwrap();
    kincal()
        .args([
            "identify",
            "--robot",
            NOM,
            "-o",
            cal,
            "datasets/irb2000-cubes/internal-600.csv",
        ])
        .assert()
        .success();
    let text = std::fs::read_to_string(cal).unwrap();
    assert!(text.contains("[calibration.nominal]"), "{text}");
    assert_eq!(
        load_robot(cal).nominal_from_record().unwrap().chain(),
        load_robot(NOM).chain()
    );
    for args in [
        &["--method", "pose", TARGETS][..],
        &["tests/data/compensate_program.csv"][..],
    ] {
        let mut with = vec!["compensate", "--robot", cal, "--nominal", NOM];
        with.extend_from_slice(args);
        let mut without = vec!["compensate", "--robot", cal];
        without.extend_from_slice(args);
        assert_eq!(stdout_of(&with), stdout_of(&without), "{args:?}");
    }
}

/// `text` (a CSV with rx, ry, rz in roll-pitch-yaw degrees) with rx, ry, rz rewritten as a
/// rotation vector in radians, as a UR controller writes a pose.
fn to_rotvec(text: &str) -> String {
    let mut lines = text.lines();
    let header = lines.next().unwrap();
    let col = |c: &str| header.split(',').position(|h| h == c).unwrap();
    let idx = [col("rx"), col("ry"), col("rz")];
    let mut out = format!("{header}\n");
    for l in lines {
        let mut f: Vec<String> = l.split(',').map(String::from).collect();
        let rpy = idx.map(|i| f[i].parse::<f64>().unwrap().to_radians());
        let v = kincal::kinematics::rotation_vector(&kincal::kinematics::rpy_matrix(rpy));
        for (i, x) in idx.into_iter().zip(v.iter()) {
            f[i] = format!("{x}");
        }
        out.push_str(&f.join(","));
        out.push('\n');
    }
    out
}

#[test]
fn rotation_vector_targets_give_rotation_vector_commands() {
    // Targets as a UR controller writes them (rotation vectors, radians): the pose commands come
    // back the same way, and are the roll-pitch-yaw run's commands rewritten so.
    let rpy = stdout_of(&[
        "compensate",
        "--robot",
        CAL,
        "--nominal",
        NOM,
        "--method",
        "pose",
        TARGETS,
    ]);
    let out = kincal()
        .args([
            "compensate",
            "--robot",
            CAL,
            "--nominal",
            NOM,
            "--method",
            "pose",
        ])
        .args(["--orientation", "rotvec", "--angle-unit", "rad", "-"])
        .write_stdin(to_rotvec(&std::fs::read_to_string(TARGETS).unwrap()))
        .assert()
        .success();
    let got = stdout_text(&out);
    let want = to_rotvec(&rpy);
    let (tw, tg) = (table(&want, &P), table(&got, &P));
    assert_eq!(tw.len(), tg.len());
    for c in P {
        for (a, b) in tw.col(c).iter().zip(tg.col(c)) {
            assert!((a - b).abs() < 1e-9, "{c}: {a} vs {b}");
        }
    }
}

#[test]
fn targets_in_the_wrong_frame_get_a_hint() {
    // The calibrated IRB2000 stands in the measurement frame; the same targets moved 3 m away
    // (as if written in another frame) are all out of reach, and the summary says why.
    let text = std::fs::read_to_string(TARGETS).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap();
    let xi = header.split(',').position(|c| c == "x").unwrap();
    let mut moved = format!("{header}\n");
    for l in lines {
        let mut f: Vec<String> = l.split(',').map(String::from).collect();
        f[xi] = (f[xi].parse::<f64>().unwrap() + 3000.0).to_string();
        moved.push_str(&f.join(","));
        moved.push('\n');
    }
    compensate_cal()
        .arg("-")
        .write_stdin(moved)
        .assert()
        .success()
        .stderr(
            predicate::str::contains("out of the arm's reach")
                .and(predicate::str::contains("[base]")),
        );
    // Reachable targets get no such hint.
    compensate_cal()
        .arg(TARGETS)
        .assert()
        .success()
        .stderr(predicate::str::contains("out of the arm's reach").not());
}

#[test]
fn unreachable_rows_are_reported_and_strict_fails_without_output() {
    let dir = tempfile::tempdir().unwrap();
    let out_path = dir.path().join("out.csv");
    let out_s = out_path.to_str().unwrap();
    compensate_cal()
        .args(["-o", out_s, "tests/data/compensate_unreachable.csv"])
        .assert()
        .success()
        .stderr(
            predicate::str::contains("4 targets: 3 ok, 0 beyond joint limits, 1 unreachable")
                .and(predicate::str::contains("line 4 (id far): unreachable")),
        );
    let t = table(&std::fs::read_to_string(&out_path).unwrap(), &Q);
    assert_eq!(
        t.text_col("status").unwrap(),
        &["ok", "ok", "unreachable", "ok"]
    );
    assert!(t.col("residual")[2] > 1000.0);
    std::fs::remove_file(&out_path).unwrap();
    compensate_cal()
        .args([
            "--strict",
            "-o",
            out_s,
            "tests/data/compensate_unreachable.csv",
        ])
        .assert()
        .code(1)
        .stderr(predicate::str::contains("--strict"));
    assert!(!out_path.exists());
}

#[test]
fn bad_input_exits_2_naming_the_line() {
    let cases: &[(&[&str], &str)] = &[
        (
            &["compensate", "--robot", CAL, "tests/data/compensate_partial_pose.csv"],
            "compensate_partial_pose.csv:1: incomplete pose, missing column rz",
        ),
        (
            &["compensate", "--robot", CAL, "tests/data/compensate_bad_orientation.csv"],
            "compensate_bad_orientation.csv:3 (column 'ry'): orientation ry = 97.5 deg is out of range",
        ),
        (
            &["compensate", "--robot", CAL, "tests/data/compensate_partial_joints.csv"],
            "compensate_partial_joints.csv:2 (column 'q3'): empty field: give every joint of the start guess or none",
        ),
        (
            &["compensate", "--robot", CAL, "tests/data/compensate_no_columns.csv"],
            "no pose and no joint columns",
        ),
        (
            &["compensate", "--robot", CAL, "tests/data/compensate_five_joints.csv"],
            "has 6 joints but the log has 5 joint columns",
        ),
        (
            &[
                "compensate",
                "--robot",
                CAL,
                "--nominal",
                "tests/data/compensate_5dof.toml",
                TARGETS,
            ],
            "has 5 joints but the calibrated robot",
        ),
        (
            &["compensate", "--robot", CAL, "--method", "pose", TARGETS],
            "has no [calibration.nominal] record",
        ),
        (
            &[
                "compensate",
                "--robot",
                CAL,
                "--redefinition",
                "linear",
                TARGETS,
            ],
            "--redefinition is a form of --method pose",
        ),
        (
            &["compensate", "--robot", CAL, "--start", "1,2", TARGETS],
            "--start: the robot has 6 joints but 2 values were given",
        ),
    ];
    for (args, msg) in cases {
        kincal()
            .args(*args)
            .assert()
            .code(2)
            .stdout(predicate::str::is_empty())
            .stderr(predicate::str::contains(*msg));
    }
    // A bad row after good ones: no output file.
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out.csv");
    compensate_cal()
        .args([
            "-o",
            out.to_str().unwrap(),
            "tests/data/compensate_bad_orientation.csv",
        ])
        .assert()
        .code(2);
    assert!(!out.exists());
}

// ---------------------------------------------------------------------------------------------
// The closed loop: `kincal simulate` (a robot with known errors, tracker points with 10 um noise),
// `kincal identify`, `kincal compensate` on held-out targets, and the true robot moved with the
// output.

/// The identification's own predicted 3D RMS position error at the configurations `held`: its
/// covariance `s^2 (J^T J)^-1` over the parameters it identified (those with a `std` in its
/// report), propagated to each tool point.
fn predicted_error(
    calibrated: &Robot,
    report: &serde_json::Value,
    log: &Path,
    held: &[Vec<f64>],
) -> f64 {
    let (chain, params) = calibrated.compile();
    let names: Vec<&str> = report["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|p| p["std"].is_number())
        .map(|p| p["name"].as_str().unwrap())
        .collect();
    let elements: Vec<usize> = names
        .iter()
        .map(|n| params.iter().find(|p| p.name == *n).unwrap().element)
        .collect();
    let n = elements.len();
    let t = kincal::io::read_table(
        &kincal::io::Input::Path(log.to_path_buf()),
        &TableSpec::required(&["q1", "q2", "q3", "q4", "q5", "q6", "x", "y", "z"]),
    )
    .unwrap();
    let mut data = Points::new(6);
    for i in 0..t.len() {
        let q = calibrated.joints_in(&row_of(&t, &Q, i));
        let u = calibrated.units;
        let p = Vector3::new(
            u.len_in(t.col("x")[i]),
            u.len_in(t.col("y")[i]),
            u.len_in(t.col("z")[i]),
        );
        data.push(&q, p);
    }
    let problem = PointProblem {
        chain: &chain,
        params: elements.clone(),
        data: &data,
        weight: 0.0,
    };
    let ne = normal_equations(&problem, &vec![0.0; n]);
    let s2 = ne.ssr / (ne.rows - n) as f64;
    let cov = ne.jtj.clone().try_inverse().unwrap() * s2;
    let mut tw = vec![Twist::default(); n];
    let mut var = 0.0;
    for q in held {
        chain.fk_jacobian(q, &elements, &mut tw);
        let mut j = DMatrix::zeros(3, n);
        for (k, t) in tw.iter().enumerate() {
            for a in 0..3 {
                j[(a, k)] = t.lin[a];
            }
        }
        var += (&j * &cov * j.transpose()).trace();
    }
    (var / held.len() as f64).sqrt()
}

/// A frame as a row x, y, z, rx, ry, rz in the units `u` of a robot file.
fn pose_row(u: Units, f: &Frame) -> Vec<f64> {
    let p = f.to_pose();
    vec![
        u.len_out(p[0]),
        u.len_out(p[1]),
        u.len_out(p[2]),
        u.ang_out(p[3]),
        u.ang_out(p[4]),
        u.ang_out(p[5]),
    ]
}

/// Writes `rows` under the columns `id` (t0, t1, ...) and `header` to the CSV file `path`.
fn write_csv(path: &Path, header: &[&str], rows: &[Vec<f64>]) {
    let mut s = format!("id,{}\n", header.join(","));
    for (i, r) in rows.iter().enumerate() {
        s.push_str(&format!("t{i}"));
        for v in r {
            s.push_str(&format!(",{}", kincal::io::fmt_num(*v)));
        }
        s.push('\n');
    }
    std::fs::write(path, s).unwrap();
}

#[test]
fn identified_robot_moved_with_the_output_arrives_within_the_predicted_error() {
    let dir = tempfile::tempdir().unwrap();
    let path = |f: &str| dir.path().join(f).to_str().unwrap().to_string();
    let nominal = load_robot(NOM);
    // A robot with errors of up to 1 mm and 0.1 deg on its identification set, placed in a
    // tracker frame; 300 tracker points with 10 um noise per axis.
    kincal()
        .args([
            "simulate",
            "--robot",
            NOM,
            "--measure",
            "points",
            "--error-scale",
            "1,0.1",
            "--base",
            "1500,-400,200,0,0,30",
            "--count",
            "300",
            "--noise",
            "0.01",
            "--seed",
            "2026",
            "--truth",
            &path("truth.json"),
            "-o",
            &path("log.csv"),
        ])
        .assert()
        .success();
    let errors =
        kincal::simulate::errors::read_errors_json(Path::new(&path("truth.json")), &nominal)
            .unwrap();
    let truth = kincal::simulate::errors::apply_errors(&nominal, &errors).unwrap();
    kincal()
        .args([
            "identify",
            "--robot",
            NOM,
            "-o",
            &path("calibrated.toml"),
            "--report",
            &path("report.json"),
            &path("log.csv"),
        ])
        .assert()
        .success();
    let calibrated = load_robot(path("calibrated.toml"));
    let report = read_json(path("report.json"));
    let tc = truth.chain();
    let nc = nominal.chain();

    // Held-out targets: true poses at other configurations, well inside the limits.
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(77);
    let limits = truth.limits_internal();
    let held: Vec<Vec<f64>> = (0..100)
        .map(|_| {
            limits
                .iter()
                .map(|l| {
                    let [lo, hi] = l.unwrap();
                    let (m, h) = (0.5 * (lo + hi), 0.3 * (hi - lo).min(4.0));
                    rng.gen_range(m - h..m + h)
                })
                .collect()
        })
        .collect();
    let predicted = predicted_error(&calibrated, &report, Path::new(&path("log.csv")), &held);
    let u = nominal.units;
    let target_frames: Vec<Frame> = held.iter().map(|q| tc.fk(q)).collect();
    let target_rows: Vec<Vec<f64>> = target_frames.iter().map(|f| pose_row(u, f)).collect();
    let targets = path("targets.csv");
    write_csv(Path::new(&targets), &P, &target_rows);
    let cal_s = path("calibrated.toml");

    // Where the true robot goes with joints from a run of compensate.
    let arrival = |text: &str| -> Vec<f64> {
        let t = table(text, &Q);
        let st = t.text_col("status").unwrap();
        assert!(st.iter().all(|s| s == "ok"), "{text}");
        (0..t.len())
            .map(|i| {
                let q = nominal.joints_in(&row_of(&t, &Q, i));
                (tc.fk(&q).p - target_frames[i].p).norm()
            })
            .collect()
    };
    let compensated = arrival(&stdout_of(&[
        "compensate",
        "--robot",
        &cal_s,
        "--nominal",
        NOM,
        &targets,
    ]));
    // Uncompensated: the nominal controller's own inverse kinematics, with the targets placed
    // in its frame as well as the identification could place them (the calibrated base), so
    // that what remains is the kinematic error alone.
    let to_nominal = nominal
        .base_frame()
        .compose(&calibrated.base_frame().inverse());
    let nominal_rows: Vec<Vec<f64>> = target_frames
        .iter()
        .map(|f| pose_row(u, &to_nominal.compose(f)))
        .collect();
    let nominal_targets = path("nominal_targets.csv");
    write_csv(Path::new(&nominal_targets), &P, &nominal_rows);
    let naive = arrival(&stdout_of(&[
        "compensate",
        "--robot",
        NOM,
        &nominal_targets,
    ]));
    let (after, before) = (rms(&compensated), rms(&naive));
    eprintln!(
        "joint: 3D RMS {before:.4} mm uncompensated, {after:.5} mm compensated, {predicted:.5} mm predicted"
    );
    assert!(before > 1.0, "{before}");
    assert!(after < 0.020, "{after}");
    assert!(after < 2.0 * predicted, "{after} vs predicted {predicted}");

    // Pose redefinition, closing the loop through the nominal controller's inverse kinematics,
    // in the configuration compensate predicts for it (its joints rounded to whole degrees, as
    // a controller's configuration data would give it).
    for form in ["exact", "linear"] {
        let text = stdout_of(&[
            "compensate",
            "--robot",
            &cal_s,
            "--nominal",
            NOM,
            "--method",
            "pose",
            "--redefinition",
            form,
            &targets,
        ]);
        let t = table(&text, &[&P[..], &Q[..]].concat());
        let errs: Vec<f64> = (0..t.len())
            .map(|i| {
                let command = pose_frame(&nominal, row_of(&t, &P, i).try_into().unwrap());
                let config: Vec<f64> = row_of(&t, &Q, i).iter().map(|v| v.round()).collect();
                let start = nominal.joints_in(&config);
                let r = ik::solve(&nc, &command, &start, ik::Target::Pose, &Default::default());
                assert!(r.position_error < 1e-6);
                (tc.fk(&r.q).p - target_frames[i].p).norm()
            })
            .collect();
        let e = rms(&errs);
        let mut sorted = errs.clone();
        sorted.sort_by(f64::total_cmp);
        let median = sorted[sorted.len() / 2];
        eprintln!(
            "pose-{form}: 3D RMS {e:.5} mm, median {median:.5} mm (compensate's predicted residual RMS {:.5} mm)",
            rms(t.col("residual"))
        );
        if form == "exact" {
            assert!(e < 0.020, "{form}: {e}");
            assert!(e < 2.0 * predicted, "{form}: {e}");
        } else {
            // The paper's one linear step: second order in the errors, so a few micrometres
            // typically, but up to a millimetre near wrist singularities, where the joints for
            // the redefined pose differ most from those for the desired one. The `residual`
            // column says so row by row.
            assert!(median < 0.020, "{form}: median {median}");
            for (a, r) in errs.iter().zip(t.col("residual")) {
                assert!((a - r).abs() < 0.020, "{a} vs predicted {r}");
            }
        }
    }
}
