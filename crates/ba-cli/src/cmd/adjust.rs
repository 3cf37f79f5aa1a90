//! `bacal adjust PROBLEM`: bundle-adjust a BAL file (plain or `.bz2`).
//!
//! Progress (one line per iteration, Ceres's columns) and the summary go to stderr; `--json`
//! prints a `bacal.solve-summary/1` document on stdout with an added `iterations_log`
//! (`[{"iteration", "cost", "cumulative_time_s"}]`, iteration 0 = the start). `--output` is
//! written atomically and only after a successful solve. BAL problems have a free 7-dof
//! similarity gauge, left to the LM damping as Ceres does (`Gauge::FreeDamped`).

use std::path::PathBuf;

use anyhow::Context;
use ba_core::io::bal;
use ba_core::io::summary::SolveSummary;
use ba_core::solver::{
    self, Gauge, IterationSummary, LinearSolver, Loss, SolveOptions, SolveReport, Termination,
};
use serde_json::{Value, json};

use crate::exit::SolveFailed;

/// Linear solver choice.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum SolverArg {
    /// Dense for small reduced systems, sparse Cholesky for medium, PCG for large.
    Auto,
    /// Dense Cholesky of the reduced camera system.
    Dense,
    /// Sparse Cholesky (AMD ordering, symbolic factorisation reused).
    Sparse,
    /// PCG with a block-Jacobi preconditioner on the implicit reduced system.
    Iterative,
}

/// Flags of `bacal adjust`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The BAL problem (`.txt` or `.txt.bz2`).
    pub problem: PathBuf,
    /// Robust loss `NAME[:SCALE]` (trivial, huber, soft_l1, cauchy, tukey), scale in pixels.
    #[arg(long, default_value = "trivial")]
    pub loss: String,
    /// Linear solver.
    #[arg(long, value_enum, default_value = "auto")]
    pub solver: SolverArg,
    /// Worker threads (0: all cores).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Iteration limit.
    #[arg(long, default_value_t = 50)]
    pub max_iterations: usize,
    /// Write the adjusted problem here (BAL text), atomically.
    #[arg(long)]
    pub output: Option<PathBuf>,
    /// Print the summary as `bacal.solve-summary/1` JSON on stdout.
    #[arg(long)]
    pub json: bool,
    /// Compare the assembled Jacobian with finite differences instead of solving.
    #[arg(long)]
    pub check_jacobian: bool,
    /// No per-iteration progress on stderr.
    #[arg(long, short)]
    pub quiet: bool,
    /// Moving-camera problems (observations with frame times, libmv tracks).
    #[command(flatten)]
    pub trajectory: super::trajectory::TrajectoryArgs,
}

/// Runs `bacal adjust`.
pub fn run(args: Args) -> anyhow::Result<()> {
    if super::trajectory::wants(&args) {
        return super::trajectory::run(&args);
    }
    let loss = Loss::parse(&args.loss).context("--loss")?;
    let mut problem_bal = bal::read_file(&args.problem)?;
    problem_bal
        .check_structure()
        .with_context(|| args.problem.display().to_string())?;
    let (mut problem, blocks) = solver::bal::problem(&problem_bal, loss)
        .with_context(|| format!("building the problem of {}", args.problem.display()))?;
    if args.check_jacobian {
        let c = solver::check::jacobian(&problem)?;
        eprintln!(
            "Jacobian check: {} entries, max abs error {:.3e}, max rel error {:.3e}, {} failing blocks",
            c.entries, c.max_abs_error, c.max_rel_error, c.failed_blocks
        );
        if let Some(w) = &c.worst {
            return Err(anyhow::Error::new(SolveFailed(format!(
                "Jacobian mismatch: residual {} row {} block `{}` coordinate {}: analytic {:e}, numeric {:e}",
                w.residual.0,
                w.row,
                problem.name(w.block)?,
                w.coordinate,
                w.analytic,
                w.numeric
            ))));
        }
        return Ok(());
    }
    let options = SolveOptions {
        linear_solver: match args.solver {
            SolverArg::Auto => LinearSolver::Auto,
            SolverArg::Dense => LinearSolver::Dense,
            SolverArg::Sparse => LinearSolver::Sparse,
            SolverArg::Iterative => LinearSolver::Iterative,
        },
        threads: args.threads,
        max_iterations: args.max_iterations,
        gauge: Gauge::FreeDamped,
        ..SolveOptions::default()
    };
    let quiet = args.quiet;
    if !quiet {
        eprintln!(
            "iter      cost      cost_change  |gradient|   |step|    tr_radius  ls_iter  iter_time  total_time"
        );
    }
    let report = solver::solve(&mut problem, &options, |it: &IterationSummary| {
        if !quiet {
            eprintln!(
                "{:4} {:12.6e} {:12.2e} {:11.2e} {:9.2e} {:10.2e} {:7} {:9.2e} {:10.2e}",
                it.iteration,
                it.cost,
                it.cost_change,
                it.gradient_max_norm,
                it.step_norm,
                it.trust_region_radius,
                it.linear_solver_iterations,
                it.iteration_time_s,
                it.cumulative_time_s
            );
        }
    })?;
    print_summary(&report);
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&summary_json(&report, loss))?
        );
    }
    if report.termination == Termination::Failed || !report.final_cost.is_finite() {
        return Err(anyhow::Error::new(SolveFailed(format!(
            "solve failed: {}",
            report.message
        ))));
    }
    if let Some(out) = &args.output {
        solver::bal::write_back(&problem, &blocks, &mut problem_bal)?;
        bal::write_file(out, &problem_bal)?;
    }
    Ok(())
}

fn print_summary(r: &SolveReport) {
    let t = &r.time_s;
    eprintln!(
        "{}: {} ({} iterations, {} solver)\n  cost {:.6e} -> {:.6e}, RMS {:.4} -> {:.4} px over {} observations, {} parameters\n  time {:.3} s: residuals+Jacobians {:.3}, Schur {:.3}, factorization {:.3}, back-substitution {:.3}, other {:.3}",
        r.termination.name(),
        r.message,
        r.iterations,
        r.linear_solver.name(),
        r.initial_cost,
        r.final_cost,
        r.initial_rms,
        r.final_rms,
        r.observations,
        r.parameters,
        t.total,
        t.jacobians,
        t.schur,
        t.factorization,
        t.back_substitution,
        t.other
    );
    for l in &r.robust {
        eprintln!(
            "  {} loss (scale {}): {} of {} observations down-weighted",
            l.loss.name(),
            l.scale,
            l.downweighted,
            l.residuals
        );
    }
}

/// The `bacal.solve-summary/1` document, with `iterations_log` and the linear solver added.
fn summary_json(r: &SolveReport, loss: Loss) -> Value {
    let summary = SolveSummary::from_report(r, loss);
    let mut v = summary.to_value();
    if let Value::Object(m) = &mut v {
        m.insert("linear_solver".into(), json!(r.linear_solver.name()));
        m.insert("message".into(), json!(r.message));
        m.insert(
            "iterations_log".into(),
            Value::Array(
                r.history
                    .iter()
                    .map(|h| json!({"iteration": h.iteration, "cost": h.cost, "cumulative_time_s": h.cumulative_time_s}))
                    .collect(),
            ),
        );
    }
    v
}
