//! Numeric differentiation: central-difference Jacobians and their comparison with analytic
//! ones (as Ceres's `NumericDiffCostFunction` and `GradientChecker`). There is exactly one
//! finite-difference helper in the project: this one.
//!
//! ```text
//! column j of J ≈ (f(x + h e_j) − f(x − h e_j)) / 2h,   h = FD_STEP · max(1, |x_j|)
//! ```
//! The truncation error of the central quotient is O(h²) and its rounding error O(ε/h), so
//! `FD_STEP = 1e-6` leaves about 1e-9 relative error in well-scaled Jacobians, far below the
//! 1e-6 relative tolerance the project's tests use.
//!
//! For a whole problem, [`check_problem_jacobian`] compares the engine's assembled Jacobian
//! (after tangent maps, σ-whitening and block placement) with these differences through each
//! block's own `⊞`: the gradient check of a custom [`Residual`](crate::solver::Residual).
//!
//! ```
//! use ba_core::diff::{numeric_jacobian, worst_jacobian_entry};
//! use nalgebra::{DMatrix, Matrix2x3, Vector2, Vector3};
//!
//! let f = |x: &Vector3<f64>| Vector2::new(x[0] * x[1], x[2].sin());
//! let x = Vector3::new(2.0_f64, 3.0, 0.5);
//! let analytic = Matrix2x3::new(x[1], x[0], 0.0, 0.0, 0.0, x[2].cos());
//! let numeric = numeric_jacobian(f, &x);
//! let (a, n) = (DMatrix::from_column_slice(2, 3, analytic.as_slice()),
//!               DMatrix::from_column_slice(2, 3, numeric.as_slice()));
//! assert_eq!(worst_jacobian_entry(&a, &n, 1e-6, 1e-9), None);
//! ```

use nalgebra::{DMatrix, DVector, SMatrix, SVector};

pub use crate::solver::check::{
    JacobianCheck, JacobianMismatch, jacobian as check_problem_jacobian,
    jacobian_with as check_problem_jacobian_with,
};

/// Relative step of the central differences.
pub const FD_STEP: f64 = 1e-6;

/// Central-difference Jacobian of a fixed-size map `f: R^N → R^M` at `x`.
pub fn numeric_jacobian<const M: usize, const N: usize>(
    f: impl Fn(&SVector<f64, N>) -> SVector<f64, M>,
    x: &SVector<f64, N>,
) -> SMatrix<f64, M, N> {
    let mut jac = SMatrix::<f64, M, N>::zeros();
    for j in 0..N {
        let h = FD_STEP * x[j].abs().max(1.0);
        let mut xp = *x;
        let mut xm = *x;
        xp[j] += h;
        xm[j] -= h;
        let col = (f(&xp) - f(&xm)) / (2.0 * h);
        jac.set_column(j, &col);
    }
    jac
}

/// Central-difference Jacobian of a map between dynamically sized vectors.
pub fn numeric_jacobian_dyn(
    f: impl Fn(&DVector<f64>) -> DVector<f64>,
    x: &DVector<f64>,
) -> DMatrix<f64> {
    let f0 = f(x);
    let mut jac = DMatrix::<f64>::zeros(f0.len(), x.len());
    for j in 0..x.len() {
        let h = FD_STEP * x[j].abs().max(1.0);
        let mut xp = x.clone();
        let mut xm = x.clone();
        xp[j] += h;
        xm[j] -= h;
        let col = (f(&xp) - f(&xm)) / (2.0 * h);
        jac.set_column(j, &col);
    }
    jac
}

/// [`numeric_jacobian_dyn`] at step `h` and the entrywise spread `|J_h − J_2h|` against the
/// same differences at twice the step (`δ ↦ f(2δ)` at step `h`, halved). The rounding error
/// of the step-`h` quotient is about twice that of step `2h` and its truncation error a
/// quarter, so the spread bounds the quotient's own error where rounding inside `f` (large
/// intermediate values, long products) exceeds the `ε·|f|/h` of the module doc. A wrong
/// analytic entry differs from both quotients alike and stays visible above it.
pub fn numeric_jacobian_dyn_with_spread(
    f: impl Fn(&DVector<f64>) -> DVector<f64>,
    x: &DVector<f64>,
) -> (DMatrix<f64>, DMatrix<f64>) {
    let numeric = numeric_jacobian_dyn(&f, x);
    let numeric_2h = numeric_jacobian_dyn(|d: &DVector<f64>| f(&(x + (d - x) * 2.0)), x) / 2.0;
    let spread = (&numeric - numeric_2h).abs();
    (numeric, spread)
}

/// Largest violation of `|a − n| ≤ abs + rel · max(|a|, |n|)` over the entries, as
/// `(row, col, analytic, numeric)`, or `None` when every entry passes. A NaN entry counts as
/// the largest violation; matrices of different shapes give `Some((0, 0, NaN, NaN))`.
pub fn worst_jacobian_entry(
    analytic: &DMatrix<f64>,
    numeric: &DMatrix<f64>,
    rel: f64,
    abs: f64,
) -> Option<(usize, usize, f64, f64)> {
    if analytic.shape() != numeric.shape() {
        return Some((0, 0, f64::NAN, f64::NAN));
    }
    let mut worst: Option<(f64, usize, usize)> = None;
    for c in 0..analytic.ncols() {
        for r in 0..analytic.nrows() {
            let (a, n) = (analytic[(r, c)], numeric[(r, c)]);
            // NaN in either entry counts as an infinite excess.
            let excess = (a - n).abs() - (abs + rel * a.abs().max(n.abs()));
            let excess = if excess.is_nan() {
                f64::INFINITY
            } else {
                excess
            };
            if excess > 0.0 && worst.is_none_or(|(w, _, _)| excess > w) {
                worst = Some((excess, r, c));
            }
        }
    }
    worst.map(|(_, r, c)| (r, c, analytic[(r, c)], numeric[(r, c)]))
}
