//! Conversion between `photogrammetric` and `brown`.
//!
//! # The affine part: exact
//! Both models centre their distortion on the principal point, and with zero distortion they
//! are the same pinhole camera (see [`super::photogrammetric`] for the frames):
//! ```text
//! fx = fy = f / s,   cx = (W − 1)/2 + x0 / s,   cy = (H − 1)/2 − y0 / s
//! f = s (fx + fy)/2, x0 = s (cx − (W − 1)/2),   y0 = s ((H − 1)/2 − cy)
//! ```
//! (`fx ≠ fy` has no photogrammetric counterpart: the mean is used, and the reported error
//! shows the cost.) With zero distortion the conversion is exact (to rounding).
//!
//! # The distortion: a linear least-squares fit
//! The photogrammetric correction `Δ` is evaluated at the *measured* point (an inverse model,
//! `x̄ + Δ(x̄) = x̄_i`) while Brown's is evaluated at the *ideal* point (a forward model,
//! `x_d = x_n + Δ_B(x_n)`); neither family contains the other's inverse, so only a fit is
//! possible. Both corrections are linear in their coefficients, so with the affine part fixed,
//! the coefficients of the target come from one linear least-squares problem over a
//! [`FIT_GRID`] × [`FIT_GRID`] grid of pixels spanning the whole image (corners included). At
//! each pixel `uv`, the source gives the ray and the target's affine part gives its own
//! distorted (measured) coordinates:
//! ```text
//! to brown:            Δ_B(x_n) · [k1 k2 k3 p1 p2] = x_d − x_n     x_n: source ray, x_d = K⁻¹ uv
//! to photogrammetric:  Δ(x̄) · [K1 K2 K3 P1 P2]     = x̄_i − x̄       x̄ from uv, x̄_i = f (x_n, −y_n)
//! ```
//! The Brown residual is the reprojection error in pixels divided by `fx`; the photogrammetric
//! residual is, to first order, the pixel error times `s`. The columns are equilibrated
//! before an SVD solve. The returned errors are *measured*, not predicted: the converted
//! camera projects the source's ray through every pixel of an [`ERROR_GRID`] × [`ERROR_GRID`]
//! grid spanning the image, and `max_error_px` and `rms_error_px` are taken over those
//! reprojection errors.

use nalgebra::{DMatrix, DVector, SMatrix, Vector2};

use super::Camera;
use super::radial_tangential::Coefficients;
use super::registry::{OpenCvCamera, OpenCvFlavour};
use super::{
    Brown, CameraModel, DistortionMap, FocalCentre, ImageGeometry, InverseCorrection,
    Photogrammetric, PlaneToPixel, RadialTangential,
};
use crate::{Error, Result};

/// Pixels per side of the grid the distortion is fitted on.
pub const FIT_GRID: u32 = 41;
/// Pixels per side of the grid the reported errors are measured on.
pub const ERROR_GRID: u32 = 161;

/// A converted camera and how well it reproduces the source.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Conversion<C> {
    /// The camera in the target model.
    pub camera: C,
    /// Largest reprojection error over the error grid (pixels).
    pub max_error_px: f64,
    /// Root mean square reprojection error over the error grid (pixels).
    pub rms_error_px: f64,
}

/// The `brown` camera closest to `camera` (exact affine part, fitted distortion).
pub fn brown_from_photogrammetric(camera: &Photogrammetric) -> Result<Conversion<Brown>> {
    let geometry = camera.constants();
    let (s, c) = (geometry.pixel_size, geometry.centre_px());
    let (plane, corr) = (camera.affine(), camera.distortion());
    let affine = FocalCentre {
        fx: corr.f / s,
        fy: corr.f / s,
        cx: c.x + plane.x0 / s,
        cy: c.y - plane.y0 / s,
    };
    let columns = RadialTangential::default();
    let mut rows = Vec::new();
    for uv in grid(&geometry, FIT_GRID) {
        let xn = ray_through(camera, &uv)?;
        let xd = Vector2::new(
            (uv.x - affine.cx) / affine.fx,
            (uv.y - affine.cy) / affine.fy,
        );
        let mut dxd_dk = SMatrix::<f64, 2, 5>::zeros();
        columns.distort_with_jacobians(&xn, dxd_dk.columns_mut(0, 5));
        rows.push((dxd_dk, xd - xn));
    }
    let k = least_squares(&rows)?;
    let distortion = RadialTangential::from_params(k.as_slice())?;
    let brown = Brown::try_new(distortion, affine)?;
    measure(camera, brown, &geometry)
}

/// The `photogrammetric` camera of image `geometry` closest to `camera` (exact affine part
/// for `fx = fy`, fitted distortion).
pub fn photogrammetric_from_brown(
    camera: &Brown,
    geometry: ImageGeometry,
) -> Result<Conversion<Photogrammetric>> {
    geometry.validate()?;
    let (s, c) = (geometry.pixel_size, geometry.centre_px());
    let k = camera.affine();
    let plane = PlaneToPixel {
        x0: s * (k.cx - c.x),
        y0: s * (c.y - k.cy),
        geometry,
    };
    let f = s * (k.fx + k.fy) / 2.0;
    let columns = Coefficients {
        k1: 0.0,
        k2: 0.0,
        k3: 0.0,
        tx: 0.0,
        ty: 0.0,
    };
    let mut rows = Vec::new();
    for uv in grid(&geometry, FIT_GRID) {
        let xn = ray_through(camera, &uv)?;
        let xbar = super::AffineMap::invert(&plane, &uv);
        let ideal = Vector2::new(f * xn.x, -f * xn.y);
        let (_, _, ddelta_dc) = columns.delta_with_jacobians(&xbar);
        rows.push((ddelta_dc, ideal - xbar));
    }
    let c = least_squares(&rows)?;
    let correction = InverseCorrection::from_params(&[f, c[0], c[1], c[2], c[3], c[4]])?;
    let photo = Photogrammetric::try_new(correction, plane)?;
    measure(camera, photo, &geometry)
}

/// `ERROR_GRID`-style grid of `n × n` pixel centres spanning `[0, W−1] × [0, H−1]`.
fn grid(geometry: &ImageGeometry, n: u32) -> impl Iterator<Item = Vector2<f64>> {
    let (w, h) = (
        f64::from(geometry.width) - 1.0,
        f64::from(geometry.height) - 1.0,
    );
    let last = f64::from(n - 1);
    (0..n).flat_map(move |i| {
        (0..n).map(move |j| Vector2::new(w * f64::from(i) / last, h * f64::from(j) / last))
    })
}

/// The normalized ray `(x_n, y_n)` through pixel `uv`, or an error naming the pixel.
fn ray_through<const N: usize, C: CameraModel<N>>(
    camera: &C,
    uv: &Vector2<f64>,
) -> Result<Vector2<f64>> {
    let ray = camera.unproject(uv).ok_or_else(|| {
        Error::Numerical(format!(
            "the source camera cannot be unprojected at pixel ({}, {}): its distortion folds \
             inside the image",
            uv.x, uv.y
        ))
    })?;
    Ok(Vector2::new(ray.x / ray.z, ray.y / ray.z))
}

/// Minimizes `Σ ‖A_i c − b_i‖²` over `c ∈ R⁵` (columns equilibrated, SVD solve).
fn least_squares(rows: &[(SMatrix<f64, 2, 5>, Vector2<f64>)]) -> Result<DVector<f64>> {
    let mut a = DMatrix::<f64>::zeros(2 * rows.len(), 5);
    let mut b = DVector::<f64>::zeros(2 * rows.len());
    for (i, (ai, bi)) in rows.iter().enumerate() {
        a.view_mut((2 * i, 0), (2, 5)).copy_from(ai);
        b.rows_mut(2 * i, 2).copy_from(bi);
    }
    let norms = DVector::from_iterator(5, a.column_iter().map(|c| c.norm()));
    if norms.iter().any(|n| !(*n > 0.0 && n.is_finite())) {
        return Err(Error::rank_deficient(
            "distortion fit: a coefficient has no effect on the grid",
        ));
    }
    for (j, n) in norms.iter().enumerate() {
        a.column_mut(j).unscale_mut(*n);
    }
    let svd = a.svd(true, true);
    let smax = svd.singular_values.max();
    let determined = svd.singular_values.min() > 1e-12 * smax;
    if !determined {
        return Err(Error::rank_deficient(
            "distortion fit: coefficients not determined by the grid",
        ));
    }
    let c = svd
        .solve(&b, 0.0)
        .map_err(|e| Error::Numerical(format!("distortion fit: {e}")))?;
    Ok(c.component_div(&norms))
}

/// Reprojects the source's ray through every pixel of the error grid with `target`.
fn measure<const NS: usize, const NT: usize, S: CameraModel<NS>, T: CameraModel<NT>>(
    source: &S,
    target: T,
    geometry: &ImageGeometry,
) -> Result<Conversion<T>> {
    let (mut max, mut sum_sq, mut count) = (0.0_f64, 0.0, 0.0);
    for uv in grid(geometry, ERROR_GRID) {
        let ray = source.unproject(&uv).ok_or_else(|| {
            Error::Numerical(format!("the source camera cannot be unprojected at {uv:?}"))
        })?;
        let back = target.project(&ray).ok_or_else(|| {
            Error::Numerical(format!(
                "the converted camera cannot project the ray through pixel ({}, {})",
                uv.x, uv.y
            ))
        })?;
        let e = (back - uv).norm();
        max = max.max(e);
        sum_sq += e * e;
        count += 1.0;
    }
    Ok(Conversion {
        camera: target,
        max_error_px: max,
        rms_error_px: (sum_sq / count).sqrt(),
    })
}

/// A `photogrammetric` camera as OpenCV holds it: the closest `brown` camera
/// ([`brown_from_photogrammetric`]), with the conversion error in the note.
pub fn opencv_from_photogrammetric(camera: &Camera) -> Result<OpenCvCamera> {
    let Camera::Photogrammetric(m) = camera else {
        return Err(Error::Invalid(format!(
            "a {} camera is not photogrammetric",
            camera.model_name()
        )));
    };
    let conv = brown_from_photogrammetric(m)?;
    let p = Camera::Brown(conv.camera).params();
    Ok(OpenCvCamera {
        k: super::registry::k_from_params(&p),
        d: vec![p[4], p[5], p[7], p[8], p[6]],
        flavour: OpenCvFlavour::Standard,
        note: Some(format!(
            "photogrammetric converted to OpenCV's model: reprojection difference RMS \
             {:.3e} px, max {:.3e} px",
            conv.rms_error_px, conv.max_error_px
        )),
    })
}

#[cfg(test)]
mod tests {
    use super::super::photogrammetric::tests::{HEIGHT, WIDTH, scaled};
    use super::*;
    use nalgebra::Vector3;

    /// Reprojection errors of `target` against `source` over a dense grid offset from the
    /// fit and error grids (every 4th pixel plus the image's first and last rows and
    /// columns).
    fn dense_errors<const NS: usize, const NT: usize>(
        source: &impl CameraModel<NS>,
        target: &impl CameraModel<NT>,
    ) -> (f64, f64) {
        let (mut max, mut sum_sq, mut count) = (0.0_f64, 0.0, 0.0);
        let us = (1..WIDTH).step_by(4).chain([0, WIDTH - 1]);
        for u in us {
            let vs = (1..HEIGHT).step_by(4).chain([0, HEIGHT - 1]);
            for v in vs {
                let uv = Vector2::new(f64::from(u), f64::from(v));
                let ray = source.unproject(&uv).unwrap();
                let e = (target.project(&ray).unwrap() - uv).norm();
                max = max.max(e);
                sum_sq += e * e;
                count += 1.0;
            }
        }
        (max, (sum_sq / count).sqrt())
    }

    #[test]
    fn zero_distortion_converts_exactly_both_ways() {
        for s in [1.0, 0.005] {
            let photo = scaled(s, 950.0, 17.0, -11.0, [0.0; 3], [0.0; 2]);
            let conv = brown_from_photogrammetric(&photo).unwrap();
            assert!(conv.max_error_px < 1e-6, "{conv:?}");
            let (max, _) = dense_errors(&photo, &conv.camera);
            assert!(max < 1e-6, "{max}");
            let p = conv.camera.params();
            assert!((p[0] - 950.0).abs() < 1e-9 && (p[1] - 950.0).abs() < 1e-9);
            assert!(
                (p[2] - 656.5).abs() < 1e-9 && (p[3] - 490.5).abs() < 1e-9,
                "{p:?}"
            );
            assert!(p.rows(4, 5).amax() < 1e-12, "{p:?}");

            let back = photogrammetric_from_brown(&conv.camera, photo.constants()).unwrap();
            assert!(back.max_error_px < 1e-6, "{back:?}");
            let (max, _) = dense_errors(&photo, &back.camera);
            assert!(max < 1e-6, "{max}");
            let q = back.camera.params() - photo.params();
            assert!(q.rows(0, 3).amax() < 1e-9 * s.max(1.0) * 1e3, "{q:?}");
        }
    }

    #[test]
    fn a_point_projects_alike_through_both_models() {
        let photo = scaled(0.0048, 1100.0, -23.0, 8.0, [0.0; 3], [0.0; 2]);
        let brown = brown_from_photogrammetric(&photo).unwrap().camera;
        for p in [
            Vector3::new(0.3, -0.2, 1.0),
            Vector3::new(-0.5, 0.35, 4.0),
            Vector3::z(),
        ] {
            let d = brown.project(&p).unwrap() - photo.project(&p).unwrap();
            assert!(d.norm() < 1e-9, "{p:?}: {d:?}");
        }
    }

    /// The reported errors match the dense check grid's to 1 %: the error is smooth and
    /// largest at the image border, which both grids sample.
    fn assert_honest(reported: (f64, f64), dense: (f64, f64), context: &str) {
        assert!(
            dense.0 <= reported.0 * 1.01 && dense.0 >= reported.0 * 0.99,
            "{context}: reported max {} px, dense grid max {} px",
            reported.0,
            dense.0
        );
        assert!(
            (dense.1 - reported.1).abs() <= 0.01 * dense.1,
            "{context}: reported rms {} px, dense grid rms {} px",
            reported.1,
            dense.1
        );
    }

    #[test]
    fn fitted_conversions_report_their_errors_honestly() {
        for (k, p) in [
            ([-0.12, 0.02, 0.0], [3e-4, -2e-4]),
            ([0.08, -0.01, 0.002], [-1e-3, 5e-4]),
            ([-0.3, 0.08, -0.01], [0.0, 0.0]),
        ] {
            let photo = scaled(0.005, 900.0, 6.0, -4.0, k, p);
            let conv = brown_from_photogrammetric(&photo).unwrap();
            let dense = dense_errors(&photo, &conv.camera);
            let context = format!("to brown, k = {k:?}");
            assert_honest((conv.max_error_px, conv.rms_error_px), dense, &context);
            assert!(conv.max_error_px > 1e-6, "{context}: a fit cannot be exact");

            let back = photogrammetric_from_brown(&conv.camera, photo.constants()).unwrap();
            let dense = dense_errors(&conv.camera, &back.camera);
            let context = format!("to photogrammetric, k = {k:?}");
            assert_honest((back.max_error_px, back.rms_error_px), dense, &context);
        }
    }

    #[test]
    fn unequal_focal_lengths_show_in_the_error() {
        let brown =
            Brown::from_params(&[900.0, 909.0, 640.0, 480.0, 0.0, 0.0, 0.0, 0.0, 0.0]).unwrap();
        let geometry = ImageGeometry::try_new(WIDTH, HEIGHT, None).unwrap();
        let conv = photogrammetric_from_brown(&brown, geometry).unwrap();
        // fy/f − 1 = 0.5 %, times the half-height of 480 px: a few pixels at the border.
        assert!(conv.max_error_px > 1.0, "{conv:?}");
        let dense = dense_errors(&brown, &conv.camera);
        assert_honest((conv.max_error_px, conv.rms_error_px), dense, "fx ≠ fy");
    }

    #[test]
    fn a_folding_source_is_an_error() {
        let brown =
            Brown::from_params(&[500.0, 500.0, 640.0, 480.0, -0.5, 0.0, 0.0, 0.0, 0.0]).unwrap();
        let geometry = ImageGeometry::try_new(WIDTH, HEIGHT, None).unwrap();
        assert!(matches!(
            photogrammetric_from_brown(&brown, geometry),
            Err(Error::Numerical(_))
        ));
    }
}
