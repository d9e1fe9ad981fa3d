//! The normal equations of wide problems (error models with maps) on every core, the same bytes
//! as the block-by-block accumulation of [`super::normal_equations`].
//!
//! The columns are split once per call into *dense* ones (non-zero in most rows of the first
//! blocks: chain elements, compliances, harmonics) and *sparse* ones (spline coefficients, prior
//! rows). Each entry of `J^T J` then has one accumulator for the chunk:
//!
//! - dense x dense: register tiles of 4 x 8 entries running down the rows (a SYRK), the rows'
//!   dense values packed contiguously;
//! - sparse x dense: per sparse column a row of the dense width, updated only by the blocks in
//!   which the sparse column is non-zero;
//! - sparse x sparse: the pairs of a block's non-zero sparse columns.
//!
//! Every accumulator starts at `+0` for the chunk and receives the products `J_ra J_rb` of the
//! chunk's rows in row order (a product and then a sum, no fused multiply-add), as the reference
//! does; the products the reference skips are exact zeros here (a zero factor times a finite
//! value), which leave a sum unchanged (`v + 0 = v`, and a sum that starts at `+0` is never `-0`
//! in round-to-nearest). So each entry is the reference's to the bit, on any number of threads.
//! A block with a value that is not finite makes the call fall back to the reference.
//!
//! The workers share each chunk: every worker evaluates its part of each batch of blocks and
//! hands it to the others, and each worker accumulates its own entries (tiles, sparse rows) over
//! all parts in block order. So the work of one chunk is split by entries, not by rows, and the
//! chunks and their order (the sums of [`super::map_chunks`]) stay as they are.

use super::{Normal, Problem, CHUNK_BLOCKS};
use nalgebra::{DMatrix, DVector};
use std::ops::Range;
use std::sync::{mpsc, Arc};

/// Parameters from which [`super::normal_equations`] takes this path.
pub(crate) const WIDE: usize = 64;

/// Blocks per batch (each worker evaluates `BATCH / workers` of them).
const BATCH: usize = 32;

/// Blocks looked at to split the columns into dense and sparse.
const PROBE: usize = 64;

/// Which columns are dense and which sparse.
struct Layout {
    /// Dense columns, increasing.
    dense: Vec<usize>,
    /// Sparse columns, increasing.
    sparse: Vec<usize>,
    /// The dense width padded to a multiple of 8.
    padded: usize,
}

impl Layout {
    /// Columns non-zero in at least half the rows of the first [`PROBE`] blocks are dense.
    fn of(problem: &dyn Problem, x: &[f64]) -> Layout {
        let n = problem.dim();
        let mut count = vec![0usize; n];
        let mut rows = 0usize;
        problem.eval(x, 0..problem.blocks().min(PROBE), true, &mut |_, r, jac| {
            for row in jac.chunks(n).take(r.len()) {
                for (c, v) in count.iter_mut().zip(row) {
                    *c += (*v != 0.0) as usize;
                }
            }
            rows += r.len();
        });
        let (mut dense, mut sparse) = (Vec::new(), Vec::new());
        for (c, &k) in count.iter().enumerate() {
            if rows > 0 && 2 * k >= rows {
                dense.push(c);
            } else {
                sparse.push(c);
            }
        }
        let padded = dense.len().div_ceil(8) * 8;
        Layout {
            dense,
            sparse,
            padded,
        }
    }
}

/// One worker's evaluated part of a batch.
#[derive(Default)]
struct Part {
    /// Residuals, row by row.
    r: Vec<f64>,
    /// Dense values, `padded` per row.
    d: Vec<f64>,
    /// Per block: first row, rows, first entry of `sp`, sparse columns, first entry of `val`.
    blocks: Vec<(usize, usize, usize, usize, usize)>,
    /// Sparse columns of each block (indices among the sparse), increasing.
    sp: Vec<usize>,
    /// Their values: for each block's sparse column, one value per row of the block.
    val: Vec<f64>,
    /// Whether every value is finite.
    finite: bool,
}

impl Part {
    fn of(problem: &dyn Problem, x: &[f64], range: Range<usize>, lay: &Layout) -> Part {
        let n = problem.dim();
        let ns = lay.sparse.len();
        let mut part = Part {
            finite: true,
            ..Part::default()
        };
        // Which columns are non-zero in some row of the block, and their list among the sparse.
        let mut any = vec![0u8; n];
        let mut list: Vec<usize> = vec![0; ns];
        problem.eval(x, range, true, &mut |_, r, jac| {
            part.push(r, jac, n, lay, &mut any, &mut list);
        });
        part
    }

    /// Add one block (`r`, row-major `jac` of `n` columns); `any` and `list` are scratch.
    fn push(
        &mut self,
        r: &[f64],
        jac: &[f64],
        n: usize,
        lay: &Layout,
        any: &mut [u8],
        list: &mut [usize],
    ) {
        let part = self;
        avx2_or_plain!(Part::push_loops; part: &mut Part, r: &[f64], jac: &[f64], n: usize,
            lay: &Layout, any: &mut [u8], list: &mut [usize]);
    }

    /// The loops of [`Part::push`].
    #[inline(always)]
    fn push_loops(
        &mut self,
        r: &[f64],
        jac: &[f64],
        n: usize,
        lay: &Layout,
        any: &mut [u8],
        list: &mut [usize],
    ) {
        let p = lay.padded;
        let row0 = self.r.len();
        let k = r.len();
        let sp0 = self.sp.len();
        let val0 = self.val.len();
        self.r.extend_from_slice(r);
        let mut finite = all_finite(r);
        any.fill(0);
        for row in jac.chunks(n).take(k) {
            finite &= all_finite(row);
            let at = self.d.len();
            self.d.resize(at + p, 0.0);
            for (dst, &c) in self.d[at..].iter_mut().zip(&lay.dense) {
                *dst = row[c];
            }
            for (m, &v) in any.iter_mut().zip(row) {
                *m |= (v != 0.0) as u8;
            }
        }
        let mut count = 0;
        for (si, &c) in lay.sparse.iter().enumerate() {
            list[count] = si;
            count += any[c] as usize;
        }
        for &si in &list[..count] {
            let c = lay.sparse[si];
            self.sp.push(si);
            self.val.extend((0..k).map(|a| jac[a * n + c]));
        }
        self.finite &= finite;
        self.blocks.push((row0, k, sp0, count, val0));
    }
}

/// Whether every value of `v` is finite (its exponent bits not all ones), without branches.
#[inline(always)]
fn all_finite(v: &[f64]) -> bool {
    const EXP: u64 = 0x7ff0_0000_0000_0000;
    v.iter()
        .fold(0u64, |f, x| f | ((x.to_bits() & EXP) == EXP) as u64)
        == 0
}

/// One worker's accumulators for a chunk (only its own entries are written).
struct Sums {
    /// Dense x dense, `padded x padded` row-major (upper triangle read).
    dd: Vec<f64>,
    /// Sparse x dense: a row of `padded` per sparse column.
    sd: Vec<f64>,
    /// Sparse x sparse: row `si / workers` of `ns` for each sparse column `si` of this
    /// worker's (upper triangle read).
    ss: Vec<f64>,
    /// `J^T r`, dense then sparse.
    rd: Vec<f64>,
    rs: Vec<f64>,
    ssr: f64,
    rows: usize,
}

impl Sums {
    fn new(lay: &Layout, workers: usize) -> Sums {
        let (p, ns) = (lay.padded, lay.sparse.len());
        Sums {
            dd: vec![0.0; p * p],
            sd: vec![0.0; ns * p],
            ss: vec![0.0; ns.div_ceil(workers) * ns],
            rd: vec![0.0; p],
            rs: vec![0.0; ns],
            ssr: 0.0,
            rows: 0,
        }
    }
}

/// The tiles `(first row, first column)` of the dense upper triangle, 4 x 8 each.
fn tiles(padded: usize) -> Vec<(usize, usize)> {
    let mut t = Vec::new();
    for a0 in (0..padded).step_by(4) {
        for b0 in (0..padded).step_by(8) {
            if b0 + 8 > a0 {
                t.push((a0, b0));
            }
        }
    }
    t
}

/// Add the parts of one batch (in order) to worker `w`'s entries of `sums`.
fn accumulate(
    sums: &mut Sums,
    parts: &[Arc<Part>],
    lay: &Layout,
    tiles: &[(usize, usize)],
    w: usize,
    workers: usize,
) {
    avx2_or_plain!(accumulate_loops; sums: &mut Sums, parts: &[Arc<Part>], lay: &Layout,
        tiles: &[(usize, usize)], w: usize, workers: usize);
}

/// The loops of [`accumulate`].
#[inline(always)]
fn accumulate_loops(
    sums: &mut Sums,
    parts: &[Arc<Part>],
    lay: &Layout,
    tiles: &[(usize, usize)],
    w: usize,
    workers: usize,
) {
    let p = lay.padded;
    let ns = lay.sparse.len();
    // Dense x dense: this worker's tiles, down every row of the batch.
    for &(a0, b0) in tiles.iter().skip(w).step_by(workers) {
        let mut acc = [[0.0f64; 8]; 4];
        for (i, a) in acc.iter_mut().enumerate() {
            a.copy_from_slice(&sums.dd[(a0 + i) * p + b0..(a0 + i) * p + b0 + 8]);
        }
        for part in parts {
            for row in part.d.chunks_exact(p) {
                let b: [f64; 8] = row[b0..b0 + 8].try_into().expect("eight columns");
                for (i, a) in acc.iter_mut().enumerate() {
                    let f = row[a0 + i];
                    for j in 0..8 {
                        a[j] += f * b[j];
                    }
                }
            }
        }
        for (i, a) in acc.iter().enumerate() {
            sums.dd[(a0 + i) * p + b0..(a0 + i) * p + b0 + 8].copy_from_slice(a);
        }
    }
    for part in parts {
        if w == 0 {
            if p > 0 {
                for (row, &rk) in part.d.chunks_exact(p).zip(&part.r) {
                    for (g, &v) in sums.rd.iter_mut().zip(row) {
                        *g += v * rk;
                    }
                }
            }
            for &rk in &part.r {
                sums.ssr += rk * rk;
            }
            sums.rows += part.r.len();
        }
        for &(row0, k, sp0, count, val0) in &part.blocks {
            let sp = &part.sp[sp0..sp0 + count];
            for (e, &si) in sp.iter().enumerate() {
                if si % workers != w {
                    continue;
                }
                // This block's values of sparse column si, one per row.
                let f = &part.val[val0 + e * k..val0 + (e + 1) * k];
                // J^T r.
                for (a, &fa) in f.iter().enumerate() {
                    sums.rs[si] += fa * part.r[row0 + a];
                }
                // Sparse x dense, rows in order (three at a time share one pass).
                let dst = &mut sums.sd[si * p..(si + 1) * p];
                let rows = &part.d[row0 * p..(row0 + k) * p];
                let mut a = 0;
                while a + 3 <= k {
                    let (x, y, z) = (
                        &rows[a * p..(a + 1) * p],
                        &rows[(a + 1) * p..(a + 2) * p],
                        &rows[(a + 2) * p..(a + 3) * p],
                    );
                    let (fx, fy, fz) = (f[a], f[a + 1], f[a + 2]);
                    for (((d, x), y), z) in dst.iter_mut().zip(x).zip(y).zip(z) {
                        let mut v = *d;
                        v += fx * x;
                        v += fy * y;
                        v += fz * z;
                        *d = v;
                    }
                    a += 3;
                }
                while a < k {
                    let fx = f[a];
                    for (d, x) in dst.iter_mut().zip(&rows[a * p..(a + 1) * p]) {
                        *d += fx * x;
                    }
                    a += 1;
                }
                // Sparse x sparse, from this column on.
                let own = si / workers;
                let srow = &mut sums.ss[own * ns..(own + 1) * ns];
                for (e2, &sj) in sp.iter().enumerate().skip(e) {
                    let g = &part.val[val0 + e2 * k..val0 + (e2 + 1) * k];
                    let mut v = srow[sj];
                    for (fa, ga) in f.iter().zip(g) {
                        v += fa * ga;
                    }
                    srow[sj] = v;
                }
            }
        }
    }
}

/// The normal equations of `problem` at `x` with [`Layout`] tiles on `workers` threads: the
/// chunks of [`super::map_chunks`] one after the other, each shared by the workers; `None` when
/// a value is not finite (the caller then takes the reference path).
pub(crate) fn normal_equations(problem: &dyn Problem, x: &[f64], workers: usize) -> Option<Normal> {
    let n = problem.dim();
    let blocks = problem.blocks();
    let lay = Layout::of(problem, x);
    let tl = tiles(lay.padded);
    let chunks: Vec<Range<usize>> = (0..blocks.div_ceil(CHUNK_BLOCKS).max(1))
        .map(|i| i * CHUNK_BLOCKS..((i + 1) * CHUNK_BLOCKS).min(blocks))
        .collect();
    let workers = workers.max(1);
    // The batches of every chunk, and each worker's part of each batch.
    let batches: Vec<(usize, Range<usize>)> = chunks
        .iter()
        .enumerate()
        .flat_map(|(c, r)| {
            (r.start..r.end)
                .step_by(BATCH)
                .map(move |s| (c, s..(s + BATCH).min(r.end)))
        })
        .collect();
    let part_of = |b: &Range<usize>, w: usize| -> Range<usize> {
        let len = b.len();
        let step = len.div_ceil(workers);
        let s = (b.start + w * step).min(b.end);
        s..(s + step).min(b.end)
    };
    // Each worker: its entries of every chunk, or None after a value that is not finite.
    let work = |w: usize,
                tx: Vec<Option<mpsc::Sender<Arc<Part>>>>,
                rx: Vec<Option<mpsc::Receiver<Arc<Part>>>>|
     -> Option<Vec<Sums>> {
        let mut out = Vec::with_capacity(chunks.len());
        let mut sums = Sums::new(&lay, workers);
        let mut chunk = 0;
        let mut ok = true;
        for (c, b) in &batches {
            if *c != chunk {
                out.push(std::mem::replace(&mut sums, Sums::new(&lay, workers)));
                chunk = *c;
            }
            let mine = Arc::new(Part::of(problem, x, part_of(b, w), &lay));
            for t in tx.iter().flatten() {
                // A worker that stopped has seen the same value that is not finite.
                let _ = t.send(mine.clone());
            }
            let parts: Vec<Arc<Part>> = (0..workers)
                .map(|v| match &rx[v] {
                    Some(r) => r.recv().expect("every worker sends every part"),
                    None => mine.clone(),
                })
                .collect();
            if !parts.iter().all(|p| p.finite) {
                ok = false;
                break;
            }
            accumulate(&mut sums, &parts, &lay, &tl, w, workers);
        }
        out.push(sums);
        ok.then_some(out)
    };
    // Channels: tx[w][v] sends w's parts to v.
    let mut txs: Vec<Vec<Option<mpsc::Sender<Arc<Part>>>>> = (0..workers)
        .map(|_| (0..workers).map(|_| None).collect())
        .collect();
    let mut rxs: Vec<Vec<Option<mpsc::Receiver<Arc<Part>>>>> = (0..workers)
        .map(|_| (0..workers).map(|_| None).collect())
        .collect();
    for w in 0..workers {
        for v in 0..workers {
            if w != v {
                let (t, r) = mpsc::channel();
                txs[w][v] = Some(t);
                rxs[v][w] = Some(r);
            }
        }
    }
    let mut per_worker: Vec<Option<Vec<Sums>>> = std::thread::scope(|s| {
        let work = &work;
        let mut handles = Vec::new();
        let mut mine = None;
        for (w, (tx, rx)) in txs.into_iter().zip(rxs).enumerate() {
            if w == 0 {
                mine = Some((tx, rx));
            } else {
                handles.push(s.spawn(move || work(w, tx, rx)));
            }
        }
        let (tx, rx) = mine.expect("worker 0");
        let mut all = vec![work(0, tx, rx)];
        all.extend(handles.into_iter().map(|h| h.join().expect("worker")));
        all
    });
    if per_worker.iter().any(Option::is_none) {
        return None;
    }
    let per_worker: Vec<Vec<Sums>> = per_worker
        .iter_mut()
        .map(|s| s.take().expect("checked"))
        .collect();
    let p = lay.padded;
    let ns = lay.sparse.len();
    let mut total = Normal {
        jtj: DMatrix::zeros(n, n),
        jtr: DVector::zeros(n),
        ssr: 0.0,
        rows: 0,
        norms: None,
    };
    // Dense x dense: tile t belongs to worker t % workers.
    let mut owner = vec![0usize; p * p];
    for (t, &(a0, b0)) in tl.iter().enumerate() {
        for i in 0..4 {
            for j in 0..8 {
                owner[(a0 + i) * p + b0 + j] = t % workers;
            }
        }
    }
    let mut by_worker: Vec<_> = per_worker.into_iter().map(Vec::into_iter).collect();
    for _ in &chunks {
        let sums: Vec<Sums> = by_worker
            .iter_mut()
            .map(|w| w.next().expect("one sum per chunk and worker"))
            .collect();
        // Symmetric: the column-major slice is written at (a, b) and (b, a) alike.
        let mut m = vec![0.0; n * n];
        let mut jtr = DVector::zeros(n);
        for (i, &a) in lay.dense.iter().enumerate() {
            for (j, &b) in lay.dense.iter().enumerate().skip(i) {
                let v = sums[owner[i * p + j]].dd[i * p + j];
                m[a * n + b] = v;
                m[b * n + a] = v;
            }
            jtr[a] = sums[0].rd[i];
        }
        for (si, &s) in lay.sparse.iter().enumerate() {
            let own_sums = &sums[si % workers];
            for (i, &a) in lay.dense.iter().enumerate() {
                let v = own_sums.sd[si * p + i];
                m[s * n + a] = v;
                m[a * n + s] = v;
            }
            let own = si / workers;
            for (sj, &b) in lay.sparse.iter().enumerate().skip(si) {
                let v = own_sums.ss[own * ns + sj];
                m[s * n + b] = v;
                m[b * n + s] = v;
            }
            jtr[s] = own_sums.rs[si];
        }
        total.jtj += DMatrix::from_vec(n, n, m);
        total.jtr += jtr;
        total.ssr += sums[0].ssr;
        total.rows += sums[0].rows;
    }
    Some(total)
}

#[cfg(test)]
mod tests {
    use super::super::{normal_equations_by_blocks, BlockSink};
    use super::*;

    /// Blocks of 3 rows (and 1-row prior blocks at the end) with dense columns, a few sparse
    /// runs per block, zeros, negative zeros and tiny values: like a spline model's Jacobian.
    struct Sparse {
        n: usize,
        blocks: usize,
        priors: usize,
    }

    fn value(seed: u64) -> f64 {
        let (s, u) = crate::solve::hashed(seed);
        match s % 17 {
            0 => 0.0,
            1 => -0.0,
            2 => u * 1e-300,
            _ => u * 10f64.powi((s % 11) as i32 - 5),
        }
    }

    impl Problem for Sparse {
        fn dim(&self) -> usize {
            self.n
        }
        fn blocks(&self) -> usize {
            self.blocks + self.priors
        }
        fn max_rows(&self) -> usize {
            3
        }
        fn eval(&self, x: &[f64], range: Range<usize>, want_jac: bool, sink: &mut BlockSink) {
            let n = self.n;
            for b in range {
                let seed = (b as u64 + 1) * 1000 + (x[0].to_bits() % 7);
                if b >= self.blocks {
                    let mut jac = vec![0.0; n];
                    jac[(b * 7) % n] = 1.0 + b as f64;
                    sink(b, &[value(seed)], if want_jac { &jac } else { &[] });
                    continue;
                }
                let rows = 3;
                let r: Vec<f64> = (0..rows).map(|k| value(seed + k as u64)).collect();
                let mut jac = vec![0.0; rows * n];
                let starts = [20 + (b * 5) % 30, 55 + (b * 11) % 40, 100 + (b * 3) % 20];
                for k in 0..rows {
                    for c in 0..20 {
                        jac[k * n + c] = value(seed * 31 + (k * n + c) as u64);
                    }
                    for &s0 in &starts {
                        for c in s0..(s0 + 4).min(n) {
                            jac[k * n + c] = value(seed * 37 + (k * n + c) as u64);
                        }
                    }
                }
                sink(b, &r, if want_jac { &jac } else { &[] });
            }
        }
    }

    fn bits(ne: &Normal) -> (Vec<u64>, Vec<u64>, u64, usize) {
        (
            ne.jtj.iter().map(|v| v.to_bits()).collect(),
            ne.jtr.iter().map(|v| v.to_bits()).collect(),
            ne.ssr.to_bits(),
            ne.rows,
        )
    }

    #[test]
    fn the_tiled_normal_equations_are_the_reference_bytes_on_any_number_of_workers() {
        // Two chunks (the second partly prior rows), so the chunk sums are exercised too.
        let p = Sparse {
            n: 130,
            blocks: CHUNK_BLOCKS + 300,
            priors: 90,
        };
        let x = vec![0.5; p.n];
        let reference = bits(&normal_equations_by_blocks(&p, &x));
        for workers in [1, 2, 3] {
            let ne = normal_equations(&p, &x, workers).expect("finite");
            assert_eq!(bits(&ne), reference, "{workers} workers");
        }
        assert!(reference.0.iter().filter(|&&v| v != 0).count() > 5000);
    }

    #[test]
    fn a_problem_without_dense_columns_keeps_its_residuals() {
        // Prior rows only: every column sparse, so no dense pass, and still the sum of squares.
        let p = Sparse {
            n: 80,
            blocks: 0,
            priors: 500,
        };
        let x = vec![0.25; p.n];
        let reference = bits(&normal_equations_by_blocks(&p, &x));
        for workers in [1, 2] {
            let ne = normal_equations(&p, &x, workers).expect("finite");
            assert_eq!(bits(&ne), reference, "{workers} workers");
        }
        assert!(normal_equations_by_blocks(&p, &x).ssr > 0.0);
    }

    /// [`Sparse`] with one value that is not finite.
    struct WithInfinity(Sparse);

    impl Problem for WithInfinity {
        fn dim(&self) -> usize {
            self.0.dim()
        }
        fn blocks(&self) -> usize {
            self.0.blocks()
        }
        fn max_rows(&self) -> usize {
            3
        }
        fn eval(&self, x: &[f64], range: Range<usize>, want_jac: bool, sink: &mut BlockSink) {
            self.0.eval(x, range, want_jac, &mut |b, r, j| {
                if b == 77 && want_jac {
                    let mut j = j.to_vec();
                    j[5] = f64::INFINITY;
                    sink(b, r, &j);
                } else {
                    sink(b, r, j);
                }
            });
        }
    }

    #[test]
    fn a_value_that_is_not_finite_is_left_to_the_reference() {
        let p = WithInfinity(Sparse {
            n: 70,
            blocks: 200,
            priors: 0,
        });
        for workers in [1, 2] {
            assert!(normal_equations(&p, &vec![0.0; 70], workers).is_none());
        }
    }
}
