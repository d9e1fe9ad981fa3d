//! A chain compiled for evaluation at many joint values of one chain value: the same arithmetic as
//! [`Chain::fk`] and [`Chain::fk_jacobian`], bit for bit, with what does not depend on the joints
//! done once.
//!
//! Within one evaluation of many measurements every element without a joint variable is a
//! constant. Compiling the chain once
//!
//! - computes the sine and cosine of every constant rotation (the UR5's 18 of its 24 rotations:
//!   its twists, Hayati's `beta`s, the base and tool), where [`Chain::fk`] computes them for
//!   every point; every sine and cosine here and in [`Chain`] is [`trig::sin_cos`] (kincal's
//!   own, not the C library's), inlined at each joint rotation of the walk, where it overlaps the
//!   frame products (computing a point's joint sines before its walk measured slower);
//! - walks four points at once if asked ([`Compiled::fk4`], [`Compiled::fk_jacobian4`]): the
//!   same operations on four lanes, the joints' sines and cosines by [`trig::sin_cos_lanes`]
//!   across the points, so each lane has the numbers of its own walk;
//! - drops the constant elements whose value is exactly zero (a rotation by `+-0` or a
//!   translation by `+-0` leaves the frame's numbers as they are: `x cos 0 + y sin 0 = x`);
//! - records which frames the requested derivatives need, so a point writes only those and
//!   allocates nothing.
//!
//! What is not done: folding a run of constant elements into one fixed frame (the UR5's 42
//! elements would become its 6 joint rotations and 7 frame products). It reassociates the
//! products, so the poses change in their last bits and so does every number identify prints to
//! full precision; and a folding prototype measured with `benches/fk.rs` (wall clock, loaded
//! machine) ran forward kinematics in 0.55 of [`Chain::fk`]'s time, no better than this
//! compiled chain's 0.55 (CPU time).
//!
//! The one difference from [`Chain`]: where a dropped element would have turned an exact `-0.0`
//! entry into `+0.0`, the compiled chain keeps `-0.0`; no sum of nonzero terms sees the sign.

use super::{trig, Chain, Frame, Op, Twist};
use nalgebra::Vector3;

/// One step of the compiled forward pass.
#[derive(Debug, Clone, Copy)]
enum Step {
    /// Translation along column `axis` by a constant.
    Move { axis: usize, v: f64 },
    /// Rotation mixing columns `i` and `j` by a constant angle (its sine and cosine).
    Turn { i: usize, j: usize, s: f64, c: f64 },
    /// An element carrying joint `joint`: `op(value + q[joint])`.
    Joint { op: Op, value: f64, joint: usize },
    /// Record the axis (column `axis`) and origin of the current frame for derivative `slot`.
    Mark { axis: usize, slot: usize },
}

/// A [`Chain`] compiled for repeated evaluation, and the derivatives with respect to a fixed
/// list of element values. Build it once per chain value ([`Compiled::new`]) and evaluate it at
/// many joint values; it holds its own work space (`&mut self`).
#[derive(Debug, Clone)]
pub struct Compiled {
    steps: Vec<Step>,
    /// The steps before the first joint: they do not depend on the joints, so they run once, in
    /// [`Compiled::new`], and every point starts from their frame (the same operations on the
    /// same numbers, so the same bits; their marks stay as recorded then).
    prefix: usize,
    /// The frame after the first `prefix` steps.
    start: Frame,
    /// Whether derivative `k` is of a rotation.
    rotation: Vec<bool>,
    /// Per derivative, the axis and origin recorded by the last pass.
    marks: Vec<(Vector3<f64>, Vector3<f64>)>,
    /// The same for the last pass of four points ([`Compiled::fk_jacobian4`]), as lanes.
    marks4: Vec<Mark4>,
}

/// Four points' frames as lanes: entry `[k][l]` is point `l`'s, the rotation column by column
/// (`r[3 * column + row]`).
#[derive(Debug, Clone, Copy)]
struct Frames4 {
    r: [[f64; 4]; 9],
    p: [[f64; 4]; 3],
}

/// Four points' axis (`[0..3]`) and origin (`[3..6]`) of one derivative, as lanes.
type Mark4 = [[f64; 4]; 6];

impl Frames4 {
    /// `f` in every lane.
    fn splat(f: &Frame) -> Self {
        Frames4 {
            r: std::array::from_fn(|e| [f.r[(e % 3, e / 3)]; 4]),
            p: std::array::from_fn(|k| [f.p[k]; 4]),
        }
    }
    /// Lane `l`'s frame.
    fn lane(&self, l: usize) -> Frame {
        Frame {
            r: nalgebra::Matrix3::from_fn(|row, col| self.r[3 * col + row][l]),
            p: Vector3::new(self.p[0][l], self.p[1][l], self.p[2][l]),
        }
    }
}

/// The columns a rotation about `op`'s axis mixes (as [`Frame::apply`]).
fn columns(op: Op) -> (usize, usize) {
    match op {
        Op::Rx => (1, 2),
        Op::Ry => (2, 0),
        _ => (0, 1),
    }
}

impl Compiled {
    /// Compile `chain` for the derivatives with respect to the values of the elements `which`
    /// (in that order, repeats allowed; empty for forward kinematics alone).
    pub fn new(chain: &Chain, which: &[usize]) -> Self {
        let mut wanted: Vec<Vec<usize>> = vec![Vec::new(); chain.elements.len()];
        for (k, &e) in which.iter().enumerate() {
            wanted[e].push(k);
        }
        let mut steps = Vec::with_capacity(chain.elements.len() + which.len());
        for (e, el) in chain.elements.iter().enumerate() {
            for &slot in &wanted[e] {
                steps.push(Step::Mark {
                    axis: el.op.axis(),
                    slot,
                });
            }
            // `+ 0.0` as Chain::fk adds for an element without a joint (it turns -0 into +0).
            let v = el.value + 0.0;
            let step = match (el.joint, el.op.is_rotation()) {
                (Some(joint), _) => Step::Joint {
                    op: el.op,
                    value: el.value,
                    joint,
                },
                (None, _) if v == 0.0 => continue,
                (None, false) => Step::Move {
                    axis: el.op.axis(),
                    v,
                },
                (None, true) => {
                    let (s, c) = trig::sin_cos(v);
                    let (i, j) = columns(el.op);
                    Step::Turn { i, j, s, c }
                }
            };
            steps.push(step);
        }
        let prefix = steps
            .iter()
            .position(|s| matches!(s, Step::Joint { .. }))
            .unwrap_or(steps.len());
        let mut marks = vec![(Vector3::zeros(), Vector3::zeros()); which.len()];
        let start = run(&steps[..prefix], Frame::identity(), &[], Some(&mut marks));
        Compiled {
            steps,
            prefix,
            start,
            rotation: which
                .iter()
                .map(|&e| chain.elements[e].op.is_rotation())
                .collect(),
            // The prefix's marks in every lane (the four-point walk starts after them too).
            marks4: marks
                .iter()
                .map(|(a, o)| [[a.x; 4], [a.y; 4], [a.z; 4], [o.x; 4], [o.y; 4], [o.z; 4]])
                .collect(),
            marks,
        }
    }

    /// Number of derivatives [`Compiled::fk_jacobian`] writes.
    pub fn len(&self) -> usize {
        self.rotation.len()
    }

    /// True when compiled for forward kinematics alone.
    pub fn is_empty(&self) -> bool {
        self.rotation.is_empty()
    }

    /// The forward pass from the prefix's frame; records the marks when `mark`.
    #[inline]
    fn walk(&mut self, q: &[f64], mark: bool) -> Frame {
        let marks = if mark {
            Some(&mut self.marks[..])
        } else {
            None
        };
        run(&self.steps[self.prefix..], self.start, q, marks)
    }

    /// The tool frame at joint values `q` (mm or rad): [`Chain::fk`]'s numbers.
    pub fn fk(&mut self, q: &[f64]) -> Frame {
        self.walk(q, false)
    }

    /// The tool frame and the derivative of the tool pose with respect to each compiled element's
    /// value (written to `out`, in the order given to [`Compiled::new`]): the numbers of
    /// [`Chain::fk_jacobian`].
    pub fn fk_jacobian(&mut self, q: &[f64], out: &mut [Twist]) -> Frame {
        debug_assert_eq!(out.len(), self.marks.len());
        let f = self.walk(q, true);
        let tip = f.p;
        for ((o, &(axis, origin)), &rot) in out.iter_mut().zip(&self.marks).zip(&self.rotation) {
            *o = Twist::of_element(rot, axis, origin, tip);
        }
        f
    }

    /// [`Compiled::fk`] at each joint vector of `joints`, in order, handed to `each`: four a walk
    /// ([`Compiled::fk4`]) and the last one to three one by one, so the same frames, bit for bit.
    pub fn fk_each<'q>(
        &mut self,
        joints: impl IntoIterator<Item = &'q [f64]>,
        mut each: impl FnMut(Frame),
    ) {
        let mut it = joints.into_iter().fuse();
        while let Some(a) = it.next() {
            match (it.next(), it.next(), it.next()) {
                (Some(b), Some(c), Some(d)) => {
                    self.fk4([a, b, c, d]).into_iter().for_each(&mut each)
                }
                (b, c, _) => {
                    for q in [Some(a), b, c].into_iter().flatten() {
                        each(self.fk(q));
                    }
                }
            }
        }
    }

    /// [`Compiled::fk`] of four points at once, `q[l]` giving frame `l`: the same numbers (the
    /// same operations, each on four lanes; AVX2 where the processor has it).
    pub fn fk4(&mut self, q: [&[f64]; 4]) -> [Frame; 4] {
        let f = walk4(&self.steps[self.prefix..], &self.start, q, None);
        std::array::from_fn(|l| f.lane(l))
    }

    /// [`Compiled::fk_jacobian`] of four points at once, `q[l]` giving frame `l` and the
    /// derivatives `out[l]`: the same numbers.
    pub fn fk_jacobian4(&mut self, q: [&[f64]; 4], out: [&mut [Twist]; 4]) -> [Frame; 4] {
        let f = walk4(
            &self.steps[self.prefix..],
            &self.start,
            q,
            Some(&mut self.marks4[..]),
        );
        let frames: [Frame; 4] = std::array::from_fn(|l| f.lane(l));
        for (l, out) in out.into_iter().enumerate() {
            debug_assert_eq!(out.len(), self.marks4.len());
            let tip = frames[l].p;
            for ((o, m), &rot) in out.iter_mut().zip(&self.marks4).zip(&self.rotation) {
                let axis = Vector3::new(m[0][l], m[1][l], m[2][l]);
                let origin = Vector3::new(m[3][l], m[4][l], m[5][l]);
                *o = Twist::of_element(rot, axis, origin, tip);
            }
        }
        frames
    }

    /// The tool point and its derivative with respect to each compiled element's value, written
    /// row-major as the 3 x [`Compiled::len`] block `jac` (the position rows of
    /// [`Compiled::fk_jacobian`]; no orientation is formed).
    pub fn point_jacobian(&mut self, q: &[f64], jac: &mut [f64]) -> Vector3<f64> {
        let n = self.marks.len();
        debug_assert_eq!(jac.len(), 3 * n);
        let tip = self.walk(q, true).p;
        let (jx, rest) = jac.split_at_mut(n);
        let (jy, jz) = rest.split_at_mut(n);
        for (k, (&(axis, origin), &rot)) in self.marks.iter().zip(&self.rotation).enumerate() {
            let lin = if rot {
                axis.cross(&(tip - origin))
            } else {
                axis
            };
            jx[k] = lin.x;
            jy[k] = lin.y;
            jz[k] = lin.z;
        }
        tip
    }
}

/// Apply `steps` to the frame `f` at joint values `q`, recording the marks in `marks` if given.
#[inline(always)]
fn run(
    steps: &[Step],
    mut f: Frame,
    q: &[f64],
    mut marks: Option<&mut [(Vector3<f64>, Vector3<f64>)]>,
) -> Frame {
    for step in steps {
        match *step {
            Step::Move { axis, v } => f.p += f.r.column(axis) * v,
            Step::Turn { i, j, s, c } => {
                let ci = f.r.column(i).into_owned();
                let cj = f.r.column(j).into_owned();
                f.r.set_column(i, &(ci * c + cj * s));
                f.r.set_column(j, &(cj * c - ci * s));
            }
            Step::Joint { op, value, joint } => f.apply(op, value + q[joint]),
            Step::Mark { axis, slot } => {
                if let Some(m) = marks.as_deref_mut() {
                    m[slot] = (f.r.column(axis).into_owned(), f.p);
                }
            }
        }
    }
    f
}

/// [`run`] for four points at once from the prefix's frame `start` (every lane), with AVX2
/// where the processor has it; records the marks in `marks` if given.
fn walk4(steps: &[Step], start: &Frame, q: [&[f64]; 4], marks: Option<&mut [Mark4]>) -> Frames4 {
    avx2_or_plain!(run4; steps: &[Step], start: &Frame, q: [&[f64]; 4], marks: Option<&mut [Mark4]> => Frames4)
}

/// The operations of [`run`] on four lanes: each lane computes what [`run`] computes for its
/// point, in the same order (separate multiplies and adds, the same `trig` operations).
#[inline(always)]
fn run4(steps: &[Step], start: &Frame, q: [&[f64]; 4], mut marks: Option<&mut [Mark4]>) -> Frames4 {
    let mut f = Frames4::splat(start);
    for step in steps {
        match *step {
            Step::Move { axis, v } => {
                for k in 0..3 {
                    for l in 0..4 {
                        f.p[k][l] += f.r[3 * axis + k][l] * v;
                    }
                }
            }
            Step::Turn { i, j, s, c } => turn4(&mut f, i, j, &[s; 4], &[c; 4]),
            Step::Joint { op, value, joint } => {
                let x: [f64; 4] = std::array::from_fn(|l| value + q[l][joint]);
                if op.is_rotation() {
                    let (s, c) = trig::sin_cos_lanes(&x);
                    let (i, j) = columns(op);
                    turn4(&mut f, i, j, &s, &c);
                } else {
                    let axis = op.axis();
                    for k in 0..3 {
                        for (l, &v) in x.iter().enumerate() {
                            f.p[k][l] += f.r[3 * axis + k][l] * v;
                        }
                    }
                }
            }
            Step::Mark { axis, slot } => {
                if let Some(m) = marks.as_deref_mut() {
                    m[slot] = [
                        f.r[3 * axis],
                        f.r[3 * axis + 1],
                        f.r[3 * axis + 2],
                        f.p[0],
                        f.p[1],
                        f.p[2],
                    ];
                }
            }
        }
    }
    f
}

/// The rotation of [`Frame::apply`] on four lanes: columns `i`, `j` become
/// `ci c + cj s` and `cj c - ci s`.
#[inline(always)]
fn turn4(f: &mut Frames4, i: usize, j: usize, s: &[f64; 4], c: &[f64; 4]) {
    for k in 0..3 {
        for l in 0..4 {
            let a = f.r[3 * i + k][l];
            let b = f.r[3 * j + k][l];
            f.r[3 * i + k][l] = a * c[l] + b * s[l];
            f.r[3 * j + k][l] = b * c[l] - a * s[l];
        }
    }
}
