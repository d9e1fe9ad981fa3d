//! Planning 50 UR5 measurements from 5000 admissible candidates (target: under 1 s; results in
//! docs/plan.md).
//!
//! - `plan_{d,i,hybrid}_50`: `kincal plan --count 50` without the prediction ladder or the random
//!   comparison: pool, Jacobians of the 27 parameters (25 identifiable from points), the design.
//! - `plan_i_50_full`: the same as the command line runs it by default: the design, the ladder of
//!   six more designs (10 to 100 configurations) and the random-configuration predictions.
//!
//! `cargo bench --bench plan` (or `-- plan_d` for the matching ones) prints each one's median
//! wall and CPU time over 5 samples and the wall time's ratio to the 1 s target.

mod common;

use kincal::plan::{self, Config};
use kincal::robot::Robot;
use std::hint::black_box;
use std::path::Path;

fn config(robot: &Robot, criterion: plan::Criterion, full: bool) -> Config {
    let params = kincal::params::select(robot, None, "bench").unwrap();
    let mut cfg = Config::new(50, params);
    cfg.criterion = criterion;
    if !full {
        cfg.ladder = vec![];
        cfg.random_designs = 0;
    }
    cfg
}

fn main() {
    let robot =
        Robot::from_file(&Path::new(env!("CARGO_MANIFEST_DIR")).join("robots/ur5.toml")).unwrap();
    for (name, criterion, full) in [
        ("plan_d_50", plan::Criterion::D, false),
        ("plan_i_50", plan::Criterion::I, false),
        ("plan_hybrid_50", plan::Criterion::Hybrid, false),
        ("plan_i_50_full", plan::Criterion::I, true),
    ] {
        if !common::selected(name) {
            continue;
        }
        let cfg = config(&robot, criterion, full);
        let (wall, cpu) = common::median(5, || {
            black_box(plan::plan(&robot, &cfg).unwrap());
        });
        println!(
            "{name:<16} {wall:.3} s wall, {cpu:.3} s CPU, {:.2} of the 1 s target",
            wall / 1.0
        );
    }
}
