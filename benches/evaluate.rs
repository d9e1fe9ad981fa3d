//! `evaluate` on large point logs: per-row errors with base registration, the statistics of every
//! breakdown (JSON), and the SVG plot, on 1,000 and 100,000 points (the library alone; the
//! command as a user runs it, CSV in and report out, is in `benches/io.rs`).
//!
//! `cargo bench --bench evaluate` (or `-- errors` for the matching ones) prints each one's median
//! wall and CPU time (process, all threads) and the CPU time's ratio to a physical reference
//! measured in the same run: one pass of the forward kinematics over the same points.

mod common;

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
        measurements: kincal::measure::Measurements::Points(kincal::measure::Points {
            dof: robot.dof(),
            q: q.concat(),
            p,
            payload: Vec::new(),
        }),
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

fn main() {
    let robot = Robot::from_file(Path::new("robots/ur5.toml")).unwrap();
    let cal = robot.with_errors([("a2", 0.1), ("d4", -0.05)]).unwrap();
    println!(
        "{:<14} {:>10} {:>10} {:>8}",
        "bench", "wall ms", "CPU ms", "/FK"
    );
    for n in [1_000usize, 100_000] {
        let samples = if n > 10_000 { 5 } else { 21 };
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
        let chain = robot.chain();
        let (_, fk) = common::median(samples, || {
            let mut acc = 0.0;
            for q in d.rows() {
                acc += chain.fk(q).p.x;
            }
            std::hint::black_box(acc);
        });
        let e =
            Evaluation::Points(evaluate::evaluate_points(&robot, &models, &d, "bench").unwrap());
        let benches: [(String, Box<dyn Fn()>); 3] = [
            (
                format!("errors_{n}"),
                Box::new(|| {
                    std::hint::black_box(
                        evaluate::evaluate_points(&robot, &models, &d, "bench").unwrap(),
                    );
                }),
            ),
            (
                format!("json_{n}"),
                Box::new(|| {
                    std::hint::black_box(report::json(&e));
                }),
            ),
            (
                format!("svg_{n}"),
                Box::new(|| {
                    std::hint::black_box(plot::svg(&e).unwrap());
                }),
            ),
        ];
        for (name, f) in benches {
            if !common::selected(&name) {
                continue;
            }
            let (wall, cpu) = common::median(samples, f);
            println!(
                "{name:<14} {:>10.2} {:>10.2} {:>8.1}",
                wall * 1e3,
                cpu * 1e3,
                cpu / fk
            );
        }
    }
}
