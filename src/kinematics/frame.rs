//! Rigid frames and the fixed-axis roll-pitch-yaw convention of SPEC.md.

use super::Op;
use nalgebra::{Matrix3, Vector3};

/// A rigid transform: rotation `r` and translation `p` (mm).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    /// Rotation matrix (columns are the frame's axes in the parent frame).
    pub r: Matrix3<f64>,
    /// Origin in the parent frame (mm).
    pub p: Vector3<f64>,
}

impl Default for Frame {
    fn default() -> Self {
        Frame::identity()
    }
}

impl Frame {
    /// The identity transform.
    pub fn identity() -> Self {
        Frame {
            r: Matrix3::identity(),
            p: Vector3::zeros(),
        }
    }

    /// The pose `Trans(x, y, z) Rz(rz) Ry(ry) Rx(rx)` (mm, rad).
    pub fn from_pose(xyz: [f64; 3], rpy: [f64; 3]) -> Self {
        Frame {
            r: rpy_matrix(rpy),
            p: Vector3::new(xyz[0], xyz[1], xyz[2]),
        }
    }

    /// Position and roll-pitch-yaw of this frame (mm, rad).
    pub fn to_pose(&self) -> [f64; 6] {
        let rpy = rpy_from_matrix(&self.r);
        [self.p.x, self.p.y, self.p.z, rpy[0], rpy[1], rpy[2]]
    }

    /// Right-multiply by one elementary transform: `self = self * op(v)`.
    #[inline]
    pub fn apply(&mut self, op: Op, v: f64) {
        match op {
            Op::Tx => self.p += self.r.column(0) * v,
            Op::Ty => self.p += self.r.column(1) * v,
            Op::Tz => self.p += self.r.column(2) * v,
            Op::Rx | Op::Ry | Op::Rz => {
                let (s, c) = super::trig::sin_cos(v);
                let (i, j) = match op {
                    Op::Rx => (1, 2),
                    Op::Ry => (2, 0),
                    _ => (0, 1),
                };
                let ci = self.r.column(i).into_owned();
                let cj = self.r.column(j).into_owned();
                self.r.set_column(i, &(ci * c + cj * s));
                self.r.set_column(j, &(cj * c - ci * s));
            }
        }
    }

    /// Composition `self * other`.
    pub fn compose(&self, other: &Frame) -> Frame {
        Frame {
            r: self.r * other.r,
            p: self.r * other.p + self.p,
        }
    }

    /// The inverse transform.
    pub fn inverse(&self) -> Frame {
        let rt = self.r.transpose();
        Frame {
            r: rt,
            p: -(rt * self.p),
        }
    }

    /// Map a point from this frame to the parent frame.
    pub fn transform_point(&self, v: &Vector3<f64>) -> Vector3<f64> {
        self.r * v + self.p
    }
}

/// `Rz(rz) Ry(ry) Rx(rx)` for `rpy = [rx, ry, rz]` in radians.
pub fn rpy_matrix(rpy: [f64; 3]) -> Matrix3<f64> {
    let (s, c) = super::trig::sin_cos_lanes(&rpy);
    let (sx, cx) = (s[0], c[0]);
    let (sy, cy) = (s[1], c[1]);
    let (sz, cz) = (s[2], c[2]);
    Matrix3::new(
        cz * cy,
        cz * sy * sx - sz * cx,
        cz * sy * cx + sz * sx,
        sz * cy,
        sz * sy * sx + cz * cx,
        sz * sy * cx - cz * sx,
        -sy,
        cy * sx,
        cy * cx,
    )
}

/// The `[rx, ry, rz]` (radians) with `R = Rz(rz) Ry(ry) Rx(rx)`; `ry` in [-pi/2, pi/2].
/// At the singularity `|ry| = pi/2` the roll is set to zero and the yaw carries the rotation.
pub fn rpy_from_matrix(r: &Matrix3<f64>) -> [f64; 3] {
    let ry = (-r[(2, 0)]).atan2((r[(0, 0)].powi(2) + r[(1, 0)].powi(2)).sqrt());
    if r[(0, 0)].abs() < 1e-12 && r[(1, 0)].abs() < 1e-12 {
        // Gimbal lock: only rz - rx (or rz + rx) is defined.
        let rz = (-r[(0, 1)]).atan2(r[(1, 1)]);
        return [0.0, ry, rz];
    }
    let rz = r[(1, 0)].atan2(r[(0, 0)]);
    let rx = r[(2, 1)].atan2(r[(2, 2)]);
    [rx, ry, rz]
}

/// The rotation vector (axis times angle, angle in [0, pi]) of a rotation matrix.
///
/// Accurate to rounding for small angles (from the skew-symmetric part, not from the trace
/// alone) and near pi (from the symmetric part).
pub fn rotation_vector(r: &Matrix3<f64>) -> Vector3<f64> {
    let v = Vector3::new(
        r[(2, 1)] - r[(1, 2)],
        r[(0, 2)] - r[(2, 0)],
        r[(1, 0)] - r[(0, 1)],
    ) * 0.5;
    let s = v.norm(); // sin(angle)
    let c = (r.trace() - 1.0) * 0.5; // cos(angle)
    let angle = s.atan2(c);
    if s < 1e-300 && c > 0.0 {
        return Vector3::zeros();
    }
    if c > -0.9 {
        // sin(angle) is well conditioned relative to the angle here.
        return if s == 0.0 {
            Vector3::zeros()
        } else {
            v * (angle / s)
        };
    }
    // Near pi: the axis from the largest diagonal of (R + I) / 2 = a a^T (1 - cos) + cos I ...
    let b = (r + r.transpose()) * 0.5 - Matrix3::identity() * c;
    let k = (0..3)
        .max_by(|&i, &j| b[(i, i)].total_cmp(&b[(j, j)]))
        .unwrap_or(0);
    let mut axis: Vector3<f64> = b.column(k).into_owned();
    axis /= axis.norm().max(1e-300);
    if axis.dot(&v) < 0.0 {
        axis = -axis;
    }
    axis * angle
}
