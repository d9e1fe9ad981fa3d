//! A payload per log row (issue 18), through the binary: a UR5 with known link masses and gravity
//! compliance carries 0, 2 and 5 kg; the truth file measures it (`kincal fk` and `kincal simulate
//! --configurations`, both reading the `payload` columns), `identify` recovers the compliances,
//! a fit that ignores the column is worse on rows with another payload, `compensate` inverts the
//! deflection under each target's payload, and the payload columns' bad input exits 2.

mod common;

use common::model_truth::*;
use common::*;
use kincal::measure::Measurements;
use kincal::measure::Points;
use kincal::model::{record, ErrorModel, ModelSpec};
use kincal::robot::Robot;
use rand::{Rng, SeedableRng};
use std::path::Path;

/// Link masses (kg) and centres of mass (mm, in the link frames) of a UR5, roughly as its
/// maker gives them.
const MASSES: [(f64, [f64; 3]); 6] = [
    (3.7, [0.0, -25.0, 0.0]),
    (8.4, [212.0, 0.0, 113.0]),
    (2.3, [150.0, 0.0, 26.0]),
    (1.2, [0.0, 10.0, 0.0]),
    (1.2, [0.0, -10.0, 0.0]),
    (0.25, [0.0, 0.0, -20.0]),
];

/// The payload centre (mm, tool frame) of every loaded row.
const CENTRE: [f64; 3] = [0.0, 30.0, 80.0];

/// The library UR5 with `mass` and `com` in each `[[joint]]` table.
fn nominal_text() -> String {
    let text = std::fs::read_to_string(robot_path("ur5-gts3800.toml")).unwrap();
    let mut out = String::new();
    let mut k = 0;
    for line in text.lines() {
        out.push_str(line);
        out.push('\n');
        if line.starts_with("[[joint]]") {
            let (m, c) = MASSES[k];
            out.push_str(&format!(
                "mass = {m}\ncom = [{}, {}, {}]\n",
                c[0], c[1], c[2]
            ));
            k += 1;
        }
    }
    assert_eq!(k, 6);
    out
}

/// The nominal robot with masses (written to `dir`) and a truth robot: geometric errors and
/// one compliance per joint (1e-5 to 3e-5 rad per N m) over the ranges of `q`.
fn robots(dir: &Path, q: &[Vec<f64>]) -> (String, String, Robot) {
    let nominal_path = write(dir, "nominal.toml", &nominal_text());
    let nominal = load_robot(&nominal_path);
    let mut t = nominal.clone();
    for (name, e) in [("a2", 0.3), ("d4", -0.2), ("theta3", 0.02)] {
        let v = t.get_param(name).unwrap();
        t.set_param(name, v + e).unwrap();
    }
    let mut pts = Points::new(6);
    for r in q {
        pts.push(&nominal.joints_in(r), Default::default());
    }
    let spec = ModelSpec::parse("geometric+compliance").unwrap();
    let mut model = ErrorModel::for_data(&nominal, &spec, &Measurements::Points(pts)).unwrap();
    assert!(model.uses_payload());
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    for c in model.coef.iter_mut() {
        *c = rng.gen_range(1e-5..3e-5);
    }
    let mut cal = toml::Table::new();
    cal.insert("nominal".into(), Robot::nominal_record(&nominal, &t).into());
    t.calibration = Some(cal);
    t.model = Some(record::record_of(&nominal, &model));
    let truth_path = write(dir, "truth.toml", &t.to_toml_string());
    let truth = load_robot(&truth_path);
    (nominal_path, truth_path, truth)
}

/// Joints (deg) with a payload column: row i carries `loads[i % loads.len()]` kg at [`CENTRE`].
fn joints_payload_csv(q: &[Vec<f64>], loads: &[f64]) -> String {
    let mut s = String::from("q1,q2,q3,q4,q5,q6,payload,payload_x,payload_y,payload_z\n");
    for (i, r) in q.iter().enumerate() {
        let v: Vec<String> = r.iter().map(|x| format!("{x}")).collect();
        let m = loads[i % loads.len()];
        let c = if m == 0.0 { [0.0; 3] } else { CENTRE };
        s.push_str(&format!("{},{m},{},{},{}\n", v.join(","), c[0], c[1], c[2]));
    }
    s
}

/// Identify `log` with compliance; the calibrated file and the report.
fn identify(dir: &Path, nominal: &str, log: &str, name: &str) -> (String, serde_json::Value) {
    let cal = dir.join(format!("{name}.toml")).display().to_string();
    let report = dir.join(format!("{name}.json")).display().to_string();
    let (code, _, err) = run_kincal(&[
        "identify",
        "--robot",
        nominal,
        "--model",
        "geometric+compliance",
        "--ridge-maps",
        "0",
        "--params",
        "default",
        "-o",
        &cal,
        "--report",
        &report,
        log,
    ]);
    assert_eq!(code, 0, "{err}");
    (cal, read_json(&report))
}

/// The compliance coefficients of a robot file's `[model.coefficients]` (file units).
fn compliances(robot: &Robot) -> Vec<(String, f64)> {
    robot
        .model
        .as_ref()
        .unwrap()
        .coefficients
        .iter()
        .filter(|(k, _)| k.starts_with('c'))
        .map(|(k, v)| (k.clone(), *v))
        .collect()
}

fn identified(rep: &serde_json::Value) -> Vec<String> {
    rep["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["name"].as_str().unwrap().to_string())
        .collect()
}

#[test]
fn per_row_payloads_are_identified_matter_on_other_payloads_and_are_compensated() {
    let dir = tempfile::tempdir().unwrap();
    let q = configs(300, 1);
    let (nominal, truth_path, truth) = robots(dir.path(), &q);
    let joints = write(
        dir.path(),
        "joints.csv",
        &joints_payload_csv(&q, &[0.0, 2.0, 5.0]),
    );
    let log_text = stdout_of(&["fk", "--robot", &truth_path, &joints]);
    assert!(log_text.starts_with("q1,q2,q3,q4,q5,q6,payload,payload_x,payload_y,payload_z,x,"));
    let log = write(dir.path(), "log.csv", &log_text);

    // Noise-free: the compliances come back to 1e-6 (relative), the fit to the noise floor.
    let (cal, rep) = identify(dir.path(), &nominal, &log, "cal");
    let after = rep["fit"]["rms_after"].as_f64().unwrap();
    assert!(after < 1e-6, "train RMS {after} mm");
    let names = identified(&rep);
    let fitted = load_robot(&cal);
    let got: std::collections::BTreeMap<String, f64> = compliances(&fitted).into_iter().collect();
    let mut checked = 0;
    for (name, v) in compliances(&truth) {
        if !names.contains(&name) {
            continue;
        }
        let g = got.get(&name).copied().unwrap_or(0.0);
        eprintln!("{name}: fitted {g}, truth {v}");
        assert!(
            (g - v).abs() <= 1e-6 * v.abs(),
            "{name}: fitted {g}, truth {v}"
        );
        checked += 1;
    }
    // c1 (a vertical axis) carries no gravity torque, and c6 turns the tool point about itself;
    // c2..c5 are seen.
    assert!(
        checked >= 4,
        "only {checked} compliances identified: {names:?}"
    );

    // The same log with the payload columns renamed (so not read): a fit that ignores the payload.
    let blind = log_text.replacen(
        "payload,payload_x,payload_y,payload_z",
        "load,load_x,load_y,load_z",
        1,
    );
    let blind = write(dir.path(), "blind.csv", &blind);
    let (cal_blind, rep_blind) = identify(dir.path(), &nominal, &blind, "blind");
    let blind_rms = rep_blind["fit"]["rms_after"].as_f64().unwrap();
    assert!(
        blind_rms > 100.0 * after.max(1e-9),
        "{blind_rms} vs {after}"
    );

    // Held-out rows with another payload (8 kg), inside the fitted ranges.
    let fresh: Vec<Vec<f64>> = inside_ranges(configs(60, 2), &q);
    assert!(fresh.len() > 30);
    let heavy = write(dir.path(), "heavy.csv", &joints_payload_csv(&fresh, &[8.0]));
    let plain = write(dir.path(), "plain.csv", &joints_csv(&fresh));
    let true_heavy = stdout_of(&["fk", "--robot", &truth_path, &heavy]);
    let d_model = max_distance(
        &xyz(&stdout_of(&["fk", "--robot", &cal, &heavy])),
        &xyz(&true_heavy),
    );
    let d_blind = max_distance(
        &xyz(&stdout_of(&["fk", "--robot", &cal_blind, &plain])),
        &xyz(&true_heavy),
    );
    eprintln!("held out at 8 kg: {d_model} mm with the payload, {d_blind} mm ignoring it");
    assert!(d_model < 1e-5, "with the payload: {d_model} mm");
    assert!(
        d_blind > 0.05 && d_blind > 1000.0 * d_model,
        "ignoring the payload: {d_blind} mm (with it {d_model} mm)"
    );

    // compensate: pose targets the truth reaches at `fresh` under 8 kg, with the payload columns;
    // the truth at the commands, under the same payload, lands on them.
    let mut t = String::from("x,y,z,rx,ry,rz,payload,payload_x,payload_y,payload_z\n");
    for line in true_heavy.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        t.push_str(&format!("{},{}\n", f[10..16].join(","), f[6..10].join(",")));
    }
    let targets = write(dir.path(), "targets.csv", &t);
    let land = |targets: &str| {
        let (code, out, err) =
            run_kincal(&["compensate", "--robot", &cal, "--method", "joint", targets]);
        assert_eq!(code, 0, "{err}");
        let cmd = columns(&out, &["q1", "q2", "q3", "q4", "q5", "q6"]);
        let cmd_csv = joints_payload_csv(&cmd, &[8.0]);
        let cmd_path = write(dir.path(), "commands.csv", &cmd_csv);
        let arrived = stdout_of(&["fk", "--robot", &truth_path, &cmd_path]);
        max_distance(&xyz(&arrived), &xyz(&true_heavy))
    };
    let d = land(&targets);
    assert!(
        d < 1e-5,
        "compensated commands land {d} mm from the targets"
    );
    // Without the payload column the inverse takes out the unloaded deflection: far off.
    let unloaded = t.replacen("payload,payload_x,payload_y,payload_z", "a,b,c,e", 1);
    let d0 = land(&write(dir.path(), "targets0.csv", &unloaded));
    eprintln!("compensated: {d} mm with the payload column, {d0} mm without");
    assert!(d0 > 0.05, "without the payload column: {d0} mm");
}

#[test]
fn noisy_payload_logs_recover_the_compliances_within_a_few_std() {
    let dir = tempfile::tempdir().unwrap();
    let q = configs(400, 3);
    let (nominal, truth_path, truth) = robots(dir.path(), &q);
    let joints = write(
        dir.path(),
        "joints.csv",
        &joints_payload_csv(&q, &[0.0, 2.0, 5.0]),
    );
    // simulate reads the payload of each configuration and writes it to the log.
    let log = dir.path().join("log.csv").display().to_string();
    let (code, _, err) = run_kincal(&[
        "simulate",
        "--robot",
        &truth_path,
        "--configurations",
        &joints,
        "--measure",
        "points",
        "--noise",
        "0.01",
        "--seed",
        "4",
        "-o",
        &log,
    ]);
    assert_eq!(code, 0, "{err}");
    let text = std::fs::read_to_string(&log).unwrap();
    assert!(
        text.lines()
            .next()
            .unwrap()
            .ends_with(",payload,payload_x,payload_y,payload_z"),
        "{}",
        text.lines().next().unwrap()
    );
    let (_, rep) = identify(dir.path(), &nominal, &log, "cal");
    let truth: std::collections::BTreeMap<String, f64> = compliances(&truth).into_iter().collect();
    let mut checked = 0;
    for p in rep["parameters"].as_array().unwrap() {
        let name = p["name"].as_str().unwrap();
        let Some(&v) = truth.get(name) else { continue };
        let fitted = p["nominal"].as_f64().unwrap() + p["error"].as_f64().unwrap();
        let std = p["std"].as_f64().unwrap();
        eprintln!("{name}: fitted {fitted} +- {std}, truth {v}");
        assert!(std > 0.0, "{name}: std {std}");
        assert!(
            (fitted - v).abs() < 5.0 * std,
            "{name}: fitted {fitted} +- {std}, truth {v}"
        );
        checked += 1;
    }
    assert!(checked >= 4, "{checked} compliances checked");
}

#[test]
fn bad_payload_columns_exit_2_naming_the_line_and_what_to_change() {
    let dir = tempfile::tempdir().unwrap();
    let nominal = write(dir.path(), "nominal.toml", &nominal_text());
    let row = "0,-90,90,-90,90,0";
    for (header, values, expect) in [
        ("payload", "-1", "log.csv:2"),
        ("payload", "1e9", "from 0 to"),
        ("payload", "nan", "finite"),
        (
            "payload_x,payload_y,payload_z",
            "0,0,1",
            "no 'payload' column",
        ),
        (
            "payload,payload_x",
            "1,0",
            "payload_x, payload_y and payload_z together",
        ),
        (
            "payload,payload_x,payload_y,payload_z",
            "1,1e300,0,0",
            "robot reaches",
        ),
    ] {
        let log = write(
            dir.path(),
            "log.csv",
            &format!("q1,q2,q3,q4,q5,q6,{header}\n{row},{values}\n"),
        );
        for cmd in ["fk", "compensate"] {
            let (code, out, err) = run_kincal(&[cmd, "--robot", &nominal, &log]);
            if cmd == "compensate" {
                // joints alone are a program and need a nominal model: check the header errors.
                if code == 2 && err.contains("[calibration.nominal]") {
                    continue;
                }
            }
            assert_eq!(code, 2, "{cmd} {header}={values}: {out}{err}");
            assert!(err.contains(expect), "{cmd} {header}={values}: {err}");
            assert!(!err.contains("panicked"), "{err}");
        }
    }
    // identify and evaluate read point logs with a payload column the same way.
    let log = write(
        dir.path(),
        "points.csv",
        "q1,q2,q3,q4,q5,q6,x,y,z,payload\n0,-90,90,-90,90,0,1,2,3,-2\n",
    );
    for args in [
        vec![
            "identify",
            "--robot",
            &nominal,
            "--model",
            "geometric+compliance",
            &log,
        ],
        vec!["evaluate", "--robot", &nominal, &log],
    ] {
        let (code, _, err) = run_kincal(&args);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(
            err.contains("points.csv:2") && err.contains("payload"),
            "{err}"
        );
    }
}

#[test]
fn a_payload_column_the_model_does_not_use_is_a_warning() {
    let dir = tempfile::tempdir().unwrap();
    let joints = write(
        dir.path(),
        "joints.csv",
        "q1,q2,q3,q4,q5,q6,payload\n0,-90,90,-90,90,0,3\n",
    );
    // A geometric robot: no compliance term.
    let (code, out, err) = run_kincal(&["fk", "--robot", &robot_arg("ur5-gts3800.toml"), &joints]);
    assert_eq!(code, 0, "{err}");
    assert!(out.lines().count() == 2);
    assert!(
        err.contains("'payload' column has no effect") && err.contains("add compliance"),
        "{err}"
    );
    // Compliance with lumped unit masses: the payload has no coefficient.
    let q = configs(120, 6);
    let truth = truth(&q, "geometric+compliance@2-3");
    let truth_path = write(dir.path(), "truth.toml", &truth.to_toml_string());
    let jp = write(dir.path(), "jp.csv", &joints_payload_csv(&q, &[0.0, 5.0]));
    let log = write(
        dir.path(),
        "log.csv",
        &stdout_of(&["fk", "--robot", &truth_path, &jp]),
    );
    let (code, _, err) = run_kincal(&[
        "identify",
        "--robot",
        &robot_arg("ur5-gts3800.toml"),
        "--model",
        "geometric+compliance@2-3",
        &log,
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(
        err.contains("has no effect") && err.contains("lumped unit masses"),
        "{err}"
    );
}

/// The `--model` grammar on hostile input: every malformed or absurd model exits 2 with what to
/// change, never a panic, a hang or an allocation failure.
#[test]
fn hostile_model_strings_exit_2_with_the_fault_named() {
    let dir = tempfile::tempdir().unwrap();
    let robot = robot_arg("ur5-gts3800.toml");
    let log = dir.path().join("log.csv").display().to_string();
    let (code, _, err) = run_kincal(&[
        "simulate",
        "--robot",
        &robot,
        "--measure",
        "points",
        "--count",
        "60",
        "--seed",
        "1",
        "--noise",
        "0.01",
        "-o",
        &log,
    ]);
    assert_eq!(code, 0, "{err}");
    for (model, expect) in [
        ("tilt@J", "'J' is not a joint number"),
        ("complience", "unknown term 'complience'"),
        ("", "empty model"),
        ("+", "unknown term ''"),
        ("geometric++compliance", "unknown term ''"),
        ("auto+compliance", "unknown term 'auto'"),
        ("harmonics:", "harmonic order ''"),
        ("harmonics:,", "harmonic order ''"),
        ("harmonics:0", "from 1 to 1000"),
        ("harmonics:-1", "from 1 to 1000"),
        ("harmonics:99999999999", "from 1 to 1000"),
        ("spline:", "knot spacing ''"),
        ("spline:0", "not a positive number"),
        ("spline:-3", "not a positive number"),
        ("spline:nan", "not a positive number"),
        ("spline:inf", "not a positive number"),
        ("spline:1e-300", "at most 2000"),
        ("spline:1e-9", "give a knot spacing of at least 0.18 deg"),
        ("spline:0.01@1", "at most 2000"),
        ("compliance@", "is not a joint number"),
        ("compliance@0", "'0' is not a joint number"),
        ("compliance@7", "names joint 7"),
        ("compliance@1-64", "has 6 joints"),
        ("compliance@3-1", "runs backwards"),
        ("tilt@1-", "'1-' is not a joint number"),
        ("compliance@1-99999999999999999999", "is not a joint number"),
        ("harmonics:1@-1", "'-1' is not a joint number"),
        ("spline:5@1-6+spline:5@2", "twice"),
        // Too many coefficients for the rows: refused by the equation count, quickly.
        ("spline:0.2", "equations for 10827 free parameters"),
    ] {
        let (code, _, err) = run_kincal(&["identify", "--robot", &robot, "--model", model, &log]);
        assert_eq!(code, 2, "--model '{model}': {err}");
        assert!(err.contains(expect), "--model '{model}': {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
}

/// `[model]` tables in robot files with wrong types, wrong lengths, NaN and absurd values: exit
/// 2 naming the file, line and what is wrong.
#[test]
fn hostile_model_tables_exit_2_with_file_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let base = std::fs::read_to_string(robot_path("ur5-gts3800.toml")).unwrap();
    let joints = write(
        dir.path(),
        "j.csv",
        "q1,q2,q3,q4,q5,q6\n0,-90,90,-90,90,0\n",
    );
    let r6 = "ranges = [[0,1],[0,1],[0,1],[0,1],[0,1],[0,1]]";
    for (extra, expect) in [
        ("[model]\nterms = 5".to_string(), "expected a string"),
        (
            "[model]\nterms = \"compliance\"\ngravity = [0.0, 0.0, 0.0]".into(),
            "gravity must be a non-zero direction",
        ),
        (
            "[model]\nterms = \"compliance\"\ngravity = [nan, 0.0, 1.0]".into(),
            "gravity must be a non-zero direction",
        ),
        (
            "[model]\nterms = \"compliance\"\ngravity = [0.0, 0.0, -1.0, 4.0]".into(),
            "gravity must be a non-zero direction",
        ),
        (
            "[model]\nterms = \"compliance\"\ngravity = \"down\"".into(),
            "invalid type",
        ),
        (
            "[model]\nterms = \"compliance\"\nranges = [[0,1]]".into(),
            "one [min, max] per joint",
        ),
        (
            "[model]\nterms = \"compliance\"\nranges = [[0,1,2],[0,1],[0,1],[0,1],[0,1],[0,1]]"
                .into(),
            "one [min, max] per joint",
        ),
        (
            "[model]\nterms = \"compliance\"\nranges = [[nan,1],[0,1],[0,1],[0,1],[0,1],[0,1]]"
                .into(),
            "one [min, max] per joint",
        ),
        (
            "[model]\nterms = \"compliance\"\n[model.coefficients]\n\"c2.m3\" = 1.0".into(),
            "need the 'ranges'",
        ),
        (
            format!("[model]\nterms = \"compliance\"\n{r6}\n[model.coefficients]\n\"c2.m3\" = nan"),
            "must be a finite number",
        ),
        (
            format!(
                "[model]\nterms = \"compliance\"\n{r6}\n[model.coefficients]\n\"c2.m3\" = \"x\""
            ),
            "invalid type",
        ),
        (
            format!(
                "[model]\nterms = \"compliance\"\n{r6}\n[model.coefficients]\n\"c2.m3\" = 1e308"
            ),
            "beyond 1e4 turns",
        ),
        (
            format!("[model]\nterms = \"compliance\"\n{r6}\n[model.coefficients]\n\"c9\" = 1.0"),
            "no such coefficient",
        ),
        (
            format!("[model]\nterms = \"spline:0.00001\"\n{r6}"),
            "at most 2000",
        ),
        (
            "[model]\nterms = \"compliance\"\n[model.payload]\nmass = -1.0".into(),
            "mass must be a number of kg from 0 to",
        ),
        (
            "[model]\nterms = \"compliance\"\n[model.payload]\nmass = nan".into(),
            "mass must be a number of kg from 0 to",
        ),
        (
            "[model]\nterms = \"compliance\"\n[model.payload]\nmass = 1e300".into(),
            "mass must be a number of kg from 0 to",
        ),
        (
            "[model]\nterms = \"compliance\"\n[model.payload]\nmass = \"heavy\"".into(),
            "invalid type",
        ),
        (
            "[model]\nterms = \"compliance\"\n[model.payload]\ncom = [1.0, 2.0, 3.0]".into(),
            "missing field `mass`",
        ),
        (
            "[model]\nterms = \"compliance\"\n[model.payload]\nmass = 1.0\ncom = [1.0, 2.0]".into(),
            "com must hold three finite numbers",
        ),
        (
            "[model]\nterms = \"compliance\"\n[model.payload]\nmass = 1.0\ncom = [1e308, 0, 0]"
                .into(),
            "robot reaches",
        ),
        (
            "[model]\nterms = \"compliance\"\npayload = 5".into(),
            "invalid type",
        ),
    ] {
        let robot = write(dir.path(), "bad.toml", &format!("{base}\n{extra}\n"));
        let (code, _, err) = run_kincal(&["fk", "--robot", &robot, &joints]);
        assert_eq!(code, 2, "{extra}: {err}");
        assert!(
            err.contains("bad.toml:") && err.contains(expect),
            "{extra}: {err}"
        );
        assert!(!err.contains("panicked"), "{err}");
    }
}

/// compensate with maps, compliance and tilts fitted on a narrow range, on targets far outside
/// it: every target gets a command (the maps left out there), with one warning per joint.
#[test]
fn compensate_outside_the_fitted_ranges_warns_and_completes() {
    let dir = tempfile::tempdir().unwrap();
    let robot = robot_arg("ur5-gts3800.toml");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
    let centre = [0.0, -90.0, 90.0, -90.0, 90.0, 0.0];
    let near: Vec<Vec<f64>> = (0..150)
        .map(|_| {
            centre
                .iter()
                .map(|c| c + rng.gen_range(-30.0..30.0))
                .collect()
        })
        .collect();
    let jr = write(dir.path(), "near.csv", &joints_csv(&near));
    let log = dir.path().join("log.csv").display().to_string();
    let (code, _, err) = run_kincal(&[
        "simulate",
        "--robot",
        &robot,
        "--measure",
        "points",
        "--configurations",
        &jr,
        "--seed",
        "2",
        "--noise",
        "0.01",
        "-o",
        &log,
    ]);
    assert_eq!(code, 0, "{err}");
    let cal = dir.path().join("cal.toml").display().to_string();
    let (code, _, err) = run_kincal(&[
        "identify",
        "--robot",
        &robot,
        "--model",
        "geometric+compliance+tilt+spline:10",
        "-o",
        &cal,
        &log,
    ]);
    assert_eq!(code, 0, "{err}");
    let far: Vec<Vec<f64>> = (0..20)
        .map(|_| (0..6).map(|_| rng.gen_range(-170.0..170.0)).collect())
        .collect();
    let poses = stdout_of(&[
        "fk",
        "--robot",
        &robot,
        &write(dir.path(), "far.csv", &joints_csv(&far)),
    ]);
    let mut t = String::from("x,y,z,rx,ry,rz\n");
    for line in poses.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        t.push_str(&format!("{}\n", f[6..12].join(",")));
    }
    let targets = write(dir.path(), "targets.csv", &t);
    for method in ["joint", "pose"] {
        let (code, out, err) =
            run_kincal(&["compensate", "--robot", &cal, "--method", method, &targets]);
        assert_eq!(code, 0, "{method}: {err}");
        assert_eq!(out.lines().count(), 21, "{method}: {out}");
        assert!(
            err.contains("outside the range") && err.contains("maps are left out"),
            "{err}"
        );
        assert!(!err.contains("panicked"), "{err}");
    }
}

/// The payload reaches the cross-validation folds, leave-campaign-out (two logs, one without the
/// column: its rows carry no payload) and the `--model auto` ladder: noise-free, every held-out
/// error is at the noise floor only if each fold's fit and prediction use each row's payload.
#[test]
fn payloads_reach_the_folds_the_campaigns_and_the_ladder() {
    let dir = tempfile::tempdir().unwrap();
    let q = configs(300, 11);
    let (nominal, truth_path, _) = robots(dir.path(), &q);
    let loaded = write(
        dir.path(),
        "loaded.csv",
        &joints_payload_csv(&q[..200], &[2.0, 5.0]),
    );
    let a = write(
        dir.path(),
        "a.csv",
        &stdout_of(&["fk", "--robot", &truth_path, &loaded]),
    );
    let bare = write(dir.path(), "bare.csv", &joints_csv(&q[200..]));
    let b = write(
        dir.path(),
        "b.csv",
        &stdout_of(&["fk", "--robot", &truth_path, &bare]),
    );
    let report = dir.path().join("r.json").display().to_string();
    let cv = |args: &[&str]| {
        let mut all = vec![
            "identify",
            "--robot",
            &nominal,
            "--ridge-maps",
            "0",
            "--params",
            "default",
            "--report",
            &report,
            "--seed",
            "1",
        ];
        all.extend_from_slice(args);
        let (code, _, err) = run_kincal(&all);
        assert_eq!(code, 0, "{args:?}: {err}");
        read_json(&report)
    };
    let held =
        |r: &serde_json::Value, key: &str| r["cv"][key]["held_out"]["mean"].as_f64().unwrap();
    let r = cv(&["--model", "geometric+compliance", "--cv", "4", &a]);
    let k = held(&r, "k_fold");
    assert!(k < 1e-5, "4-fold held-out mean {k} mm");
    let r = cv(&["--model", "geometric+compliance", "--cv", "3", &a, &b]);
    let (k, lco) = (held(&r, "k_fold"), held(&r, "leave_campaign_out"));
    assert!(
        k < 1e-5 && lco < 1e-5,
        "k-fold {k} mm, leave-campaign-out {lco} mm"
    );
    // The ladder keeps compliance: with the payload it explains everything.
    let r = cv(&["--model", "auto", "--cv", "3", &a]);
    let chosen = r["ladder"]["model"].as_str().unwrap().to_string();
    assert!(chosen.contains("compliance"), "chose {chosen}");
    let k = held(&r, "k_fold");
    assert!(k < 1e-4, "auto: held-out mean {k} mm ({chosen})");
}

/// A touch log with a payload column: touches are fitted and evaluated with the geometric model,
/// so identify and evaluate say the column has no effect (summary and report), and the fit is
/// the same as without the column.
#[test]
fn a_touch_log_with_payload_says_the_column_has_no_effect() {
    let dir = tempfile::tempdir().unwrap();
    let src = root().join("datasets/puma560-planes");
    let text = std::fs::read_to_string(src.join("touches-table2-scale.csv")).unwrap();
    let mut with = String::new();
    for (k, line) in text.lines().enumerate() {
        with.push_str(line);
        with.push_str(if k == 0 { ",payload\n" } else { ",5\n" });
    }
    let log = dir.path().join("touches.csv");
    std::fs::write(&log, with).unwrap();
    let planes = src.join("planes-aligned.toml").display().to_string();
    let robot = robot_arg("puma560.toml");
    let fit = |log: &Path, name: &str| {
        let out = dir.path().join(format!("{name}.toml"));
        let rep = dir.path().join(format!("{name}.json"));
        let (code, _, err) = run_kincal(&[
            "identify",
            "--robot",
            &robot,
            "--planes",
            &planes,
            "-o",
            out.to_str().unwrap(),
            "--report",
            rep.to_str().unwrap(),
            log.to_str().unwrap(),
        ]);
        assert_eq!(code, 0, "{err}");
        let report: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&rep).unwrap()).unwrap();
        (err, report, std::fs::read_to_string(&out).unwrap())
    };
    let (err, report, calibrated) = fit(&log, "with");
    assert!(err.contains("the payload column has no effect"), "{err}");
    let warned = report["warnings"].as_array().unwrap().iter().any(|w| {
        w.as_str()
            .unwrap()
            .contains("the payload column has no effect")
    });
    assert!(warned, "{}", report["warnings"]);
    let (err0, _, calibrated0) = fit(&src.join("touches-table2-scale.csv"), "without");
    assert!(!err0.contains("payload"), "{err0}");
    // The same parameters (the record's file names differ).
    let values = |t: &str| -> Vec<String> {
        t.lines()
            .filter(|l| !l.contains("touches") && !l.contains(".csv"))
            .map(str::to_string)
            .collect()
    };
    assert_eq!(values(&calibrated), values(&calibrated0));
    let (code, _, err) = run_kincal(&[
        "evaluate",
        "--robot",
        &robot,
        "--planes",
        &planes,
        log.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("the payload column has no effect"), "{err}");
}
