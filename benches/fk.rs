//! Forward kinematics and the parameter Jacobian per point on the UR5 (42 chain elements, the
//! complete default parameter set plus the six base parameters identify frees), the inner loop of
//! every identification.
//!
//! `cargo bench --bench fk` prints, per path, the median CPU time per point over 21 samples, its
//! ratio to the previous release's figure (issue #16, measured on main 18cddbb: FK alone 356 ns,
//! FK + Jacobian 504 ns) and to a physical reference measured in the same run: the time to read
//! the point's joints and add them up (the memory traffic every path pays), and the chain's FK
//! (the walk of its 42 elements).

mod common;

use common::thread_cpu_ns;
use kincal::kinematics::{Chain, Compiled, Twist};
use kincal::robot::Robot;
use rand::SeedableRng;
use std::hint::black_box;

/// Points per sample: enough that one sample takes milliseconds.
const POINTS: usize = 20_000;
/// Samples per path; the median is printed.
const SAMPLES: usize = 21;
/// Previous release (issue #16): FK alone and FK + Jacobian per point, ns.
const PREVIOUS_FK: f64 = 356.0;
const PREVIOUS_FK_JACOBIAN: f64 = 504.0;

/// Median CPU time per point (ns) of `f` over all points.
fn per_point(q: &[Vec<f64>], mut f: impl FnMut(&[f64]) -> f64) -> f64 {
    let mut t: Vec<f64> = (0..SAMPLES)
        .map(|_| {
            let start = thread_cpu_ns();
            let mut acc = 0.0;
            for qi in q {
                acc += f(black_box(qi));
            }
            black_box(acc);
            (thread_cpu_ns() - start) / q.len() as f64
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[SAMPLES / 2]
}

/// Median CPU time per point (ns) of `f` over all points, four points per call.
fn per_point4(q: &[Vec<f64>], mut f: impl FnMut([&[f64]; 4]) -> f64) -> f64 {
    let mut t: Vec<f64> = (0..SAMPLES)
        .map(|_| {
            let start = thread_cpu_ns();
            let mut acc = 0.0;
            for qi in q.chunks_exact(4) {
                acc += f(black_box([&qi[0], &qi[1], &qi[2], &qi[3]]));
            }
            black_box(acc);
            (thread_cpu_ns() - start) / q.len() as f64
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[SAMPLES / 2]
}

fn main() {
    // `cargo bench` passes `--bench`; a filter argument is ignored (one group).
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("robots/ur5.toml");
    let mut robot = Robot::from_file(&path).expect("robots/ur5.toml");
    robot.base = [2800.0, -450.0, 320.0, 1.5, -2.0, 147.0];
    let set = kincal::params::select(&robot, None, "bench").expect("default set");
    let chain: Chain = robot.chain();
    let mut which = set.elements();
    for k in 0..6 {
        if !which.contains(&k) {
            which.push(k); // the base, as identify frees it
        }
    }
    let n = which.len();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let q = kincal::simulate::random_configurations(&robot, POINTS, &mut rng);

    let read = per_point(&q, |qi| qi.iter().sum());
    let chain_fk = per_point(&q, |qi| chain.fk(qi).p.x);
    let mut tw = vec![Twist::default(); n];
    let chain_fkj = per_point(&q, |qi| {
        chain.fk_jacobian(qi, &which, &mut tw).p.x + tw[n - 1].lin.x
    });
    let mut fk_only = Compiled::new(&chain, &[]);
    let comp_fk = per_point(&q, |qi| fk_only.fk(qi).p.x);
    let mut comp = Compiled::new(&chain, &which);
    let comp_fkj = per_point(&q, |qi| comp.fk_jacobian(qi, &mut tw).p.x + tw[n - 1].lin.x);
    let mut jac = vec![0.0; 3 * n];
    let comp_point = per_point(&q, |qi| {
        comp.point_jacobian(qi, &mut jac).x + jac[3 * n - 1]
    });

    let comp_fk4 = per_point4(&q, |qi| fk_only.fk4(qi)[3].p.x);
    let mut tw4: Vec<Vec<Twist>> = vec![vec![Twist::default(); n]; 4];
    let comp_fkj4 = per_point4(&q, |qi| {
        let [a, b, c, d] = &mut tw4[..] else {
            unreachable!("four")
        };
        comp.fk_jacobian4(qi, [a, b, c, d])[3].p.x + tw4[3][n - 1].lin.x
    });

    println!(
        "UR5, {} elements, {n} parameters, {POINTS} points x {SAMPLES} samples (median per point)",
        chain.elements.len()
    );
    println!("reference: read and sum the joints {read:8.1} ns");
    println!(
        "{:<44} {:>9} {:>10} {:>9} {:>9}",
        "path", "ns/point", "/previous", "/read", "/chain fk"
    );
    let row = |name: &str, t: f64, previous: f64| {
        println!(
            "{name:<44} {t:9.1} {:>10.3} {:>9.1} {:>9.3}",
            t / previous,
            t / read,
            t / chain_fk
        );
    };
    row("Chain::fk", chain_fk, PREVIOUS_FK);
    row("Chain::fk_jacobian", chain_fkj, PREVIOUS_FK_JACOBIAN);
    row("Compiled::fk", comp_fk, PREVIOUS_FK);
    row(
        "Compiled::fk_jacobian (position, orientation)",
        comp_fkj,
        PREVIOUS_FK_JACOBIAN,
    );
    row(
        "Compiled::point_jacobian (identify, points)",
        comp_point,
        PREVIOUS_FK_JACOBIAN,
    );
    row("Compiled::fk4 (four points a walk)", comp_fk4, PREVIOUS_FK);
    row(
        "Compiled::fk_jacobian4 (four a walk; identify)",
        comp_fkj4,
        PREVIOUS_FK_JACOBIAN,
    );
}
