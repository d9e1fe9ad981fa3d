//! Identification: the run from a log to a calibrated robot and its report, for every
//! measurement kind, over the problem definition and solvers of [`crate::solve`].
//!
//! The module root is `src/identify.rs` (not `src/identify/mod.rs`) so that the old
//! `identify/mod.rs`, now `solve/mod.rs`, keeps its history and merges by rename detection.
//!
//! The solver modules and the problem definition are re-exported here under their old paths
//! (`identify::lm`, `identify::Problem`, ...) while the other branches of issue #17 merge; new
//! code uses [`crate::solve`].

pub mod campaigns;
pub mod cv;
pub mod ladder;
pub mod report;
pub mod run;
pub mod search;
pub mod touches;

pub use crate::solve::{
    abc, de, gsa, identifiability, linear, lm, metaheuristic, pso, robust, solver,
};
pub use crate::solve::{
    chunks, map_chunks, normal_equations, sample_blocks, stacked, sum_of_squares, threads,
    BlockSink, Normal, Problem, CHUNK_BLOCKS,
};
