//! The one error type of `ba-core`.

use std::path::PathBuf;

/// Shorthand for results of this crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Everything that can go wrong in `ba-core`. Input errors name the file, line or JSON path.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A text file could not be parsed.
    #[error("{path}:{line}: {msg}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What was wrong and what was expected.
        msg: String,
    },
    /// A JSON document is well-formed but a field is missing, ill-typed or out of range.
    #[error("{path}: {field}: {msg}")]
    Field {
        /// The file (or `-` for standard input).
        path: PathBuf,
        /// JSON path of the field, e.g. `frames[3].views[0].points[7]`.
        field: String,
        /// What was wrong and what was expected.
        msg: String,
    },
    /// An input is invalid for a reason not tied to a file position.
    #[error("{0}")]
    Invalid(String),
    /// A camera parameter is outside the model's valid range.
    #[error("intrinsic `{name}` = {value} is invalid: {reason}")]
    InvalidIntrinsic {
        /// Parameter name as in `PARAM_NAMES`.
        name: &'static str,
        /// The offending value.
        value: f64,
        /// Why it is invalid.
        reason: &'static str,
    },
    /// The normal equations are singular: the named parameter blocks are not determined.
    #[error("rank-deficient problem: {0}")]
    RankDeficient(String),
    /// A numerical factorisation or iteration failed.
    #[error("numerical failure: {0}")]
    Numerical(String),
    /// An I/O error, with the file it concerned.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// A configuration cannot be initialised (too few points, coplanar or collinear points, …).
    #[error("degenerate configuration: {0}")]
    Degenerate(crate::init::Degeneracy),
    /// Detecting a target in images failed (bad images or board spec, or no board anywhere).
    #[error(transparent)]
    Detect(#[from] crate::detect::DetectError),
}

impl Error {
    /// An I/O error about `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }
}
