//! The least-squares problem definition and the solvers that read it, below every measurement
//! kind and every command.
//!
//! A [`Problem`] is a list of residual blocks (one per measurement) and their Jacobian with respect
//! to the free parameters. Points, poses and probe touches (in `measure`) differ only in the
//! residual; the solvers here differ only in how they search. [`normal_equations`] accumulates
//! `J^T J` and `J^T r` block by block on all cores, so memory is bounded by the parameter count,
//! not by the number of points.
//!
//! This module imports nothing above `kinematics`, `robot`, `params` and `units`: `measure`
//! implements [`Problem`] for its measurement kinds and `identify` runs the pipeline.

pub mod abc;
pub mod cholesky;
pub mod de;
mod gram_rank;
pub mod gsa;
pub mod identifiability;
pub mod linear;
pub mod lm;
pub mod metaheuristic;
mod narrow;
mod normal;
pub mod pso;
pub mod robust;
pub mod solver;

use nalgebra::{DMatrix, DVector};
use std::ops::Range;

/// The callback of [`Problem::eval`]: block index, residuals, row-major Jacobian.
pub type BlockSink<'a> = dyn FnMut(usize, &[f64], &[f64]) + 'a;

/// A least-squares problem in blocks: residuals and their derivatives with respect to `dim()`
/// parameters.
pub trait Problem: Sync {
    /// Number of free parameters.
    fn dim(&self) -> usize;
    /// Number of residual blocks (measurements).
    fn blocks(&self) -> usize;
    /// Largest number of rows of any block.
    fn max_rows(&self) -> usize;
    /// Evaluate the blocks in `range` at parameters `x`, calling `sink(block, r, jac)` for each,
    /// where `jac` is row-major `r.len() x dim()` (empty when `want_jac` is false).
    fn eval(&self, x: &[f64], range: Range<usize>, want_jac: bool, sink: &mut BlockSink);
    /// Evaluate the blocks listed in `blocks`, in that order, calling `sink(i, r, jac)` with `i`
    /// the position in the list. The same numbers as [`Problem::eval`] block by block (the
    /// default); problems with a set-up cost per call (a chain to perturb) do it once here.
    fn eval_list(&self, x: &[f64], blocks: &[usize], want_jac: bool, sink: &mut BlockSink) {
        for (i, &b) in blocks.iter().enumerate() {
            self.eval(x, b..b + 1, want_jac, &mut |_, r, j| sink(i, r, j));
        }
    }
    /// The largest magnitude of the values a residual is computed from, in the residuals' unit
    /// (for measured points, the largest measured coordinate): a residual is computed with a
    /// rounding error of a few units in the last place of this. [`lm::solve`] stops when its
    /// Gauss-Newton step would change the residuals by no more than that rounding. 0 (the
    /// default) when not known: no such stop.
    fn magnitude(&self) -> f64 {
        0.0
    }
}

/// The largest absolute coordinate of `points` (0 for none; a non-finite coordinate gives a
/// non-finite result): the [`Problem::magnitude`] of residuals that are differences of them.
pub fn largest_coordinate(points: &[nalgebra::Vector3<f64>]) -> f64 {
    points
        .iter()
        .map(|p| p.x.abs().max(p.y.abs()).max(p.z.abs()))
        .fold(0.0, f64::max)
}

/// `J^T J`, `J^T r` and the sum of squared residuals at one point.
#[derive(Debug, Clone)]
pub struct Normal {
    /// `J^T J` (dim x dim).
    pub jtj: DMatrix<f64>,
    /// `J^T r`.
    pub jtr: DVector<f64>,
    /// Sum of squared residuals.
    pub ssr: f64,
    /// Number of residual rows.
    pub rows: usize,
    /// The residual norm of every block, in block order (`sqrt` of the block's sum of squares,
    /// the numbers of [`robust::block_norms`] at the same point), when the path that summed
    /// these equations kept them: narrow problems do ([`normal_equations`]), wide ones do not.
    pub norms: Option<Vec<f64>>,
}

/// The parallel helpers live below every module ([`crate::parallel`]); re-exported here for the
/// solvers and their callers.
pub use crate::parallel::{chunks, map_chunks, threads, CHUNK_BLOCKS};

/// Accumulate the normal equations of `problem` at `x`, block by block, on all cores.
/// The result is deterministic and the same on every machine: the chunks are fixed
/// ([`map_chunks`]) and summed in order.
pub fn normal_equations(problem: &dyn Problem, x: &[f64]) -> Normal {
    if problem.dim() >= normal::WIDE {
        if let Some(ne) = normal::normal_equations(problem, x, threads()) {
            return ne;
        }
        return normal_equations_by_blocks(problem, x);
    }
    // Narrow problems: each chunk in register tiles ([`narrow`]), the reference's bytes; a chunk
    // with a value that is not finite by the reference itself.
    sum_chunks(
        problem.dim(),
        map_chunks(problem.blocks(), |range| {
            narrow::chunk(problem, x, range.clone())
                .unwrap_or_else(|| reference_chunk(problem, x, range))
        }),
    )
}

/// [`normal_equations`] block by block, each chunk on one core: the reference the wide path
/// ([`normal`]) and the narrow one ([`narrow`]) reproduce to the bit, and the path of chunks with
/// values that are not finite.
fn normal_equations_by_blocks(problem: &dyn Problem, x: &[f64]) -> Normal {
    sum_chunks(
        problem.dim(),
        map_chunks(problem.blocks(), |range| reference_chunk(problem, x, range)),
    )
}

/// The sum of the chunks' normal equations, in chunk order.
fn sum_chunks(n: usize, parts: Vec<Normal>) -> Normal {
    let mut total = Normal {
        jtj: DMatrix::zeros(n, n),
        jtr: DVector::zeros(n),
        ssr: 0.0,
        rows: 0,
        norms: Some(Vec::new()),
    };
    for p in parts {
        total.jtj += p.jtj;
        total.jtr += p.jtr;
        total.ssr += p.ssr;
        total.rows += p.rows;
        total.norms = match (total.norms, p.norms) {
            (Some(mut all), Some(part)) => {
                all.extend(part);
                Some(all)
            }
            _ => None,
        };
    }
    total
}

/// The normal equations of the blocks `range`, block by block (the reference of every path).
fn reference_chunk(problem: &dyn Problem, x: &[f64], range: Range<usize>) -> Normal {
    let n = problem.dim();
    let mut norms = BlockNorms::new(range.clone());
    // Upper triangle accumulated in a flat buffer, mirrored at the end.
    let mut jtj = vec![0.0; n * n];
    let mut jtr = vec![0.0; n];
    let mut ssr = 0.0;
    let mut rows = 0;
    // The non-zero columns of a row of a sparse block.
    let mut nz: Vec<usize> = Vec::with_capacity(n);
    problem.eval(x, range, true, &mut |b, r, jac| {
        norms.set(b, r);
        // A sparse block (error-model maps: a spline has four non-zero basis functions per
        // joint and row) runs over its non-zero columns only; a dense one takes the blocked
        // rank updates. Either way every sum adds the same non-zero products in the same
        // row order, so the result is the dense one to the bit.
        if jac.iter().filter(|v| **v != 0.0).count() * 2 < jac.len() {
            if !accumulate_sparse(&mut jtj, &mut jtr, n, r, jac, &mut nz) {
                for (k, &rk) in r.iter().enumerate() {
                    let row = &jac[k * n..(k + 1) * n];
                    nz.clear();
                    nz.extend((0..n).filter(|&a| row[a] != 0.0));
                    for (i, &a) in nz.iter().enumerate() {
                        let ja = row[a];
                        jtr[a] += ja * rk;
                        let dst = &mut jtj[a * n..(a + 1) * n];
                        for &b in &nz[i..] {
                            dst[b] += ja * row[b];
                        }
                    }
                }
            }
        } else {
            accumulate(&mut jtj, &mut jtr, n, r, jac);
        }
        for &rk in r {
            ssr += rk * rk;
        }
        rows += r.len();
    });
    let mut m = DMatrix::from_row_slice(n, n, &jtj);
    for a in 0..n {
        for b in 0..a {
            m[(a, b)] = m[(b, a)];
        }
    }
    Normal {
        jtj: m,
        jtr: DVector::from_vec(jtr),
        ssr,
        rows,
        norms: norms.finish(),
    }
}

/// Add one block's rows to the upper triangle of `J^T J` (row-major, `n x n`) and to `J^T r`.
///
/// Every entry receives the products of the rows in row order, each row skipped where its
/// factor is zero, so the sums are the same bytes as adding one row at a time; three rows at a
/// time share one load and store of each entry of `J^T J` (a point block is one pass).
///
/// On x86-64 processors with AVX2 the same loops run four entries per instruction: separate
/// multiplies and adds (no fused multiply-add), so the same bytes as without it.
fn accumulate(jtj: &mut [f64], jtr: &mut [f64], n: usize, r: &[f64], jac: &[f64]) {
    avx2_or_plain!(accumulate_rows; jtj: &mut [f64], jtr: &mut [f64], n: usize, r: &[f64], jac: &[f64])
}

/// The loops of [`accumulate`].
#[inline(always)]
fn accumulate_rows(jtj: &mut [f64], jtr: &mut [f64], n: usize, r: &[f64], jac: &[f64]) {
    for (rc, jc) in r.chunks(3).zip(jac.chunks(3 * n)) {
        for a in 0..n {
            let mut f = [0.0; 3];
            let mut rows: [&[f64]; 3] = [&[]; 3];
            let mut c = 0;
            for (k, &rk) in rc.iter().enumerate() {
                let row = &jc[k * n + a..(k + 1) * n];
                let ja = row[0];
                if ja != 0.0 {
                    jtr[a] += ja * rk;
                    f[c] = ja;
                    rows[c] = row;
                    c += 1;
                }
            }
            let dst = &mut jtj[a * n + a..(a + 1) * n];
            match c {
                0 => {}
                1 => {
                    for (d, x) in dst.iter_mut().zip(rows[0]) {
                        *d += f[0] * x;
                    }
                }
                2 => {
                    for ((d, x), y) in dst.iter_mut().zip(rows[0]).zip(rows[1]) {
                        let mut v = *d;
                        v += f[0] * x;
                        v += f[1] * y;
                        *d = v;
                    }
                }
                _ => {
                    for (((d, x), y), z) in dst.iter_mut().zip(rows[0]).zip(rows[1]).zip(rows[2]) {
                        let mut v = *d;
                        v += f[0] * x;
                        v += f[1] * y;
                        v += f[2] * z;
                        *d = v;
                    }
                }
            }
        }
    }
}

/// Add a sparse block's rows to the upper triangle of `J^T J` and to `J^T r`, over the union
/// of the rows' non-zero columns taken as contiguous runs, so the inner loops are contiguous
/// like [`accumulate`]'s. Returns false (and adds nothing) when the block holds a value that is
/// not finite, for the caller's row-at-a-time loop.
///
/// The same bytes as that loop: every entry receives the products of the rows in row order, and
/// the extra products a union brings are zeros, which leave a sum unchanged (`v + 0 = v`, and a
/// sum that starts at `+0` is never `-0`: round to nearest gives `+0` for an exact zero sum).
fn accumulate_sparse(
    jtj: &mut [f64],
    jtr: &mut [f64],
    n: usize,
    r: &[f64],
    jac: &[f64],
    nz: &mut Vec<usize>,
) -> bool {
    // Which columns are non-zero in some row (marked 1), and whether every value is finite.
    nz.clear();
    nz.resize(n, 0);
    let mut finite = true;
    for row in jac.chunks(n) {
        for (m, &v) in nz.iter_mut().zip(row) {
            *m |= (v != 0.0) as usize;
            finite &= v.is_finite();
        }
    }
    if !finite {
        return false;
    }
    // Contiguous runs of the union: [start, end).
    let mut runs: Vec<(usize, usize)> = Vec::new();
    for a in (0..n).filter(|&a| nz[a] != 0) {
        match runs.last_mut() {
            Some(last) if last.1 == a => last.1 = a + 1,
            _ => runs.push((a, a + 1)),
        }
    }
    let runs = &runs[..];
    avx2_or_plain!(accumulate_runs;
        jtj: &mut [f64], jtr: &mut [f64], n: usize, r: &[f64], jac: &[f64], runs: &[(usize, usize)]);
    true
}

/// The loops of [`accumulate_sparse`]: for each non-zero column `a`, the rows (three at a time,
/// in order) times their entries over the runs from `a` on.
#[inline(always)]
fn accumulate_runs(
    jtj: &mut [f64],
    jtr: &mut [f64],
    n: usize,
    r: &[f64],
    jac: &[f64],
    runs: &[(usize, usize)],
) {
    for (rc, jc) in r.chunks(3).zip(jac.chunks(3 * n)) {
        for (ri, &(s0, e0)) in runs.iter().enumerate() {
            for a in s0..e0 {
                let mut f = [0.0; 3];
                let mut rows: [&[f64]; 3] = [&[]; 3];
                let mut c = 0;
                for (k, &rk) in rc.iter().enumerate() {
                    let row = &jc[k * n..(k + 1) * n];
                    let ja = row[a];
                    if ja != 0.0 {
                        jtr[a] += ja * rk;
                        f[c] = ja;
                        rows[c] = row;
                        c += 1;
                    }
                }
                if c == 0 {
                    continue;
                }
                let dst = &mut jtj[a * n..(a + 1) * n];
                for (k, &(s, e)) in runs[ri..].iter().enumerate() {
                    let s = if k == 0 { a } else { s };
                    let d = &mut dst[s..e];
                    match c {
                        1 => {
                            for (d, x) in d.iter_mut().zip(&rows[0][s..e]) {
                                *d += f[0] * x;
                            }
                        }
                        2 => {
                            for ((d, x), y) in d.iter_mut().zip(&rows[0][s..e]).zip(&rows[1][s..e])
                            {
                                let mut v = *d;
                                v += f[0] * x;
                                v += f[1] * y;
                                *d = v;
                            }
                        }
                        _ => {
                            for (((d, x), y), z) in d
                                .iter_mut()
                                .zip(&rows[0][s..e])
                                .zip(&rows[1][s..e])
                                .zip(&rows[2][s..e])
                            {
                                let mut v = *d;
                                v += f[0] * x;
                                v += f[1] * y;
                                v += f[2] * z;
                                *d = v;
                            }
                        }
                    }
                }
            }
        }
    }
}

/// The residual norms of the blocks of one chunk, as the sink sees them.
pub(crate) struct BlockNorms {
    range: Range<usize>,
    norms: Vec<f64>,
    seen: usize,
}

impl BlockNorms {
    pub(crate) fn new(range: Range<usize>) -> BlockNorms {
        BlockNorms {
            norms: vec![0.0; range.len()],
            range,
            seen: 0,
        }
    }
    /// Block `b`'s residuals `r`: its norm as [`robust::block_norms`] computes it.
    #[inline]
    pub(crate) fn set(&mut self, b: usize, r: &[f64]) {
        if let Some(v) = b
            .checked_sub(self.range.start)
            .and_then(|k| self.norms.get_mut(k))
        {
            *v = r.iter().map(|a| a * a).sum::<f64>().sqrt();
            self.seen += 1;
        }
    }
    /// The norms, if every block of the range was seen once.
    pub(crate) fn finish(self) -> Option<Vec<f64>> {
        (self.seen == self.norms.len()).then_some(self.norms)
    }
}

/// Sum of squared residuals at `x` (no Jacobian), on all cores; the same on every machine
/// ([`map_chunks`]).
pub fn sum_of_squares(problem: &dyn Problem, x: &[f64]) -> f64 {
    map_chunks(problem.blocks(), |range| {
        let mut ssr = 0.0;
        problem.eval(x, range, false, &mut |_, r, _| {
            ssr += r.iter().map(|v| v * v).sum::<f64>();
        });
        ssr
    })
    .into_iter()
    .sum()
}

/// The Euclidean length of every column of a stacked Jacobian: the one column scaling of every
/// rank decision and column-scaled step (identifiability, the plane observability, Zhong and
/// Lewis's eq. 17), so they do not depend on the units. Levenberg-Marquardt, which never stacks
/// the Jacobian, takes the same lengths from the diagonal of `J^T J` (`lm::column_scales`).
pub fn column_norms(jac: &DMatrix<f64>) -> Vec<f64> {
    (0..jac.ncols()).map(|c| jac.column(c).norm()).collect()
}

/// `jac` with every column divided by its length (a zero column by 1e-300, so it stays zero),
/// and the lengths divided by.
pub fn unit_columns(jac: &DMatrix<f64>) -> (DMatrix<f64>, Vec<f64>) {
    let norms: Vec<f64> = column_norms(jac).iter().map(|v| v.max(1e-300)).collect();
    let mut m = jac.clone();
    for (c, nc) in norms.iter().enumerate() {
        m.column_mut(c).scale_mut(1.0 / nc);
    }
    (m, norms)
}

/// The stacked residuals and Jacobian of the blocks `which` (all blocks when `None`).
pub fn stacked(
    problem: &dyn Problem,
    x: &[f64],
    which: Option<&[usize]>,
) -> (DMatrix<f64>, DVector<f64>) {
    let n = problem.dim();
    let mut rows_r: Vec<f64> = Vec::new();
    let mut rows_j: Vec<f64> = Vec::new();
    let mut take = |_: usize, r: &[f64], j: &[f64]| {
        rows_r.extend_from_slice(r);
        rows_j.extend_from_slice(j);
    };
    match which {
        None => problem.eval(x, 0..problem.blocks(), true, &mut take),
        Some(list) => problem.eval_list(x, list, true, &mut take),
    }
    let m = rows_r.len();
    (
        DMatrix::from_row_slice(m, n, &rows_j),
        DVector::from_vec(rows_r),
    )
}

/// Evenly spaced block indices, at most `max` of them, for analyses that need the stacked
/// Jacobian of a very large problem.
pub fn sample_blocks(blocks: usize, max: usize) -> Vec<usize> {
    if blocks <= max {
        return (0..blocks).collect();
    }
    (0..max).map(|i| i * blocks / max).collect()
}

/// Test data: a seed hashed (a multiply-add step and a xor-shift-multiply mix) to its mixed bits
/// and a uniform value in `[-0.5, 0.5)`, for the normal-equation tests' Jacobian entries.
#[cfg(test)]
pub(crate) fn hashed(seed: u64) -> (u64, f64) {
    let mut s = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    s ^= s >> 29;
    s = s.wrapping_mul(0xbf58476d1ce4e5b9);
    (s, (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::parallel::map_chunks_on;

    #[test]
    fn accumulation_is_the_same_bytes_as_one_row_at_a_time() {
        // Blocks of 1 to 7 rows with zeros, negative zeros and tiny values in the Jacobian.
        let n = 9;
        let mut jtj = vec![0.0; n * n];
        let mut jtr = vec![0.0; n];
        let (mut jtj1, mut jtr1) = (jtj.clone(), jtr.clone());
        let mut seed = 7u64;
        let mut next = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let u = (seed >> 11) as f64 / (1u64 << 53) as f64;
            match seed % 7 {
                0 => 0.0,
                1 => -0.0,
                2 => u * 1e-300,
                _ => (u - 0.5) * 10f64.powi((seed % 13) as i32 - 6),
            }
        };
        for rows in (1..=7).cycle().take(60) {
            let r: Vec<f64> = (0..rows).map(|_| next()).collect();
            let jac: Vec<f64> = (0..rows * n).map(|_| next()).collect();
            accumulate(&mut jtj, &mut jtr, n, &r, &jac);
            for (k, &rk) in r.iter().enumerate() {
                let row = &jac[k * n..(k + 1) * n];
                for a in 0..n {
                    if row[a] == 0.0 {
                        continue;
                    }
                    jtr1[a] += row[a] * rk;
                    for b in a..n {
                        jtj1[a * n + b] += row[a] * row[b];
                    }
                }
            }
        }
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&jtj), bits(&jtj1));
        assert_eq!(bits(&jtr), bits(&jtr1));
        assert!(jtj.iter().any(|&v| v != 0.0));
    }

    #[test]
    fn sparse_accumulation_is_the_same_bytes_as_one_row_at_a_time() {
        // Sparse blocks of 3 and 6 rows (a few runs of non-zero columns, rows that differ in
        // their zeros), with negative zeros and tiny values among the non-zeros.
        let n = 40;
        let mut seed = 11u64;
        let mut next = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            seed
        };
        let (mut jtj, mut jtr) = (vec![0.0; n * n], vec![0.0; n]);
        let (mut jtj1, mut jtr1) = (jtj.clone(), jtr.clone());
        let mut nz = Vec::new();
        for block in 0..80 {
            let rows = if block % 2 == 0 { 3 } else { 6 };
            let mut jac = vec![0.0; rows * n];
            let r: Vec<f64> = (0..rows)
                .map(|_| (next() >> 11) as f64 / (1u64 << 53) as f64 - 0.5)
                .collect();
            let starts = [next() as usize % 8, 10 + next() as usize % 20, 36];
            for k in 0..rows {
                for &s0 in &starts {
                    for a in s0..(s0 + 4).min(n) {
                        let u = next();
                        jac[k * n + a] = match u % 9 {
                            0 => 0.0,
                            1 => -0.0,
                            2 => ((u >> 11) as f64) * 1e-320,
                            _ => {
                                ((u >> 11) as f64 / (1u64 << 53) as f64 - 0.5)
                                    * 10f64.powi((u % 11) as i32 - 5)
                            }
                        };
                    }
                }
            }
            assert!(accumulate_sparse(&mut jtj, &mut jtr, n, &r, &jac, &mut nz));
            for (k, &rk) in r.iter().enumerate() {
                let row = &jac[k * n..(k + 1) * n];
                for a in (0..n).filter(|&a| row[a] != 0.0) {
                    jtr1[a] += row[a] * rk;
                    for b in (a..n).filter(|&b| row[b] != 0.0) {
                        jtj1[a * n + b] += row[a] * row[b];
                    }
                }
            }
        }
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&jtj), bits(&jtj1));
        assert_eq!(bits(&jtr), bits(&jtr1));
        assert!(jtj.iter().filter(|&&v| v != 0.0).count() > n);
        // A block with a value that is not finite is left to the caller.
        let mut jac = vec![0.0; 3 * n];
        jac[5] = f64::INFINITY;
        assert!(!accumulate_sparse(
            &mut jtj, &mut jtr, n, &[1.0; 3], &jac, &mut nz
        ));
    }

    #[test]
    fn the_median_by_selection_is_the_sorted_middle() {
        // Odd and even lengths, repeats, both zeros: the value of a full sort, to the bit.
        let sorted_median = |v: &[f64]| {
            let mut s = v.to_vec();
            s.sort_by(f64::total_cmp);
            let m = s.len() / 2;
            if s.len() % 2 == 1 {
                s[m]
            } else {
                0.5 * (s[m - 1] + s[m])
            }
        };
        for len in 1..40usize {
            let v: Vec<f64> = (0..len)
                .map(|i| match (i * 7919) % 11 {
                    0 => 0.0,
                    1 => -0.0,
                    k => ((i * 31) % 17) as f64 * 0.125 - k as f64,
                })
                .collect();
            assert_eq!(
                robust::median(&v).to_bits(),
                sorted_median(&v).to_bits(),
                "{v:?}"
            );
        }
        assert_eq!(robust::median(&[]), 0.0);
    }

    #[test]
    fn chunked_sums_do_not_depend_on_the_number_of_threads() {
        // Sums in a fixed chunk order are the same bytes on one core or many, so a run on a
        // 2-core CI machine and a 16-core workstation writes the same calibrated file.
        let values: Vec<f64> = (0..10_000)
            .map(|i| ((i as f64) * 0.7).sin() * 10f64.powi((i % 13) - 6))
            .collect();
        let sum_on = |workers: usize| -> f64 {
            map_chunks_on(workers, values.len(), |r| values[r].iter().sum::<f64>())
                .into_iter()
                .sum()
        };
        let one = sum_on(1);
        for workers in [2, 3, 5, 8] {
            assert_eq!(
                sum_on(workers).to_bits(),
                one.to_bits(),
                "{workers} threads"
            );
        }
        // The chunks cover every block once, in order.
        let ranges = map_chunks_on(3, 5000, |r| r);
        assert_eq!(ranges.first().unwrap().start, 0);
        assert_eq!(ranges.last().unwrap().end, 5000);
        assert!(ranges.windows(2).all(|w| w[0].end == w[1].start));
        assert_eq!(map_chunks_on(4, 0, |r| r.len()), vec![0]);
    }
}
