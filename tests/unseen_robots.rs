//! `identify --model auto` on simulated stand-ins for the robots of issue 18 that kincal has no
//! data of (docs/models.md, "Simulated stand-ins for the robots we have not seen"), through the
//! binary: an IRB 120 whose joints and links deflect under gravity (compliance and link tilts)
//! must get a rung with tilts and come within a few standard errors of the truth model's
//! held-out error; a 7-axis arm with little data must climb what the data carries, skip the rest
//! with a reason and exit 0.

mod common;

use common::{data_arg, read_json, robot_arg, stdout_json, stdout_of};
use std::path::Path;

/// Simulate `count` points of `truth` (geometric errors `scale`, noise `noise`) into `dir`:
/// the training log (seed 1, whose truth JSON fixes the errors) or, with `errors`, a log of the
/// same true robot at other configurations (seed 2).
fn simulate(
    dir: &Path,
    name: &str,
    truth: &str,
    count: usize,
    noise: &str,
    errors: Result<&str, &str>,
) -> String {
    let log = dir.join(name).display().to_string();
    let truth_json = dir.join("truth.json").display().to_string();
    let count = count.to_string();
    let mut args = vec![
        "simulate",
        "-q",
        "--robot",
        truth,
        "--measure",
        "points",
        "--count",
        &count,
        "--noise",
        noise,
        "-o",
        &log,
    ];
    match errors {
        Err(scale) => args.extend([
            "--error-scale",
            scale,
            "--seed",
            "1",
            "--truth",
            &truth_json,
        ]),
        Ok(e) => args.extend(["--errors", e, "--seed", "2"]),
    }
    stdout_of(&args);
    log
}

/// Identify `model` on `log` (nominal robot `robot`): the calibrated file and the report.
fn identify(
    dir: &Path,
    tag: &str,
    robot: &str,
    model: &str,
    log: &str,
) -> (String, serde_json::Value) {
    let cal = dir.join(format!("{tag}.toml")).display().to_string();
    let rep = dir.join(format!("{tag}.json")).display().to_string();
    stdout_of(&[
        "identify", "-q", "--robot", robot, "--model", model, "-o", &cal, "--report", &rep, log,
    ]);
    (cal.clone(), read_json(&rep))
}

/// Held-out mean 3D error of `cal` on `test` and its standard error.
fn held_out(robot: &str, cal: &str, test: &str) -> (f64, f64) {
    let r = stdout_json(&[
        "evaluate",
        "--robot",
        robot,
        "--calibrated",
        cal,
        "--keep-base",
        "--json",
        test,
    ]);
    let e = &r["calibrated"]["3d"];
    let n = r["calibrated"]["count"].as_f64().unwrap();
    (
        e["mean"].as_f64().unwrap(),
        e["std"].as_f64().unwrap() / n.sqrt(),
    )
}

#[test]
fn auto_finds_the_tilts_of_an_irb120_and_reaches_the_truth_floor() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let robot = data_arg("irb120_reflector.toml");
    let truth = data_arg("irb120_truth.toml");
    let train = simulate(d, "train.csv", &truth, 400, "0.03", Err("0.1,0.01"));
    let errors = d.join("truth.json").display().to_string();
    let test = simulate(d, "test.csv", &truth, 200, "0.03", Ok(&errors));

    let (auto, report) = identify(d, "auto", &robot, "auto", &train);
    let ladder = &report["ladder"];
    let rungs = ladder["rungs"].as_array().unwrap();
    let names: Vec<&str> = rungs.iter().map(|r| r["model"].as_str().unwrap()).collect();
    assert_eq!(
        &names[..3],
        [
            "geometric",
            "geometric+compliance",
            "geometric+compliance+tilt"
        ],
        "{ladder}"
    );
    // The tilts earn their place: beyond one standard error of compliance alone, carried up.
    let kf = |i: usize| {
        let k = &rungs[i]["cv"]["k_fold"];
        (
            k["held_out"]["mean"].as_f64().unwrap(),
            k["mean_se"].as_f64().unwrap(),
        )
    };
    assert!(kf(2).0 + kf(2).1 < kf(1).0, "{ladder}");
    assert!(rungs[2].get("set_aside").is_none(), "{ladder}");
    let chosen = ladder["model"].as_str().unwrap();
    assert!(chosen.contains("+tilt"), "{chosen}");
    assert!(rungs[3..]
        .iter()
        .all(|r| r["model"].as_str().unwrap().contains("+tilt")));

    // On fresh poses: far better than geometric, within 3 standard errors of the truth's model
    // fitted on the same data (the floor the noise leaves).
    let (geo, _) = identify(d, "geo", &robot, "geometric", &train);
    let (floor, _) = identify(d, "floor", &robot, "geometric+compliance+tilt", &train);
    let (g, _) = held_out(&robot, &geo, &test);
    let (f, se) = held_out(&robot, &floor, &test);
    let (a, _) = held_out(&robot, &auto, &test);
    assert!(a <= f + 3.0 * se, "auto {a} vs floor {f} +- {se}");
    assert!(g - a > 0.8 * (g - f), "geometric {g}, auto {a}, floor {f}");
}

#[test]
fn a_seven_axis_arm_with_little_data_climbs_what_the_data_carries() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let robot = robot_arg("barrett_wam.toml");
    let truth = data_arg("wam_truth.toml");
    // 25 points, 75 equations: geometric (40 free) and compliance fit, the tilt rung's free
    // parameters do not; it is skipped with the reason and the ladder stops there.
    let train = simulate(d, "small.csv", &truth, 25, "1.6", Err("0.5,0.05"));
    let (_, report) = identify(d, "small", &robot, "auto", &train);
    let ladder = &report["ladder"];
    let rungs = ladder["rungs"].as_array().unwrap();
    assert!(!rungs.is_empty() && rungs.len() <= 2, "{ladder}");
    let skipped = ladder["skipped"].as_array().unwrap();
    assert_eq!(skipped.len(), 1, "{ladder}");
    assert_eq!(skipped[0]["model"], "geometric+compliance+tilt");
    assert!(
        skipped[0]["reason"]
            .as_str()
            .unwrap()
            .contains("equations of 25 training measurements"),
        "{ladder}"
    );
    // Nothing worse than geometric on the held-out folds is chosen.
    let mean = |r: &serde_json::Value| r["cv"]["k_fold"]["held_out"]["mean"].as_f64().unwrap();
    let chosen = ladder["chosen"].as_u64().unwrap() as usize;
    assert!(mean(&rungs[chosen]) <= mean(&rungs[0]), "{ladder}");

    // Too few for anything but geometric: compliance skipped too, geometric chosen, exit 0.
    let tiny = simulate(d, "tiny.csv", &truth, 15, "1.6", Err("0.5,0.05"));
    let (_, report) = identify(d, "tiny", &robot, "auto", &tiny);
    let ladder = &report["ladder"];
    assert_eq!(ladder["rungs"].as_array().unwrap().len(), 1, "{ladder}");
    assert_eq!(ladder["model"], "geometric");
    assert_eq!(ladder["skipped"][0]["model"], "geometric+compliance");
}
