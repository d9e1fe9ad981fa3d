//! Identification of a UR5 (27 parameters, base unknown) from 200 to 10^6 simulated points:
//! the whole library pipeline (registration, identifiability, Levenberg-Marquardt, statistics).
//!
//! `cargo bench --bench identify` runs all sizes; `cargo bench --bench identify -- 1000000` one.
//! Per size it prints the median process CPU time and wall time of `pipeline::identify`, the ratio
//! to the size ten times smaller (issue #16's goal: t(10^6) / t(10^5) <= 11), and the ratio to a
//! physical reference measured in the same run: one pass of the point residuals and their
//! Jacobian over the same points (`kinematics::Compiled`), the arithmetic one Gauss-Newton
//! iteration cannot avoid. The previous release's figures are for the whole CLI process
//! (issue #16: 10^6 points 4.45 CPU-s, 146 points 6.5 ms); this bench times the library alone
//! (no CSV parsing, no output files), so it prints no ratio to them.

mod common;

use kincal::identify::pipeline::{self, Config};
use kincal::kinematics::Compiled;
use kincal::measure::logs::LogMeta;
use kincal::measure::Measurements;
use kincal::measure::Points;
use kincal::params;
use kincal::robot::Robot;
use rand::SeedableRng;
use rand_distr::Normal;
use std::hint::black_box;

fn setup(n: usize) -> (Robot, params::ParamSet, Measurements, LogMeta) {
    let (nominal, set, truth) = common::nominal_and_truth(
        "ur5.toml",
        &[
            ("a2", 0.4),
            ("a3", -0.3),
            ("d4", 0.2),
            ("alpha2", 0.02),
            ("theta3", -0.03),
            ("tool.z", 0.5),
        ],
        [2800.0, -450.0, 320.0, 1.5, -2.0, 147.0],
    );
    let chain = truth.chain();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let qs = kincal::simulate::random_configurations(&nominal, n, &mut rng);
    let nd = Normal::new(0.0, 0.01).unwrap();
    let mut pts = Points::new(6);
    for q in &qs {
        let p = chain.fk(q).p + common::noise3(&nd, &mut rng);
        pts.push(q, p);
    }
    let meta = common::bench_meta(n);
    (nominal, set, Measurements::Points(pts), meta)
}

fn main() {
    let filter: Option<usize> = std::env::args().skip(1).find_map(|a| a.parse().ok());
    println!(
        "{:>8} {:>10} {:>10} {:>12} {:>12}",
        "points", "CPU s", "wall s", "/10x fewer", "/J pass"
    );
    let mut previous: Option<(usize, f64)> = None;
    for &n in &[200usize, 10_000, 100_000, 1_000_000] {
        if filter.is_some_and(|f| f != n) {
            continue;
        }
        let (robot, set, data, meta) = setup(n);
        let samples = if n >= 1_000_000 {
            3
        } else if n >= 100_000 {
            5
        } else {
            21
        };
        let (wall, cpu) = common::median(samples, || {
            let out = pipeline::identify(&robot, &set, &data, &meta, &Config::default()).unwrap();
            assert!(out.converged());
            black_box(out.report.fit.rms_after);
        });
        // The reference: one pass of residuals and Jacobian over the same points, one thread.
        let Measurements::Points(pts) = &data else {
            unreachable!("points")
        };
        let chain = robot.chain();
        let which = set.elements();
        let (_, pass) = common::median(samples, || {
            let mut comp = Compiled::new(&chain, &which);
            let mut jac = vec![0.0; 3 * which.len()];
            let mut acc = 0.0;
            for i in 0..pts.len() {
                acc += (comp.point_jacobian(pts.joints(i), &mut jac) - pts.p[i]).x + jac[0];
            }
            black_box(acc);
        });
        let scaling = match previous {
            Some((m, t)) if m * 10 == n => format!("{:12.2}", cpu / t),
            _ => format!("{:>12}", "-"),
        };
        println!(
            "{n:>8} {cpu:10.4} {wall:10.4} {scaling} {:12.1}",
            cpu / pass
        );
        previous = Some((n, cpu));
    }
}
