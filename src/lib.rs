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

/// `$loops($args)` compiled for AVX2 where the processor has it (checked at run time), else
/// as built. The loops are `#[inline(always)]` functions of separate multiplies and adds (no
/// fused multiply-add), so both give the same bytes: AVX2 only runs four entries per
/// instruction. Every AVX2 path goes through here (the solvers' and the vectorised sine and
/// cosine of `kinematics::trig`); defined at the crate root so every module sees it.
macro_rules! avx2_or_plain {
    ($loops:path; $($arg:ident: $ty:ty),* $(,)? $(=> $ret:ty)?) => {{
        #[cfg(target_arch = "x86_64")]
        {
            #[target_feature(enable = "avx2")]
            unsafe fn avx2($($arg: $ty),*) $(-> $ret)? {
                $loops($($arg),*)
            }
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: the processor supports AVX2, checked just above.
                unsafe { avx2($($arg),*) }
            } else {
                $loops($($arg),*)
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            $loops($($arg),*)
        }
    }};
}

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
