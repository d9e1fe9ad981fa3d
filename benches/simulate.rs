//! Simulating 1,000,000 tracker points (target: under 2 s on the 2-core machine; results in
//! docs/simulate.md).
//!
//! - `points_1m`: one million random UR5 configurations, the true robot's tool point (base 2.8 m
//!   away, induced errors) plus 10 um Gaussian noise: `simulate::random_configurations` and
//!   `simulate::points`.
//! - `points_1m_csv`: the same and the CSV text `kincal simulate --measure points` writes.
//! - `tracker_stream_1m`: one million tracker samples of a 38-waypoint program (the joints at
//!   each sample's time, true FK, noise): `simulate::stream::tracker_stream`.
//!
//! `cargo bench --bench simulate` (or `-- csv` for the matching ones) prints each one's median
//! wall and CPU time (process, all threads) over 5 samples and the CPU time's ratio to a physical
//! reference measured in the same run: one pass of the forward kinematics over the same 10^6
//! configurations. The command as a user runs it, CSV file out, is in `benches/io.rs`.

mod common;

use kincal::robot::Robot;
use kincal::simulate::{self, Noise, Stream, StreamOptions};
use std::hint::black_box;
use std::path::Path;

const N: usize = 1_000_000;

fn setup() -> (Robot, kincal::kinematics::Chain) {
    let robot =
        Robot::from_file(&Path::new(env!("CARGO_MANIFEST_DIR")).join("robots/ur5.toml")).unwrap();
    let set = kincal::params::select(&robot, None, "bench").unwrap();
    let errs = simulate::random_errors(
        &robot,
        &set,
        0.08,
        0.005,
        &mut simulate::rng(1, Stream::Errors),
    );
    let (truth, _) =
        simulate::true_robot(&robot, &errs, Some([2800.0, 0.0, 0.0, 0.0, 0.0, 180.0])).unwrap();
    let chain = truth.chain();
    (robot, chain)
}

fn main() {
    let (robot, chain) = setup();
    let noise = Noise::position(0.01);
    let configurations =
        simulate::random_configurations(&robot, N, &mut simulate::rng(1, Stream::Configurations));
    let (_, fk) = common::median(5, || {
        let mut acc = 0.0;
        for q in &configurations {
            acc += chain.fk(q).p.x;
        }
        black_box(acc);
    });
    println!(
        "{:<18} {:>8} {:>8} {:>6}",
        "bench", "wall s", "CPU s", "/FK"
    );
    let time = |name: &str, f: &mut dyn FnMut()| {
        if common::selected(name) {
            let (wall, cpu) = common::median(5, f);
            println!("{name:<18} {wall:>8.3} {cpu:>8.3} {:>6.1}", cpu / fk);
        }
    };
    time("points_1m", &mut || {
        let q = simulate::random_configurations(
            &robot,
            N,
            &mut simulate::rng(1, Stream::Configurations),
        );
        let p = simulate::points(&chain, &q, &noise, &mut simulate::rng(1, Stream::Noise));
        black_box(p.len());
    });
    time("points_1m_csv", &mut || {
        let q = simulate::random_configurations(
            &robot,
            N,
            &mut simulate::rng(1, Stream::Configurations),
        );
        let p = simulate::points(&chain, &q, &noise, &mut simulate::rng(1, Stream::Noise));
        let text = simulate::csv::points_csv(&robot, &p, &simulate::csv::Labels::default());
        black_box(text.len());
    });
    let opt = StreamOptions {
        duration: N as f64 / 10.0,
        clock_offset: 0.0,
        ..StreamOptions::default()
    };
    let wp =
        simulate::random_configurations(&robot, 38, &mut simulate::rng(2, Stream::Configurations));
    let program = simulate::Program::new(wp, &opt).unwrap();
    time("tracker_stream_1m", &mut || {
        let (t, p) = simulate::stream::tracker_stream(
            &program,
            &chain,
            &opt,
            0.01,
            &mut simulate::rng(1, Stream::Noise),
        );
        assert_eq!(t.len(), N + 1);
        black_box(p.len());
    });
}
