//! Files in and out: CSV logs with line numbers in every error, stdin/stdout, and output files
//! that appear only when the whole run succeeded.

pub mod csvlog;
pub mod diag;
pub mod logformat;
pub mod output;
pub mod textcolumn;

pub use csvlog::{read_table, Table, TableSpec};
pub use logformat::{ColumnMap, Decimal, Expr, LogFormat};
pub use output::{eprint, Output, OutputTarget};
pub use textcolumn::TextColumn;

use std::path::PathBuf;

/// Where an input comes from: a file, or standard input for `-`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Input {
    /// A file path.
    Path(PathBuf),
    /// Standard input.
    Stdin,
}

impl Input {
    /// `-` is standard input, anything else a path.
    pub fn from_arg(s: &str) -> Self {
        if s == "-" {
            Input::Stdin
        } else {
            Input::Path(PathBuf::from(s))
        }
    }
    /// The name used in messages.
    pub fn name(&self) -> String {
        match self {
            Input::Path(p) => p.display().to_string(),
            Input::Stdin => "<stdin>".into(),
        }
    }
}

/// Significant digits kept by [`fmt_num`]: 1e-9 mm on a 1 m arm, far below any measurement.
pub const SIGNIFICANT_DIGITS: i32 = 12;

/// Format a number for CSV output with [`SIGNIFICANT_DIGITS`] significant digits, trailing zeros
/// trimmed, so that `-5.54` prints as `-5.54` and not as `-5.53999999999999`. Very small or very
/// large magnitudes use scientific notation.
pub fn fmt_num(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return if v.is_finite() {
            "0".into()
        } else {
            format!("{v}")
        };
    }
    let exp = v.abs().log10().floor() as i32;
    let trim = |s: String| -> String {
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    };
    let out = if !(-6..15).contains(&exp) {
        let s = format!("{:.*e}", (SIGNIFICANT_DIGITS - 1) as usize, v);
        let (m, e) = s.split_once('e').unwrap_or((&s, "0"));
        format!("{}e{e}", trim(m.to_string()))
    } else {
        let decimals = (SIGNIFICANT_DIGITS - 1 - exp).max(0) as usize;
        trim(format!("{v:.decimals$}"))
    };
    if out == "-0" {
        "0".into()
    } else {
        out
    }
}

#[cfg(test)]
mod tests {
    use super::fmt_num;

    #[test]
    fn numbers_print_short_and_read_back_close() {
        assert_eq!(fmt_num(-5.539999999999992), "-5.54");
        assert_eq!(fmt_num(-817.0), "-817");
        assert_eq!(fmt_num(0.1 + 0.2), "0.3");
        assert_eq!(fmt_num(-0.0), "0");
        assert_eq!(fmt_num(1.5e-9), "1.5e-9");
        assert_eq!(fmt_num(-1e-13), "-1e-13");
        for v in [
            123.456789012345,
            0.000123456789012,
            98765.4321,
            -2.5e-7,
            3.0e17,
        ] {
            let back: f64 = fmt_num(v).parse().unwrap();
            assert!((back - v).abs() <= v.abs() * 1e-11, "{v} -> {}", fmt_num(v));
        }
    }
}
