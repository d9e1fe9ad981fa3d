//! Point residuals after the least-squares robot-to-tracker transform of Khanesar et al. eq. 8-9
//! ([`RegisteredPoints`]), the problem the derivative-free searches of `identify` score when the
//! measurement frame is unknown.

use super::{PointProblem, Points};
use crate::kinematics::{register, trig, Frame, Op};
use crate::solve::{BlockSink, Problem};
use nalgebra::{Matrix3, Vector3};
use std::ops::Range;

/// Point residuals after the least-squares robot-to-tracker transform of Khanesar et al. eq. 8-9:
/// for parameters `x`, the model points `p_i(x)` (nominal chain with the free elements offset by
/// `x`) are registered onto the measured points by [`register::rigid`], and block `i` is
/// `T p_i(x) - p_measured_i`. The Jacobian (when asked) is `R dp_i/dx` with the transform held
/// fixed, exact for the gradient of the sum of squares at the registration's optimum (envelope
/// theorem).
///
/// Without a Jacobian the model points come from a precomputed evaluator: per point the chain
/// between the free elements is multiplied out once, so an evaluation costs one small matrix-vector
/// product per free element per point instead of a full forward kinematics.
pub struct RegisteredPoints<'a> {
    inner: PointProblem<'a>,
    fast: Option<FastPoints>,
}

impl<'a> RegisteredPoints<'a> {
    /// The registered problem of `data` with the free chain elements `params`.
    pub fn new(chain: &'a crate::kinematics::Chain, params: Vec<usize>, data: &'a Points) -> Self {
        // Bound the memory of the precomputation (about 100 bytes per point and segment).
        let fast = (data.len() * (params.len() + 1) <= 4_000_000)
            .then(|| FastPoints::new(chain, &params, data));
        RegisteredPoints {
            inner: PointProblem {
                chain,
                params,
                data,
                weight: 0.0,
            },
            fast,
        }
    }

    /// Model points at `x` (before registration).
    pub fn model_points(&self, x: &[f64]) -> Vec<Vector3<f64>> {
        match &self.fast {
            Some(f) => f.points(x),
            None => {
                let mut m = Vec::with_capacity(self.inner.data.len());
                self.inner
                    .eval(x, 0..self.inner.data.len(), false, &mut |i, r, _| {
                        m.push(Vector3::new(r[0], r[1], r[2]) + self.inner.data.p[i]);
                    });
                m
            }
        }
    }

    /// The robot-to-tracker transform at `x` (identity when the points do not determine it).
    pub fn transform(&self, x: &[f64]) -> Frame {
        register::rigid(&self.model_points(x), &self.inner.data.p).unwrap_or_default()
    }
}

impl Problem for RegisteredPoints<'_> {
    fn dim(&self) -> usize {
        self.inner.params.len()
    }
    fn blocks(&self) -> usize {
        self.inner.data.len()
    }
    fn max_rows(&self) -> usize {
        3
    }
    fn eval(&self, x: &[f64], range: Range<usize>, want_jac: bool, sink: &mut BlockSink) {
        let model = self.model_points(x);
        let t = register::rigid(&model, &self.inner.data.p).unwrap_or_default();
        let meas = &self.inner.data.p;
        if !want_jac {
            for i in range {
                let r = t.transform_point(&model[i]) - meas[i];
                sink(i, &[r.x, r.y, r.z], &[]);
            }
            return;
        }
        let n = self.dim();
        let mut jac = vec![0.0; 3 * n];
        self.inner.eval(x, range, true, &mut |i, _, j| {
            rotate_rows(&t.r, j, n, &mut jac);
            let r = t.transform_point(&model[i]) - meas[i];
            sink(i, &[r.x, r.y, r.z], &jac);
        });
    }
    fn magnitude(&self) -> f64 {
        self.inner.magnitude()
    }
}

fn rotate_rows(r: &Matrix3<f64>, j: &[f64], n: usize, out: &mut [f64]) {
    for k in 0..n {
        let v = r * Vector3::new(j[k], j[n + k], j[2 * n + k]);
        out[k] = v.x;
        out[n + k] = v.y;
        out[2 * n + k] = v.z;
    }
}

/// Tool points of a fixed set of joint configurations as a function of a few free chain values:
/// `p = F_0 E_1(v_1) F_1 ... E_K(v_K) F_K o`, with the constant segments `F_k` multiplied out per
/// point.
struct FastPoints {
    /// Free elements in chain order: (op, position in x, nominal value).
    free: Vec<(Op, usize, f64)>,
    /// Per point: K + 1 segments.
    seg: Vec<Frame>,
    /// Per point and free element: the joint variable added to it (0 when none).
    q: Vec<f64>,
    /// Per point and free element: cos and sin of (nominal + joint) for rotations.
    cs: Vec<(f64, f64)>,
    points: usize,
}

impl FastPoints {
    fn new(chain: &crate::kinematics::Chain, params: &[usize], data: &Points) -> FastPoints {
        let mut order: Vec<(usize, usize)> =
            params.iter().enumerate().map(|(i, &e)| (e, i)).collect();
        order.sort();
        let free: Vec<(Op, usize, f64)> = order
            .iter()
            .map(|&(e, i)| (chain.elements[e].op, i, chain.elements[e].value))
            .collect();
        let k = free.len();
        let mut seg = Vec::with_capacity(data.len() * (k + 1));
        let mut q = Vec::with_capacity(data.len() * k);
        let mut cs = Vec::with_capacity(data.len() * k);
        for i in 0..data.len() {
            let qi = data.joints(i);
            let mut f = Frame::identity();
            let mut next = 0;
            for (e, el) in chain.elements.iter().enumerate() {
                let jv = el.joint.map_or(0.0, |j| qi[j]);
                if next < k && order[next].0 == e {
                    seg.push(f);
                    f = Frame::identity();
                    q.push(jv);
                    let (s, c) = trig::sin_cos(el.value + jv);
                    cs.push((c, s));
                    next += 1;
                } else {
                    f.apply(el.op, el.value + jv);
                }
            }
            seg.push(f);
        }
        FastPoints {
            free,
            seg,
            q,
            cs,
            points: data.len(),
        }
    }

    fn points(&self, x: &[f64]) -> Vec<Vector3<f64>> {
        let k = self.free.len();
        let dx: Vec<(f64, f64, f64)> = self
            .free
            .iter()
            .map(|&(_, i, _)| {
                let (s, c) = trig::sin_cos(x[i]);
                (x[i], c, s)
            })
            .collect();
        (0..self.points)
            .map(|i| {
                let seg = &self.seg[i * (k + 1)..(i + 1) * (k + 1)];
                let mut v = seg[k].p;
                for m in (0..k).rev() {
                    let (op, _, nominal) = self.free[m];
                    let (d, cx, sx) = dx[m];
                    match op {
                        Op::Tx => v.x += nominal + self.q[i * k + m] + d,
                        Op::Ty => v.y += nominal + self.q[i * k + m] + d,
                        Op::Tz => v.z += nominal + self.q[i * k + m] + d,
                        _ => {
                            let (ca, sa) = self.cs[i * k + m];
                            let (c, s) = (ca * cx - sa * sx, sa * cx + ca * sx);
                            v = match op {
                                Op::Rx => Vector3::new(v.x, c * v.y - s * v.z, s * v.y + c * v.z),
                                Op::Ry => Vector3::new(c * v.x + s * v.z, v.y, -s * v.x + c * v.z),
                                _ => Vector3::new(c * v.x - s * v.y, s * v.x + c * v.y, v.z),
                            };
                        }
                    }
                    v = seg[m].r * v + seg[m].p;
                }
                v
            })
            .collect()
    }
}

#[cfg(test)]
mod tests;
