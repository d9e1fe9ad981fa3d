//! The normal equations of one chunk of a narrow problem (fewer than [`super::normal::WIDE`]
//! parameters, such as a chain's geometric parameters), the same bytes as the block-by-block
//! accumulation of [`super::normal_equations`] and faster.
//!
//! The blocks' Jacobian rows are copied into a batch (each row padded with zeros to a multiple of
//! [`TB`] columns), and every `TA x TB` tile of the upper triangle of `J^T J` is then accumulated
//! in registers down all the rows of the batch: one load and store of each entry per batch instead
//! of per block, and no branch on the values.
//!
//! The same bytes as the reference: each entry starts at `+0` for the chunk and receives the
//! products `J_ra J_rb` of the chunk's rows in row order (a product and then a sum, no fused
//! multiply-add); the products the reference skips (a zero factor `J_ra`) are exact zeros here,
//! which leave a sum unchanged (`v + 0 = v`, and a sum that starts at `+0` is never `-0` in
//! round-to-nearest). `J^T r` and the sum of squares likewise. A chunk holding a value that is not
//! finite (where `0 x inf` would not be zero) is left to the reference (`None`).

use super::{BlockNorms, BlockSink, Normal, Problem};
use nalgebra::{DMatrix, DVector};
use std::ops::Range;

/// Rows of a tile.
const TA: usize = 4;
/// Columns of a tile (the padding of a row).
const TB: usize = 4;
/// Residual rows per batch (a few tens of kB of rows, held in the first-level cache).
const BATCH_ROWS: usize = 96;

/// The accumulators of one chunk.
struct Chunk {
    /// Parameters.
    n: usize,
    /// `n` padded to a multiple of [`TB`].
    p: usize,
    /// `J^T J`, `p x p` row-major (the tiles' entries; the upper triangle is read).
    jtj: Vec<f64>,
    /// `J^T r`, `p` entries.
    jtr: Vec<f64>,
    ssr: f64,
    rows: usize,
    /// The batch: residuals and padded Jacobian rows.
    r: Vec<f64>,
    d: Vec<f64>,
    /// The tiles `(first row, first column)` touching the upper triangle.
    tiles: Vec<(usize, usize)>,
    /// Whether every value so far is finite.
    finite: bool,
    /// The blocks' residual norms.
    norms: BlockNorms,
}

impl Chunk {
    fn new(n: usize, range: Range<usize>) -> Chunk {
        let p = n.div_ceil(TB) * TB;
        let mut tiles = Vec::new();
        for a0 in (0..p).step_by(TA) {
            for b0 in (0..p).step_by(TB) {
                if b0 + TB > a0 {
                    tiles.push((a0, b0));
                }
            }
        }
        Chunk {
            n,
            p,
            jtj: vec![0.0; p * p],
            jtr: vec![0.0; p],
            ssr: 0.0,
            rows: 0,
            r: Vec::with_capacity(BATCH_ROWS),
            d: Vec::with_capacity(BATCH_ROWS * p),
            tiles,
            finite: true,
            norms: BlockNorms::new(range),
        }
    }

    /// Add block `b`: residuals `r`, row-major Jacobian `jac` (`r.len() x n`).
    fn push(&mut self, b: usize, r: &[f64], jac: &[f64]) {
        if !self.finite {
            return;
        }
        self.norms.set(b, r);
        let (n, p) = (self.n, self.p);
        if self.r.len() + r.len() > BATCH_ROWS {
            self.flush();
        }
        let mut finite = all_finite(r);
        for (row, &rk) in jac.chunks_exact(n).zip(r) {
            finite &= all_finite(row);
            let at = self.d.len();
            self.d.resize(at + p, 0.0);
            self.d[at..at + n].copy_from_slice(row);
            self.ssr += rk * rk;
        }
        self.r.extend_from_slice(r);
        self.rows += r.len();
        self.finite &= finite && jac.len() == r.len() * n;
    }

    /// Accumulate the batch and empty it.
    fn flush(&mut self) {
        if self.finite && !self.r.is_empty() {
            let c = &mut *self;
            avx2_or_plain!(flush_loops; c: &mut Chunk);
        }
        self.r.clear();
        self.d.clear();
    }

    /// The chunk's normal equations (`None` when a value was not finite).
    fn finish(mut self) -> Option<Normal> {
        self.flush();
        if !self.finite {
            return None;
        }
        let (n, p) = (self.n, self.p);
        let mut m = DMatrix::zeros(n, n);
        for a in 0..n {
            for b in a..n {
                let v = self.jtj[a * p + b];
                m[(a, b)] = v;
                m[(b, a)] = v;
            }
        }
        Some(Normal {
            jtj: m,
            jtr: DVector::from_row_slice(&self.jtr[..n]),
            ssr: self.ssr,
            rows: self.rows,
            norms: self.norms.finish(),
        })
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

/// The loops of [`Chunk::flush`]: every tile down every row of the batch, then `J^T r`.
#[inline(always)]
fn flush_loops(c: &mut Chunk) {
    let p = c.p;
    for &(a0, b0) in &c.tiles {
        let mut acc = [[0.0f64; TB]; TA];
        for (i, a) in acc.iter_mut().enumerate() {
            a.copy_from_slice(&c.jtj[(a0 + i) * p + b0..(a0 + i) * p + b0 + TB]);
        }
        for row in c.d.chunks_exact(p) {
            let b: [f64; TB] = row[b0..b0 + TB].try_into().expect("a tile's columns");
            for (i, a) in acc.iter_mut().enumerate() {
                let f = row[a0 + i];
                for j in 0..TB {
                    a[j] += f * b[j];
                }
            }
        }
        for (i, a) in acc.iter().enumerate() {
            c.jtj[(a0 + i) * p + b0..(a0 + i) * p + b0 + TB].copy_from_slice(a);
        }
    }
    for (row, &rk) in c.d.chunks_exact(p).zip(&c.r) {
        for (g, &v) in c.jtr.iter_mut().zip(row) {
            *g += v * rk;
        }
    }
}

/// The normal equations of the blocks `range` of `problem` at `x`, the bytes of the reference's
/// chunk; `None` when a value is not finite.
pub(crate) fn chunk(problem: &dyn Problem, x: &[f64], range: Range<usize>) -> Option<Normal> {
    if problem.dim() == 0 {
        return None;
    }
    let mut c = Chunk::new(problem.dim(), range.clone());
    let sink: &mut BlockSink = &mut |b, r, jac| c.push(b, r, jac);
    problem.eval(x, range, true, sink);
    c.finish()
}

#[cfg(test)]
mod tests {
    use super::super::{normal_equations, normal_equations_by_blocks, reference_chunk};
    use super::*;

    /// Blocks of 1 to 7 rows with zeros, negative zeros, tiny values and sparse rows (most
    /// values zero, as in a prior row), and optionally one value that is not finite.
    struct Mixed {
        n: usize,
        blocks: usize,
        bad: Option<(usize, f64)>,
    }

    fn value(seed: u64) -> f64 {
        let (s, u) = crate::solve::hashed(seed);
        match s % 13 {
            0 => 0.0,
            1 => -0.0,
            2 => u * 1e-300,
            3 => u * 1e-310,
            _ => u * 10f64.powi((s % 11) as i32 - 5),
        }
    }

    impl Problem for Mixed {
        fn dim(&self) -> usize {
            self.n
        }
        fn blocks(&self) -> usize {
            self.blocks
        }
        fn max_rows(&self) -> usize {
            7
        }
        fn eval(&self, x: &[f64], range: Range<usize>, want_jac: bool, sink: &mut BlockSink) {
            let n = self.n;
            for b in range {
                let rows = 1 + b % 7;
                let seed = (b as u64 + 1) * 7919 + x[0].to_bits() % 5;
                let r: Vec<f64> = (0..rows).map(|k| value(seed + k as u64)).collect();
                let sparse = b % 5 == 0;
                let mut jac: Vec<f64> = (0..rows * n)
                    .map(|k| {
                        if sparse && k % 6 != 0 {
                            0.0
                        } else {
                            value(seed * 31 + k as u64)
                        }
                    })
                    .collect();
                if let Some((bb, v)) = self.bad {
                    if bb == b {
                        jac[(b * 3) % (rows * n)] = v;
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
    fn the_tiled_chunk_is_the_reference_bytes() {
        for n in [1, 3, 8, 9, 25, 27, 40, 63] {
            let p = Mixed {
                n,
                blocks: 700,
                bad: None,
            };
            let x = vec![0.5; n];
            for range in [0..700, 3..4, 10..333] {
                let tiled = chunk(&p, &x, range.clone()).expect("finite");
                let reference = reference_chunk(&p, &x, range);
                assert_eq!(bits(&tiled), bits(&reference), "{n} parameters");
                assert!(tiled.jtj.iter().filter(|v| **v != 0.0).count() >= n);
            }
        }
    }

    #[test]
    fn the_narrow_normal_equations_are_the_reference_bytes() {
        // Several chunks, one of them with a value that is not finite (left to the reference).
        for bad in [None, Some((3000, f64::INFINITY)), Some((10, f64::NAN))] {
            let p = Mixed {
                n: 25,
                blocks: 5000,
                bad,
            };
            let x = vec![0.25; 25];
            let ne = normal_equations(&p, &x);
            assert_eq!(bits(&ne), bits(&normal_equations_by_blocks(&p, &x)));
            assert!(ne.ssr.is_finite());
            assert_eq!(ne.jtj.iter().all(|v| v.is_finite()), bad.is_none());
        }
        // The residual norms kept are block_norms' at the same point, to the bit.
        let p = Mixed {
            n: 9,
            blocks: 4500,
            bad: None,
        };
        let x = vec![0.75; 9];
        let kept = normal_equations(&p, &x)
            .norms
            .expect("narrow keeps the norms");
        let norms = super::super::robust::block_norms(&p, &x, 4500);
        let bits1 = |v: &[f64]| v.iter().map(|a| a.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits1(&kept), bits1(&norms));
        assert!(norms.iter().filter(|v| **v > 0.0).count() > 4000);
        let bad = Mixed {
            n: 25,
            blocks: 50,
            bad: Some((20, f64::NEG_INFINITY)),
        };
        assert!(chunk(&bad, &[0.0; 25], 0..50).is_none());
        assert!(chunk(&bad, &[0.0; 25], 21..50).is_some());
    }
}
