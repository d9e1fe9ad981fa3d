//! Measurements and their residuals: each kind implements [`crate::solve::Problem`].
//!
//! Residuals are `model - measured` and the Jacobian is the derivative of the model with respect
//! to the free parameters (chain element values, in mm and rad). This module sits between the
//! commands (`identify`, `evaluate`, ...) and the problem definition and solvers of
//! [`crate::solve`]; it imports nothing from above.

pub mod logs;
pub mod planes;
pub mod plausibility;
pub mod points;
pub mod poses;
pub mod registered;

pub use planes::{Planes, Touches};
pub use points::{PointProblem, Points};
pub use poses::{PoseProblem, Poses};
pub use registered::RegisteredPoints;

use crate::robot::{ParamGroup, Robot};
use crate::units::Quantity;

/// Translations of the joints and tool (mm): the scale of the robot, without its base placement.
pub fn robot_reach(robot: &Robot) -> f64 {
    let (chain, params) = robot.compile();
    params
        .iter()
        .filter(|p| p.group != ParamGroup::Base && p.quantity == Quantity::Length)
        .map(|p| chain.elements[p.element].value.abs())
        .sum::<f64>()
        .max(1.0)
}
