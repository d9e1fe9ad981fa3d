//! Speed of identification from probe touches: the normal equations of the joint plane model, and
//! the whole `identify --planes` pipeline (gauge analysis and LM, or the iterated linear models),
//! on the PUMA 560 touching Zhong and Lewis's three planes with Table 4's errors.
//!
//! `cargo bench --bench planes` prints each one's median wall and CPU time (21 samples of the
//! normal equations, 11 of each pipeline).

mod common;

use kincal::identify::pipeline::Config;
use kincal::identify::touches::identify_planes;
use kincal::measure::planes::{synth::touch_planes, PlaneModel, PlaneProblem, Planes, Touches};
use kincal::params;
use kincal::robot::Robot;
use kincal::solve::normal_equations;
use kincal::solve::solver::SolverKind;
use rand::SeedableRng;
use std::path::Path;

fn setup(count: usize) -> (Robot, Planes, Touches) {
    let dir = env!("CARGO_MANIFEST_DIR");
    let r = Robot::from_file(Path::new(&format!("{dir}/robots/puma560.toml"))).unwrap();
    let text =
        std::fs::read_to_string(format!("{dir}/tests/data/puma560_table4_errors.json")).unwrap();
    let errs: Vec<serde_json::Value> = serde_json::from_str(&text).unwrap();
    let truth = r
        .with_errors(
            errs.iter()
                .map(|e| (e["name"].as_str().unwrap(), e["error"].as_f64().unwrap())),
        )
        .unwrap();
    let known = Planes::from_file(
        Path::new(&format!("{dir}/tests/data/planes_known.toml")),
        r.units,
    )
    .unwrap();
    let actual: Vec<_> = known
        .planes
        .iter()
        .map(|p| (p.normal.unwrap(), p.offset.unwrap()))
        .collect();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let t = touch_planes(
        &truth.chain(),
        &r.limits_internal(),
        &actual,
        count,
        0.0,
        &mut rng,
    )
    .unwrap();
    let oriented = Planes::from_file(
        Path::new(&format!("{dir}/tests/data/planes_general.toml")),
        r.units,
    )
    .unwrap();
    (r, oriented, t)
}

fn main() {
    let (r, planes, t) = setup(60);
    let sel = params::select(&r, None, "bench").unwrap();
    let chain = r.chain();
    let model = PlaneModel::new(&planes, &t, &chain);
    let prob = PlaneProblem {
        chain: &chain,
        elements: sel.elements(),
        model: &model,
        data: &t,
        gauge: None,
    };
    let x = prob.start();
    let (wall, cpu) = common::median(21, || {
        std::hint::black_box(normal_equations(&prob, &x));
    });
    println!(
        "planes normal equations, 180 touches, 23 + 9 unknowns: {:.1} us wall, {:.1} us CPU",
        wall * 1e6,
        cpu * 1e6
    );
    for solver in [SolverKind::Lm, SolverKind::Linear] {
        let cfg = Config {
            solver,
            ..Config::default()
        };
        let (wall, cpu) = common::median(11, || {
            std::hint::black_box(identify_planes(&r, &sel, &planes, &t, &cfg).unwrap());
        });
        println!(
            "identify --planes, general model, 180 touches, {}: {:.2} ms wall, {:.2} ms CPU",
            solver.name(),
            wall * 1e3,
            cpu * 1e3
        );
    }
}
