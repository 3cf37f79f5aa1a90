//! `bacal`: camera calibration and bundle adjustment from the command line.
//!
//! Results go to files or stdout, progress and logs to stderr. Exit codes (one rule for every
//! command, see `exit.rs`): 0 success (or a broken pipe), 1 the job ran on usable input and
//! failed (a failed solve, no result, a failed gate), 2 bad input or usage (clap uses 2 for
//! usage errors too).

mod cli;
mod cmd;
mod exit;

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let args = cli::Cli::parse();
    if let Some(bytes) = args.max_memory {
        ba_core::limits::set_budget(bytes);
    }
    match cmd::run(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => exit::report(&err),
    }
}
