//! The one mapping from errors to exit codes, and printing the error once (as ripgrep does).
//!
//! | code | meaning |
//! | --- | --- |
//! | 0 | success (also a broken pipe on stdout: the reader stopped reading) |
//! | 1 | the job ran on usable input and failed: a rank-deficient or numerically failed solve, a solve that terminated as failed, no usable result (every point failed, no view usable), a failed gate (`--check-jacobian`), views that are each usable but together do not determine a camera |
//! | 2 | bad input: the data or flags cannot be used as given — a file that cannot be read or parsed, a missing or out-of-range field, an invalid flag or intrinsic, a size beyond the memory budget (`ba_core::limits`, `--max-memory`), a degenerate view or point set (too few, collinear points), an input the command does not take; clap's usage errors are 2 too |
//!
//! The rule is [`ba_core::Error::is_bad_input`] for library errors, the same in every command;
//! [`SolveFailed`] marks the CLI's own job failures; any other error (I/O of the CLI, messages
//! without a library error) is bad input. The first classified error of the chain, outermost
//! first, decides.

use std::process::ExitCode;

/// Marks an error as a failed job (exit code 1) rather than bad input (exit code 2).
#[derive(Debug)]
pub struct SolveFailed(pub String);

impl std::fmt::Display for SolveFailed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for SolveFailed {}

/// Exit code 1: the job ran and failed.
pub const JOB_FAILED: u8 = 1;
/// Exit code 2: the input cannot be used as given.
pub const BAD_INPUT: u8 = 2;

/// The exit code of `err` (1 or 2), by the rule of this module.
pub fn code(err: &anyhow::Error) -> u8 {
    for cause in err.chain() {
        if cause.downcast_ref::<SolveFailed>().is_some() {
            return JOB_FAILED;
        }
        if let Some(e) = cause.downcast_ref::<ba_core::Error>() {
            return if e.is_bad_input() {
                BAD_INPUT
            } else {
                JOB_FAILED
            };
        }
    }
    BAD_INPUT
}

/// Prints the error chain once on stderr and returns its exit code.
pub fn report(err: &anyhow::Error) -> ExitCode {
    for cause in err.chain() {
        let kind = match cause.downcast_ref::<std::io::Error>() {
            Some(io) => Some(io.kind()),
            None => cause
                .downcast_ref::<ba_core::Error>()
                .and_then(ba_core::Error::io_kind),
        };
        if kind == Some(std::io::ErrorKind::BrokenPipe) {
            return ExitCode::SUCCESS;
        }
    }
    eprintln!("bacal: error: {err:#}");
    ExitCode::from(code(err))
}

#[cfg(test)]
mod tests {
    use super::*;
    use anyhow::Context;

    fn of(e: ba_core::Error) -> u8 {
        code(&Err::<(), _>(e).context("running").unwrap_err())
    }

    #[test]
    fn the_same_condition_gives_the_same_code() {
        assert_eq!(of(ba_core::Error::rank_deficient("x")), JOB_FAILED);
        assert_eq!(of(ba_core::Error::Numerical("x".into())), JOB_FAILED);
        assert_eq!(of(ba_core::Error::NoResult("x".into())), JOB_FAILED);
        assert_eq!(of(ba_core::Error::Invalid("x".into())), BAD_INPUT);
        assert_eq!(
            of(ba_core::Error::invalid_argument("--loss", "x")),
            BAD_INPUT
        );
        assert_eq!(
            of(ba_core::Error::InvalidIntrinsic {
                name: "fx",
                value: -1.0,
                reason: "must be > 0"
            }),
            BAD_INPUT
        );
        let undetermined = |view_problems: Vec<String>| ba_core::Error::Uninitialisable {
            camera: "cam".into(),
            cause: Box::new(ba_core::Error::Invalid("x".into())),
            view_problems,
        };
        assert_eq!(of(undetermined(Vec::new())), JOB_FAILED);
        assert_eq!(of(undetermined(vec!["collinear".into()])), BAD_INPUT);
        assert_eq!(code(&anyhow::anyhow!("a message")), BAD_INPUT);
        assert_eq!(
            code(&anyhow::Error::new(SolveFailed("x".into())).context("y")),
            JOB_FAILED
        );
    }
}
