//! The Direct Linear Transformation (Abdel-Aziz & Karara 1971; seed 001 ch. 4): a 3 × 4
//! projection matrix from ≥ 6 non-coplanar control points, and its decomposition.
//!
//! ```text
//!      L1 X + L2 Y + L3 Z + L4             L5 X + L6 Y + L7 Z + L8
//! x = ─────────────────────────,     y = ─────────────────────────        (seed 4.1.8–9)
//!      L9 X + L10 Y + L11 Z + 1            L9 X + L10 Y + L11 Z + 1
//!
//! P = [ L1  L2  L3  L4 ]                 x ~ P [X Y Z 1]ᵀ
//!     [ L5  L6  L7  L8 ]
//!     [ L9  L10 L11 1  ]
//! ```
//! Each point gives the two rows of seed (4.2.3), written homogeneously:
//! `[Xᵀ 1  0ᵀ 0  −x Xᵀ −x] p = 0` and `[0ᵀ 0  Xᵀ 1  −y Xᵀ −y] p = 0`, `p` = the 12 entries
//! of `P` row by row. We solve `min ‖A p‖, ‖p‖ = 1` by SVD on Hartley-normalised 2-D and 3-D
//! coordinates and map back, `P = T₂⁻¹ P̃ T₃` (Hartley & Zisserman Alg. 7.1). This is the seed's
//! least squares (4.2.5) except for the gauge: the seed fixes `L12 = 1`, which breaks down when
//! the object-space origin lies in the camera's principal plane and is not invariant under
//! normalisation; the `L1..L11` are recovered afterwards as `P / P₃₄`
//! ([`Dlt::l_coefficients`]).
//!
//! The returned `P` is *oriented*: scaled so that its third row has unit norm in its first three
//! entries and every control point has positive `w = P₃ · [X; 1]`, which is then the point's
//! depth along the optical axis.
//!
//! The DLT works in whatever 2-D coordinates it is given. [`Dlt::decompose`] reads them as
//! bacal pixels (`u` right, `v` down; camera frame `z` forward, see [`crate::conventions`]);
//! [`Dlt::decompose_photogrammetric`] reads them as photogrammetric image coordinates
//! (`x` right, `y` up; camera looking down `−z`). Giving one the other's coordinates is
//! reported as [`Degeneracy::Mirrored`].
//!
//! # Decomposition in bacal's terms
//! ```text
//! P = [M | p₄] ~ K [R | t],   K = [fx  s  cx]     (upper triangular, K₃₃ = 1, fx, fy > 0)
//!                                 [0  fy  cy]
//!                                 [0   0   1]
//! ```
//! `M = K R` is an RQ decomposition, computed as a Householder QR of the row-reversed `M`:
//! with `J` the exchange matrix, `(J M)ᵀ = Q̃ R̃` gives `M = (J R̃ᵀ J)(J Q̃ᵀ)`; the signs are
//! then fixed so that `diag K > 0`. Because `P` is oriented and `det M > 0` for pixels with
//! `v` down, `det R = +1`. Then `t = K⁻¹ p₄` and the projection centre `C = −Rᵀ t = −M⁻¹ p₄`
//! (seed 4.2.7). A non-zero skew `s` is reported, not forced to zero.

use nalgebra::{DMatrix, Matrix3, Matrix3x4, Vector2, Vector3};

use super::{Degeneracy, linear, normalize, planarity};
use crate::Result;
use crate::geometry::Pose;
use crate::geometry::quaternion::{quat_from_matrix, quat_to_matrix};

/// The minimum number of control points of the 11-parameter DLT.
pub const MIN_POINTS: usize = 6;

/// An oriented 3 × 4 projection matrix estimated by the DLT (see the module doc).
#[derive(Debug, Clone, PartialEq)]
pub struct Dlt {
    p: Matrix3x4<f64>,
}

/// `P = K [R | t]` in bacal's terms (pixels with `v` down, camera `z` forward).
#[derive(Debug, Clone, PartialEq)]
pub struct DltDecomposition {
    /// Upper-triangular intrinsics with `K₃₃ = 1`: `[[fx, skew, cx], [0, fy, cy], [0, 0, 1]]`.
    pub k: Matrix3<f64>,
    /// `X_cam = R X_world + t`.
    pub cam_from_world: Pose,
    /// The projection centre in world coordinates, `−Rᵀ t`.
    pub center: Vector3<f64>,
}

impl DltDecomposition {
    /// `K₁₂`, the skew of the pixel axes (zero for every bacal camera model).
    pub fn skew(&self) -> f64 {
        self.k[(0, 1)]
    }

    /// `K [R | t]` (equal to the oriented `P` up to rounding).
    pub fn projection_matrix(&self) -> Matrix3x4<f64> {
        let mut rt = Matrix3x4::zeros();
        rt.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&quat_to_matrix(&self.cam_from_world.rotation));
        rt.set_column(3, &self.cam_from_world.translation);
        self.k * rt
    }
}

/// Estimates the DLT from ≥ 6 non-coplanar control points and their 2-D images.
///
/// Errors ([`Degeneracy`]): different lengths, fewer than [`MIN_POINTS`], a non-finite
/// coordinate, collinear or coplanar control points (under the thresholds of
/// [`planarity`]), a rank-deficient system (a critical configuration), or control points on
/// both sides of the camera.
pub fn estimate(points3: &[Vector3<f64>], pixels: &[Vector2<f64>]) -> Result<Dlt> {
    if points3.len() != pixels.len() {
        return Err(Degeneracy::LengthMismatch {
            first: points3.len(),
            second: pixels.len(),
        }
        .into());
    }
    if points3.len() < MIN_POINTS {
        return Err(Degeneracy::TooFewPoints {
            method: "DLT",
            needed: MIN_POINTS,
            got: points3.len(),
        }
        .into());
    }
    normalize::check_finite3(points3, "object point")?;
    normalize::check_finite2(pixels, "image point")?;
    let spread = planarity::spread(points3);
    match spread.shape() {
        planarity::Shape::Collinear => {
            return Err(Degeneracy::Collinear {
                what: "control points",
                ratio: spread.width(),
                tol: planarity::COLLINEARITY_TOL,
            }
            .into());
        }
        planarity::Shape::Planar => {
            return Err(Degeneracy::Coplanar {
                ratio: spread.thickness(),
                tol: planarity::COPLANARITY_TOL,
            }
            .into());
        }
        planarity::Shape::Volume => {}
    }
    let n3 = normalize::normalize3(points3, "control points")?;
    let n2 = normalize::normalize2(pixels, "image points")?;

    let mut a = DMatrix::zeros(2 * points3.len(), 12);
    for (i, (xw, xi)) in n3.points.iter().zip(&n2.points).enumerate() {
        let h = xw.push(1.0);
        for j in 0..4 {
            a[(2 * i, j)] = h[j];
            a[(2 * i, 8 + j)] = -xi.x * h[j];
            a[(2 * i + 1, 4 + j)] = h[j];
            a[(2 * i + 1, 8 + j)] = -xi.y * h[j];
        }
    }
    let p_vec = linear::null_vector(&a, "DLT")?;
    let p_norm = Matrix3x4::from_row_slice(p_vec.as_slice());
    let t2_inv = n2
        .transform
        .try_inverse()
        .ok_or_else(|| crate::Error::Numerical("DLT: normalisation not invertible".into()))?;
    let p = t2_inv * p_norm * n3.transform;
    Ok(Dlt {
        p: orient(&p, points3)?,
    })
}

/// The seed's own estimate (eq. 4.2.5): `L12 = 1` fixed and `L1 … L11` by linear least
/// squares on the coordinates as given (no normalisation), then oriented like [`estimate`].
///
/// On exact projective data both agree. On data that are not projective (image points with
/// distortion) they minimise different algebraic errors and differ: on seed 001 §6.2's
/// simulation by 0.03 in `Z_L` (see `docs/calibration.md`), where this one reproduces the
/// seed's figures. It breaks down when the object-space origin lies in the camera's principal
/// plane; prefer [`estimate`] otherwise. Errors as [`estimate`], whose checks run first.
pub fn estimate_seed(points3: &[Vector3<f64>], pixels: &[Vector2<f64>]) -> Result<Dlt> {
    estimate(points3, pixels)?;
    let n = points3.len();
    let mut a = DMatrix::zeros(2 * n, 11);
    let mut b = nalgebra::DVector::zeros(2 * n);
    for (i, (xw, xi)) in points3.iter().zip(pixels).enumerate() {
        let h = xw.push(1.0);
        for j in 0..4 {
            a[(2 * i, j)] = h[j];
            a[(2 * i + 1, 4 + j)] = h[j];
        }
        for j in 0..3 {
            a[(2 * i, 8 + j)] = -xi.x * xw[j];
            a[(2 * i + 1, 8 + j)] = -xi.y * xw[j];
        }
        b[2 * i] = xi.x;
        b[2 * i + 1] = xi.y;
    }
    let l = a
        .svd(true, true)
        .solve(&b, 0.0)
        .map_err(|e| crate::Error::Numerical(format!("DLT (L12 = 1): {e}")))?;
    let mut row_major = l.as_slice().to_vec();
    row_major.push(1.0);
    Dlt::from_projection(&Matrix3x4::from_row_slice(&row_major), points3)
}

/// Scales `p` so that `‖P₃,₁..₃‖ = 1` and the points have positive `w`; errors if the points
/// straddle the principal plane.
pub(crate) fn orient(p: &Matrix3x4<f64>, points3: &[Vector3<f64>]) -> Result<Matrix3x4<f64>> {
    let scale = p.fixed_view::<1, 3>(2, 0).norm();
    if !(scale > 0.0 && scale.is_finite()) {
        return Err(crate::Error::Numerical(
            "DLT: the third row of P vanishes".into(),
        ));
    }
    let row3 = p.row(2);
    let positive = points3
        .iter()
        .filter(|x| row3.dot(&x.push(1.0).transpose()) > 0.0)
        .count();
    let total = points3.len();
    let behind = positive.min(total - positive);
    if behind > 0 {
        return Err(Degeneracy::Cheirality { behind, total }.into());
    }
    let sign = if positive == total { 1.0 } else { -1.0 };
    Ok(p * (sign / scale))
}

impl Dlt {
    /// Wraps a projection matrix (e.g. from another estimator), oriented on `points3` as
    /// described in the module doc.
    pub fn from_projection(p: &Matrix3x4<f64>, points3: &[Vector3<f64>]) -> Result<Self> {
        Ok(Dlt {
            p: orient(p, points3)?,
        })
    }

    /// The oriented projection matrix `P`.
    pub fn projection_matrix(&self) -> Matrix3x4<f64> {
        self.p
    }

    /// The seed's `[L1, …, L11]`, i.e. `P / P₃₄`. `P₃₄` is the depth of the object-space
    /// origin; errors when `|P₃₄| ≤ 1e-9 ‖C‖`, i.e. the origin lies (to within 1e-9 rad) in the
    /// camera's principal plane or at its centre, where the seed's gauge `L12 = 1` does not
    /// exist.
    pub fn l_coefficients(&self) -> Result<[f64; 11]> {
        let p34 = self.p[(2, 3)];
        let m: Matrix3<f64> = self.p.fixed_view::<3, 3>(0, 0).into_owned();
        let center_norm = m
            .try_inverse()
            .map_or(f64::INFINITY, |mi| (mi * self.p.column(3)).norm());
        let l = self.p / p34;
        let mut out = [0.0; 11];
        for (k, o) in out.iter_mut().enumerate() {
            *o = l[(k / 4, k % 4)];
        }
        let has_gauge = p34.abs() > 1e-9 * center_norm;
        if !has_gauge || !out.iter().all(|x| x.is_finite()) {
            return Err(crate::Error::Invalid(
                "the object-space origin lies in the camera's principal plane: L12 = 1 \
                 cannot be imposed"
                    .into(),
            ));
        }
        Ok(out)
    }

    /// The image of `x` under `P`, or `None` if `x` is not in front of the camera.
    pub fn project(&self, x: &Vector3<f64>) -> Option<Vector2<f64>> {
        let h = self.p * x.push(1.0);
        (h.z > 0.0).then(|| Vector2::new(h.x / h.z, h.y / h.z))
    }

    /// RMS of the 2-D distances between `pixels` and the projections of `points3`
    /// (in the units of the 2-D coordinates); `None` if a point is behind the camera or the
    /// lists are empty or of different lengths.
    pub fn rms(&self, points3: &[Vector3<f64>], pixels: &[Vector2<f64>]) -> Option<f64> {
        if points3.is_empty() || points3.len() != pixels.len() {
            return None;
        }
        let mut sum = 0.0;
        for (x, uv) in points3.iter().zip(pixels) {
            sum += (self.project(x)? - uv).norm_squared();
        }
        Some((sum / points3.len() as f64).sqrt())
    }

    /// `P ~ K [R | t]` with the 2-D coordinates read as bacal pixels (`v` down).
    /// Errors with [`Degeneracy::Mirrored`] if they are mirrored (e.g. image `y` up).
    pub fn decompose(&self) -> Result<DltDecomposition> {
        decompose_krt(&self.p)
    }
}

/// RQ decomposition of an oriented `P` (see the module doc).
pub(crate) fn decompose_krt(p: &Matrix3x4<f64>) -> Result<DltDecomposition> {
    let m: Matrix3<f64> = p.fixed_view::<3, 3>(0, 0).into_owned();
    let p4: Vector3<f64> = p.column(3).into_owned();
    let det = m.determinant();
    if !(det.is_finite() && det != 0.0) {
        return Err(crate::Error::Numerical(
            "DLT: the left 3 × 3 block of P is singular".into(),
        ));
    }
    if det < 0.0 {
        return Err(Degeneracy::Mirrored {
            expected: "pixels with v down (for image y up use decompose_photogrammetric)",
        }
        .into());
    }
    let j = Matrix3::new(0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0);
    let qr = (j * m).transpose().qr();
    let (q, r) = (qr.q(), qr.r());
    let mut k = j * r.transpose() * j;
    let mut rot = j * q.transpose();
    let signs = Matrix3::from_diagonal(&k.diagonal().map(|d| if d < 0.0 { -1.0 } else { 1.0 }));
    k *= signs;
    rot = signs * rot;
    let k33 = k[(2, 2)];
    k /= k33;
    let (fx, fy) = (k[(0, 0)], k[(1, 1)]);
    if !(fx > 0.0 && fx.is_finite()) {
        return Err(Degeneracy::BadFocalLength { value: fx }.into());
    }
    if !(fy > 0.0 && fy.is_finite()) {
        return Err(Degeneracy::BadFocalLength { value: fy }.into());
    }
    let translation = k
        .solve_upper_triangular(&(p4 / k33))
        .ok_or_else(|| crate::Error::Numerical("DLT: K is singular".into()))?;
    let center = -(rot.transpose() * translation);
    Ok(DltDecomposition {
        k,
        cam_from_world: Pose::new(quat_from_matrix(&rot)?, translation),
        center,
    })
}

#[cfg(test)]
mod tests;
