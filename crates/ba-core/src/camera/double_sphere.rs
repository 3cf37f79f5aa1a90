//! `double-sphere`: the double sphere camera of Usenko, Demmel and Cremers (2018),
//! `[fx, fy, cx, cy, xi, alpha]`, for lenses up to and beyond 180°.
//!
//! ```text
//! d1 = ‖p‖,   d2 = √(X² + Y² + (ξ d1 + Z)²)
//! u = fx X / (α d2 + (1 − α)(ξ d1 + Z)) + cx,   v = fy Y / (…) + cy
//! ```
//! The paper's map is homogeneous of degree 0 in `p` and symmetric about the axis, so it is a
//! radial map of the angle `θ` off the axis alone. With `s = sin θ`, `c = cos θ` (a unit
//! point: `d1 = 1`) it is the [`DoubleSphereLens`] on the [`Equidistant`] projection:
//! ```text
//! r(θ) = s / D,   D = α d2 + (1 − α)(ξ + c),   d2 = √(s² + (ξ + c)²)
//! r'(θ) = N / D²,  N = α (c (1 + ξ²) + ξ (1 + c²)) / d2 + (1 − α)(1 + ξ c)
//! dr/dξ = −s/D² · (α (ξ + c)/d2 + 1 − α),   dr/dα = −s/D² · (d2 − ξ − c)
//! ```
//! **Validity.** A direction is imaged when `D > 0` and `N > 0`: the image radius is still
//! growing with the angle, so the map is invertible up to there (the angles where it holds form
//! one interval `[0, θ_max)`, [`DoubleSphereLens::max_angle`]). This is the exact condition; the
//! paper's `Z > −w2 d1` is not: it admits angles past the fold for some lenses (ξ = −0.71,
//! α = 0.77: up to 66.2° where the radius peaks at 64.0°) and stops short of it for others
//! (ξ = −0.2, α = 0.6: 122.1° against 123.2°).
//! A point outside is reported (`None`), never projected to a NaN.
//!
//! **Unprojection** is the paper's closed form (its eq. 43–47), from `m = x_d`:
//! ```text
//! r² = m_x² + m_y²,   (no ray when α > ½ and r² > 1/(2α − 1))
//! m_z = (1 − α² r²) / (α √(1 − (2α − 1) r²) + 1 − α)
//! ray = (m_z ξ + √(m_z² + (1 − ξ²) r²)) / (m_z² + r²) · (m_x, m_y, m_z) − (0, 0, ξ)
//! ```
//! followed by the validity test of the ray's angle, so a pixel beyond the lens's image circle
//! is reported (`None`). Parameters: `ξ > −1`, `0 ≤ α ≤ 1` (the paper's ranges).

use nalgebra::{Matrix2, Vector2};

use super::angular::{RadialAt, radial, sinc};
use super::registry::{
    CalibrationEntry, Camera, ModelEntry, first_four, focal_centre_then_zeros, pixel_centre,
};
use super::{
    CameraModel, Composed, DistortionMap, Equidistant, FocalCentre, ParamColumns, ProjectionMap,
    expect_len, finite,
};
use crate::{Error, Result};

/// The double sphere camera `[fx, fy, cx, cy, xi, alpha]` (see [`super::double_sphere`]).
pub type DoubleSphere = Composed<Equidistant, DoubleSphereLens, FocalCentre, 6>;

/// The registry entry of `double-sphere`.
pub const ENTRY: ModelEntry = ModelEntry {
    name: "double-sphere",
    summary: "fx fy cx cy xi alpha: double sphere camera (Usenko et al. 2018), lenses up to and \
              beyond 180°",
    param_names: &<DoubleSphere as CameraModel<6>>::PARAM_NAMES,
    build: |p, _| Ok(Camera::DoubleSphere(DoubleSphere::from_params(p)?)),
    wide_angle: true,
    calibration: Some(CalibrationEntry {
        // ξ and α are always estimated: no optional terms.
        terms: &[],
        rank_fallback: &[],
        principal_point: [2, 3],
        image_centre: pixel_centre,
        focal_pair: Some([0, 1]),
        // ξ = −0.2, α = 0.6 (a typical fitted lens; near the axis r ≈ θ/(1 + ξ), 25 % more
        // than K's pinhole, within the reach of the solve). Not ξ = 0: there d2 = 1 and
        // D = α + (1 − α) cos θ, so fx, ξ and α all move the radius within the span of
        // {1, cos θ}: a rank-deficient start.
        from_pinhole: |k, _, _, _| {
            let mut p = focal_centre_then_zeros(k, 0);
            p.extend([-0.2, 0.6]);
            p
        },
    }),
    pinhole_part: Some(first_four),
    opencv: None,
};

/// The radial map of the double sphere camera, parameters `[xi, alpha]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DoubleSphereLens {
    /// Distance between the centres of the two spheres (`ξ > −1`).
    pub xi: f64,
    /// Weight of the second sphere against the pinhole (`0 ≤ α ≤ 1`).
    pub alpha: f64,
}

/// The intermediates of `r(θ)` at one angle.
struct At {
    c: f64,
    d2: f64,
    den: f64,
    slope_num: f64,
}

impl DoubleSphereLens {
    #[inline]
    fn at(&self, theta: f64) -> At {
        let (s, c) = theta.sin_cos();
        let (xi, alpha) = (self.xi, self.alpha);
        let xc = xi + c;
        let d2 = s.hypot(xc);
        let den = alpha * d2 + (1.0 - alpha) * xc;
        let slope_num = alpha * (c * (1.0 + xi * xi) + xi * (1.0 + c * c)) / d2
            + (1.0 - alpha) * (1.0 + xi * c);
        At {
            c,
            d2,
            den,
            slope_num,
        }
    }

    /// Whether the lens images the direction `θ` radians off the axis (see the module docs).
    pub fn images_angle(&self, theta: f64) -> bool {
        let at = self.at(theta);
        (0.0..std::f64::consts::PI).contains(&theta) && at.den > 0.0 && at.slope_num > 0.0
    }

    /// The largest angle off the axis that the lens images (radians, to 1e-12), `θ_max`: the
    /// half field of view of the model, whatever the image size.
    pub fn max_angle(&self) -> f64 {
        max_angle(|theta| self.images_angle(theta))
    }
}

/// The end of the interval `[0, θ_max)` on which `images` holds, by bisection (to 1e-12 rad).
pub(crate) fn max_angle(images: impl Fn(f64) -> bool) -> f64 {
    let pi = std::f64::consts::PI;
    let (mut lo, mut hi) = (0.0, pi);
    if images(pi * (1.0 - 1e-12)) {
        return pi;
    }
    while hi - lo > 1e-12 {
        let mid = 0.5 * (lo + hi);
        if images(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

impl DistortionMap for DoubleSphereLens {
    const N: usize = 2;
    const PARAM_NAMES: &'static [&'static str] = &["xi", "alpha"];

    fn write_params(&self, out: &mut [f64]) {
        out[..2].copy_from_slice(&[self.xi, self.alpha]);
    }

    fn from_params(params: &[f64]) -> Result<Self> {
        expect_len(params, Self::PARAM_NAMES)?;
        let xi = finite("xi", params[0])?;
        if xi <= -1.0 {
            return Err(Error::InvalidIntrinsic {
                name: "xi",
                value: xi,
                reason: "must be > -1",
            });
        }
        let alpha = finite("alpha", params[1])?;
        if !(0.0..=1.0).contains(&alpha) {
            return Err(Error::InvalidIntrinsic {
                name: "alpha",
                value: alpha,
                reason: "must be in [0, 1]",
            });
        }
        Ok(DoubleSphereLens { xi, alpha })
    }

    #[inline]
    fn distort(&self, xe: &Vector2<f64>) -> Option<Vector2<f64>> {
        let theta = xe.norm();
        if !self.images_angle(theta) {
            return None;
        }
        Some(xe * (sinc(theta) / self.at(theta).den))
    }

    #[inline]
    fn distort_with_jacobians(
        &self,
        xe: &Vector2<f64>,
        dxd_dparams: ParamColumns<'_>,
    ) -> Option<(Vector2<f64>, Matrix2<f64>)> {
        let theta = xe.norm();
        if !self.images_angle(theta) {
            return None;
        }
        let At {
            c,
            d2,
            den,
            slope_num,
        } = self.at(theta);
        let sc = sinc(theta);
        let xc = self.xi + c;
        let minus_sc_d2 = -sc / (den * den);
        let at = RadialAt {
            q: sc / den,
            slope: slope_num / (den * den),
            dr_dparams_over_theta: [
                minus_sc_d2 * (self.alpha * xc / d2 + 1.0 - self.alpha),
                minus_sc_d2 * (d2 - xc),
            ],
        };
        Some(radial(xe, &at, dxd_dparams))
    }

    fn undistort(&self, xd: &Vector2<f64>) -> Option<Vector2<f64>> {
        let (xi, alpha) = (self.xi, self.alpha);
        let r2 = xd.norm_squared();
        let under = 1.0 - (2.0 * alpha - 1.0) * r2;
        if under < 0.0 {
            return None;
        }
        let mz_den = alpha * under.sqrt() + 1.0 - alpha;
        if mz_den <= 0.0 {
            return None;
        }
        let mz = (1.0 - alpha * alpha * r2) / mz_den;
        let disc = mz * mz + (1.0 - xi * xi) * r2;
        if disc < 0.0 {
            return None;
        }
        let factor = (mz * xi + disc.sqrt()) / (mz * mz + r2);
        let ray = nalgebra::Vector3::new(factor * xd.x, factor * xd.y, factor * mz - xi);
        let xe = Equidistant.project(&ray)?;
        self.images_angle(xe.norm()).then_some(xe)
    }
}

#[cfg(test)]
mod tests {
    use super::super::CameraModel;
    use super::super::check::{self, Region, Sampler, TestRng};
    use super::super::wide_check;
    use super::*;
    use nalgebra::Vector3;
    use rand::Rng;

    fn draw(rng: &mut TestRng) -> DoubleSphere {
        let fx = rng.random_range(1300.0..1700.0);
        DoubleSphere::from_params(&[
            fx,
            fx * rng.random_range(0.95..1.05),
            640.0 + rng.random_range(-40.0..40.0),
            480.0 + rng.random_range(-40.0..40.0),
            rng.random_range(-0.3..0.1),
            rng.random_range(0.5..0.7),
        ])
        .unwrap()
    }

    /// Random double sphere cameras whose 1280×960 image the shared driver can check (see
    /// [`wide_check::mirror_safe`]).
    fn random_double_sphere(rng: &mut TestRng) -> DoubleSphere {
        wide_check::mirror_safe(rng, draw, Region::image(1280, 960))
    }

    /// A random lens of the wide ranges of the tests (fields of view from 100° to 360°).
    fn wide(rng: &mut TestRng) -> DoubleSphere {
        DoubleSphere::from_params(&[
            rng.random_range(200.0..400.0),
            rng.random_range(200.0..400.0),
            rng.random_range(300.0..340.0),
            rng.random_range(220.0..260.0),
            rng.random_range(-0.6..1.2),
            rng.random_range(0.0..1.0),
        ])
        .unwrap()
    }

    #[test]
    fn double_sphere_passes_the_model_checks() {
        check::model(
            "double-sphere",
            Sampler {
                camera: random_double_sphere,
                region: Region::image(1280, 960),
                param_scales: check::unit_scales,
            },
        );
    }

    #[test]
    fn wide_lenses_jacobians_near_the_axis_and_the_limit() {
        wide_check::jacobians_over_the_field("double-sphere", wide, |c: &DoubleSphere| {
            c.distortion().max_angle()
        });
    }

    #[test]
    fn closed_form_unprojection_inverts_projection_up_to_the_limit() {
        wide_check::round_trip_over_the_field("double-sphere", wide, |c: &DoubleSphere| {
            c.distortion().max_angle()
        });
    }

    #[test]
    fn matches_the_papers_formula() {
        let mut rng = crate::testing::rng(4);
        for _ in 0..500 {
            let cam = wide(&mut rng);
            let p = [
                cam.params()[0],
                cam.params()[1],
                cam.params()[2],
                cam.params()[3],
            ];
            let (xi, alpha) = (cam.distortion().xi, cam.distortion().alpha);
            let theta = rng.random_range(0.0..cam.distortion().max_angle());
            let phi = rng.random_range(0.0..std::f64::consts::TAU);
            let dist = rng.random_range(0.5..5.0);
            let q = Vector3::new(
                theta.sin() * phi.cos(),
                theta.sin() * phi.sin(),
                theta.cos(),
            ) * dist;
            let d1 = q.norm();
            let zx = xi * d1 + q.z;
            let d2 = (q.x * q.x + q.y * q.y + zx * zx).sqrt();
            let den = alpha * d2 + (1.0 - alpha) * zx;
            let expected = Vector2::new(p[0] * q.x / den + p[2], p[1] * q.y / den + p[3]);
            let uv = cam.project(&q).unwrap();
            assert!(
                (uv - expected).norm() < 1e-9 * expected.norm().max(1.0),
                "{uv} {expected}"
            );
        }
    }

    #[test]
    fn points_beyond_the_limit_and_pixels_beyond_the_image_circle_are_reported() {
        let cam = DoubleSphere::from_params(&[300.0, 300.0, 320.0, 240.0, -0.2, 0.6]).unwrap();
        let limit = cam.distortion().max_angle();
        // ξ = −0.2, α = 0.6: the radius r(θ) = sin θ / D peaks (the fold) at 123.24° off the
        // axis (the argmax of r over a 1e5-point grid, computed apart in numpy).
        assert!(
            (limit.to_degrees() - 123.237).abs() < 0.01,
            "{}",
            limit.to_degrees()
        );
        let at = |theta: f64| Vector3::new(theta.sin(), 0.0, theta.cos());
        assert!(cam.project(&at(limit - 1e-6)).is_some());
        assert!(cam.project(&at(limit + 1e-6)).is_none());
        assert!(cam.project_with_jacobians(&at(limit + 1e-6)).is_none());
        assert!(cam.project(&Vector3::new(0.0, 0.0, -1.0)).is_none());
        let edge = cam.project(&at(limit - 1e-9)).unwrap();
        let beyond = Vector2::new(320.0 + (edge.x - 320.0) * 1.01, 240.0);
        assert!(cam.unproject(&beyond).is_none());
        assert!(cam.unproject(&Vector2::new(320.0 + 1e4, 240.0)).is_none());
        // The paper's ranges are enforced.
        assert!(DoubleSphere::from_params(&[300.0, 300.0, 320.0, 240.0, -1.0, 0.6]).is_err());
        assert!(DoubleSphere::from_params(&[300.0, 300.0, 320.0, 240.0, 0.0, 1.1]).is_err());
    }

    #[test]
    fn the_valid_angles_form_one_interval() {
        let mut rng = crate::testing::rng(8);
        for _ in 0..200 {
            let lens = *wide(&mut rng).distortion();
            let limit = lens.max_angle();
            for i in 0..400 {
                let theta = f64::from(i) / 400.0 * std::f64::consts::PI;
                assert_eq!(
                    lens.images_angle(theta),
                    theta < limit,
                    "{lens:?} θ = {theta}"
                );
            }
        }
    }

    #[test]
    fn noise_free_calibration_recovers_every_parameter() {
        // A Kalibr/basalt-like 190° fisheye, boards up to 85° off the axis.
        let truth = DoubleSphere::from_params(&[350.0, 351.5, 515.0, 508.0, -0.21, 0.59]).unwrap();
        wide_check::noise_free_recovery(&truth, "double-sphere", (1024, 1024), 85.0);
    }
}
