//! `kincal identify --cv K` and campaigns: cross-validated held-out errors, leave-campaign-out,
//! several logs each in its own measurement frame. Runs the real binary on logs that `kincal
//! simulate` writes into a temporary directory.

mod common;

use common::{data_arg, kincal, read_json, robot_arg, run_kincal, stderr_text};
use serde_json::Value;
use std::path::{Path, PathBuf};

/// The UR5's identify set without `a5` and `alpha5`, which point measurements cannot separate
/// from `theta5` and `d5` (identify holds them, so errors on them would stay in the residual).
const ERRORS_ON: &str = "a1,alpha1,theta2,a2,alpha2,beta2,theta3,a3,alpha3,beta3,theta4,d4,a4,alpha4,theta5,d5,tool.x,tool.y,tool.z";

/// A simulated UR5 point log: errors of +-0.3 mm / +-0.03 deg on [`ERRORS_ON`], the true base
/// at `base` (tracker frame), `count` points, noise `noise` mm per axis.
fn simulate(dir: &Path, name: &str, base: &str, count: usize, noise: f64, seed: u64) -> PathBuf {
    let out = dir.join(name);
    let (code, _, err) = run_kincal(&[
        "simulate",
        "--robot",
        &robot_arg("ur5.toml"),
        "--measure",
        "points",
        "--error-scale",
        "0.3,0.03",
        "--params",
        ERRORS_ON,
        "--base",
        base,
        "--count",
        &count.to_string(),
        "--noise",
        &noise.to_string(),
        "--seed",
        &seed.to_string(),
        "-o",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    out
}

/// `identify --report` on `logs` with `extra` flags: the report.
fn identify(dir: &Path, logs: &[&Path], extra: &[&str]) -> Value {
    let report = dir.join("report.json");
    let mut args: Vec<String> = vec![
        "identify".into(),
        "--robot".into(),
        robot_arg("ur5.toml"),
        "-o".into(),
        dir.join("cal.toml").display().to_string(),
        "--report".into(),
        report.display().to_string(),
    ];
    args.extend(extra.iter().map(|s| s.to_string()));
    args.extend(logs.iter().map(|p| p.display().to_string()));
    let a = kincal().args(&args).assert().success();
    let summary = stderr_text(&a);
    assert!(summary.contains("cross-validation") || !extra.contains(&"--cv"));
    read_json(&report)
}

fn num(v: &Value) -> f64 {
    v.as_f64().unwrap()
}

const TRACKER_A: &str = "2800,-450,320,1.5,-2,147";
const TRACKER_B: &str = "-1900,2300,-150,-0.5,1,-63";

#[test]
fn noise_free_cv_error_is_zero_and_folds_cover_every_point() {
    let dir = tempfile::tempdir().unwrap();
    let log = simulate(dir.path(), "a.csv", TRACKER_A, 120, 0.0, 1);
    let r = identify(dir.path(), &[&log], &["--cv", "5"]);
    let k = &r["cv"]["k_fold"];
    assert_eq!(k["scheme"], "k-fold");
    assert_eq!(k["model"], "geometric");
    let folds = k["folds"].as_array().unwrap();
    assert_eq!(folds.len(), 5);
    let held: u64 = folds
        .iter()
        .map(|f| f["held_out"]["count"].as_u64().unwrap())
        .sum();
    assert_eq!(held, 120);
    for f in folds {
        // Round-robin folds: 24 each, fitted on the other 96.
        assert_eq!(f["held_out"]["count"], 24);
        assert_eq!(f["trained_on"], 96);
    }
    assert!(num(&k["held_out"]["mean"]) < 1e-6, "{k}");
    assert!(r.get("campaigns").is_none());
    assert!(r["cv"].get("leave_campaign_out").is_none());
}

#[test]
fn noisy_cv_error_is_near_the_noise_and_above_the_training_error() {
    let dir = tempfile::tempdir().unwrap();
    let sigma = 0.05;
    let log = simulate(dir.path(), "a.csv", TRACKER_A, 300, sigma, 2);
    let r = identify(dir.path(), &[&log], &["--cv", "5"]);
    let k = &r["cv"]["k_fold"];
    let rms = num(&k["held_out"]["rms"]);
    // The 3D error of a point with N(0, sigma) per axis has RMS sqrt(3) sigma; the held-out
    // error adds the estimation error of 27 parameters from 240 points (about 6 % more).
    let floor = 3f64.sqrt() * sigma;
    assert!(rms > floor && rms < 1.15 * floor, "{rms} vs {floor}");
    assert!(rms > num(&r["fit"]["rms_after"]));
    let se = num(&k["rms_se"]);
    assert!(se > 0.0 && se < 0.2 * rms, "{se}");
}

#[test]
fn folds_follow_the_seed() {
    let dir = tempfile::tempdir().unwrap();
    let log = data_arg("ur5_points.csv");
    let log = Path::new(&log);
    let run = |seed: &str, n: usize| {
        let report = dir.path().join(format!("r-{seed}-{n}.json"));
        kincal()
            .args([
                "identify",
                "--robot",
                &robot_arg("ur5.toml"),
                "--cv",
                "4",
                "--seed",
                seed,
                "-o",
                dir.path().join("c.toml").to_str().unwrap(),
                "--report",
                report.to_str().unwrap(),
                log.to_str().unwrap(),
            ])
            .assert()
            .success();
        std::fs::read_to_string(report).unwrap()
    };
    let a = run("3", 1);
    assert_eq!(a, run("3", 2));
    let b = run("4", 1);
    assert_ne!(a, b, "another seed draws other folds");
}

#[test]
fn several_logs_are_campaigns_each_in_its_own_frame() {
    let dir = tempfile::tempdir().unwrap();
    // The same robot (same seed: same errors) measured from two tracker positions.
    let a = simulate(dir.path(), "a.csv", TRACKER_A, 80, 0.0, 5);
    let b = simulate(dir.path(), "b.csv", TRACKER_B, 80, 0.0, 5);
    let r = identify(dir.path(), &[&a, &b], &["--cv", "4"]);
    let c = &r["campaigns"];
    let frames = c["frames"].as_array().unwrap();
    assert_eq!(frames.len(), 2);
    assert_eq!(frames[0]["campaign"], a.display().to_string());
    assert_eq!(frames[1]["count"], 80);
    assert_eq!(c["converged"], true);
    // Each campaign moved into one frame: the geometric model fits both to the noise floor.
    assert!(num(&r["fit"]["rms_after"]) < 1e-5, "{}", r["fit"]);
    let lco = &r["cv"]["leave_campaign_out"];
    assert_eq!(lco["scheme"], "leave-campaign-out");
    assert_eq!(lco["frame_refitted"], true);
    let labels: Vec<&str> = lco["folds"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["label"].as_str().unwrap())
        .collect();
    assert_eq!(labels, [a.display().to_string(), b.display().to_string()]);
    assert!(num(&lco["held_out"]["mean"]) < 1e-5, "{lco}");
    assert_eq!(r["cv"]["k_fold"]["folds"].as_array().unwrap().len(), 4);
}

#[test]
fn one_frame_for_logs_of_different_frames_would_not_fit() {
    // The control for the test above: one log with both campaigns' rows and no campaign column
    // is one frame, and the fit is poor.
    let dir = tempfile::tempdir().unwrap();
    let a = simulate(dir.path(), "a.csv", TRACKER_A, 80, 0.0, 5);
    let b = simulate(
        dir.path(),
        "b.csv",
        "2805,-450,320,1.5,-2,147.5",
        80,
        0.0,
        5,
    );
    let text_a = std::fs::read_to_string(&a).unwrap();
    let text_b = std::fs::read_to_string(&b).unwrap();
    let both = dir.path().join("both.csv");
    let rows_b: String = text_b.lines().skip(1).map(|l| format!("{l}\n")).collect();
    std::fs::write(&both, format!("{text_a}{rows_b}")).unwrap();
    let r = identify(dir.path(), &[&both], &[]);
    assert!(num(&r["fit"]["rms_after"]) > 0.5, "{}", r["fit"]);
}

#[test]
fn campaign_column_holds_whole_campaigns_out() {
    let dir = tempfile::tempdir().unwrap();
    let log = simulate(dir.path(), "a.csv", TRACKER_A, 90, 0.01, 6);
    let text = std::fs::read_to_string(&log).unwrap();
    let mut out = String::new();
    for (i, line) in text.lines().enumerate() {
        let label = match i {
            0 => "campaign".to_string(),
            _ => ["june", "july", "august"][(i - 1) / 30].to_string(),
        };
        out.push_str(&format!("{line},{label}\n"));
    }
    let with = dir.path().join("campaigns.csv");
    std::fs::write(&with, out).unwrap();
    let r = identify(dir.path(), &[&with], &["--cv", "3"]);
    let lco = &r["cv"]["leave_campaign_out"];
    let folds = lco["folds"].as_array().unwrap();
    let labels: Vec<&str> = folds.iter().map(|f| f["label"].as_str().unwrap()).collect();
    assert_eq!(labels, ["june", "july", "august"]);
    for f in folds {
        assert_eq!(f["held_out"]["count"], 30);
        assert_eq!(f["trained_on"], 60);
    }
    // One measurement frame (one tracker set-up): three frames found, all but identical.
    for f in r["campaigns"]["frames"].as_array().unwrap() {
        assert_eq!(f["count"], 30);
    }
    // Held-out error near the noise floor: sqrt(3) * 0.01 plus the estimation error.
    let mean = num(&lco["held_out"]["mean"]);
    assert!(mean < 0.03, "{lco}");
}

#[test]
fn bad_fold_counts_are_usage_errors() {
    let log = data_arg("ur5_points.csv");
    let robot = robot_arg("ur5.toml");
    for (k, says) in [("1", "at least 2"), ("500", "more folds than")] {
        let (code, _, err) = run_kincal(&["identify", "--robot", &robot, "--cv", k, &log]);
        assert_eq!(code, 2, "{err}");
        assert!(err.contains(says), "{err}");
    }
    let (code, _, err) = run_kincal(&["identify", "--robot", &robot, &log, "-"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("standard input"), "{err}");
}

// ---- The model ladder (library level: the truth carries error-model terms) ----

use kincal::identify::ladder;
use kincal::identify::run::Config;
use kincal::measure::logs::LogMeta;
use kincal::measure::Measurements;
use kincal::measure::Points;
use kincal::model::{ErrorModel, ModelSpec, TermSpec};
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

/// Points of the UR5 with geometric errors, a tracker base, and optionally a joint-2 gear
/// harmonic `amp * sin(order q2)` (rad); noise `sigma` mm per axis.
fn ladder_points(
    n: usize,
    harmonic: Option<(u32, f64)>,
    sigma: f64,
    seed: u64,
) -> (kincal::robot::Robot, Measurements) {
    let robot = common::library_robot("ur5.toml");
    let mut truth = robot
        .with_errors([
            ("a2", 0.3),
            ("theta3", 0.02),
            ("d4", -0.25),
            ("tool.z", 0.4),
        ])
        .unwrap();
    truth.base = [2800.0, -450.0, 320.0, 1.5, -2.0, 147.0];
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let qs = kincal::simulate::random_configurations(&robot, n, &mut rng);
    let chain = truth.chain();
    let model = harmonic.map(|(order, amp)| {
        let spec = ModelSpec {
            terms: vec![TermSpec::Harmonics {
                orders: vec![order],
                joints: Some(vec![1]),
            }],
        };
        let ranges = vec![[-10.0, 10.0]; 6];
        let mut m = ErrorModel::build(&truth, &spec, &ranges).unwrap();
        m.coef = vec![amp, 0.3 * amp];
        m
    });
    let nd = Normal::new(0.0, sigma.max(1e-300)).unwrap();
    let mut pts = Points::new(6);
    for q in &qs {
        let qe = model.as_ref().map_or(q.clone(), |m| m.effective(q));
        let mut p = chain.fk(&qe).p;
        if sigma > 0.0 {
            p += nalgebra::Vector3::new(
                nd.sample(&mut rng),
                nd.sample(&mut rng),
                nd.sample(&mut rng),
            );
        }
        pts.push(q, p);
    }
    (robot, Measurements::Points(pts))
}

fn climb(robot: &kincal::robot::Robot, data: &Measurements) -> ladder::LadderReport {
    let meta = LogMeta {
        source: "sim".into(),
        lines: (2..data.len() as u64 + 2).collect(),
        ..Default::default()
    };
    let (_, all) = robot.compile();
    let mut set = kincal::params::select(robot, None, "test").unwrap();
    for p in all
        .iter()
        .filter(|p| p.group == kincal::robot::ParamGroup::Base)
    {
        if set.position(&p.name).is_none() {
            set.params.push(p.clone());
        }
    }
    let cfg = Config::default();
    let (report, _) =
        ladder::climb(robot, &set, data, &meta, 5, &cfg, 1000.0, &|_, _, _| {}).unwrap();
    report
}

#[test]
fn ladder_keeps_geometric_when_the_robot_has_no_other_errors() {
    let (robot, data) = ladder_points(400, None, 0.02, 21);
    let r = climb(&robot, &data);
    assert_eq!(r.chosen, 0, "{}", ladder::summary_lines(&r, &robot));
    assert_eq!(r.model, "geometric");
    assert!(r.rungs.len() >= 2);
}

#[test]
fn ladder_finds_a_gear_harmonic_and_chooses_a_richer_rung() {
    // 2e-4 rad at order 9 on the shoulder: about 0.1 mm at the tool, five times the noise.
    let (robot, data) = ladder_points(400, Some((9, 2e-4)), 0.02, 21);
    let r = climb(&robot, &data);
    let text = ladder::summary_lines(&r, &robot);
    assert!(r.chosen > 0, "{text}");
    assert!(
        r.rungs.iter().any(|g| g.model.contains("harmonics:9@2")),
        "the search should find order 9 on joint 2: {text}"
    );
    let best = &r.rungs[r.chosen].cv.k_fold.held_out;
    let geometric = &r.rungs[0].cv.k_fold.held_out;
    assert!(best.mean < 0.7 * geometric.mean, "{text}");
}

/// Every `step`-th joint configuration (rad) of a log of the UR10 ipa dataset (`;` separated,
/// decimal commas, joints in radians in the columns named below).
fn ipa_joints(file: &str, step: usize, count: usize) -> Vec<Vec<f64>> {
    let path = format!("{}/datasets/ur10-ipa/{file}", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(';').collect();
    let cols: Vec<usize> = [
        "shoulder_pan",
        "shoulder_lift",
        "elbow",
        "wrist_1",
        "wrist_2",
        "wrist_3",
    ]
    .iter()
    .map(|n| {
        head.iter()
            .position(|h| *h == format!("{n}_joint"))
            .unwrap()
    })
    .collect();
    lines
        .step_by(step)
        .take(count)
        .map(|l| {
            let f: Vec<&str> = l.split(';').collect();
            cols.iter()
                .map(|&c| f[c].replace(',', ".").parse().unwrap())
                .collect()
        })
        .collect()
}

/// Points of `robot` at `qs` with geometric errors and an error no fitted model has (joint
/// harmonics of orders 9 and 7 on joints 2 and 3, about 0.1 mm at the tool), noise `sigma` mm
/// per axis.
fn unmodelled_points(
    robot: &kincal::robot::Robot,
    qs: &[Vec<f64>],
    sigma: f64,
    seed: u64,
) -> Measurements {
    let truth = robot
        .with_errors([("a2", 0.3), ("theta3", 0.02), ("d4", 0.25)])
        .unwrap();
    let chain = truth.chain();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let nd = Normal::new(0.0, sigma).unwrap();
    let mut pts = Points::new(6);
    for q in qs {
        let mut qe = q.clone();
        qe[1] += 1.7e-4 * (9.0 * q[1]).sin();
        qe[2] += 1.0e-4 * (7.0 * q[2]).cos();
        let p = chain.fk(&qe).p
            + nalgebra::Vector3::new(
                nd.sample(&mut rng),
                nd.sample(&mut rng),
                nd.sample(&mut rng),
            );
        pts.push(q, p);
    }
    Measurements::Points(pts)
}

/// Mean 3D error (mm) of a fitted model on `data`, the measurement frame refitted first.
fn refitted_mean_error(fit: &kincal::identify::cv::FittedChain, data: &Measurements) -> f64 {
    use kincal::identify::cv::FittedModel;
    let pred: Vec<nalgebra::Vector3<f64>> = (0..data.len())
        .map(|i| fit.tool_frame(data.joints(i), data.payload(i)).p)
        .collect();
    let meas: Vec<nalgebra::Vector3<f64>> = (0..data.len()).map(|i| data.position(i)).collect();
    let t = kincal::kinematics::register::rigid(&pred, &meas).unwrap();
    pred.iter()
        .zip(&meas)
        .map(|(p, m)| (t.transform_point(p) - m).norm())
        .sum::<f64>()
        / data.len() as f64
}

#[test]
fn compliance_fitted_on_one_campaign_is_no_worse_than_geometric_on_another() {
    // Lumped-mass compliance columns are nearly collinear on a given set of poses; fitted without
    // a prior they take large cancelling values against what the model lacks, which hold on the
    // training poses and not on others (the UR10's series A -> B, docs/models.md). The poses are
    // the real ones of the two series; the robot is simulated.
    let robot = common::library_robot("ur10.toml");
    let a = ipa_joints("series_a_grid.csv", 29, 400);
    let b = ipa_joints("series_b_joint_configurations.csv", 5, 290);
    let (train, test) = (
        unmodelled_points(&robot, &a, 0.01, 1),
        unmodelled_points(&robot, &b, 0.01, 2),
    );
    let meta = LogMeta {
        source: "sim".into(),
        lines: (2..train.len() as u64 + 2).collect(),
        ..Default::default()
    };
    let (_, all) = robot.compile();
    let mut set = kincal::params::select(&robot, None, "test").unwrap();
    for p in all
        .iter()
        .filter(|p| p.group == kincal::robot::ParamGroup::Base)
    {
        if set.position(&p.name).is_none() {
            set.params.push(p.clone());
        }
    }
    let fit = |terms: Option<&str>, ridge: f64| {
        let cfg = Config {
            ridge_maps: ridge,
            ..Config::default()
        };
        let f = kincal::identify::cv::ModelFitter {
            robot: &robot,
            set: &set,
            cfg: &cfg,
            weight: 1000.0,
            terms: terms.map(|t| ModelSpec::parse(t).unwrap()),
            keep: None,
            exclude: Vec::new(),
        };
        let fitted = f.fit_chain(&train, &meta).unwrap();
        (
            refitted_mean_error(&fitted, &train),
            refitted_mean_error(&fitted, &test),
        )
    };
    let geometric = fit(None, 0.1);
    let prior = fit(Some("geometric+compliance"), 0.1);
    let free = fit(Some("geometric+compliance"), 0.0);
    let text = format!(
        "mean error on series A / B poses, mm: geometric {geometric:?}, compliance with its prior {prior:?}, without {free:?}"
    );
    assert!(prior.0 <= geometric.0 + 1e-6, "{text}");
    assert!(prior.1 <= 1.05 * geometric.1, "{text}");
    // The scenario is the one that needs the prior: without it the other poses suffer.
    assert!(free.1 > 1.5 * geometric.1, "{text}");
}

#[test]
fn with_campaigns_the_ladder_is_judged_on_the_next_campaign() {
    // Campaign "a" has a joint-2 gear harmonic, campaign "b" (the same robot measured again) has
    // not: pooled K-fold rewards the harmonic, but fitted on one campaign it misleads on the
    // other. The ladder must judge on leave-campaign-out and choose nothing worse than geometric.
    let (robot, with) = ladder_points(200, Some((9, 2e-4)), 0.01, 21);
    let (_, without) = ladder_points(200, None, 0.01, 22);
    let data = kincal::identify::cv::concat(&[with, without]).unwrap();
    let meta = LogMeta {
        source: "sim".into(),
        lines: (2..data.len() as u64 + 2).collect(),
        campaigns: Some(
            (0..data.len())
                .map(|i| if i < 200 { "a" } else { "b" }.to_string())
                .collect(),
        ),
        ..Default::default()
    };
    let (_, all) = robot.compile();
    let mut set = kincal::params::select(&robot, None, "test").unwrap();
    for p in all
        .iter()
        .filter(|p| p.group == kincal::robot::ParamGroup::Base)
    {
        if set.position(&p.name).is_none() {
            set.params.push(p.clone());
        }
    }
    let cfg = Config::default();
    let (r, _) = ladder::climb(&robot, &set, &data, &meta, 5, &cfg, 1000.0, &|_, _, _| {}).unwrap();
    let text = ladder::summary_lines(&r, &robot);
    assert_eq!(r.judged_on, kincal::identify::cv::Scheme::LeaveCampaignOut);
    let lco = |i: usize| {
        r.rungs[i]
            .cv
            .leave_campaign_out
            .as_ref()
            .unwrap()
            .held_out
            .mean
    };
    let kf = |i: usize| r.rungs[i].cv.k_fold.held_out.mean;
    // The scenario: a harmonic rung wins on K-fold and loses on the next campaign.
    let h = r
        .rungs
        .iter()
        .position(|g| g.model.contains("harmonics:9"))
        .unwrap_or_else(|| panic!("no harmonic rung: {text}"));
    assert!(kf(h) < 0.9 * kf(0) && lco(h) > lco(0), "{text}");
    assert!(!r.rungs[r.chosen].model.contains("harmonics"), "{text}");
    assert!(lco(r.chosen) <= lco(0) && kf(r.chosen) <= kf(0), "{text}");
    assert!(
        r.note.as_deref().unwrap_or("").contains("harmonics:9"),
        "{text}"
    );
    assert!(text.contains("leave-campaign-out error"), "{text}");
}
