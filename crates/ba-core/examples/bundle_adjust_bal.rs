//! Bundle-adjusts a BAL problem (the format of the "Bundle Adjustment in the Large" data sets)
//! and writes the refined problem.
//!
//! ```text
//! cargo run --release -p ba-core --example bundle_adjust_bal -- [PROBLEM.txt[.bz2]] [OUT.txt]
//! ```
//! Default input: `fixtures/bal/sfm-small.bal` (a simulated scene). Points are eliminated
//! (Schur complement); the gauge is left free and damped, as in Ceres's `bundle_adjuster`.

use ba_core::io::bal;
use ba_core::solver::{self, Gauge, Loss, LossKind, SolveOptions};
use std::path::PathBuf;

fn main() -> Result<(), ba_core::Error> {
    let mut args = std::env::args().skip(1);
    let input = args.next().map_or_else(
        || PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/bal/sfm-small.bal"),
        PathBuf::from,
    );
    let mut problem_bal = bal::read_file(&input)?;
    problem_bal.check_structure()?;
    // A Huber loss at 1 px keeps a few bad matches from dominating.
    let loss = Loss::try_new(LossKind::Huber, 1.0)?;
    let (mut problem, blocks) = solver::bal::problem(&problem_bal, loss)?;
    let options = SolveOptions {
        gauge: Gauge::FreeDamped,
        ..SolveOptions::default()
    };
    let report = solver::solve(&mut problem, &options, |it| {
        eprintln!(
            "{:4} cost {:12.6e}  |g| {:9.2e}  radius {:9.2e}",
            it.iteration, it.cost, it.gradient_max_norm, it.trust_region_radius
        );
    })?;
    println!(
        "{}: {} cameras, {} points, {} observations; {} ({}) after {} iterations; RMS {:.4} → {:.4} px",
        input.display(),
        problem_bal.cameras.len(),
        problem_bal.points.len(),
        problem_bal.observations.len(),
        report.termination.name(),
        report.message,
        report.iterations,
        report.initial_rms,
        report.final_rms
    );
    if let Some(out) = args.next() {
        solver::bal::write_back(&problem, &blocks, &mut problem_bal)?;
        bal::write_file(out.as_ref(), &problem_bal)?;
        println!("wrote {out}");
    }
    Ok(())
}
