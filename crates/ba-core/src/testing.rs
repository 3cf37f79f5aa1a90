//! Test support shared by every crate: Jacobian assertions (panicking, for tests) and seeded
//! random inputs, on top of the public central differences of [`crate::diff`] (re-exported
//! here for the tests).
//!
//! Compiled for this crate's tests and, with the `testing` feature, for other crates'
//! dev-dependencies only; no shipped binary enables it.
#![allow(clippy::panic)]

pub use crate::diff::{
    FD_STEP, numeric_jacobian, numeric_jacobian_dyn, numeric_jacobian_dyn_with_spread,
    worst_jacobian_entry,
};
use nalgebra::{DMatrix, SMatrix};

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
    assert_eq!(
        analytic.shape(),
        numeric.shape(),
        "Jacobian shapes differ ({context})"
    );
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
