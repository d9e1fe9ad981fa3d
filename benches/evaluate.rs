//! `evaluate` on large point logs: per-row errors with base registration, the statistics of every
//! breakdown (JSON), and the SVG plot.

use criterion::{criterion_group, criterion_main, Criterion};
use kincal::evaluate::{self, plot, report, Evaluation, Measured, ModelSpec, Placement};
use kincal::kinematics::Frame;
use kincal::measure::logs::{LogMeta, Split};
use kincal::robot::Robot;
use nalgebra::Vector3;
use rand::SeedableRng;
use std::path::Path;

fn data(robot: &Robot, n: usize) -> Measured {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let q = kincal::simulate::random_configurations(robot, n, &mut rng);
    let chain = robot.chain();
    let world = Frame::from_pose([2800.0, -50.0, 300.0], [0.0, 0.0, 0.5]);
    let p = q
        .iter()
        .enumerate()
        .map(|(i, q)| {
            let f = i as f64;
            world.transform_point(&chain.fk(q).p)
                + Vector3::new((f * 0.37).sin(), (f * 0.11).cos(), (f * 0.07).sin()) * 0.05
        })
        .collect();
    Measured {
        q,
        p,
        r: None,
        payload: Vec::new(),
        meta: LogMeta {
            source: "bench".into(),
            lines: (2..n as u64 + 2).collect(),
            ids: None,
            sets: Some(
                (0..n)
                    .map(|i| {
                        if i % 10 < 7 {
                            Split::Train
                        } else {
                            Split::Test
                        }
                    })
                    .collect(),
            ),
            regions: Some((0..n).map(|i| format!("cube{}", i % 5)).collect()),
            ..Default::default()
        },
    }
}

fn bench(c: &mut Criterion) {
    let robot = Robot::from_file(Path::new("robots/ur5.toml")).unwrap();
    let cal = robot.with_errors([("a2", 0.1), ("d4", -0.05)]).unwrap();
    let mut g = c.benchmark_group("evaluate");
    g.sample_size(10);
    for n in [1_000usize, 100_000] {
        let d = data(&robot, n);
        let models = [
            ModelSpec {
                label: "nominal",
                robot: &robot,
                base: Placement::Register,
            },
            ModelSpec {
                label: "calibrated",
                robot: &cal,
                base: Placement::Register,
            },
        ];
        g.bench_function(format!("errors_{n}"), |b| {
            b.iter(|| evaluate::evaluate_points(&robot, &models, &d, "bench").unwrap())
        });
        let e =
            Evaluation::Points(evaluate::evaluate_points(&robot, &models, &d, "bench").unwrap());
        g.bench_function(format!("json_{n}"), |b| b.iter(|| report::json(&e)));
        g.bench_function(format!("svg_{n}"), |b| b.iter(|| plot::svg(&e).unwrap()));
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
