//! Measured tool points (laser tracker, measurement arm, controller TCP): three residuals each.

use crate::kinematics::{Chain, Twist};
use crate::solve::Problem;
use nalgebra::Vector3;
use std::ops::Range;

/// Joint readings paired with measured points, in internal units (mm, rad), stored flat.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Points {
    /// Joints per measurement.
    pub dof: usize,
    /// Joint values, `dof` per measurement.
    pub q: Vec<f64>,
    /// Measured points.
    pub p: Vec<Vector3<f64>>,
}

impl Points {
    /// An empty set for a robot with `dof` joints.
    pub fn new(dof: usize) -> Self {
        Points {
            dof,
            q: Vec::new(),
            p: Vec::new(),
        }
    }
    /// Number of measurements.
    pub fn len(&self) -> usize {
        self.p.len()
    }
    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.p.is_empty()
    }
    /// Joints of measurement `i`.
    pub fn joints(&self, i: usize) -> &[f64] {
        &self.q[i * self.dof..(i + 1) * self.dof]
    }
    /// Add one measurement.
    pub fn push(&mut self, q: &[f64], p: Vector3<f64>) {
        debug_assert_eq!(q.len(), self.dof);
        self.q.extend_from_slice(q);
        self.p.push(p);
    }
    /// The measurements at the given indices.
    pub fn subset(&self, idx: &[usize]) -> Points {
        let mut out = Points::new(self.dof);
        for &i in idx {
            out.push(self.joints(i), self.p[i]);
        }
        out
    }
}

/// Point residuals `p_model(x) - p_measured` for the chain elements `params` offset by `x`.
pub struct PointProblem<'a> {
    /// Nominal chain.
    pub chain: &'a Chain,
    /// Chain elements that are free.
    pub params: Vec<usize>,
    /// The measurements.
    pub data: &'a Points,
}

impl Problem for PointProblem<'_> {
    fn dim(&self) -> usize {
        self.params.len()
    }
    fn blocks(&self) -> usize {
        self.data.len()
    }
    fn max_rows(&self) -> usize {
        3
    }
    fn eval(
        &self,
        x: &[f64],
        range: Range<usize>,
        want_jac: bool,
        sink: &mut crate::solve::BlockSink,
    ) {
        let chain = self.chain.perturbed(&self.params, x);
        let n = self.params.len();
        let mut tw = vec![Twist::default(); if want_jac { n } else { 0 }];
        let mut jac = vec![0.0; if want_jac { 3 * n } else { 0 }];
        for i in range {
            let q = self.data.joints(i);
            let f = if want_jac {
                let f = chain.fk_jacobian(q, &self.params, &mut tw);
                for (k, t) in tw.iter().enumerate() {
                    jac[k] = t.lin.x;
                    jac[n + k] = t.lin.y;
                    jac[2 * n + k] = t.lin.z;
                }
                f
            } else {
                chain.fk(q)
            };
            let r = f.p - self.data.p[i];
            sink(i, &[r.x, r.y, r.z], &jac);
        }
    }
}
