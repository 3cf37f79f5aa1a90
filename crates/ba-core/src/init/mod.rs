//! Initial guesses without user guesses: DLT, homographies, Zhang's closed form and PnP.
//!
//! Everything here is *linear* (closed-form SVD / Cholesky solutions). These functions produce
//! starting points for the solver and never refine them: refinement is the engine's job.
//!
//! | configuration of the control points            | method                                    |
//! |------------------------------------------------|-------------------------------------------|
//! | ≥ 6 non-coplanar points, unknown intrinsics    | [`dlt`] (11 parameters), then decomposed  |
//! | planar target, ≥ 4 points per view             | [`homography`] per view, then [`zhang`]   |
//! | intrinsics known, one view                     | [`pnp`] (planar: homography; else DLT)    |
//! | a whole calibration data set                   | [`calibration::initialise`]               |
//!
//! Whether points are planar or collinear is decided once, in [`planarity`], with the documented
//! thresholds [`planarity::COPLANARITY_TOL`] and [`planarity::COLLINEARITY_TOL`]. Every linear
//! system is solved on Hartley-normalised coordinates ([`normalize`]). Degenerate input
//! (too few points, NaN, coplanar points for the DLT, collinear points, rank-deficient systems,
//! points on both sides of the camera, mirrored image coordinates) is an
//! [`Error::Degenerate`](crate::Error::Degenerate) carrying a typed [`Degeneracy`] that names the
//! reason; per-view failures of [`calibration::initialise`] are [`calibration::ViewInitError`]s
//! naming the view, for the caller to turn into warnings.
//!
//! Frames and pixels follow [`crate::conventions`]: bacal camera frame `x` right, `y` down,
//! `z` forward, pixels `v` down. The photogrammetric convention (image `y` up, camera looking
//! down `−z`) is used only by [`dlt::Dlt::decompose_photogrammetric`].

pub mod calibration;
pub mod dlt;
pub mod homography;
pub(crate) mod linear;
pub mod normalize;
pub mod photogrammetric;
pub mod planarity;
pub mod pnp;
pub mod zhang;

#[cfg(test)]
mod test_support;

/// Why a configuration cannot be initialised. Carried by
/// [`Error::Degenerate`](crate::Error::Degenerate).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Degeneracy {
    /// Fewer points than the method's minimum.
    #[error("{method} needs at least {needed} points, got {got}")]
    TooFewPoints {
        /// The estimator, e.g. `"DLT"`.
        method: &'static str,
        /// Its minimum number of points.
        needed: usize,
        /// How many were given.
        got: usize,
    },
    /// Fewer views than the method's minimum.
    #[error("{method} needs at least {needed} usable views, got {got}")]
    TooFewViews {
        /// The estimator, e.g. `"Zhang"`.
        method: &'static str,
        /// Its minimum number of views.
        needed: usize,
        /// How many were usable.
        got: usize,
    },
    /// The point lists have different lengths.
    #[error("{first} points but {second} image points")]
    LengthMismatch {
        /// Number of object / plane points.
        first: usize,
        /// Number of image points.
        second: usize,
    },
    /// A coordinate is NaN or infinite.
    #[error("{what} {index} is not finite")]
    NonFinite {
        /// `"object point"`, `"plane point"` or `"image point"`.
        what: &'static str,
        /// Its index in the input.
        index: usize,
    },
    /// The control points are (nearly) coplanar: the DLT is undetermined; use a planar method.
    #[error(
        "the control points are coplanar (relative thickness {ratio:.2e} < {tol:.0e}); \
         use the planar route (homography / Zhang)"
    )]
    Coplanar {
        /// Smallest over largest singular value of the centred points.
        ratio: f64,
        /// The threshold in force, [`planarity::COPLANARITY_TOL`].
        tol: f64,
    },
    /// The points are (nearly) collinear.
    #[error("the {what} are collinear (relative width {ratio:.2e} < {tol:.0e})")]
    Collinear {
        /// `"control points"`, `"plane points"` or `"image points"`.
        what: &'static str,
        /// Second over largest singular value of the centred points.
        ratio: f64,
        /// The threshold in force, [`planarity::COLLINEARITY_TOL`].
        tol: f64,
    },
    /// The linear system has more than a one-dimensional null space (a critical configuration).
    #[error("the {method} system is rank deficient (singular-value ratio {ratio:.2e})")]
    RankDeficient {
        /// The estimator.
        method: &'static str,
        /// Second-smallest over largest singular value of the normalised system.
        ratio: f64,
    },
    /// The points do not all lie on the same side of the camera's principal plane.
    #[error("the points are not all in front of the camera ({behind} of {total} behind)")]
    Cheirality {
        /// Points on the minority side.
        behind: usize,
        /// All points.
        total: usize,
    },
    /// The image coordinates have the opposite handedness to the one the decomposition expects.
    #[error("the image coordinates are mirrored: expected {expected}")]
    Mirrored {
        /// The convention expected, e.g. `"pixels with v down"`.
        expected: &'static str,
    },
    /// The estimated image of the absolute conic `B = K⁻ᵀK⁻¹` is not positive definite.
    #[error("Zhang's B = K^-T K^-1 is not positive definite: the views do not determine K")]
    NotPositiveDefinite,
    /// A single view needs the principal point (e.g. the image centre) to be given.
    #[error("a single view determines only fx, fy: give the principal point (image centre)")]
    PrincipalPointRequired,
    /// The estimated focal length is not positive and finite.
    #[error("the estimated focal length {value} is not positive and finite")]
    BadFocalLength {
        /// The estimate.
        value: f64,
    },
    /// The camera model cannot unproject an image point (e.g. outside its distortion's domain),
    /// or unprojects it behind the camera (`bal` looks down `−z`).
    #[error("image point {index} cannot be unprojected to a ray in front of the camera")]
    Unprojectable {
        /// Its index in the input.
        index: usize,
    },
}

impl From<Degeneracy> for crate::Error {
    fn from(d: Degeneracy) -> Self {
        crate::Error::Degenerate(d)
    }
}
