//! Identification: the run from a log to a calibrated robot and its report, for every
//! measurement kind, over the problem definition and solvers of [`crate::solve`].
//!
//! The module root is `src/identify.rs` (not `src/identify/mod.rs`) so that the old
//! `identify/mod.rs`, now `solve/mod.rs`, keeps its history and merges by rename detection.

pub mod campaigns;
pub mod cv;
pub mod ladder;
pub mod report;
pub mod run;
pub mod search;
pub mod touches;
