//! Measurements and their residuals: each kind implements [`crate::solve::Problem`].
//!
//! Residuals are `model - measured` and the Jacobian is the derivative of the model with respect
//! to the free parameters (chain element values, in mm and rad). This module sits between the
//! commands (`identify`, `evaluate`, ...) and the problem definition and solvers of
//! [`crate::solve`]; it imports nothing from above.

pub mod dataset;
pub mod logs;
pub mod payload;
pub mod planes;
pub mod plausibility;
pub mod points;
pub mod poses;
pub mod registered;
pub mod tool;

pub use dataset::{MeasureKind, Measurements};
pub use planes::{Planes, Touches};
pub use points::{PointProblem, Points};
pub use poses::{PoseProblem, Poses};
pub use registered::RegisteredPoints;
pub use tool::ToolMeasurements;
