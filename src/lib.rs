//! kincal: robot kinematic calibration.
//!
//! The library does the work; `main.rs` only parses, calls [`cli::run`] and maps errors to exit
//! codes. Module map (see `docs/architecture.md`):
//!
//! - [`robot`]: robot TOML, validation, conventions compiled to a chain, calibrated files out.
//! - [`kinematics`]: chains of elementary transforms, FK, Jacobians, inverse kinematics.
//! - [`params`]: parameter names, selection and patterns.
//! - [`measure`]: measurement kinds and their residuals.
//! - [`identify`]: the shared problem definition, identifiability, solvers.
//! - [`evaluate`]: accuracy statistics, reports and plots of models on logs.
//! - [`report`]: the one-file HTML calibration report.
//! - [`compensate`]: joint and pose compensation of targets.
//! - [`gate`]: accuracy gates for CI (`--fail-above`, exit status 3).
//! - [`io`]: CSV logs and outputs.
//! - [`cli`]: clap arguments turned into validated configurations, one file per subcommand.

#![warn(missing_docs)]

pub mod cli;
pub mod compensate;
pub mod error;
pub mod evaluate;
pub mod gate;
pub mod identify;
pub mod io;
pub mod kinematics;
pub mod measure;
pub mod model;
pub mod parallel;
pub mod params;
pub mod plan;
pub mod report;
pub mod robot;
pub mod simulate;
pub mod solve;
pub mod sync;
pub mod units;

pub use error::{Error, Location, Result};
