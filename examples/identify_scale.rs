//! Identify a UR5 (27 parameters, base unknown) from N simulated points and print the time; for
//! measuring peak memory with `/usr/bin/time -v` (see docs/identify.md).
//!
//! `cargo run --release --example identify_scale -- 1000000`

use kincal::identify::run::{self, Config};
use kincal::measure::logs::LogMeta;
use kincal::measure::Measurements;
use kincal::measure::Points;
use kincal::params;
use kincal::robot::Robot;
use nalgebra::Vector3;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use std::time::Instant;

/// CPU time (user + system, all threads) of this process in seconds, from /proc (Linux; 10 ms
/// resolution), or NaN elsewhere.
fn cpu_seconds() -> f64 {
    std::fs::read_to_string("/proc/self/stat")
        .ok()
        .and_then(|s| {
            let rest = s.rsplit_once(')')?.1;
            let f: Vec<&str> = rest.split_whitespace().collect();
            let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
            Some(ticks / 100.0)
        })
        .unwrap_or(f64::NAN)
}

fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(200);
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("robots/ur5.toml");
    let nominal = Robot::from_file(&path).unwrap();
    let set = params::select(&nominal, None, "example").unwrap();
    let mut truth = nominal
        .with_errors([
            ("a2", 0.4),
            ("a3", -0.3),
            ("d4", 0.2),
            ("alpha2", 0.02),
            ("theta3", -0.03),
            ("tool.z", 0.5),
        ])
        .unwrap();
    truth.base = [2800.0, -450.0, 320.0, 1.5, -2.0, 147.0];
    let chain = truth.chain();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let nd = Normal::new(0.0, 0.01).unwrap();
    let mut pts = Points::new(6);
    for q in kincal::simulate::random_configurations(&nominal, n, &mut rng) {
        let noise = Vector3::new(
            nd.sample(&mut rng),
            nd.sample(&mut rng),
            nd.sample(&mut rng),
        );
        pts.push(&q, chain.fk(&q).p + noise);
    }
    let meta = LogMeta {
        source: "example".into(),
        lines: (2..n as u64 + 2).collect(),
        ..Default::default()
    };
    let data = Measurements::Points(pts);
    let t = Instant::now();
    let c0 = cpu_seconds();
    let out = run::identify(&nominal, &set, &data, &meta, &Config::default()).unwrap();
    let dt = t.elapsed();
    let cpu = cpu_seconds() - c0;
    eprint!("{}", out.summary);
    println!(
        "{n} points: {:.3} s wall, {cpu:.2} s CPU, {} iterations, converged {}",
        dt.as_secs_f64(),
        out.report.iterations,
        out.converged()
    );
}
