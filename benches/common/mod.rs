//! CPU clocks shared by the benchmarks that print their own ratios (`fk`, `identify`): on a
//! machine shared with other work, wall time measures the load, not the code. Each bench uses one
//! of the two clocks, hence the `dead_code` allowance.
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
