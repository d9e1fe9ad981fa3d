//! `identify --model auto` (the whole cross-validated model ladder, issue #18) and a fixed model
//! with maps on a simulated UR10-like set of 2,000 points, against a plain geometric fit of the
//! same points.
//!
//! `cargo bench --bench ladder` prints, for each fit, the median process CPU time and wall time
//! of `pipeline::identify` (the library pipeline, no CSV parsing or output files), and two ratios:
//! to the plain geometric fit of the same points (the physical reference: the same data, the
//! chain alone), and to the previous release's figure recorded in docs/models.md for a real set
//! of that size (`--model auto` on a random 20 % of the UR10 ipa series A, 2,382 points:
//! 24.6 CPU s, whole CLI process, loaded machine). Issue #18 asks for the ladder on 2,000
//! points in under 10 s on 2 cores and a fixed model in well under a second.
//!
//! Two fixed models are timed: the terms the ladder chose on series A with its splines on joints
//! 1-3 only (388 parameters), and the widest, those terms as chosen (`+spline:2@1-3,5`, about 450
//! coefficients),
//! each against the last figure recorded for it in docs/benchmarks.md (the quiet-machine table
//! of main 41498b6: 0.92 CPU s for the 388-parameter fit, 3.4 CPU s, the lower end of its range,
//! for series A's 459-coefficient fit on its 2,382 real points).
//!
//! Then the same fixed models on the real data they were chosen on: the release binary (`identify
//! --train 0.2 --seed 0`, the whole CLI process, median of the samples, wall and CPU of the
//! child) on datasets/ur10-ipa/series_a_grid.csv (2,382 training points) with series A's chosen
//! terms without and with `+tilt` (459 and 479 identified coefficients), each against a plain
//! geometric fit of the same points and the last figure recorded for it in docs/benchmarks.md
//! (quiet machine: 1.37 s and 1.60 s wall on main f5883ed, before the outlier search's Cauchy
//! refit took one Newton step per round).
//!
//! The truth: robots/ur10.toml with geometric errors, an unknown measurement frame, joint-angle
//! errors of gear orders on joints 1-3 (tens of arcseconds) and a gravity deflection of joints
//! 2 and 3, measured with 0.02 mm noise, at joints drawn uniformly over the ranges of the UR10
//! series A (so the splines have as many coefficients as on that real set).

mod common;

use kincal::identify::pipeline::{self, Config};
use kincal::measure::logs::LogMeta;
use kincal::measure::Measurements;
use kincal::measure::Points;
use kincal::model::{ErrorModel, ModelSpec};
use kincal::params;
use kincal::robot::Robot;
use rand::{Rng, SeedableRng};
use rand_distr::Normal;
use std::hint::black_box;

/// The previous release's CPU seconds for `--model auto` on 2,382 real UR10 points
/// (docs/models.md, issue #18).
const PREVIOUS_LADDER_CPU_S: f64 = 24.6;

/// The fixed model timed: the terms the ladder chose on the UR10 series A, splines on joints 1-3.
const FIXED: &str = "geometric+compliance+harmonics:8,17,23,25@1+harmonics:6,10,14,17,24,29@2+harmonics:8,17@3+spline:2@1-3";

/// The widest fixed model: the terms the ladder chose on the UR10 series A (docs/models.md).
const WIDEST: &str = "geometric+compliance+harmonics:8,17,23,25@1+harmonics:6,10,14,17,24,29@2+harmonics:8,17@3+spline:2@1-3,5";

/// The last recorded CPU seconds of [`FIXED`] in this bench (docs/benchmarks.md, main 41498b6,
/// quiet machine).
const PREVIOUS_FIXED_CPU_S: f64 = 0.92;

/// The last recorded CPU seconds of [`WIDEST`], on the 2,382 real points of series A (the same
/// table: 3.4-4.5 s, the lower end taken).
const PREVIOUS_WIDEST_CPU_S: f64 = 3.4;

/// [`WIDEST`] with link tilts: the model `--model auto` chooses on series A (479 coefficients).
const WIDEST_TILT: &str = "geometric+compliance+tilt+harmonics:8,17,23,25@1+harmonics:6,10,14,17,24,29@2+harmonics:8,17@3+spline:2@1-3,5";

/// The last recorded wall seconds of [`WIDEST`] and [`WIDEST_TILT`] on series A through the CLI
/// (docs/benchmarks.md, "Re-measured at the end of the seventh session": main f5883ed, quiet
/// machine, the lower ends).
const PREVIOUS_REAL_WALL_S: [f64; 2] = [1.37, 1.60];

/// Median (wall s, CPU s) of `samples` runs of `kincal identify` on 20 % of series A with
/// `--model model` (none: the geometric fit), and the identified parameter count.
fn real_fit(samples: usize, model: Option<&str>) -> (f64, f64, usize) {
    let dir = std::env::temp_dir().join(format!("kincal-ladder-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temporary directory");
    let (mut wall, mut cpu) = (Vec::new(), Vec::new());
    let mut count = 0;
    for _ in 0..samples {
        let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_kincal"));
        cmd.current_dir(env!("CARGO_MANIFEST_DIR")).args([
            "identify",
            "--quiet",
            "--robot",
            "robots/ur10.toml",
            "--columns",
            "datasets/ur10-ipa/format.toml",
            "--train",
            "0.2",
            "--seed",
            "0",
        ]);
        if let Some(m) = model {
            cmd.args(["--model", m]);
        }
        let report = dir.join("report.json");
        cmd.arg("-o")
            .arg(dir.join("cal.toml"))
            .arg("--report")
            .arg(&report)
            .arg("datasets/ur10-ipa/series_a_grid.csv");
        let (c, w) = (common::children_cpu(), std::time::Instant::now());
        let out = cmd.output().expect("kincal runs");
        wall.push(w.elapsed().as_secs_f64());
        cpu.push(common::children_cpu() - c);
        assert!(
            out.status.success(),
            "{cmd:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let text = std::fs::read_to_string(&report).expect("the report");
        let json: serde_json::Value = serde_json::from_str(&text).expect("JSON");
        count = json["parameters"].as_array().map_or(0, |a| a.len());
    }
    let _ = std::fs::remove_dir_all(&dir);
    wall.sort_by(f64::total_cmp);
    cpu.sort_by(f64::total_cmp);
    (wall[samples / 2], cpu[samples / 2], count)
}

/// Joint ranges (deg) of the UR10 ipa series A.
const RANGES_DEG: [[f64; 2]; 6] = [
    [-177.6, 33.9],
    [-171.2, 6.1],
    [-135.9, 118.8],
    [-179.7, 171.9],
    [-133.9, 127.5],
    [-180.0, 179.9],
];

fn setup(n: usize) -> (Robot, params::ParamSet, Measurements, LogMeta) {
    let (nominal, set, truth) = common::nominal_and_truth(
        "ur10.toml",
        &[
            ("a2", 0.5),
            ("a3", -0.4),
            ("d4", 0.3),
            ("alpha2", 0.02),
            ("theta3", -0.03),
            ("tool.z", 0.4),
        ],
        [2100.0, -380.0, 450.0, 0.8, -1.2, 95.0],
    );
    let chain = truth.chain();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(18);
    let nd = Normal::new(0.0, 0.02).unwrap();
    let arcsec = (1.0f64 / 3600.0).to_radians();
    let mut pts = Points::new(6);
    for _ in 0..n {
        let q: Vec<f64> = RANGES_DEG
            .iter()
            .map(|r| rng.gen_range(r[0].to_radians()..=r[1].to_radians()))
            .collect();
        let mut qe = q.clone();
        qe[0] += arcsec * (40.0 * (8.0 * q[0]).sin() + 25.0 * (17.0 * q[0]).cos());
        qe[1] += arcsec * (60.0 * (17.0 * q[1]).sin() + 30.0 * (6.0 * q[1] + 0.4).sin())
            + 5e-5 * (q[1]).cos();
        qe[2] += arcsec * (35.0 * (8.0 * q[2]).cos() + 20.0 * (23.0 * q[2]).sin())
            + 3e-5 * (q[1] + q[2]).cos();
        let p = chain.fk(&qe).p + common::noise3(&nd, &mut rng);
        pts.push(&q, p);
    }
    let meta = common::bench_meta(n);
    (nominal, set, Measurements::Points(pts), meta)
}

fn main() {
    let n = 2000;
    let (robot, set, data, meta) = setup(n);
    let samples: usize = std::env::args()
        .skip(1)
        .find_map(|a| a.parse().ok())
        .unwrap_or(3);
    let fit = |set: &params::ParamSet, cfg: &Config| {
        let out = pipeline::identify(&robot, set, &data, &meta, cfg).unwrap();
        assert!(out.converged());
        black_box(out.report.fit.rms_after);
        out
    };
    // The plain geometric fit: the physical reference.
    let geometric = Config::default();
    let (geo_wall, geo_cpu) = common::median(samples, || {
        fit(&set, &geometric);
    });
    // Fixed models with maps: parameters identified, median wall and CPU seconds.
    let fixed_fit = |terms: &str| {
        let spec = ModelSpec::parse(terms).unwrap();
        let em = ErrorModel::for_data(&robot, &spec, &data).unwrap();
        let fixed_set = params::select_with_terms(&robot, &em.params(), None, "bench").unwrap();
        let fixed = Config {
            model: Some(em),
            ..Config::default()
        };
        let mut fixed_params = 0;
        let (wall, cpu) = common::median(samples, || {
            fixed_params = fit(&fixed_set, &fixed).report.parameters.len();
        });
        (fixed_params, wall, cpu)
    };
    let (fixed_params, fix_wall, fix_cpu) = fixed_fit(FIXED);
    let (widest_params, wide_wall, wide_cpu) = fixed_fit(WIDEST);
    // The whole ladder, 5-fold.
    let auto = Config {
        auto_model: true,
        cv: Some(5),
        ..Config::default()
    };
    let mut chosen = String::new();
    let (lad_wall, lad_cpu) = common::median(samples, || {
        let out = fit(&set, &auto);
        chosen = out.report.ladder.as_ref().map_or(String::new(), |l| {
            format!("{} ({} parameters)", l.model, l.rungs[l.chosen].parameters)
        });
    });
    println!(
        "{n} simulated UR10-like points, median of {samples} runs, {} threads",
        kincal::solve::threads()
    );
    println!(
        "{:<24} {:>8} {:>8} {:>12} {:>14}",
        "fit", "CPU s", "wall s", "/geometric", "/last recorded"
    );
    println!(
        "{:<24} {geo_cpu:8.3} {geo_wall:8.3} {:>12} {:>14}",
        "geometric", "1.0", "-"
    );
    println!(
        "{:<24} {fix_cpu:8.3} {fix_wall:8.3} {:12.1} {:14.2}",
        format!("fixed, {fixed_params} parameters"),
        fix_cpu / geo_cpu,
        fix_cpu / PREVIOUS_FIXED_CPU_S
    );
    println!(
        "{:<24} {wide_cpu:8.3} {wide_wall:8.3} {:12.1} {:14.2}",
        format!("fixed, {widest_params} parameters"),
        wide_cpu / geo_cpu,
        wide_cpu / PREVIOUS_WIDEST_CPU_S
    );
    println!(
        "{:<24} {lad_cpu:8.3} {lad_wall:8.3} {:12.1} {:14.2}",
        "--model auto, 5-fold",
        lad_cpu / geo_cpu,
        lad_cpu / PREVIOUS_LADDER_CPU_S
    );
    println!("chosen: {chosen}");
    // The real series A through the CLI.
    let (geo_w, geo_c, geo_n) = real_fit(samples, None);
    println!();
    println!(
        "UR10 series A, --train 0.2 (2,382 points), kincal identify (whole process), median of {samples}"
    );
    println!(
        "{:<28} {:>8} {:>8} {:>12} {:>18}",
        "fit", "CPU s", "wall s", "wall/geometric", "wall/last recorded"
    );
    println!(
        "{:<28} {geo_c:8.3} {geo_w:8.3} {:>12} {:>18}",
        format!("geometric, {geo_n} parameters"),
        "1.0",
        "-"
    );
    for (model, last) in [WIDEST, WIDEST_TILT].iter().zip(PREVIOUS_REAL_WALL_S) {
        let (w, c, k) = real_fit(samples, Some(model));
        println!(
            "{:<28} {c:8.3} {w:8.3} {:12.1} {:18.2}",
            format!("fixed, {k} parameters"),
            w / geo_w,
            w / last
        );
    }
}
