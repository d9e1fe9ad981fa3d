//! The I/O-bound commands as a user runs them, through the release binary: `kincal simulate`
//! writing 10^6 points, `kincal evaluate` of those 10^6 points (nominal and calibrated models,
//! bases registered), `kincal sync` on datasets/ur5-tracker with `--robot`, and (`-- small`)
//! the README's identify of datasets/ur5-tracker (100 training points, report and calibrated
//! robot written) with `kincal --version` beside it.
//!
//! `cargo bench --bench io` (or `-- evaluate` for one) prints, per command, the median wall time
//! and CPU time (user + sys of the child process, all threads) over the samples, the wall time's
//! ratio to the previous release's figure (issue #16, measured on main 18cddbb on a quiet
//! 2-core machine: simulate 2.1 s, evaluate 2.9 s, sync 0.37 s) and the CPU time's ratio to a
//! physical reference measured in the same run: reading the command's input files into memory
//! and writing as many bytes as the command wrote (`/ref`). A machine shared with other work
//! inflates wall time; the CPU figures are the fairer ones there.
//!
//! The small identify is a few milliseconds, most of it process start, so it is timed over
//! [`SMALL_SAMPLES`] runs and its ratios are to `kincal --version` and `/bin/true` measured
//! alternately with it (the start-up floor of the same binary, and of any process on the
//! machine) and to the last recorded figure, 5.0 ms wall on main b769e95 (`perf stat -r 40`,
//! load 1.2); the goal of issue #16 is 3 ms. Its outputs go to the temporary directory, so on a
//! disk their two `fsync`s are in the wall time.

mod common;

use common::selected;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

const SAMPLES: usize = 5;

/// Runs of the small identify, of `kincal --version` and of `/bin/true` (alternating).
const SMALL_SAMPLES: usize = 31;

/// The README identify's last recorded wall time (s), main b769e95, load 1.2.
const SMALL_PREVIOUS: f64 = 5.0e-3;

fn kincal() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_kincal"));
    c.current_dir(env!("CARGO_MANIFEST_DIR")).arg("--quiet");
    c
}

/// Run `cmd` and check it succeeded.
fn run(cmd: &mut Command) {
    let out = cmd.output().expect("kincal runs");
    assert!(
        out.status.success(),
        "{cmd:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Median (wall s, CPU s) of `SAMPLES` runs of `make()`.
fn median(mut make: impl FnMut() -> Command) -> (f64, f64) {
    let mut wall = Vec::new();
    let mut cpu = Vec::new();
    for _ in 0..SAMPLES {
        let mut cmd = make();
        let (c, w) = (common::children_cpu(), Instant::now());
        run(&mut cmd);
        wall.push(w.elapsed().as_secs_f64());
        cpu.push(common::children_cpu() - c);
    }
    wall.sort_by(f64::total_cmp);
    cpu.sort_by(f64::total_cmp);
    (wall[SAMPLES / 2], cpu[SAMPLES / 2])
}

/// The reference: read `inputs` into memory and write `bytes` bytes to a file in `dir`; median
/// CPU seconds of this process.
fn reference(dir: &Path, inputs: &[PathBuf], bytes: u64) -> f64 {
    let out = dir.join("reference.out");
    let (_, cpu) = common::median(SAMPLES, || {
        let mut total = 0;
        for p in inputs {
            total += std::hint::black_box(std::fs::read(p).expect("input")).len();
        }
        let block = vec![b'0'; 1 << 16];
        let mut f = std::fs::File::create(&out).expect("reference file");
        let mut left = bytes;
        while left > 0 {
            let k = left.min(block.len() as u64) as usize;
            std::io::Write::write_all(&mut f, &block[..k]).expect("write");
            left -= k as u64;
        }
        std::hint::black_box(total);
    });
    cpu
}

fn size(p: &Path) -> u64 {
    std::fs::metadata(p).map_or(0, |m| m.len())
}

/// The README's identify (as a user types it, without `--quiet`) against `kincal --version`,
/// run alternately; prints the medians and their ratios.
fn small(dir: &Path) {
    let identify = || {
        let mut c = Command::new(env!("CARGO_BIN_EXE_kincal"));
        c.current_dir(env!("CARGO_MANIFEST_DIR"))
            .args(["identify", "--robot", "robots/ur5.toml", "--train", "0.7"])
            .arg("--report")
            .arg(dir.join("r.json"))
            .arg("-o")
            .arg(dir.join("c.toml"))
            .arg("datasets/ur5-tracker/points.csv");
        c
    };
    let version = || {
        let mut c = Command::new(env!("CARGO_BIN_EXE_kincal"));
        c.arg("--version");
        c
    };
    let true_ = || Command::new("/bin/true");
    let timed = |cmd: &mut Command| {
        let (c, w) = (common::children_cpu(), Instant::now());
        run(cmd);
        (w.elapsed().as_secs_f64(), common::children_cpu() - c)
    };
    // One run each first, so the page cache holds the binary and the inputs.
    run(&mut identify());
    run(&mut version());
    run(&mut true_());
    let (mut iw, mut ic, mut vw, mut vc) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let (mut tw, mut tc) = (Vec::new(), Vec::new());
    for _ in 0..SMALL_SAMPLES {
        let (w, c) = timed(&mut identify());
        iw.push(w);
        ic.push(c);
        let (w, c) = timed(&mut version());
        vw.push(w);
        vc.push(c);
        let (w, c) = timed(&mut true_());
        tw.push(w);
        tc.push(c);
    }
    let med = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let (iw, ic, vw, vc) = (med(&mut iw), med(&mut ic), med(&mut vw), med(&mut vc));
    let (tw, tc) = (med(&mut tw), med(&mut tc));
    println!(
        "small identify (median of {SMALL_SAMPLES}): {:.2} ms wall, {:.2} ms CPU; kincal --version {:.2} ms wall, {:.2} ms CPU; /bin/true {:.2} ms wall, {:.2} ms CPU",
        iw * 1e3,
        ic * 1e3,
        vw * 1e3,
        vc * 1e3,
        tw * 1e3,
        tc * 1e3
    );
    println!(
        "  identify / --version: {:.2} wall, {:.2} CPU; identify / /bin/true: {:.2} wall, {:.2} CPU; identify / previous {:.1} ms: {:.2} wall (goal 3 ms: {:.2})",
        iw / vw,
        ic / vc,
        iw / tw,
        ic / tc,
        SMALL_PREVIOUS * 1e3,
        iw / SMALL_PREVIOUS,
        3e-3 / SMALL_PREVIOUS
    );
}

fn main() {
    let dir = std::env::temp_dir().join(format!("kincal-bench-io-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temporary directory");
    if selected("small") {
        small(&dir);
        if common::filter().as_deref() == Some("small") {
            let _ = std::fs::remove_dir_all(&dir);
            return;
        }
    }
    let points = dir.join("points.csv");
    let simulate = |out: &Path| {
        let mut c = kincal();
        c.args([
            "simulate",
            "--robot",
            "robots/ur5.toml",
            "--measure",
            "points",
        ])
        .args([
            "--count",
            "1000000",
            "--error-scale",
            "0.1,0.01",
            "--noise",
            "0.01",
        ])
        .args(["--base", "2800,-450,320,1.5,-2,147", "-o"])
        .arg(out);
        c
    };
    run(&mut simulate(&points));
    println!(
        "median of {SAMPLES}; {} threads available",
        std::thread::available_parallelism().map_or(1, |n| n.get())
    );
    println!(
        "{:<10} {:>8} {:>8} {:>10} {:>8}",
        "command", "wall s", "CPU s", "/previous", "/ref"
    );
    let report = |name: &str, (wall, cpu): (f64, f64), previous: f64, reference: f64| {
        println!(
            "{name:<10} {wall:>8.3} {cpu:>8.3} {:>10.2} {:>8.1}",
            wall / previous,
            cpu / reference
        );
    };
    if selected("simulate") {
        let out = dir.join("simulated.csv");
        let t = median(|| simulate(&out));
        report("simulate", t, 2.1, reference(&dir, &[], size(&out)));
    }
    if selected("evaluate") {
        let out = dir.join("report.txt");
        let t = median(|| {
            let mut c = kincal();
            c.args(["evaluate", "--robot", "robots/ur5.toml"])
                .args([
                    "--calibrated",
                    "tests/data/golden/ur5_calibrated.toml",
                    "-o",
                ])
                .arg(&out)
                .arg(&points);
            c
        });
        let r = reference(&dir, std::slice::from_ref(&points), size(&out));
        report("evaluate", t, 2.9, r);
    }
    if selected("sync") {
        let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("datasets/ur5-tracker");
        let out = dir.join("synced.csv");
        let t = median(|| {
            let mut c = kincal();
            c.args(["sync", "--robot", "robots/ur5.toml"])
                .arg("--joints")
                .arg(data.join("stream-joints.csv"))
                .arg("--tracker")
                .arg(data.join("stream-tracker.csv"))
                .arg("-o")
                .arg(&out);
            c
        });
        let inputs = [
            data.join("stream-joints.csv"),
            data.join("stream-tracker.csv"),
        ];
        report("sync", t, 0.37, reference(&dir, &inputs, size(&out)));
    }
    let _ = std::fs::remove_dir_all(&dir);
}
