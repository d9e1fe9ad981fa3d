//! Measured tool points (laser tracker, measurement arm, controller TCP): three residuals each.

use super::tool::ToolMeasurements;
use crate::kinematics::{Frame, Twist};
use crate::measure::payload::Payload;
use nalgebra::Vector3;

/// Joint readings paired with measured points, in internal units (mm, rad), stored flat.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Points {
    /// Joints per measurement.
    pub dof: usize,
    /// Joint values, `dof` per measurement.
    pub q: Vec<f64>,
    /// Measured points.
    pub p: Vec<Vector3<f64>>,
    /// Each row's payload (a log's `payload` columns), or empty when the log has none; `None`
    /// in a row means the robot file's `[model.payload]`.
    pub payload: Vec<Option<Payload>>,
}

impl Points {
    /// The measurements of a log's columns: the joint values `q` (`dof` per row, internal
    /// units) and the measured points from the columns x, y, z, each taken from the table by
    /// `take` (which frees it once converted) and converted to mm (`units`); the rows'
    /// `payload`. The log reader of this kind (`measure::logs::measurements_consuming` through
    /// [`super::Measurements::from_columns`]).
    pub fn from_columns(
        n: usize,
        dof: usize,
        q: Vec<f64>,
        payload: Vec<Option<Payload>>,
        take: &mut dyn FnMut(&str) -> Vec<f64>,
        units: crate::units::Units,
    ) -> Self {
        Points {
            dof,
            q,
            p: positions(n, take, units),
            payload,
        }
    }

    /// An empty set for a robot with `dof` joints.
    pub fn new(dof: usize) -> Self {
        Points {
            dof,
            q: Vec::new(),
            p: Vec::new(),
            payload: Vec::new(),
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
    /// The payload of measurement `i`: its own, or `None` for the robot file's.
    pub fn payload(&self, i: usize) -> Option<&Payload> {
        self.payload.get(i).and_then(Option::as_ref)
    }
    /// The measurements at the given indices.
    pub fn subset(&self, idx: &[usize]) -> Points {
        let mut out = Points::new(self.dof);
        for &i in idx {
            out.push(self.joints(i), self.p[i]);
        }
        out.payload = subset_payload(&self.payload, idx);
        out
    }
}

/// Point residuals `p_model(x) - p_measured` for the chain elements `params` offset by `x`
/// (`weight` unused: points have no orientation rows).
pub type PointProblem<'a> = super::tool::ToolProblem<'a, Points>;

impl ToolMeasurements for Points {
    const ROWS: usize = 3;
    fn magnitude(&self, _weight: f64) -> f64 {
        crate::solve::largest_coordinate(&self.p)
    }
    fn len(&self) -> usize {
        self.p.len()
    }
    fn joints(&self, i: usize) -> &[f64] {
        Points::joints(self, i)
    }
    fn residual(&self, i: usize, f: &Frame, _: f64, out: &mut [f64]) {
        let r = f.p - self.p[i];
        out.copy_from_slice(&[r.x, r.y, r.z]);
    }
    fn jacobian_column(t: &Twist, k: usize, n: usize, _: f64, jac: &mut [f64]) {
        jac[k] = t.lin.x;
        jac[n + k] = t.lin.y;
        jac[2 * n + k] = t.lin.z;
    }
}

/// The payloads of rows `idx` of `payload` (empty stays empty: no payload column).
pub fn subset_payload(payload: &[Option<Payload>], idx: &[usize]) -> Vec<Option<Payload>> {
    if payload.is_empty() {
        Vec::new()
    } else {
        idx.iter().map(|&i| payload[i]).collect()
    }
}

/// The payloads of several sets of rows one after the other, each `(rows, payloads)`: empty when
/// none has a payload column, else rows without one get `None` (the robot file's payload).
pub fn concat_payload<'a>(
    parts: impl Iterator<Item = (usize, &'a [Option<Payload>])> + Clone,
) -> Vec<Option<Payload>> {
    if parts.clone().all(|(_, p)| p.is_empty()) {
        return Vec::new();
    }
    let mut out = Vec::new();
    for (n, p) in parts {
        if p.is_empty() {
            out.extend(std::iter::repeat(None).take(n));
        } else {
            out.extend_from_slice(p);
        }
    }
    out
}

/// The measured positions of `n` rows from the columns x, y, z (each taken and freed in turn),
/// in mm: what a point and a pose log share.
pub(crate) fn positions(
    n: usize,
    take: &mut dyn FnMut(&str) -> Vec<f64>,
    units: crate::units::Units,
) -> Vec<Vector3<f64>> {
    let mut p = vec![Vector3::zeros(); n];
    for k in 0..3 {
        let c = take(["x", "y", "z"][k]);
        for (pi, &v) in p.iter_mut().zip(&c) {
            pi[k] = units.len_in(v);
        }
    }
    p
}
