//! A custom residual on the engine: fitting `y = exp(m x + c)` to noisy samples (Ceres's curve
//! fitting example), with the analytic Jacobian checked against central differences before
//! the solve.
//!
//! ```text
//! cargo run -p ba-core --example custom_residual
//! ```

use ba_core::diff::check_problem_jacobian;
use ba_core::solver::{BlockKind, Manifold, Problem, Residual, ResidualOptions, SolveOptions};
use ba_core::{Loss, LossKind, solve};

/// `r = y − exp(m x + c)` for one sample; one parameter block `[m, c]`.
struct ExponentialResidual {
    x: f64,
    y: f64,
}

impl Residual for ExponentialResidual {
    fn dim(&self) -> usize {
        1
    }

    fn evaluate(
        &self,
        params: &[&[f64]],
        residual: &mut [f64],
        jacobians: &mut [Option<&mut [f64]>],
    ) -> bool {
        let (m, c) = (params[0][0], params[0][1]);
        let e = (m * self.x + c).exp();
        if !e.is_finite() {
            return false;
        }
        residual[0] = self.y - e;
        // Row-major 1 × 2: dr/dm, dr/dc.
        if let Some(j) = jacobians[0].as_deref_mut() {
            j[0] = -self.x * e;
            j[1] = -e;
        }
        true
    }
}

fn main() -> Result<(), ba_core::Error> {
    // Samples of y = exp(0.3 x + 0.1) with a deterministic ±5 % ripple and two gross outliers.
    let (m_true, c_true) = (0.3, 0.1);
    let samples: Vec<(f64, f64)> = (0..60)
        .map(|i| {
            let x = i as f64 * 0.1;
            let ripple = 1.0 + 0.05 * (7.3 * x).sin();
            let outlier = if i == 17 || i == 41 { 2.5 } else { 0.0 };
            (x, (m_true * x + c_true).exp() * ripple + outlier)
        })
        .collect();

    let mut problem = Problem::new();
    let mc = problem.add_block("m, c", BlockKind::Other, Manifold::Euclidean, &[0.0, 0.0])?;
    let options = ResidualOptions {
        sigma: 0.05,
        loss: Loss::try_new(LossKind::Cauchy, 2.0)?,
    };
    for &(x, y) in &samples {
        problem.add_residual(ExponentialResidual { x, y }, &[mc], options)?;
    }

    // The gradient check: the analytic Jacobian against central differences.
    let check = check_problem_jacobian(&problem)?;
    println!(
        "Jacobian check: {} entries, max rel error {:.2e}, passed: {}",
        check.entries,
        check.max_rel_error,
        check.passed()
    );
    if !check.passed() {
        return Err(ba_core::Error::Numerical(format!(
            "Jacobian mismatch: {:?}",
            check.worst
        )));
    }

    let report = solve(&mut problem, &SolveOptions::default(), |_| {})?;
    let fitted = problem.values(mc)?;
    println!(
        "{} after {} iterations: m = {:.4} (truth {m_true}), c = {:.4} (truth {c_true})",
        report.message, report.iterations, fitted[0], fitted[1]
    );
    Ok(())
}
