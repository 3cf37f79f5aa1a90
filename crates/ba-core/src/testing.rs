//! Test support shared by every crate: central finite differences and a Jacobian comparison.
//!
//! Compiled for this crate's tests and, with the `testing` feature, for other crates'
//! dev-dependencies. There is exactly one finite-difference helper in the project: this one.
//!
//! ```text
//! column j of J ≈ (f(x + h e_j) − f(x − h e_j)) / 2h,   h = FD_STEP · max(1, |x_j|)
//! ```
//! The truncation error of the central quotient is O(h²) and its rounding error O(ε/h), so
//! `FD_STEP = 1e-6` leaves about 1e-9 relative error in well-scaled Jacobians, far below the
//! 1e-6 relative tolerance the tests use.
#![allow(clippy::panic)]

use nalgebra::{DMatrix, DVector, SMatrix, SVector};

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
/// `(row, col, analytic, numeric)`, or `None` when every entry passes.
pub fn worst_jacobian_entry(
    analytic: &DMatrix<f64>,
    numeric: &DMatrix<f64>,
    rel: f64,
    abs: f64,
) -> Option<(usize, usize, f64, f64)> {
    assert_eq!(analytic.shape(), numeric.shape(), "Jacobian shapes differ");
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

/// Asserts `|a − n| ≤ abs + rel · max(|a|, |n|)` for every entry; panics naming the worst
/// entry `(row, col, analytic, numeric)` and `context` otherwise.
pub fn assert_jacobian_close<const M: usize, const N: usize>(
    analytic: &SMatrix<f64, M, N>,
    numeric: &SMatrix<f64, M, N>,
    rel: f64,
    abs: f64,
    context: &str,
) {
    let a = DMatrix::from_column_slice(M, N, analytic.as_slice());
    let n = DMatrix::from_column_slice(M, N, numeric.as_slice());
    assert_dyn_jacobian_close(&a, &n, rel, abs, context);
}

/// [`assert_jacobian_close`] for dynamically sized matrices.
pub fn assert_dyn_jacobian_close(
    analytic: &DMatrix<f64>,
    numeric: &DMatrix<f64>,
    rel: f64,
    abs: f64,
    context: &str,
) {
    if let Some((r, c, a, n)) = worst_jacobian_entry(analytic, numeric, rel, abs) {
        panic!(
            "Jacobian mismatch ({context}) at (row {r}, col {c}): analytic {a:.12e}, numeric {n:.12e}\n\
             analytic = {analytic:.6e}\nnumeric = {numeric:.6e}"
        );
    }
}

/// A seeded random number generator for reproducible tests.
pub fn rng(seed: u64) -> rand_chacha::ChaCha8Rng {
    use rand::SeedableRng;
    rand_chacha::ChaCha8Rng::seed_from_u64(seed)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Vector2, Vector3};

    #[test]
    fn central_differences_match_a_known_jacobian() {
        let f = |x: &Vector3<f64>| Vector2::new(x[0] * x[1].sin(), x[2].exp() * x[0]);
        let x = Vector3::new(0.7_f64, -1.3, 0.4);
        let analytic = SMatrix::<f64, 2, 3>::new(
            x[1].sin(),
            x[0] * x[1].cos(),
            0.0,
            x[2].exp(),
            0.0,
            x[2].exp() * x[0],
        );
        assert_jacobian_close(&analytic, &numeric_jacobian(f, &x), 1e-8, 1e-10, "known");
    }

    #[test]
    #[should_panic(expected = "Jacobian mismatch")]
    fn a_wrong_jacobian_is_caught() {
        let f = |x: &Vector2<f64>| Vector2::new(x[0] * x[0], x[1]);
        let x = Vector2::new(2.0, 1.0);
        let wrong = SMatrix::<f64, 2, 2>::new(3.9, 0.0, 0.0, 1.0);
        assert_jacobian_close(&wrong, &numeric_jacobian(f, &x), 1e-6, 1e-9, "wrong");
    }
}
