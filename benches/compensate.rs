//! Throughput of `kincal compensate` on streams of targets: the whole path from CSV text in to
//! CSV text out (parse, inverse kinematics, limits, format), as the command runs it, on the ABB
//! IRB 2000 of tests/data (calibrated against robots/irb2000.toml).
//!
//! `cargo bench --bench compensate` prints, per path, the median targets per second of wall time
//! and per CPU-second (process CPU time, all threads; on a loaded machine the wall figure
//! measures the load) over the samples, the wall figure's ratio to the previous release's
//! figure (issue #16, measured on main 18cddbb with one thread: joint 204k, pose 123k
//! targets/s), to issue #16's goal (joint 500k, pose 300k targets/s) and to a physical reference measured in the same run: reading the same CSV into
//! memory (every field parsed as a number) and writing the same number of output bytes. A filter
//! argument runs the paths whose name contains it.

mod common;

use common::{median, selected};
use kincal::compensate::stream::TargetReader;
use kincal::compensate::{Compensator, Method, Redefinition};
use kincal::io::fmt_num;
use kincal::robot::Robot;
use std::hint::black_box;
use std::path::Path;

const ROWS: usize = 20_000;
/// Samples per path; the median is printed.
const SAMPLES: usize = 9;
/// Previous release (issue #16, one thread): joint and pose targets per second.
const PREVIOUS_JOINT: f64 = 204e3;
const PREVIOUS_POSE: f64 = 123e3;
/// Issue #16's goals: joint and pose targets per second of wall time.
const GOAL_JOINT: f64 = 500e3;
const GOAL_POSE: f64 = 300e3;

fn robots() -> (Robot, Robot) {
    let dir = env!("CARGO_MANIFEST_DIR");
    let cal = Robot::from_file(Path::new(&format!(
        "{dir}/tests/data/compensate_irb2000_calibrated.toml"
    )))
    .unwrap();
    let nom = Robot::from_file(Path::new(&format!("{dir}/robots/irb2000.toml"))).unwrap();
    (cal, nom)
}

/// A program-like path: consecutive targets a few millimetres apart, as poses in the
/// calibrated world frame, optionally with joints as start guesses (the nominal joints).
fn path_csv(cal: &Robot, with_joints: bool) -> String {
    let chain = cal.chain();
    let u = cal.units;
    let mut s = String::from("id,x,y,z,rx,ry,rz");
    if with_joints {
        s.push_str(",q1,q2,q3,q4,q5,q6");
    }
    s.push('\n');
    for i in 0..ROWS {
        let t = i as f64 / ROWS as f64 * std::f64::consts::TAU * 20.0;
        let q = [
            0.6 * t.sin(),
            0.3 + 0.2 * (1.3 * t).cos(),
            -0.2 + 0.3 * (0.7 * t).sin(),
            0.5 * (0.9 * t).cos(),
            0.7 + 0.3 * (1.1 * t).sin(),
            0.8 * (0.5 * t).cos(),
        ];
        let p = chain.fk(&q).to_pose();
        s.push_str(&format!("p{i}"));
        for (k, v) in p.iter().enumerate() {
            let v = if k < 3 { u.len_out(*v) } else { u.ang_out(*v) };
            s.push(',');
            s.push_str(&fmt_num(v));
        }
        if with_joints {
            for v in cal.joints_out(&q) {
                // Rounded like a taught program: a start guess, not the answer.
                s.push(',');
                s.push_str(&fmt_num((v * 10.0).round() / 10.0));
            }
        }
        s.push('\n');
    }
    s
}

/// Compensate every row of `text`; the output bytes.
fn run(cal: &Robot, nom: &Robot, method: Method, text: &str) -> Vec<u8> {
    let mut comp = Compensator::new(cal, nom, method, None);
    let mut reader = TargetReader::new(text.as_bytes(), "bench.csv", cal).unwrap();
    let mut out: Vec<u8> = Vec::with_capacity(text.len() * 2);
    let s = reader.run(cal, &mut comp, &mut out, "bench").unwrap();
    assert_eq!(s.ok, ROWS);
    out
}

/// The physical reference: read `text` into memory with every field after the id parsed as a
/// number, and write `bytes` bytes.
fn reference(text: &str, bytes: usize) -> f64 {
    let mut rdr = csv::ReaderBuilder::new()
        .has_headers(true)
        .from_reader(text.as_bytes());
    let mut rec = csv::ByteRecord::new();
    let mut acc = 0.0;
    let mut rows = Vec::new();
    while rdr.read_byte_record(&mut rec).unwrap() {
        let mut row = [0.0; 12];
        for (k, f) in rec.iter().skip(1).enumerate() {
            row[k] = std::str::from_utf8(f).unwrap().parse::<f64>().unwrap();
            acc += row[k];
        }
        rows.push(row);
    }
    let out = vec![b'0'; bytes];
    black_box((&rows, &out));
    acc + out.len() as f64
}

fn main() {
    let (cal, nom) = robots();
    let tracked = path_csv(&cal, false);
    let started = path_csv(&cal, true);
    println!(
        "{ROWS} targets per run, median of {SAMPLES}, {} threads available",
        std::thread::available_parallelism().map_or(1, |n| n.get())
    );
    println!(
        "{:<30} {:>11} {:>13} {:>10} {:>7} {:>11}",
        "path", "targets/s", "per CPU-s", "/previous", "/goal", "/reference"
    );
    let paths: [(&str, Method, &str, f64, f64); 4] = [
        (
            "joint_path_tracked",
            Method::Joint,
            &tracked,
            PREVIOUS_JOINT,
            GOAL_JOINT,
        ),
        (
            "joint_path_with_start_joints",
            Method::Joint,
            &started,
            PREVIOUS_JOINT,
            GOAL_JOINT,
        ),
        (
            "pose_exact_path_tracked",
            Method::Pose(Redefinition::Exact),
            &tracked,
            PREVIOUS_POSE,
            GOAL_POSE,
        ),
        (
            "pose_linear_path_tracked",
            Method::Pose(Redefinition::Linear),
            &tracked,
            PREVIOUS_POSE,
            GOAL_POSE,
        ),
    ];
    for (name, method, text, previous, goal) in paths {
        if !selected(name) {
            continue;
        }
        let bytes = run(&cal, &nom, method, text).len();
        let (wall, cpu) = median(SAMPLES, || {
            black_box(run(&cal, &nom, method, text).len());
        });
        let (ref_wall, _) = median(SAMPLES, || {
            black_box(reference(text, bytes));
        });
        let rate = ROWS as f64 / wall;
        println!(
            "{name:<30} {rate:>11.0} {:>13.0} {:>10.2} {:>7.2} {:>11.1}",
            ROWS as f64 / cpu,
            rate / previous,
            rate / goal,
            wall / ref_wall
        );
    }
}
