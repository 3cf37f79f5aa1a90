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
    /// An argument (an option of a library call, a command-line flag) has a value that cannot
    /// be used; `name` is the argument (e.g. `--loss`, `knot_spacing_s`).
    #[error("{name}: {msg}")]
    InvalidArgument {
        /// The argument or flag, as the caller spells it.
        name: String,
        /// What was wrong and what was expected.
        msg: String,
    },
    /// The job ran on valid input but produced nothing usable (every point failed, no view
    /// usable, …).
    #[error("{0}")]
    NoResult(String),
    /// A camera parameter is outside the model's valid range.
    #[error("intrinsic `{name}` = {} is invalid: {reason}", show_number(*value))]
    InvalidIntrinsic {
        /// Parameter name as in `PARAM_NAMES`.
        name: &'static str,
        /// The offending value.
        value: f64,
        /// Why it is invalid.
        reason: &'static str,
    },
    /// The normal equations are singular: the named parameter blocks are not determined.
    ///
    /// `blocks` are the names of (at most the first few) undetermined blocks, `more` how many
    /// further blocks were not listed, `detail` what the check found. Errors of a geometric
    /// solve that has no blocks (two parallel rays) leave `blocks` empty.
    #[error("rank-deficient problem: {}", rank_message(blocks, *more, detail))]
    RankDeficient {
        /// Names of the undetermined parameter blocks (the first few).
        blocks: Vec<String>,
        /// Number of undetermined blocks not listed in `blocks`.
        more: usize,
        /// What the check found, e.g. "not touched by any residual".
        detail: String,
    },
    /// A numerical factorisation or iteration failed.
    #[error("numerical failure: {0}")]
    Numerical(String),
    /// An I/O error, with the file it concerned. The message includes the OS error, which is
    /// therefore not also given as the error's `source()` (a report of the chain would print it
    /// twice); [`Error::io_kind`] tells its kind.
    #[error("{path}: {error}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        error: std::io::Error,
    },
    /// A camera's intrinsics cannot be initialised from its views: `cause` is the
    /// initialisation's error, `view_problems` what makes individual views unusable ("frame
    /// \"01\", view 0 (camera \"cam\"): degenerate configuration: …"; empty when every view is
    /// usable in itself and only together they do not determine the intrinsics).
    #[error(
        "camera \"{camera}\": no view determines its intrinsics ({cause}){}{}",
        if view_problems.is_empty() { "" } else { ": " },
        view_problems.join("; ")
    )]
    Uninitialisable {
        /// The camera's name.
        camera: String,
        /// Why the initialisation failed.
        cause: Box<Error>,
        /// Why individual views cannot help, one entry per unusable view.
        view_problems: Vec<String>,
    },
    /// An error in the course of `what` (e.g. "the bspline model", "the camera of cal.json"):
    /// shown as `what: error`, classified as the error it wraps.
    #[error("{what}: {error}")]
    In {
        /// What was being done.
        what: String,
        /// The error.
        error: Box<Error>,
    },
    /// A configuration cannot be initialised (too few points, coplanar or collinear points, …).
    #[error("degenerate configuration: {0}")]
    Degenerate(crate::init::Degeneracy),
    /// Detecting a target in images failed (bad images or board spec, or no board anywhere).
    #[error(transparent)]
    Detect(#[from] crate::detect::DetectError),
}

/// A number for a message: as Rust prints it (the shortest form that reads back), but in
/// scientific notation where that would be long (|x| ≥ 1e7, or 0 < |x| < 1e-5), so that 1e300
/// is not shown with 300 digits.
pub fn show_number(x: f64) -> String {
    let a = x.abs();
    if a.is_finite() && (a >= 1e7 || (a > 0.0 && a < 1e-5)) {
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}

/// The text of a [`Error::RankDeficient`] after its `rank-deficient problem: ` prefix:
/// `` `a`, `b`, and 3 more DETAIL `` (or `DETAIL` alone without blocks).
pub fn rank_message(blocks: &[String], more: usize, detail: &str) -> String {
    if blocks.is_empty() && more == 0 {
        return detail.to_string();
    }
    let mut s: Vec<String> = blocks.iter().map(|b| format!("`{b}`")).collect();
    if more > 0 {
        s.push(format!("and {more} more"));
    }
    format!("{} {detail}", s.join(", "))
}

impl Error {
    /// A [`Error::RankDeficient`] without named blocks (a geometric solve).
    pub fn rank_deficient(detail: impl Into<String>) -> Self {
        Error::RankDeficient {
            blocks: Vec::new(),
            more: 0,
            detail: detail.into(),
        }
    }

    /// This error in the course of `what` ([`Error::In`]).
    pub fn during(self, what: impl Into<String>) -> Self {
        Error::In {
            what: what.into(),
            error: Box::new(self),
        }
    }

    /// An [`Error::InvalidArgument`] about `name`.
    pub fn invalid_argument(name: impl Into<String>, msg: impl Into<String>) -> Self {
        Error::InvalidArgument {
            name: name.into(),
            msg: msg.into(),
        }
    }

    /// Whether the error means the input (data, options, flags) cannot be used as given,
    /// rather than that a job on usable input ran and failed: the rule behind the CLI's exit
    /// codes (2 and 1).
    ///
    /// Bad input: a file or field that cannot be read, an invalid argument or intrinsic, a
    /// degenerate configuration of a view or point set checked before any solve, a camera whose
    /// views are unusable in themselves. A failed job: a rank-deficient or numerically failed
    /// solve, no usable result, a camera whose views are each usable but together do not
    /// determine its intrinsics.
    pub fn is_bad_input(&self) -> bool {
        match self {
            Error::RankDeficient { .. } | Error::Numerical(_) | Error::NoResult(_) => false,
            Error::Uninitialisable { view_problems, .. } => !view_problems.is_empty(),
            Error::In { error, .. } => error.is_bad_input(),
            _ => true,
        }
    }

    /// An I/O error about `path`.
    pub fn io(path: impl Into<PathBuf>, error: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            error,
        }
    }

    /// The kind of the I/O error this is (or wraps, [`Error::In`]), if it is one.
    pub fn io_kind(&self) -> Option<std::io::ErrorKind> {
        match self {
            Error::Io { error, .. } => Some(error.kind()),
            Error::In { error, .. } => error.io_kind(),
            _ => None,
        }
    }
}
