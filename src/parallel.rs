//! Work on both cores with results that do not depend on their number: the thread count (asked
//! once per process), contiguous chunks and an ordered parallel map. It sits below every other
//! module (CSV ingest, the solvers, evaluate and compensate use it), so no arrow points up.

use std::ops::Range;

/// Threads to use for block evaluation (the machine's, at most 8; asked once per process).
pub fn threads() -> usize {
    static THREADS: std::sync::OnceLock<usize> = std::sync::OnceLock::new();
    *THREADS.get_or_init(|| {
        std::thread::available_parallelism()
            .map_or(1, |n| n.get())
            .min(8)
    })
}

/// Split `0..n` into at most `parts` contiguous chunks.
pub fn chunks(n: usize, parts: usize) -> Vec<Range<usize>> {
    let parts = parts.max(1).min(n.max(1));
    let step = n.div_ceil(parts);
    (0..parts)
        .map(|i| (i * step).min(n)..((i + 1) * step).min(n))
        .filter(|r| !r.is_empty())
        .collect()
}

/// Blocks per chunk of a reduction over a problem's blocks ([`map_chunks`]).
pub const CHUNK_BLOCKS: usize = 2048;

/// `f` over the chunks of `0..blocks` (contiguous, [`CHUNK_BLOCKS`] each), on all cores, the
/// results in chunk order. The chunks do not depend on the number of cores, so sums of the
/// results taken in order are the same bytes on every machine.
pub fn map_chunks<T: Send>(blocks: usize, f: impl Fn(Range<usize>) -> T + Sync) -> Vec<T> {
    // One chunk runs here: the thread count (a read of the process's cgroup limits) is not
    // needed, which a small identify notices.
    let workers = if blocks <= CHUNK_BLOCKS { 1 } else { threads() };
    map_chunks_on(workers, blocks, f)
}

/// [`map_chunks`] on at most `workers` threads.
pub(crate) fn map_chunks_on<T: Send>(
    workers: usize,
    blocks: usize,
    f: impl Fn(Range<usize>) -> T + Sync,
) -> Vec<T> {
    let ranges: Vec<Range<usize>> = (0..blocks.div_ceil(CHUNK_BLOCKS).max(1))
        .map(|i| i * CHUNK_BLOCKS..((i + 1) * CHUNK_BLOCKS).min(blocks))
        .collect();
    let workers = workers.min(ranges.len());
    if workers <= 1 {
        return ranges.into_iter().map(&f).collect();
    }
    let (f, ranges) = (&f, &ranges);
    let mut done: Vec<(usize, T)> = std::thread::scope(|s| {
        let hs: Vec<_> = (0..workers)
            .map(|w| {
                s.spawn(move || {
                    (w..ranges.len())
                        .step_by(workers)
                        .map(|i| (i, f(ranges[i].clone())))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        hs.into_iter()
            .flat_map(|h| h.join().expect("worker"))
            .collect()
    });
    done.sort_by_key(|d| d.0);
    done.into_iter().map(|d| d.1).collect()
}
