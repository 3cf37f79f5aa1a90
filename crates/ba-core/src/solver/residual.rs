//! The residual interface: what a cost term computes for the engine.
//!
//! Like Ceres's `CostFunction`, except that Jacobians are taken with respect to each block's
//! *tangent* coordinates directly (see [`super::manifold`]): a pose block's Jacobian is
//! `dr/d[ω, v]`, so camera code supplies `dX/dδ = [−[X]×, I]` without an ambient→tangent
//! product. Jacobians are row-major, `dim × tangent_dim(block)`, one per block in the order the
//! blocks were given to [`super::Problem::add_residual`].
//!
//! Blocks with fixed coordinates or tied coordinates (`fx = fy`) are handled by the engine: the
//! residual always fills the full tangent Jacobian and the engine maps it to the free
//! coordinates. A `None` slot asks for no Jacobian (the block is constant or only the value is
//! needed); the residual must not compute it.

use nalgebra::SMatrix;

/// Writes an `R × C` Jacobian into a residual's row-major slot (`out[r·C + c]`).
#[inline]
pub fn write_row_major<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>, out: &mut [f64]) {
    for r in 0..R {
        for c in 0..C {
            out[r * C + c] = m[(r, c)];
        }
    }
}

/// A residual block's function: `r(x_1, …, x_k)` and its tangent Jacobians.
pub trait Residual: Send + Sync {
    /// Number of rows of the residual.
    fn dim(&self) -> usize;

    /// Evaluates the *unweighted* residual (the engine divides by σ and applies the loss).
    ///
    /// `params[k]` holds block `k`'s ambient values; `residual` has [`Residual::dim`] entries;
    /// `jacobians[k]`, when `Some`, receives `dr/dδ_k` row-major (`dim × tangent_dim_k`).
    /// Returns `false` when the residual is undefined at `params` (a point behind a camera):
    /// the engine then rejects the step that led there, or fails at the initial point.
    fn evaluate(
        &self,
        params: &[&[f64]],
        residual: &mut [f64],
        jacobians: &mut [Option<&mut [f64]>],
    ) -> bool;
}
