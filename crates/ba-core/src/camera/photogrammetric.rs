//! `photogrammetric`: the collinearity model of the calibration seed (Chigiotti 2004, §1.5,
//! eqs. 1.5.10–1.5.15), parameters `[x0, y0, f, K1, K2, K3, P1, P2]`. This module is the
//! contract `shared/FORMATS.md` points to.
//!
//! # Frames and coordinates
//! The image plane has `x` to the right and `y` **up**, origin at the image centre, in *plane
//! units* (mm, say); the photogrammetric image space looks down its `−z`. With `M` the ω-φ-κ
//! rotation and `X_L` the projection centre,
//! ```text
//! (U, V, W) = M (X − X_L)                       image space (seed eq. 1.5.12)
//! X_c = (U, −V, −W)                             bacal's camera frame (x right, y down, z forward),
//!                                               i.e. cam_from_world = (diag(1, −1, −1) M, −R X_L)
//! ```
//! # The model
//! ```text
//! ideal (eqs. 1.5.10–11):   x̄_i = −f U/W = f X_c/Z_c,      ȳ_i = −f V/W = −f Y_c/Z_c
//! measured, relative to the principal point:  x̄ = x' − x0,  ȳ = y' − y0,  r² = x̄² + ȳ²
//! collinearity with corrections (eqs. 1.5.13–14):  x̄ + Δx(x̄, ȳ) = x̄_i,  ȳ + Δy(x̄, ȳ) = ȳ_i
//! Δx = x̄ (K1 r² + K2 r⁴ + K3 r⁶) + P1 (r² + 2x̄²) + 2 P2 x̄ ȳ                 (eq. 1.5.15)
//! Δy = ȳ (K1 r² + K2 r⁴ + K3 r⁶) + 2 P1 x̄ ȳ + P2 (r² + 2ȳ²)
//! pixels:  u = (W − 1)/2 + x'/s,   v = (H − 1)/2 − y'/s
//! ```
//! `s` is the pixel size (plane units per pixel) and `W × H` the image size in pixels; they are
//! constants of the model ([`ImageGeometry`]), not parameters. With `s = 1` the plane unit is
//! the pixel. `x0, y0, f` are in plane units, `K1, K2, K3` in plane⁻², ⁻⁴, ⁻⁶ and `P1, P2` in
//! plane⁻¹. The pixel mapping follows [`crate::conventions`] (u right, v down, (0, 0) the centre
//! of the top-left pixel); the seed's own (eqs. 1.4.8–9) has typos and is not used.
//!
//! The correction `Δ` is evaluated at the *measured* coordinates, so it is the inverse of a
//! lens distortion: unprojection is closed form, projection solves `G(x̄) = x̄ + Δ(x̄) = x̄_i`
//! by Newton from `x̄_i` (failing, not guessing, when there is no root on the inner branch of `G`).
//!
//! # Pieces and Jacobians
//! Because `Δ` is polynomial in plane units, the principal distance `f` belongs to the
//! distortion piece [`InverseCorrection`] (`x_n ↦ x̄`, parameters `[f, K1, K2, K3, P1, P2]`);
//! the affine piece [`PlaneToPixel`] holds `[x0, y0]` and the pixel mapping. By the implicit
//! function theorem, with `J = I + dΔ_dx̄` at the solution:
//! ```text
//! dx̄_dxn = J⁻¹ diag(f, −f),   dx̄_df = J⁻¹ (x_n, −y_n),   dx̄_d[K1 K2 K3 P1 P2] = −J⁻¹ dΔ_d[…]
//! duv_dx̄ = diag(1/s, −1/s),   duv_dx0 = (1/s, 0),   duv_dy0 = (0, −1/s)
//! ```
//! `Δ` is the radial-tangential polynomial shared with `brown` for `(tx, ty) = (P1, P2)`; note
//! that OpenCV's `(p1, p2)` play the roles of `(P2, P1)`, with `y` flipped (see
//! [`super::convert`]).

use nalgebra::{Matrix2, Vector2};

use super::radial_tangential::Coefficients;
use super::{AffineMap, DistortionMap, ParamColumns, expect_len, finite, newton, positive};
use crate::{Error, Result};

/// The image size and pixel size of a photogrammetric camera (constants, not parameters).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImageGeometry {
    /// Image width (pixels).
    pub width: u32,
    /// Image height (pixels).
    pub height: u32,
    /// Plane units per pixel (`s`); 1 makes the plane unit the pixel.
    pub pixel_size: f64,
}

impl ImageGeometry {
    /// A `width × height` image with pixel size `pixel_size` (1 if `None`), validated.
    pub fn try_new(width: u32, height: u32, pixel_size: Option<f64>) -> Result<Self> {
        let geometry = ImageGeometry {
            width,
            height,
            pixel_size: pixel_size.unwrap_or(1.0),
        };
        geometry.validate()?;
        Ok(geometry)
    }

    /// Checks `width, height ≥ 1` and a finite `pixel_size > 0`.
    pub fn validate(&self) -> Result<()> {
        if self.width == 0 || self.height == 0 {
            return Err(Error::Invalid(format!(
                "image size {}×{} must be at least 1×1",
                self.width, self.height
            )));
        }
        positive("pixel_size", self.pixel_size).map(|_| ())
    }

    /// The pixel of the image centre, `((W − 1)/2, (H − 1)/2)`.
    pub fn centre_px(&self) -> Vector2<f64> {
        Vector2::new(
            (f64::from(self.width) - 1.0) / 2.0,
            (f64::from(self.height) - 1.0) / 2.0,
        )
    }
}

/// The photogrammetric correction solved for the measured point: `x_n ↦ x̄` with
/// `x̄ + Δ(x̄) = (f x_n, −f y_n)`; parameters `[f, K1, K2, K3, P1, P2]`, `f > 0`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InverseCorrection {
    /// Principal distance (plane units).
    pub f: f64,
    /// Radial coefficient of r² (plane⁻²).
    pub k1: f64,
    /// Radial coefficient of r⁴ (plane⁻⁴).
    pub k2: f64,
    /// Radial coefficient of r⁶ (plane⁻⁶).
    pub k3: f64,
    /// Decentring coefficient P1 (plane⁻¹).
    pub p1: f64,
    /// Decentring coefficient P2 (plane⁻¹).
    pub p2: f64,
}

impl InverseCorrection {
    #[inline]
    fn coefficients(&self) -> Coefficients {
        Coefficients {
            k1: self.k1,
            k2: self.k2,
            k3: self.k3,
            tx: self.p1,
            ty: self.p2,
        }
    }

    /// `G(x̄) = x̄ + Δ(x̄)`, the ideal coordinates of the measured point `x̄`.
    pub fn ideal(&self, xbar: &Vector2<f64>) -> Vector2<f64> {
        xbar + self.coefficients().delta(xbar)
    }

    /// Solves `G(x̄) = x̄_i` for the measured point.
    #[inline]
    fn solve(&self, xn: &Vector2<f64>) -> Option<Vector2<f64>> {
        let ideal = Vector2::new(self.f * xn.x, -self.f * xn.y);
        let c = self.coefficients();
        newton::solve(
            |x| {
                let (delta, ddelta_dx, _) = c.delta_with_jacobians(x);
                (x + delta, Matrix2::identity() + ddelta_dx)
            },
            &ideal,
            ideal,
        )
    }
}

impl DistortionMap for InverseCorrection {
    const N: usize = 6;
    const PARAM_NAMES: &'static [&'static str] = &["f", "K1", "K2", "K3", "P1", "P2"];

    fn write_params(&self, out: &mut [f64]) {
        out[..6].copy_from_slice(&[self.f, self.k1, self.k2, self.k3, self.p1, self.p2]);
    }

    fn from_params(params: &[f64]) -> Result<Self> {
        expect_len(params, Self::PARAM_NAMES)?;
        Ok(InverseCorrection {
            f: positive("f", params[0])?,
            k1: finite("K1", params[1])?,
            k2: finite("K2", params[2])?,
            k3: finite("K3", params[3])?,
            p1: finite("P1", params[4])?,
            p2: finite("P2", params[5])?,
        })
    }

    #[inline]
    fn distort(&self, xn: &Vector2<f64>) -> Option<Vector2<f64>> {
        self.solve(xn)
    }

    fn distort_with_jacobians(
        &self,
        xn: &Vector2<f64>,
        mut dxd_dparams: ParamColumns<'_>,
    ) -> Option<(Vector2<f64>, Matrix2<f64>)> {
        let xbar = self.solve(xn)?;
        let (_, ddelta_dx, ddelta_dc) = self.coefficients().delta_with_jacobians(&xbar);
        let j_inv = (Matrix2::identity() + ddelta_dx).try_inverse()?;
        dxd_dparams.set_column(0, &(j_inv * Vector2::new(xn.x, -xn.y)));
        for c in 0..5 {
            dxd_dparams.set_column(c + 1, &(-(j_inv * ddelta_dc.column(c))));
        }
        let dxbar_dxn = Matrix2::new(
            j_inv[(0, 0)] * self.f,
            -j_inv[(0, 1)] * self.f,
            j_inv[(1, 0)] * self.f,
            -j_inv[(1, 1)] * self.f,
        );
        Some((xbar, dxbar_dxn))
    }

    fn undistort(&self, xbar: &Vector2<f64>) -> Option<Vector2<f64>> {
        let (delta, ddelta_dx, _) = self.coefficients().delta_with_jacobians(xbar);
        // The same branch test as the projection's Newton solve.
        if !newton::on_inner_branch(&(Matrix2::identity() + ddelta_dx)) {
            return None;
        }
        let ideal = xbar + delta;
        Some(Vector2::new(ideal.x / self.f, -ideal.y / self.f))
    }
}

/// The principal point `(x0, y0)` (plane units) and the plane-to-pixel mapping
/// `u = (W − 1)/2 + (x0 + x̄)/s, v = (H − 1)/2 − (y0 + ȳ)/s`; parameters `[x0, y0]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlaneToPixel {
    /// Principal point, x (plane units, right of the image centre).
    pub x0: f64,
    /// Principal point, y (plane units, above the image centre).
    pub y0: f64,
    /// Image size and pixel size.
    pub geometry: ImageGeometry,
}

impl AffineMap for PlaneToPixel {
    const N: usize = 2;
    const PARAM_NAMES: &'static [&'static str] = &["x0", "y0"];
    type Constants = ImageGeometry;

    fn constants(&self) -> ImageGeometry {
        self.geometry
    }

    fn write_params(&self, out: &mut [f64]) {
        out[..2].copy_from_slice(&[self.x0, self.y0]);
    }

    fn from_constants_and_params(geometry: ImageGeometry, params: &[f64]) -> Result<Self> {
        expect_len(params, Self::PARAM_NAMES)?;
        geometry.validate()?;
        Ok(PlaneToPixel {
            x0: finite("x0", params[0])?,
            y0: finite("y0", params[1])?,
            geometry,
        })
    }

    #[inline]
    fn apply(&self, xbar: &Vector2<f64>) -> Vector2<f64> {
        let c = self.geometry.centre_px();
        let s = self.geometry.pixel_size;
        Vector2::new(c.x + (self.x0 + xbar.x) / s, c.y - (self.y0 + xbar.y) / s)
    }

    #[inline]
    fn apply_with_jacobians(
        &self,
        xbar: &Vector2<f64>,
        mut duv_dparams: ParamColumns<'_>,
    ) -> (Vector2<f64>, Matrix2<f64>) {
        let inv_s = 1.0 / self.geometry.pixel_size;
        duv_dparams[(0, 0)] = inv_s;
        duv_dparams[(1, 1)] = -inv_s;
        (self.apply(xbar), Matrix2::new(inv_s, 0.0, 0.0, -inv_s))
    }

    #[inline]
    fn invert(&self, uv: &Vector2<f64>) -> Vector2<f64> {
        let c = self.geometry.centre_px();
        let s = self.geometry.pixel_size;
        Vector2::new((uv.x - c.x) * s - self.x0, -(uv.y - c.y) * s - self.y0)
    }
}

/// The parameter block `[x0, y0, f, 0 …]` of a linear pinhole estimate `K` for a
/// `width × height` image with `pixel_size` plane units per pixel (the registry's start):
/// `f = s (fx + fy)/2,  x0 = s (cx − (W − 1)/2),  y0 = s ((H − 1)/2 − cy)`.
pub fn params_from_pinhole(
    k: &nalgebra::Matrix3<f64>,
    width: u32,
    height: u32,
    pixel_size: f64,
) -> Vec<f64> {
    let (fx, fy, cx, cy) = (k[(0, 0)], k[(1, 1)], k[(0, 2)], k[(1, 2)]);
    let (ox, oy) = (
        (f64::from(width) - 1.0) / 2.0,
        (f64::from(height) - 1.0) / 2.0,
    );
    vec![
        pixel_size * (cx - ox),
        pixel_size * (oy - cy),
        pixel_size * 0.5 * (fx + fy),
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
    ]
}

/// The pinhole part `[f/s, f/s, (W − 1)/2 + x0/s, (H − 1)/2 − y0/s]` (pixels) of the
/// parameters `[x0, y0, f, …]` (see [`super::convert`]).
pub fn pinhole_part(params: &[f64], constants: &super::registry::ModelConstants) -> [f64; 4] {
    let s = constants.pixel_size.unwrap_or(1.0);
    let c = ImageGeometry {
        width: constants.width,
        height: constants.height,
        pixel_size: s,
    }
    .centre_px();
    let (x0, y0, f) = (params[0], params[1], params[2]);
    [f / s, f / s, c.x + x0 / s, c.y - y0 / s]
}

#[cfg(test)]
pub(crate) mod tests {
    use super::super::check::{self, Region, Sampler, TestRng};
    use super::super::{CameraModel, Photogrammetric};
    use super::*;
    use crate::geometry::OmegaPhiKappa;
    use nalgebra::{SVector, Vector3};
    use rand::Rng;

    pub(crate) const WIDTH: u32 = 1280;
    pub(crate) const HEIGHT: u32 = 960;

    /// A camera from pixel-scaled quantities: focal length `f_px`, principal point offset
    /// `(x0_px, y0_px)` and dimensionless coefficients `k` (of `(r/f)²`…) and `p` (of `r/f`).
    pub(crate) fn scaled(
        s: f64,
        f_px: f64,
        x0_px: f64,
        y0_px: f64,
        k: [f64; 3],
        p: [f64; 2],
    ) -> Photogrammetric {
        let f = f_px * s;
        let geometry = ImageGeometry::try_new(WIDTH, HEIGHT, Some(s)).unwrap();
        Photogrammetric::from_constants_and_params(
            geometry,
            &[
                x0_px * s,
                y0_px * s,
                f,
                k[0] / f.powi(2),
                k[1] / f.powi(4),
                k[2] / f.powi(6),
                p[0] / f,
                p[1] / f,
            ],
        )
        .unwrap()
    }

    /// Random realistic cameras, in pixel units (s = 1) or in mm (s = 4.8 µm), invertible
    /// over the whole image.
    pub(crate) fn random_photogrammetric(rng: &mut TestRng) -> Photogrammetric {
        check::realistic(rng, draw, Region::image(WIDTH, HEIGHT))
    }

    fn draw(rng: &mut TestRng) -> Photogrammetric {
        let s = if rng.random_bool(0.5) { 1.0 } else { 0.0048 };
        scaled(
            s,
            rng.random_range(600.0..1500.0),
            rng.random_range(-40.0..40.0),
            rng.random_range(-40.0..40.0),
            [
                rng.random_range(-0.3..0.3),
                rng.random_range(-0.1..0.1),
                rng.random_range(-0.02..0.02),
            ],
            [rng.random_range(-2e-3..2e-3), rng.random_range(-2e-3..2e-3)],
        )
    }

    /// Natural scales of the parameters: plane units per pixel for `x0, y0, f`, and the
    /// coefficients' units (`f⁻²` …) for the rest.
    pub(crate) fn scales(cam: &Photogrammetric) -> SVector<f64, 8> {
        let s = cam.constants().pixel_size;
        let f = cam.distortion().f;
        SVector::<f64, 8>::from([
            s,
            s,
            s,
            f.powi(-2),
            f.powi(-4),
            f.powi(-6),
            1.0 / f,
            1.0 / f,
        ])
    }

    #[test]
    fn photogrammetric_passes_the_model_checks() {
        check::model(
            "photogrammetric",
            Sampler {
                camera: random_photogrammetric,
                region: Region::image(WIDTH, HEIGHT),
                param_scales: scales,
            },
        );
    }

    #[test]
    fn strong_distortion_jacobians() {
        // K1 > 0 is invertible everywhere; K1 < 0 folds at r̄ = 0.82 f (735 px), so only the
        // central part of the image is checked.
        for (k1, fraction) in [(0.5, 1.0), (-0.5, 0.6)] {
            for s in [1.0, 0.0048] {
                let cam = scaled(s, 900.0, 5.0, -3.0, [k1, 0.0, 0.0], [1e-3, -1e-3]);
                let mut rng = crate::testing::rng(7);
                for i in 0..200 {
                    let uv = Vector2::new(
                        639.5 + fraction * rng.random_range(-639.5..639.5),
                        479.5 + fraction * rng.random_range(-479.5..479.5),
                    );
                    let p = check::point_at(&cam, &uv, rng.random_range(0.3..20.0)).unwrap();
                    check::jacobians_at(
                        &cam,
                        &p,
                        &scales(&cam),
                        &format!("K1 ~ {k1}, s = {s} #{i}"),
                    );
                }
            }
        }
    }

    #[test]
    fn undistort_inverts_distort_over_the_whole_image() {
        let mut rng = crate::testing::rng(12);
        for i in 0..6 {
            let cam = random_photogrammetric(&mut rng);
            check::round_trip(
                &cam,
                Region::image(WIDTH, HEIGHT),
                &format!("photogrammetric #{i}"),
            );
        }
    }

    #[test]
    fn follows_the_seed_equations_through_omega_phi_kappa() {
        // Exterior orientation as the seed gives it: ω, φ, κ and the projection centre X_L;
        // the camera-frame point comes from geometry's cam_from_world = (D M, −D M X_L).
        let opk = OmegaPhiKappa::from_degrees(4.0, -7.5, 93.0);
        let centre = Vector3::new(120.0, -40.0, 1500.0);
        let s = 0.005;
        let cam = scaled(s, 1000.0, 12.0, -7.0, [-0.1, 0.02, 0.003], [5e-4, -3e-4]);
        let d = cam.distortion();
        let m = opk.matrix();
        let cam_from_world = opk.cam_from_world(&centre);
        for world in [
            Vector3::new(150.0, -20.0, 0.0),
            Vector3::new(-300.0, 250.0, 40.0),
            Vector3::new(500.0, 100.0, -60.0),
        ] {
            let uvw = m * (world - centre);
            let uv = cam
                .project(&cam_from_world.transform_point(&world))
                .unwrap();
            // Measured plane coordinates from the pixel, then eqs. 1.5.13–1.5.15 by hand.
            let (xp, yp) = ((uv.x - 639.5) * s, -(uv.y - 479.5) * s);
            let (xb, yb) = (xp - 12.0 * s, yp + 7.0 * s);
            let r2 = xb * xb + yb * yb;
            let radial = d.k1 * r2 + d.k2 * r2 * r2 + d.k3 * r2 * r2 * r2;
            let dx = xb * radial + (r2 + 2.0 * xb * xb) * d.p1 + 2.0 * xb * yb * d.p2;
            let dy = yb * radial + 2.0 * xb * yb * d.p1 + (r2 + 2.0 * yb * yb) * d.p2;
            assert!(
                (xb + dx - (-d.f * uvw.x / uvw.z)).abs() < 1e-12,
                "{world:?}"
            );
            assert!(
                (yb + dy - (-d.f * uvw.y / uvw.z)).abs() < 1e-12,
                "{world:?}"
            );
            assert!(
                xp.abs() < 3.2 && yp.abs() < 2.4,
                "{world:?} is in the image: {uv:?}"
            );
        }
    }

    #[test]
    fn principal_point_moves_the_image_as_documented() {
        // x0 > 0 moves the image right, y0 > 0 moves it up (smaller v).
        let a = scaled(0.01, 800.0, 0.0, 0.0, [0.0; 3], [0.0; 2]);
        let b = scaled(0.01, 800.0, 10.0, 20.0, [0.0; 3], [0.0; 2]);
        let p = Vector3::new(0.1, 0.2, 2.0);
        let d = b.project(&p).unwrap() - a.project(&p).unwrap();
        assert!((d - Vector2::new(10.0, -20.0)).norm() < 1e-9);
        assert!((a.project(&Vector3::z()).unwrap() - Vector2::new(639.5, 479.5)).norm() < 1e-12);
    }

    #[test]
    fn invalid_geometry_and_intrinsics_are_rejected() {
        assert!(ImageGeometry::try_new(0, 480, None).is_err());
        assert!(ImageGeometry::try_new(640, 480, Some(0.0)).is_err());
        assert!(ImageGeometry::try_new(640, 480, Some(f64::NAN)).is_err());
        let g = ImageGeometry::try_new(640, 480, None).unwrap();
        let ok = [0.0, 0.0, 800.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        assert!(Photogrammetric::from_constants_and_params(g, &ok).is_ok());
        let mut bad = ok;
        bad[2] = -800.0;
        assert!(matches!(
            Photogrammetric::from_constants_and_params(g, &bad),
            Err(Error::InvalidIntrinsic { name: "f", .. })
        ));
        let bad_geometry = ImageGeometry {
            width: 640,
            height: 480,
            pixel_size: -1.0,
        };
        assert!(Photogrammetric::from_constants_and_params(bad_geometry, &ok).is_err());
    }
}
