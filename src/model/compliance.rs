//! Gravity-torque joint compliance: a joint deflects by `dq_j = c_j tau_j(q)` under the gravity
//! torque `tau_j` about its axis of what it carries (Judd and Knasinski, "A technique to
//! calibrate industrial robots with experimental verification", IEEE T-RA 6(1), 1990, eq. 9:
//! joint deflection = compliance x torque; Gong, Yuan and Ni, IEEE T-RA 16(6), 2000, eq. 5).
//!
//! The torque is computed on the NOMINAL chain (without its base transform, so gravity is in the
//! robot's own base frame), which makes it a fixed basis function of the commanded joints and
//! keeps the model linear in the compliances. A unit mass `m` (kg) at point `p` (mm) pulls with
//! `F = m g_0 g` (N, `g` the unit gravity direction, `g_0` = 9.80665 m/s^2); the torque about the
//! axis `z_j` through `o_j` of a revolute joint is `tau_j = z_j . ((p - o_j) x F) / 1000` (N m,
//! Craig, "Introduction to Robotics", eq. 5.96 with the gravity wrench), and the force along the
//! axis of a prismatic joint is `z_j . F` (N).

use crate::kinematics::{Chain, Frame};
use nalgebra::Vector3;

/// Standard gravity (m/s^2).
pub const G0: f64 = 9.80665;

/// Where a mass sits: the origin of a link frame (the frame after a joint's row) or the tool.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Anchor {
    /// The frame after joint `k`'s row (0-based).
    Link(usize),
    /// The tool frame.
    Tool,
}

/// A mass (kg) at an offset (mm) in the frame of its anchor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mass {
    /// The frame it is fixed in.
    pub anchor: Anchor,
    /// Its centre in that frame (mm).
    pub offset: Vector3<f64>,
    /// Its mass (kg).
    pub mass: f64,
}

/// The payload type and mass bound live with the log columns that carry them
/// ([`crate::measure::payload`]), below this module.
pub use crate::measure::payload::{Payload, MAX_MASS};

impl Payload {
    /// The payload as a mass at the tool.
    pub fn as_mass(&self) -> Mass {
        Mass {
            anchor: Anchor::Tool,
            offset: self.centre,
            mass: self.mass,
        }
    }
}

/// The nominal chain torques are computed on: the robot without its base, and where each joint's
/// row ends.
#[derive(Debug, Clone, PartialEq)]
pub struct GravityChain {
    /// The nominal chain with the base transform removed (robot base frame = world).
    pub chain: Chain,
    /// For each joint, the index of the last element of its row.
    pub row_end: Vec<usize>,
    /// Unit gravity direction in the robot base frame.
    pub gravity: Vector3<f64>,
    /// Whether each joint is revolute.
    pub revolute: Vec<bool>,
}

/// The frames a torque needs at one configuration.
pub struct Pose {
    frames: Vec<Frame>,
}

impl GravityChain {
    /// Frames of the nominal chain at commanded joints `q`.
    pub fn pose(&self, q: &[f64]) -> Pose {
        Pose {
            frames: self.chain.frames(q),
        }
    }

    fn before(&self, pose: &Pose, element: usize) -> Frame {
        if element == 0 {
            Frame::identity()
        } else {
            pose.frames[element - 1]
        }
    }

    /// The gravity torque (N m; N for a prismatic joint) about joint `j` of the masses listed.
    /// Masses anchored before joint `j`'s row do not load it and are skipped.
    pub fn torque(&self, pose: &Pose, j: usize, masses: &[Mass]) -> f64 {
        let k = self.chain.joint_elements[j];
        let axis = self.chain.elements[k].op.axis();
        if self.revolute[j] {
            self.moment(pose, j, masses, axis)
        } else {
            let f = self.before(pose, k);
            let axis = f.r.column(axis).into_owned();
            masses
                .iter()
                .filter(|m| !matches!(m.anchor, Anchor::Link(l) if l < j))
                .fold(0.0, |tau, m| {
                    tau + axis.dot(&(self.gravity * (G0 * m.mass)))
                })
        }
    }

    /// The gravity moment (N m) of the masses listed about axis `axis` (0 = x, 1 = y, 2 = z) of
    /// joint `j`'s frame (the frame before the joint's element), through its origin `o_j`:
    /// `u_a . sum (p - o_j) x m g_0 g`. About the joint's own axis this is the torque compliance
    /// uses; about the other two it is the bending moment a link tilt is proportional to. Masses
    /// anchored before joint `j`'s row are skipped.
    pub fn moment(&self, pose: &Pose, j: usize, masses: &[Mass], axis: usize) -> f64 {
        let k = self.chain.joint_elements[j];
        let f = self.before(pose, k);
        let axis = f.r.column(axis).into_owned();
        let origin = f.p;
        let mut tau = 0.0;
        for m in masses {
            let frame = match m.anchor {
                Anchor::Link(l) if l < j => continue,
                Anchor::Link(l) => pose.frames[self.row_end[l]],
                Anchor::Tool => *pose.frames.last().expect("chain has elements"),
            };
            let p = frame.transform_point(&m.offset);
            let force = self.gravity * (G0 * m.mass);
            tau += axis.dot(&(p - origin).cross(&force)) / 1000.0;
        }
        tau
    }
}

/// The warning for a log with a payload column whose model does not use it (no compliance or
/// tilt terms, or compliance with lumped unit masses), naming what to change; `None` when the
/// model uses it or the log has none.
pub fn unused_warning(
    has_payload: bool,
    model: Option<&super::ErrorModel>,
    source: &str,
) -> Option<String> {
    if !has_payload || model.is_some_and(|m| m.uses_payload()) {
        return None;
    }
    let why = match model {
        Some(m) if !m.carries_payload && m.terms.iter().any(|t| !t.map) => {
            "its compliance uses lumped unit masses (give the links' 'mass' and 'com', or a [model.payload], in the robot file)"
        }
        _ => "the model has no compliance or tilt term (add compliance to --model or [model] terms)",
    };
    Some(format!(
        "{source}: the 'payload' column has no effect: {why}"
    ))
}
