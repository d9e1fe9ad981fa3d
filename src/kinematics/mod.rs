//! Kinematic chains of elementary transforms, forward kinematics and Jacobians.
//!
//! Every robot convention (`dh`, `mdh`, Hayati `beta`, `ets`, base and tool) compiles to one
//! [`Chain`] of elementary transforms `Tx Ty Tz Rx Ry Rz`, each with a constant value and at most
//! one joint variable added to it. Forward kinematics walks the chain once; the derivative of the
//! tool pose with respect to any element's value has a closed form from the frame the element acts
//! in (DESIGN.md): a translation along axis `u` of frame `k` moves the tool point by `R_k u`, and a
//! rotation about it moves the tool point by `(R_k u) x (p_tool - p_k)` and turns the tool by
//! `R_k u`. The same formula gives the joint Jacobian (a joint variable adds to its element's value).

mod compiled;
mod frame;
pub mod ik;
pub mod register;
pub mod trig;

pub use compiled::Compiled;
pub use frame::{rotation_vector, rpy_from_matrix, rpy_matrix, Frame};

use nalgebra::Vector3;

/// Which elementary transform an element is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Op {
    /// Translation along x.
    Tx,
    /// Translation along y.
    Ty,
    /// Translation along z.
    Tz,
    /// Rotation about x.
    Rx,
    /// Rotation about y.
    Ry,
    /// Rotation about z.
    Rz,
}

impl Op {
    /// True for rotations.
    pub fn is_rotation(self) -> bool {
        matches!(self, Op::Rx | Op::Ry | Op::Rz)
    }
    /// The local axis index (0 = x, 1 = y, 2 = z).
    pub fn axis(self) -> usize {
        match self {
            Op::Tx | Op::Rx => 0,
            Op::Ty | Op::Ry => 1,
            Op::Tz | Op::Rz => 2,
        }
    }
    /// Lower-case name as written in `ets` chains.
    pub fn name(self) -> &'static str {
        match self {
            Op::Tx => "tx",
            Op::Ty => "ty",
            Op::Tz => "tz",
            Op::Rx => "rx",
            Op::Ry => "ry",
            Op::Rz => "rz",
        }
    }
    /// The quantity of its value.
    pub fn quantity(self) -> crate::units::Quantity {
        if self.is_rotation() {
            crate::units::Quantity::Angle
        } else {
            crate::units::Quantity::Length
        }
    }
}

/// One elementary transform: `op(value + q_joint)`. Values are in mm or rad.
#[derive(Debug, Clone, PartialEq)]
pub struct Element {
    /// The transform.
    pub op: Op,
    /// Its constant value (mm or rad).
    pub value: f64,
    /// The 0-based joint whose variable adds to the value, if any.
    pub joint: Option<usize>,
}

/// A serial chain: base elements, joint elements, tool elements, applied left to right.
#[derive(Debug, Clone, PartialEq)]
pub struct Chain {
    /// The elements in order from the world frame to the tool point.
    pub elements: Vec<Element>,
    /// Number of joint variables.
    pub joints: usize,
    /// For each joint, the index of the element its variable moves.
    pub joint_elements: Vec<usize>,
}

/// The derivative of the tool pose with respect to one scalar: position (mm per unit) and
/// orientation (a small rotation vector in the world frame, rad per unit).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Twist {
    /// d(tool point) / d(value).
    pub lin: Vector3<f64>,
    /// d(tool orientation) / d(value) as a world-frame rotation vector.
    pub ang: Vector3<f64>,
}

impl Twist {
    /// The derivative of the tool pose at tool point `tip` with respect to the value of an
    /// element acting along or about `axis` from `origin` (world frame): a rotation moves the
    /// tool point by `axis x (tip - origin)` and turns the tool by `axis`; a translation moves it
    /// by `axis`.
    #[inline(always)]
    pub fn of_element(
        rotation: bool,
        axis: Vector3<f64>,
        origin: Vector3<f64>,
        tip: Vector3<f64>,
    ) -> Twist {
        if rotation {
            Twist {
                lin: axis.cross(&(tip - origin)),
                ang: axis,
            }
        } else {
            Twist {
                lin: axis,
                ang: Vector3::zeros(),
            }
        }
    }
}

impl Chain {
    /// Build a chain and index its joint elements. Panics in debug builds if a joint is missing.
    pub fn new(elements: Vec<Element>) -> Self {
        let joints = elements
            .iter()
            .filter_map(|e| e.joint)
            .map(|j| j + 1)
            .max()
            .unwrap_or(0);
        let mut joint_elements = vec![usize::MAX; joints];
        for (i, e) in elements.iter().enumerate() {
            if let Some(j) = e.joint {
                joint_elements[j] = i;
            }
        }
        debug_assert!(joint_elements.iter().all(|&i| i != usize::MAX));
        Chain {
            elements,
            joints,
            joint_elements,
        }
    }

    /// The tool frame in the world frame at joint values `q` (mm or rad).
    pub fn fk(&self, q: &[f64]) -> Frame {
        let mut f = Frame::identity();
        for e in &self.elements {
            let v = e.value + e.joint.map_or(0.0, |j| q[j]);
            f.apply(e.op, v);
        }
        f
    }

    /// Every frame along the chain: entry `i` is the frame after element `i`.
    pub fn frames(&self, q: &[f64]) -> Vec<Frame> {
        let mut f = Frame::identity();
        self.elements
            .iter()
            .map(|e| {
                let v = e.value + e.joint.map_or(0.0, |j| q[j]);
                f.apply(e.op, v);
                f
            })
            .collect()
    }

    /// The tool frame and the derivative of the tool pose with respect to the value of each
    /// element listed in `which` (written to `out`, same order).
    ///
    /// One forward pass stores, for every element, its axis in the world and the origin of the
    /// frame it acts in; then each derivative is the closed form of DESIGN.md.
    ///
    /// For many joint values of one chain value, [`Compiled`] gives the same numbers faster.
    pub fn fk_jacobian(&self, q: &[f64], which: &[usize], out: &mut [Twist]) -> Frame {
        debug_assert_eq!(which.len(), out.len());
        thread_local! {
            // The per-element axes and origins of pass 1, kept between calls (no allocation per
            // point).
            static AXES: std::cell::RefCell<Vec<(Vector3<f64>, Vector3<f64>)>> =
                const { std::cell::RefCell::new(Vec::new()) };
        }
        AXES.with_borrow_mut(|axes| {
            // Pass 1: frames before each element, only what is needed.
            axes.clear();
            let mut f = Frame::identity();
            for e in &self.elements {
                let axis = f.r.column(e.op.axis()).into_owned();
                axes.push((axis, f.p));
                let v = e.value + e.joint.map_or(0.0, |j| q[j]);
                f.apply(e.op, v);
            }
            let tip = f.p;
            for (o, &k) in out.iter_mut().zip(which) {
                let (axis, origin) = axes[k];
                *o = Twist::of_element(self.elements[k].op.is_rotation(), axis, origin, tip);
            }
            f
        })
    }

    /// The geometric joint Jacobian (6 x joints as twists) and the tool frame.
    pub fn joint_jacobian(&self, q: &[f64], out: &mut [Twist]) -> Frame {
        self.fk_jacobian(q, &self.joint_elements, out)
    }

    /// A copy of the chain with `dx[i]` added to the value of element `which[i]`.
    pub fn perturbed(&self, which: &[usize], dx: &[f64]) -> Chain {
        let mut c = self.clone();
        for (&k, &d) in which.iter().zip(dx) {
            c.elements[k].value += d;
        }
        c
    }

    /// A characteristic length of the chain (mm): the sum of its constant translations, base
    /// and tool included, at least 1 mm. Not the arm's reach ([`crate::robot::Robot::reach`],
    /// which leaves the base placement out).
    pub fn translation_sum(&self) -> f64 {
        self.elements
            .iter()
            .filter(|e| !e.op.is_rotation())
            .map(|e| e.value.abs())
            .sum::<f64>()
            .max(1.0)
    }
}

#[cfg(test)]
mod tests;
