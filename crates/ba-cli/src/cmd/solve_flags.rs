//! The solve flags of `bacal adjust`, shared by its two paths (BAL problems and moving cameras),
//! with the one solve setup, progress table and Jacobian-check report they use.

use std::path::PathBuf;

use anyhow::Context;
use ba_core::solver::{self, Gauge, IterationSummary, LinearSolver, Loss, Problem, SolveOptions};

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

/// Flags of a solve.
#[derive(Debug, clap::Args)]
pub struct SolveFlags {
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
}

impl SolveFlags {
    /// `--loss`.
    pub fn loss(&self) -> anyhow::Result<Loss> {
        Loss::parse(&self.loss).context("--loss")
    }

    /// The engine's options with `gauge`.
    pub fn options(&self, gauge: Gauge) -> SolveOptions {
        SolveOptions {
            linear_solver: match self.solver {
                SolverArg::Auto => LinearSolver::Auto,
                SolverArg::Dense => LinearSolver::Dense,
                SolverArg::Sparse => LinearSolver::Sparse,
                SolverArg::Iterative => LinearSolver::Iterative,
            },
            threads: self.threads,
            max_iterations: self.max_iterations,
            gauge,
            ..SolveOptions::default()
        }
    }

    /// The per-iteration progress table (Ceres's columns; `linear_iterations` adds `ls_iter`),
    /// its header printed now; silent with `--quiet` or `silent`.
    pub fn progress(
        &self,
        silent: bool,
        linear_iterations: bool,
    ) -> impl FnMut(&IterationSummary) + Send + use<> {
        let quiet = self.quiet || silent;
        if !quiet {
            eprintln!(
                "iter      cost      cost_change  |gradient|   |step|    tr_radius  {}iter_time  total_time",
                if linear_iterations { "ls_iter  " } else { "" }
            );
        }
        move |it: &IterationSummary| {
            if quiet {
                return;
            }
            let ls = if linear_iterations {
                format!(" {:7}", it.linear_solver_iterations)
            } else {
                String::new()
            };
            eprintln!(
                "{:4} {:12.6e} {:12.2e} {:11.2e} {:9.2e} {:10.2e}{ls} {:9.2e} {:10.2e}",
                it.iteration,
                it.cost,
                it.cost_change,
                it.gradient_max_norm,
                it.step_norm,
                it.trust_region_radius,
                it.iteration_time_s,
                it.cumulative_time_s
            );
        }
    }
}

/// `--check-jacobian`: compares `problem`'s assembled Jacobian with finite differences and
/// reports on stderr (`label`: the model checked); a mismatch is a failed job.
pub fn check_jacobian(problem: &Problem, label: Option<&str>) -> anyhow::Result<()> {
    let c = solver::check::jacobian(problem)?;
    eprintln!(
        "Jacobian check{}: {} entries, max abs error {:.3e}, max rel error {:.3e}, {} failing blocks",
        label.map_or(String::new(), |l| format!(" ({l})")),
        c.entries,
        c.max_abs_error,
        c.max_rel_error,
        c.failed_blocks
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
    Ok(())
}
