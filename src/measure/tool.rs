//! The residual loop every measured tool quantity shares (points, poses): perturb the chain by
//! the free parameters, walk it once per measurement for the tool frame and, when asked, its
//! derivative with respect to every free element (the closed form of `kinematics`), and let the
//! kind write its residual `model - measured` and its Jacobian rows. A kind of tool measurement
//! is a [`ToolMeasurements`] implementation: its data, its rows, its residual and its rows of the
//! Jacobian.

use crate::kinematics::{Chain, Compiled, Frame, Twist};
use crate::solve::{BlockSink, Problem};
use std::ops::Range;

/// Measurements of the tool frame at known joints.
pub trait ToolMeasurements: Sync {
    /// Residual rows per measurement.
    const ROWS: usize;
    /// Number of measurements.
    fn len(&self) -> usize;
    /// True when empty.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Joints of measurement `i` (mm, rad).
    fn joints(&self, i: usize) -> &[f64];
    /// The residual `model - measured` of measurement `i` whose modelled tool frame is `f`, into
    /// `out` (`ROWS` values); `weight` is the orientation weight (mm per rad) where the kind has
    /// orientation rows.
    fn residual(&self, i: usize, f: &Frame, weight: f64, out: &mut [f64]);
    /// Column `k` of the Jacobian of the residual (row-major `ROWS x n`) from the tool twist `t`
    /// of that free parameter; the other columns are not touched.
    fn jacobian_column(t: &Twist, k: usize, n: usize, weight: f64, jac: &mut [f64]);
    /// The Jacobian of the residual, row-major `ROWS x tw.len()`, from the tool twist of every
    /// free element: [`Self::jacobian_column`] for each.
    fn jacobian(tw: &[Twist], weight: f64, jac: &mut [f64]) {
        let n = tw.len();
        for (k, t) in tw.iter().enumerate() {
            Self::jacobian_column(t, k, n, weight, jac);
        }
    }
    /// The largest residual coordinate magnitude to expect ([`Problem::magnitude`]) with the
    /// orientation weight `weight`.
    fn magnitude(&self, weight: f64) -> f64;
}

/// The least-squares problem of tool measurements `data` for the chain elements `params` of
/// `chain`: one [`Problem`] for every kind of tool measurement ([`super::PointProblem`],
/// [`super::PoseProblem`]), evaluated by [`eval_tool`].
pub struct ToolProblem<'a, D> {
    /// Nominal chain.
    pub chain: &'a Chain,
    /// Chain elements that are free.
    pub params: Vec<usize>,
    /// The measurements.
    pub data: &'a D,
    /// Millimetres per radian for orientation rows (unused by kinds without them).
    pub weight: f64,
}

impl<D: ToolMeasurements> Problem for ToolProblem<'_, D> {
    fn dim(&self) -> usize {
        self.params.len()
    }
    fn blocks(&self) -> usize {
        self.data.len()
    }
    fn max_rows(&self) -> usize {
        D::ROWS
    }
    fn eval(&self, x: &[f64], range: Range<usize>, want_jac: bool, sink: &mut BlockSink) {
        eval_tool(
            self.chain,
            &self.params,
            self.data,
            self.weight,
            x,
            range.map(|i| (i, i)),
            want_jac,
            sink,
        );
    }
    fn eval_list(&self, x: &[f64], blocks: &[usize], want_jac: bool, sink: &mut BlockSink) {
        eval_tool(
            self.chain,
            &self.params,
            self.data,
            self.weight,
            x,
            blocks.iter().copied().enumerate(),
            want_jac,
            sink,
        );
    }
    fn magnitude(&self) -> f64 {
        self.data.magnitude(self.weight)
    }
}

/// [`crate::solve::Problem::eval`] (and `eval_list`) of tool measurements `data` for the chain
/// elements `params` of `chain` offset by `x`: the blocks `(sink index, measurement)` of
/// `blocks`, with their Jacobian when `want_jac`. The perturbed chain is compiled once
/// ([`Compiled`]: constant rotations' sin/cos once, no allocation per measurement), then walked
/// for four measurements at a time (the same numbers as one walk each).
#[allow(clippy::too_many_arguments)]
pub fn eval_tool<D: ToolMeasurements>(
    chain: &Chain,
    params: &[usize],
    data: &D,
    weight: f64,
    x: &[f64],
    blocks: impl Iterator<Item = (usize, usize)>,
    want_jac: bool,
    sink: &mut BlockSink,
) {
    let chain = chain.perturbed(params, x);
    let n = params.len();
    let mut comp = Compiled::new(&chain, if want_jac { params } else { &[] });
    let mut tw = vec![Twist::default(); if want_jac { n } else { 0 }];
    let mut jac = vec![0.0; if want_jac { D::ROWS * n } else { 0 }];
    let mut r = vec![0.0; D::ROWS];
    // Four measurements per walk of the chain ([`Compiled::fk4`], [`Compiled::fk_jacobian4`]:
    // each the numbers of its own walk), handed to the sink in order; the last few one by one.
    let mut tw4: Vec<Vec<Twist>> = vec![vec![Twist::default(); tw.len()]; 4];
    let mut group = [(0, 0); 4];
    let mut held = 0;
    for (s, i) in blocks {
        group[held] = (s, i);
        held += 1;
        if held < 4 {
            continue;
        }
        held = 0;
        let q = group.map(|(_, i)| data.joints(i));
        let frames = if want_jac {
            let [a, b, c, d] = &mut tw4[..] else {
                unreachable!("four work spaces")
            };
            comp.fk_jacobian4(q, [a, b, c, d])
        } else {
            comp.fk4(q)
        };
        for (l, &(s, i)) in group.iter().enumerate() {
            if want_jac {
                D::jacobian(&tw4[l], weight, &mut jac);
            }
            data.residual(i, &frames[l], weight, &mut r);
            sink(s, &r, &jac);
        }
    }
    for &(s, i) in &group[..held] {
        let q = data.joints(i);
        let f = if want_jac {
            let f = comp.fk_jacobian(q, &mut tw);
            D::jacobian(&tw, weight, &mut jac);
            f
        } else {
            comp.fk(q)
        };
        data.residual(i, &f, weight, &mut r);
        sink(s, &r, &jac);
    }
}
