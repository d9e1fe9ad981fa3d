//! The library's error type: every failure names where it happened and what was expected.

use std::fmt;

/// Where in an input a problem was found: a file (or `<stdin>`), and where known a line and column.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Location {
    /// File path as the user gave it, or `<stdin>`.
    pub file: String,
    /// 1-based line number, where known.
    pub line: Option<u64>,
    /// 1-based column number (character column for TOML, field number or name for CSV).
    pub column: Option<String>,
}

impl Location {
    /// A location that names only a file.
    pub fn file(file: impl Into<String>) -> Self {
        Location {
            file: file.into(),
            line: None,
            column: None,
        }
    }

    /// A location with a line.
    pub fn line(file: impl Into<String>, line: u64) -> Self {
        Location {
            file: file.into(),
            line: Some(line),
            column: None,
        }
    }

    /// A location with a line and a column (a number or a CSV column name).
    pub fn at(file: impl Into<String>, line: u64, column: impl Into<String>) -> Self {
        Location {
            file: file.into(),
            line: Some(line),
            column: Some(column.into()),
        }
    }
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file)?;
        if let Some(line) = self.line {
            write!(f, ":{line}")?;
            if let Some(col) = &self.column {
                if col.chars().all(|c| c.is_ascii_digit()) {
                    write!(f, ":{col}")?;
                } else {
                    write!(f, " (column '{col}')")?;
                }
            }
        } else if let Some(col) = &self.column {
            write!(f, " (column '{col}')")?;
        }
        Ok(())
    }
}

/// Every error kincal reports. Input and usage problems exit with status 2, others with 1.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A problem in an input file at a known place.
    #[error("{location}: {message}")]
    Input {
        /// Where the problem is.
        location: Location,
        /// What is wrong and what was expected.
        message: String,
    },
    /// A CSV row whose number of fields differs from the header's.
    #[error("{location}: expected {expected} fields as in the header, found {found}")]
    FieldCount {
        /// File and line.
        location: Location,
        /// Fields in the header.
        expected: usize,
        /// Fields in this row.
        found: usize,
    },
    /// A log whose joint columns do not match the robot.
    #[error("{file}: the robot '{robot}' has {expected} joints but the log has {found} joint columns (q1..q{found}); expected q1..q{expected}")]
    JointCount {
        /// The log.
        file: String,
        /// The robot's name.
        robot: String,
        /// Joints of the robot.
        expected: usize,
        /// Joint columns found.
        found: usize,
    },
    /// A bad command-line value or combination of options.
    #[error("{0}")]
    Usage(String),
    /// The input is well formed but cannot support the requested computation
    /// (too few points, rank-deficient data, unreachable targets...).
    #[error("{0}")]
    BadData(String),
    /// A file that cannot be read or written.
    #[error("{path}")]
    Io {
        /// The path.
        path: String,
        /// The operating-system error.
        #[source]
        source: std::io::Error,
    },
    /// A computation that did not succeed on valid input (e.g. no convergence).
    #[error("{0}")]
    Failed(String),
    /// A model worse than an accuracy gate (`--fail-above`): every output was written.
    #[error("{0}")]
    Gate(String),
}

impl Error {
    /// The process exit status this error maps to: 2 for bad input or usage, 3 for a failed
    /// accuracy gate, 1 otherwise.
    pub fn exit_code(&self) -> i32 {
        match self {
            Error::Input { .. }
            | Error::FieldCount { .. }
            | Error::JointCount { .. }
            | Error::Usage(_)
            | Error::BadData(_) => 2,
            Error::Io { source, .. } => {
                if source.kind() == std::io::ErrorKind::NotFound {
                    2
                } else {
                    1
                }
            }
            Error::Failed(_) => 1,
            Error::Gate(_) => 3,
        }
    }

    /// Shorthand for an input error at a location.
    pub fn input(location: Location, message: impl Into<String>) -> Self {
        Error::Input {
            location,
            message: message.into(),
        }
    }
}

/// Result with kincal's error.
pub type Result<T> = std::result::Result<T, Error>;

/// Byte offset to 1-based (line, column).
pub(crate) fn line_col(text: &str, offset: usize) -> (u64, u64) {
    let offset = offset.min(text.len());
    let before = &text[..offset];
    let line = before.matches('\n').count() as u64 + 1;
    let col = before
        .rfind('\n')
        .map_or(before.chars().count(), |p| before[p + 1..].chars().count()) as u64
        + 1;
    (line, col)
}
