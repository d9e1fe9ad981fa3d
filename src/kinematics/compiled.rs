//! A chain compiled for evaluation at many joint values: the constant elements between two joint
//! elements folded into one fixed frame.
//!
//! Within one evaluation of many measurements every element without a joint variable is a
//! constant, so a run of them is one rigid transform, composed once (`C_k` below) instead of one
//! `sin_cos` and one column rotation per element and point. The UR5's 42 elements become its 6
//! joint rotations and 7 fixed frames. The derivative with respect to a constant element's value
//! keeps the closed form of the module [`super`]: the frame that element acts in is the frame
//! after the joint before it (`F_a`, computed per point) times the composition `C` of the constant
//! elements between them (fixed), so its axis is `R_a (C_r u)` and its origin `p_a + R_a C_p`.
//!
//! Folding reassociates products of rotations: the tool pose agrees with [`Chain::fk`] to rounding
//! (about 1e-13 mm on a metre-sized arm), not to the last bit.

use super::{Chain, Frame, Op, Twist};
use nalgebra::Vector3;

/// One joint element, after the fixed frame of the constant elements before it.
#[derive(Debug, Clone, Copy)]
struct Step {
    /// Constant elements since the previous joint element, composed.
    pre: Frame,
    /// The joint element's transform.
    op: Op,
    /// Its constant value (added to the joint variable).
    value: f64,
    /// Its joint.
    joint: usize,
}

/// A requested derivative: the element's axis and the origin of the frame it acts in, relative
/// to the frame after joint step `anchor - 1` (the world for `anchor == 0`).
#[derive(Debug, Clone, Copy)]
struct Target {
    anchor: usize,
    axis: Vector3<f64>,
    origin: Vector3<f64>,
    rotation: bool,
}

/// A [`Chain`] with its constant runs folded, and the derivatives with respect to a fixed list of
/// element values. Build it once per chain value ([`Compiled::new`]) and evaluate it at many
/// joint values; it holds its own work space (`&mut self`).
#[derive(Debug, Clone)]
pub struct Compiled {
    steps: Vec<Step>,
    tail: Frame,
    targets: Vec<Target>,
    /// Frames after each joint step (`anchors[0]` the world), per evaluation.
    anchors: Vec<Frame>,
}

impl Compiled {
    /// Compile `chain` for the derivatives with respect to the values of the elements `which`
    /// (in that order; empty for forward kinematics alone).
    pub fn new(chain: &Chain, which: &[usize]) -> Self {
        // Element -> positions in `which` (an element may be listed more than once).
        let mut wanted: Vec<Vec<usize>> = vec![Vec::new(); chain.elements.len()];
        for (k, &e) in which.iter().enumerate() {
            wanted[e].push(k);
        }
        let mut targets = vec![
            Target {
                anchor: 0,
                axis: Vector3::zeros(),
                origin: Vector3::zeros(),
                rotation: false,
            };
            which.len()
        ];
        let mut steps = Vec::with_capacity(chain.joints);
        let mut cur = Frame::identity();
        for (e, el) in chain.elements.iter().enumerate() {
            for &k in &wanted[e] {
                targets[k] = Target {
                    anchor: steps.len(),
                    axis: cur.r.column(el.op.axis()).into_owned(),
                    origin: cur.p,
                    rotation: el.op.is_rotation(),
                };
            }
            match el.joint {
                Some(joint) => {
                    steps.push(Step {
                        pre: cur,
                        op: el.op,
                        value: el.value,
                        joint,
                    });
                    cur = Frame::identity();
                }
                None => cur.apply(el.op, el.value),
            }
        }
        let anchors = vec![Frame::identity(); steps.len() + 1];
        Compiled {
            steps,
            tail: cur,
            targets,
            anchors,
        }
    }

    /// Number of derivatives [`Compiled::fk_jacobian`] writes.
    pub fn len(&self) -> usize {
        self.targets.len()
    }

    /// True when compiled for forward kinematics alone.
    pub fn is_empty(&self) -> bool {
        self.targets.is_empty()
    }

    /// Walk the steps, storing the frame after each joint; returns the frame after the last.
    #[inline]
    fn walk(&mut self, q: &[f64], store: bool) -> Frame {
        let mut f = Frame::identity();
        for (a, s) in self.steps.iter().enumerate() {
            f = if a == 0 { s.pre } else { f.compose(&s.pre) };
            f.apply(s.op, s.value + q[s.joint]);
            if store {
                self.anchors[a + 1] = f;
            }
        }
        f
    }

    /// The tool frame at joint values `q` (mm or rad), as [`Chain::fk`] to rounding.
    pub fn fk(&mut self, q: &[f64]) -> Frame {
        let f = self.walk(q, false);
        f.compose(&self.tail)
    }

    /// The tool frame and the derivative of the tool pose with respect to each compiled element's
    /// value (written to `out`, in the order given to [`Compiled::new`]); as
    /// [`Chain::fk_jacobian`] to rounding.
    pub fn fk_jacobian(&mut self, q: &[f64], out: &mut [Twist]) -> Frame {
        debug_assert_eq!(out.len(), self.targets.len());
        let f = self.walk(q, true).compose(&self.tail);
        let tip = f.p;
        for (o, t) in out.iter_mut().zip(&self.targets) {
            let a = &self.anchors[t.anchor];
            let axis = a.r * t.axis;
            *o = if t.rotation {
                let origin = a.r * t.origin + a.p;
                Twist {
                    lin: axis.cross(&(tip - origin)),
                    ang: axis,
                }
            } else {
                Twist {
                    lin: axis,
                    ang: Vector3::zeros(),
                }
            };
        }
        f
    }

    /// The tool point and its derivative with respect to each compiled element's value, written
    /// row-major as the 3 x [`Compiled::len`] block `jac` (the position rows of
    /// [`Compiled::fk_jacobian`]). No orientation is computed.
    pub fn point_jacobian(&mut self, q: &[f64], jac: &mut [f64]) -> Vector3<f64> {
        let n = self.targets.len();
        debug_assert_eq!(jac.len(), 3 * n);
        let f = self.walk(q, true).compose(&self.tail);
        let tip = f.p;
        let (jx, rest) = jac.split_at_mut(n);
        let (jy, jz) = rest.split_at_mut(n);
        for (k, t) in self.targets.iter().enumerate() {
            let a = &self.anchors[t.anchor];
            let axis = a.r * t.axis;
            let lin = if t.rotation {
                let origin = a.r * t.origin + a.p;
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
