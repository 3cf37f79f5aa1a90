//! The covariance of a triangulated point: from the pixel noise, and from the uncertainty of
//! the calibration it was triangulated with.
//!
//! Pixel noise (first order at the refined point `X̂`, whitened residuals so `Σ⁻¹ = I`):
//!
//! ```text
//! Σ_noise = (J_xᵀ Σ_uv⁻¹ J_x)⁻¹ = (Σ_i J_iᵀ J_i)⁻¹,    J_i = dr_i/dX (whitened, 2×3)
//! ```
//!
//! Calibration (the implicit-function theorem on the optimality condition
//! `g(X, θ) = J_xᵀ r(X, θ) = 0`, with the Gauss–Newton approximation `∂g/∂X ≈ J_xᵀ J_x`,
//! `∂g/∂θ ≈ J_xᵀ J_θ` that drops the second derivatives multiplied by the residuals):
//!
//! ```text
//! dX/dθ = −(J_xᵀ J_x)⁻¹ J_xᵀ J_θ = −Σ_noise Σ_i J_iᵀ J_θ,i          (3 × dim θ)
//! Σ_calibration = (dX/dθ) Σ_θ (dX/dθ)ᵀ
//! Σ = Σ_noise + Σ_calibration     (the calibration came from other images: independent noise)
//! ```
//!
//! `θ` is the caller's parameter vector (e.g. the calibration's full state): every
//! observation names where its camera's intrinsics (in `PARAM_NAMES` order) and its
//! `cam_from_rig` tangent `δ = [ω, v]` (the left update of [`crate::conventions`]) start in `θ`
//! ([`ParameterBlocks`]); a block that is `None` is held exact (e.g. the reference camera's
//! identity pose). Only the columns the point touches are gathered, so the cost per point is
//! independent of `dim θ`.

use nalgebra::{DMatrix, Matrix3};

use super::observation::{Observation, TriangulationCamera};
use crate::{Error, Result};
use nalgebra::Vector3;

/// Where one observation's calibration parameters start in the calibration vector `θ`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ParameterBlocks {
    /// Offset of the camera's intrinsic block (`param_count` entries), or `None` if exact.
    pub intrinsics: Option<usize>,
    /// Offset of the `cam_from_rig` tangent `[ω, v]` (6 entries), or `None` if exact.
    pub cam_from_rig: Option<usize>,
}

/// The calibration covariance `Σ_θ` and, for each observation (same order), its blocks in `θ`.
#[derive(Clone, Copy, Debug)]
pub struct CalibrationCovariance<'a> {
    /// Dense symmetric covariance of `θ` (dim θ × dim θ).
    pub covariance: &'a DMatrix<f64>,
    /// One entry per observation.
    pub blocks: &'a [ParameterBlocks],
}

/// `Σ_noise = (Σ_i J_iᵀ J_i)⁻¹` at `point`; [`Error::RankDeficient`] when the information
/// matrix is singular, [`Error::Invalid`] when a camera cannot project the point.
pub fn noise_covariance<C: TriangulationCamera>(
    observations: &[Observation<C>],
    point: &Vector3<f64>,
) -> Result<Matrix3<f64>> {
    let mut h = Matrix3::zeros();
    for (i, obs) in observations.iter().enumerate() {
        let (_, j) = obs
            .whitened_residual(point)
            .ok_or_else(|| not_projectable(i, point))?;
        h += j.transpose() * j;
    }
    invert_information(&h)
}

/// Inverts a 3×3 information matrix by Cholesky, rejecting one that is not positive definite
/// or whose condition number exceeds 1e15.
fn invert_information(h: &Matrix3<f64>) -> Result<Matrix3<f64>> {
    let eig = h.symmetric_eigenvalues();
    let (lo, hi) = (eig.min(), eig.max());
    if lo.is_nan() || lo <= 1e-15 * hi {
        return Err(Error::rank_deficient(format!(
            "point information matrix has eigenvalues {:?}: the rays do not fix the point",
            eig.as_slice()
        )));
    }
    let chol = h.cholesky().ok_or_else(|| {
        Error::rank_deficient("point information matrix is not positive definite")
    })?;
    Ok(chol.inverse())
}

fn not_projectable(i: usize, point: &Vector3<f64>) -> Error {
    Error::invalid_argument(
        format!("observation {i}"),
        format!("the point {point:?} cannot be projected (behind the camera?)"),
    )
}

impl CalibrationCovariance<'_> {
    /// Checks the shapes against `observations`: square finite covariance, one block entry per
    /// observation, every block inside `θ`, and no overlap of the two blocks of one view.
    pub fn validate<C: TriangulationCamera>(&self, observations: &[Observation<C>]) -> Result<()> {
        let dim = self.covariance.nrows();
        if self.covariance.ncols() != dim {
            return Err(Error::Invalid(format!(
                "calibration covariance is {}×{}, not square",
                dim,
                self.covariance.ncols()
            )));
        }
        if !self.covariance.iter().all(|v| v.is_finite()) {
            return Err(Error::Invalid(
                "calibration covariance has a non-finite entry".into(),
            ));
        }
        if self.blocks.len() != observations.len() {
            return Err(Error::Invalid(format!(
                "calibration blocks given for {} observations, but there are {}",
                self.blocks.len(),
                observations.len()
            )));
        }
        for (i, (b, obs)) in self.blocks.iter().zip(observations).enumerate() {
            let n = obs.camera.param_count();
            let ranges = [b.intrinsics.map(|o| (o, n)), b.cam_from_rig.map(|o| (o, 6))];
            for (off, len) in ranges.iter().flatten() {
                if off.checked_add(*len).is_none_or(|end| end > dim) {
                    return Err(Error::invalid_argument(
                        format!("observation {i}"),
                        format!("calibration block [{off}, {off}+{len}) exceeds dim θ = {dim}"),
                    ));
                }
            }
            if let [Some((a, na)), Some((p, np))] = ranges {
                if a < p + np && p < a + na {
                    return Err(Error::invalid_argument(
                        format!("observation {i}"),
                        format!("intrinsic block at {a} overlaps pose block at {p}"),
                    ));
                }
            }
        }
        Ok(())
    }
}

/// `dX/dθ` restricted to the columns the point touches: `(columns, 3 × columns.len())`, with
/// `columns` the sorted indices into `θ`. See the [module documentation](self).
pub fn dpoint_dcalibration<C: TriangulationCamera>(
    observations: &[Observation<C>],
    point: &Vector3<f64>,
    blocks: &[ParameterBlocks],
) -> Result<(Vec<usize>, DMatrix<f64>)> {
    if blocks.len() != observations.len() {
        return Err(Error::Invalid(format!(
            "calibration blocks given for {} observations, but there are {}",
            blocks.len(),
            observations.len()
        )));
    }
    let mut columns: Vec<usize> = Vec::new();
    for (i, (b, obs)) in blocks.iter().zip(observations).enumerate() {
        let ranges = [
            b.intrinsics.map(|o| (o, obs.camera.param_count())),
            b.cam_from_rig.map(|o| (o, 6)),
        ];
        for (o, len) in ranges.into_iter().flatten() {
            let end = o.checked_add(len).ok_or_else(|| {
                Error::invalid_argument(
                    format!("observation {i}"),
                    format!("calibration block offset {o} overflows"),
                )
            })?;
            columns.extend(o..end);
        }
    }
    columns.sort_unstable();
    columns.dedup();
    // Every index looked up below was inserted above, so the search always succeeds.
    let local = |c: usize| columns.binary_search(&c).unwrap_or_else(|k| k);
    // B = Σ_i J_iᵀ J_θ,i  (3 × k), H = Σ_i J_iᵀ J_i.
    let mut b_mat = DMatrix::<f64>::zeros(3, columns.len());
    let mut h = Matrix3::zeros();
    for (i, (blk, obs)) in blocks.iter().zip(observations).enumerate() {
        let rj = obs
            .whitened_residual_with_calibration_jacobians(point)
            .ok_or_else(|| not_projectable(i, point))?;
        let (j, dr_dintr, dr_dpose) = (rj.dr_dx, rj.dr_dintrinsics, rj.dr_dpose);
        h += j.transpose() * j;
        let jt = j.transpose();
        if let Some(o) = blk.intrinsics {
            for c in 0..dr_dintr.ncols() {
                let col = jt * dr_dintr.fixed_view::<2, 1>(0, c);
                let mut dst = b_mat.column_mut(local(o + c));
                dst += col;
            }
        }
        if let Some(o) = blk.cam_from_rig {
            for c in 0..6 {
                let col = jt * dr_dpose.fixed_view::<2, 1>(0, c);
                let mut dst = b_mat.column_mut(local(o + c));
                dst += col;
            }
        }
    }
    let cov = invert_information(&h)?;
    let dx_dtheta = -(DMatrix::from_column_slice(3, 3, cov.as_slice()) * b_mat);
    Ok((columns, dx_dtheta))
}

/// `Σ_calibration = (dX/dθ) Σ_θ (dX/dθ)ᵀ` at `point` (validated first). See the
/// [module documentation](self).
pub fn calibration_covariance<C: TriangulationCamera>(
    observations: &[Observation<C>],
    point: &Vector3<f64>,
    calibration: &CalibrationCovariance<'_>,
) -> Result<Matrix3<f64>> {
    calibration.validate(observations)?;
    let (columns, d) = dpoint_dcalibration(observations, point, calibration.blocks)?;
    // T = D Σ_sub (3 × k), read straight from Σ_θ (column-major, so the inner loop runs down
    // a column), then Σ_calibration = T Dᵀ.
    let cov = calibration.covariance;
    let mut t = DMatrix::<f64>::zeros(3, columns.len());
    for (b, &cb) in columns.iter().enumerate() {
        let mut acc = Vector3::zeros();
        for (a, &ca) in columns.iter().enumerate() {
            acc += d.fixed_view::<3, 1>(0, a) * cov[(ca, cb)];
        }
        t.set_column(b, &acc);
    }
    let prod = t * d.transpose();
    let mut out = Matrix3::zeros();
    for r in 0..3 {
        for c in 0..3 {
            // Symmetrise against rounding.
            out[(r, c)] = 0.5 * (prod[(r, c)] + prod[(c, r)]);
        }
    }
    Ok(out)
}
