//! CPU clocks and a median timer shared by the benchmarks, which print their own ratios: on a
//! machine shared with other work, wall time measures the load, not the code. Each bench uses some
//! of them, hence the `dead_code` allowance.
#![allow(dead_code)]

/// CPU time (ns) of the calling thread.
pub fn thread_cpu_ns() -> f64 {
    cpu_ns(3) // CLOCK_THREAD_CPUTIME_ID
}

/// CPU time (ns) of the whole process, all threads.
pub fn process_cpu_ns() -> f64 {
    cpu_ns(2) // CLOCK_PROCESS_CPUTIME_ID
}

/// `clock_gettime(clock)` in ns.
#[cfg(target_os = "linux")]
fn cpu_ns(clock: i32) -> f64 {
    #[repr(C)]
    struct Timespec {
        sec: i64,
        nsec: i64,
    }
    extern "C" {
        fn clock_gettime(clock: i32, ts: *mut Timespec) -> i32;
    }
    let mut ts = Timespec { sec: 0, nsec: 0 };
    // SAFETY: `ts` is a valid, writable timespec (two longs on 64-bit Linux).
    let rc = unsafe { clock_gettime(clock, &mut ts) };
    assert_eq!(rc, 0, "clock_gettime");
    ts.sec as f64 * 1e9 + ts.nsec as f64
}

/// Wall time (ns) since the first call, where the CPU clocks are not available.
#[cfg(not(target_os = "linux"))]
fn cpu_ns(_clock: i32) -> f64 {
    use std::sync::OnceLock;
    use std::time::Instant;
    static START: OnceLock<Instant> = OnceLock::new();
    START.get_or_init(Instant::now).elapsed().as_nanos() as f64
}

/// Median (wall s, process CPU s) of `samples` runs of `f`.
pub fn median(samples: usize, mut f: impl FnMut()) -> (f64, f64) {
    let mut wall = Vec::with_capacity(samples);
    let mut cpu = Vec::with_capacity(samples);
    for _ in 0..samples {
        let (c, w) = (process_cpu_ns(), std::time::Instant::now());
        f();
        wall.push(w.elapsed().as_secs_f64());
        cpu.push((process_cpu_ns() - c) * 1e-9);
    }
    wall.sort_by(f64::total_cmp);
    cpu.sort_by(f64::total_cmp);
    (wall[samples / 2], cpu[samples / 2])
}

/// The first command-line argument that is not an option (`cargo bench` passes `--bench`): a
/// filter on the benchmark names.
pub fn filter() -> Option<String> {
    std::env::args().skip(1).find(|a| !a.starts_with("--"))
}

/// Whether the benchmark `name` passes the command line's filter.
pub fn selected(name: &str) -> bool {
    filter().map_or(true, |f| name.contains(f.as_str()))
}

/// The simulated calibration a bench fits: robots/`name`, its complete default parameter set, and
/// the truth robot (`name` with `errors`, measured from `base`).
pub fn nominal_and_truth(
    name: &str,
    errors: &[(&str, f64)],
    base: [f64; 6],
) -> (
    kincal::robot::Robot,
    kincal::params::ParamSet,
    kincal::robot::Robot,
) {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("robots")
        .join(name);
    let nominal = kincal::robot::Robot::from_file(&path).unwrap();
    let set = kincal::params::select(&nominal, None, "bench").unwrap();
    let mut truth = nominal.with_errors(errors.iter().copied()).unwrap();
    truth.base = base;
    (nominal, set, truth)
}

/// Three independent draws of `noise` (x, y, z in that order).
pub fn noise3(noise: &rand_distr::Normal<f64>, rng: &mut impl rand::Rng) -> nalgebra::Vector3<f64> {
    use rand_distr::Distribution;
    nalgebra::Vector3::new(noise.sample(rng), noise.sample(rng), noise.sample(rng))
}

/// The row metadata of `n` simulated measurements: one input named "bench", lines 2 on.
pub fn bench_meta(n: usize) -> kincal::measure::logs::LogMeta {
    kincal::measure::logs::LogMeta {
        source: "bench".into(),
        lines: (2..n as u64 + 2).collect(),
        ..Default::default()
    }
}

/// CPU seconds (user + sys) of the waited-for children so far.
#[cfg(target_os = "linux")]
pub fn children_cpu() -> f64 {
    #[repr(C)]
    struct Timeval {
        sec: i64,
        usec: i64,
    }
    #[repr(C)]
    struct Rusage {
        utime: Timeval,
        stime: Timeval,
        rest: [i64; 14],
    }
    extern "C" {
        fn getrusage(who: i32, usage: *mut Rusage) -> i32;
    }
    let mut u = Rusage {
        utime: Timeval { sec: 0, usec: 0 },
        stime: Timeval { sec: 0, usec: 0 },
        rest: [0; 14],
    };
    // SAFETY: `u` is a valid, writable struct rusage (two timevals and 14 longs on 64-bit Linux).
    let rc = unsafe { getrusage(-1, &mut u) }; // RUSAGE_CHILDREN
    assert_eq!(rc, 0, "getrusage");
    let t = |v: &Timeval| v.sec as f64 + v.usec as f64 * 1e-6;
    t(&u.utime) + t(&u.stime)
}

/// Without the child clock, wall time stands in.
#[cfg(not(target_os = "linux"))]
pub fn children_cpu() -> f64 {
    f64::NAN
}
