//! Measured tool poses (CMM cube, 6-DOF tracker): three position and three orientation residuals.
//!
//! The orientation residual is the rotation vector of `R_model R_measured^T` (world frame), scaled
//! by `weight` (mm per rad) so that position and orientation rows are commensurate.

use super::tool::ToolMeasurements;
use crate::kinematics::{rotation_vector, Frame, Twist};
use crate::measure::payload::Payload;
use nalgebra::{Matrix3, Vector3};

/// Joint readings paired with measured poses, internal units.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Poses {
    /// Joints per measurement.
    pub dof: usize,
    /// Joint values, `dof` per measurement.
    pub q: Vec<f64>,
    /// Measured positions.
    pub p: Vec<Vector3<f64>>,
    /// Measured orientations.
    pub r: Vec<Matrix3<f64>>,
    /// Each row's payload (a log's `payload` columns), or empty when the log has none; `None`
    /// in a row means the robot file's `[model.payload]`.
    pub payload: Vec<Option<Payload>>,
}

impl Poses {
    /// The measurements of a log's columns: the joint values `q` (`dof` per row, internal
    /// units), the measured orientations from the columns rx, ry, rz (roll, pitch, yaw,
    /// converted to rad) and the positions from x, y, z (to mm), in the log's `units`, each
    /// column taken from the table by `take` (which frees it once converted), orientations
    /// first; the rows' `payload`. The log reader of this kind
    /// (`measure::logs::measurements_consuming` through [`super::Measurements::from_columns`]).
    pub fn from_columns(
        n: usize,
        dof: usize,
        q: Vec<f64>,
        payload: Vec<Option<Payload>>,
        take: &mut dyn FnMut(&str) -> Vec<f64>,
        units: crate::units::Units,
    ) -> Self {
        let mut r = vec![Matrix3::zeros(); n];
        let (rx, ry, rz) = (take("rx"), take("ry"), take("rz"));
        for (i, m) in r.iter_mut().enumerate() {
            *m = crate::kinematics::rpy_matrix([
                units.ang_in(rx[i]),
                units.ang_in(ry[i]),
                units.ang_in(rz[i]),
            ]);
        }
        drop((rx, ry, rz));
        Poses {
            dof,
            q,
            p: super::points::positions(n, take, units),
            r,
            payload,
        }
    }

    /// An empty set for a robot with `dof` joints.
    pub fn new(dof: usize) -> Self {
        Poses {
            dof,
            ..Default::default()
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
    pub fn push(&mut self, q: &[f64], p: Vector3<f64>, r: Matrix3<f64>) {
        self.q.extend_from_slice(q);
        self.p.push(p);
        self.r.push(r);
    }
    /// The payload of measurement `i`: its own, or `None` for the robot file's.
    pub fn payload(&self, i: usize) -> Option<&Payload> {
        self.payload.get(i).and_then(Option::as_ref)
    }
    /// The measurements at the given indices.
    pub fn subset(&self, idx: &[usize]) -> Poses {
        let mut out = Poses::new(self.dof);
        for &i in idx {
            out.push(self.joints(i), self.p[i], self.r[i]);
        }
        out.payload = super::points::subset_payload(&self.payload, idx);
        out
    }
}

/// Pose residuals for the chain elements `params` offset by `x`; `weight` is millimetres per
/// radian for the orientation rows.
pub type PoseProblem<'a> = super::tool::ToolProblem<'a, Poses>;

impl ToolMeasurements for Poses {
    const ROWS: usize = 6;
    fn magnitude(&self, weight: f64) -> f64 {
        // Orientation rows are rotation vectors (at most pi) times the weight.
        crate::solve::largest_coordinate(&self.p).max(std::f64::consts::PI * weight)
    }
    fn len(&self) -> usize {
        self.p.len()
    }
    fn joints(&self, i: usize) -> &[f64] {
        Poses::joints(self, i)
    }
    fn residual(&self, i: usize, f: &Frame, w: f64, out: &mut [f64]) {
        let dp = f.p - self.p[i];
        let dr = rotation_vector(&(f.r * self.r[i].transpose())) * w;
        out.copy_from_slice(&[dp.x, dp.y, dp.z, dr.x, dr.y, dr.z]);
    }
    fn jacobian_column(t: &Twist, k: usize, n: usize, w: f64, jac: &mut [f64]) {
        for a in 0..3 {
            jac[a * n + k] = t.lin[a];
            jac[(3 + a) * n + k] = t.ang[a] * w;
        }
    }
}
