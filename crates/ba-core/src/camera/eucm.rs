//! `eucm`: the extended unified camera model of Khomutenko, Garcia and Martinet (2016),
//! `[fx, fy, cx, cy, alpha, beta]`, for lenses up to and beyond 180°.
//!
//! ```text
//! d = √(β (X² + Y²) + Z²)
//! u = fx X / (α d + (1 − α) Z) + cx,   v = fy Y / (…) + cy
//! ```
//! As the double sphere model ([`super::double_sphere`]) it is a radial map of the angle `θ`
//! off the axis alone: with `s = sin θ`, `c = cos θ` it is the [`EucmLens`] on the
//! [`Equidistant`] projection:
//! ```text
//! r(θ) = s / D,   D = α d + (1 − α) c,   d = √(β s² + c²)
//! r'(θ) = N / D²,  N = α c / d + 1 − α
//! dr/dα = −s/D² · (d − c),   dr/dβ = −s/D² · α s² / (2d)
//! ```
//! **Validity.** A direction is imaged when `D > 0` and `N > 0` (the radius still grows with
//! the angle; one interval `[0, θ_max)`, [`EucmLens::max_angle`]). Both reduce to
//! `Z > −w d` with `w = α/(1 − α)` for `α ≤ ½` (where `D` reaches 0 first) and
//! `w = (1 − α)/α` for `α > ½` (where the map folds first), the unified model's condition with
//! the ellipsoid's `d`. A point outside is reported (`None`), never projected to a NaN.
//!
//! **Unprojection** is the paper's closed form, from `m = x_d`:
//! ```text
//! r² = m_x² + m_y²,   (no ray when α > ½ and r² > 1/(β (2α − 1)))
//! m_z = (1 − β α² r²) / (α √(1 − (2α − 1) β r²) + 1 − α),   ray = (m_x, m_y, m_z)
//! ```
//! followed by the validity test of the ray's angle. Parameters: `0 ≤ α ≤ 1`, `β > 0`.

use nalgebra::{Matrix2, Vector2, Vector3};

use super::angular::{RadialAt, radial, sinc};
use super::double_sphere::max_angle;
use super::registry::{
    CalibrationEntry, Camera, ModelEntry, first_four, focal_centre_then_zeros, pixel_centre,
};
use super::{
    CameraModel, Composed, DistortionMap, Equidistant, FocalCentre, ParamColumns, ProjectionMap,
    expect_len, finite, positive,
};
use crate::{Error, Result};

/// The extended unified camera `[fx, fy, cx, cy, alpha, beta]` (see [`super::eucm`]).
pub type Eucm = Composed<Equidistant, EucmLens, FocalCentre, 6>;

/// The registry entry of `eucm`.
pub const ENTRY: ModelEntry = ModelEntry {
    name: "eucm",
    summary: "fx fy cx cy alpha beta: extended unified camera model (Khomutenko et al. 2016), \
              lenses up to and beyond 180°",
    param_names: &<Eucm as CameraModel<6>>::PARAM_NAMES,
    build: |p, _| Ok(Camera::Eucm(Eucm::from_params(p)?)),
    wide_angle: true,
    calibration: Some(CalibrationEntry {
        // α and β are always estimated: no optional terms.
        terms: &[],
        rank_fallback: &[],
        principal_point: [2, 3],
        image_centre: pixel_centre,
        focal_pair: Some([0, 1]),
        // α = ½, β = 1: the stereographic lens r = 2 tan(θ/2) (the pinhole near the axis).
        from_pinhole: |k, _, _, _| {
            let mut p = focal_centre_then_zeros(k, 0);
            p.extend([0.5, 1.0]);
            p
        },
    }),
    pinhole_part: Some(first_four),
    opencv: None,
};

/// The radial map of the extended unified camera, parameters `[alpha, beta]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EucmLens {
    /// Weight of the ellipsoid against the pinhole (`0 ≤ α ≤ 1`).
    pub alpha: f64,
    /// Shape of the ellipsoid (`β > 0`; `β = 1` is the unified model's sphere).
    pub beta: f64,
}

/// The intermediates of `r(θ)` at one angle.
struct At {
    c: f64,
    d: f64,
    den: f64,
    slope_num: f64,
}

impl EucmLens {
    #[inline]
    fn at(&self, theta: f64) -> At {
        let (s, c) = theta.sin_cos();
        let d = (self.beta * s * s + c * c).sqrt();
        At {
            c,
            d,
            den: self.alpha * d + (1.0 - self.alpha) * c,
            slope_num: self.alpha * c / d + 1.0 - self.alpha,
        }
    }

    /// Whether the lens images the direction `θ` radians off the axis (see the module docs).
    pub fn images_angle(&self, theta: f64) -> bool {
        let at = self.at(theta);
        (0.0..std::f64::consts::PI).contains(&theta) && at.den > 0.0 && at.slope_num > 0.0
    }

    /// The largest angle off the axis that the lens images (radians, to 1e-12), `θ_max`.
    pub fn max_angle(&self) -> f64 {
        max_angle(|theta| self.images_angle(theta))
    }
}

impl DistortionMap for EucmLens {
    const N: usize = 2;
    const PARAM_NAMES: &'static [&'static str] = &["alpha", "beta"];

    fn write_params(&self, out: &mut [f64]) {
        out[..2].copy_from_slice(&[self.alpha, self.beta]);
    }

    fn from_params(params: &[f64]) -> Result<Self> {
        expect_len(params, Self::PARAM_NAMES)?;
        let alpha = finite("alpha", params[0])?;
        if !(0.0..=1.0).contains(&alpha) {
            return Err(Error::InvalidIntrinsic {
                name: "alpha",
                value: alpha,
                reason: "must be in [0, 1]",
            });
        }
        Ok(EucmLens {
            alpha,
            beta: positive("beta", params[1])?,
        })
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
            d,
            den,
            slope_num,
        } = self.at(theta);
        let sc = sinc(theta);
        let s = theta.sin();
        let minus_sc_d2 = -sc / (den * den);
        let at = RadialAt {
            q: sc / den,
            slope: slope_num / (den * den),
            dr_dparams_over_theta: [
                minus_sc_d2 * (d - c),
                minus_sc_d2 * self.alpha * s * s / (2.0 * d),
            ],
        };
        Some(radial(xe, &at, dxd_dparams))
    }

    fn undistort(&self, xd: &Vector2<f64>) -> Option<Vector2<f64>> {
        let (alpha, beta) = (self.alpha, self.beta);
        let r2 = xd.norm_squared();
        let under = 1.0 - (2.0 * alpha - 1.0) * beta * r2;
        if under < 0.0 {
            return None;
        }
        let mz_den = alpha * under.sqrt() + 1.0 - alpha;
        if mz_den <= 0.0 {
            return None;
        }
        let mz = (1.0 - beta * alpha * alpha * r2) / mz_den;
        let xe = Equidistant.project(&Vector3::new(xd.x, xd.y, mz))?;
        self.images_angle(xe.norm()).then_some(xe)
    }
}

#[cfg(test)]
mod tests {
    use super::super::CameraModel;
    use super::super::check::{self, Region, Sampler, TestRng};
    use super::super::wide_check;
    use super::*;
    use rand::Rng;

    fn draw(rng: &mut TestRng) -> Eucm {
        let fx = rng.random_range(1300.0..1700.0);
        Eucm::from_params(&[
            fx,
            fx * rng.random_range(0.95..1.05),
            640.0 + rng.random_range(-40.0..40.0),
            480.0 + rng.random_range(-40.0..40.0),
            rng.random_range(0.5..0.7),
            rng.random_range(0.8..1.5),
        ])
        .unwrap()
    }

    /// Random EUCM cameras whose 1280×960 image the shared driver can check.
    fn random_eucm(rng: &mut TestRng) -> Eucm {
        wide_check::mirror_safe(rng, draw, Region::image(1280, 960))
    }

    /// A random lens of the wide ranges of the tests.
    fn wide(rng: &mut TestRng) -> Eucm {
        Eucm::from_params(&[
            rng.random_range(200.0..400.0),
            rng.random_range(200.0..400.0),
            rng.random_range(300.0..340.0),
            rng.random_range(220.0..260.0),
            rng.random_range(0.0..1.0),
            rng.random_range(0.3..3.0),
        ])
        .unwrap()
    }

    #[test]
    fn eucm_passes_the_model_checks() {
        check::model(
            "eucm",
            Sampler {
                camera: random_eucm,
                region: Region::image(1280, 960),
                param_scales: check::unit_scales,
            },
        );
    }

    #[test]
    fn wide_lenses_jacobians_near_the_axis_and_the_limit() {
        wide_check::jacobians_over_the_field("eucm", wide, |c: &Eucm| c.distortion().max_angle());
    }

    #[test]
    fn closed_form_unprojection_inverts_projection_up_to_the_limit() {
        wide_check::round_trip_over_the_field("eucm", wide, |c: &Eucm| c.distortion().max_angle());
    }

    #[test]
    fn matches_the_papers_formula_and_its_validity_condition() {
        let mut rng = crate::testing::rng(4);
        for _ in 0..500 {
            let cam = wide(&mut rng);
            let k = cam.params();
            let (alpha, beta) = (cam.distortion().alpha, cam.distortion().beta);
            let limit = cam.distortion().max_angle();
            let theta = rng.random_range(0.0..limit);
            let q = wide_check::direction(
                theta,
                rng.random_range(0.0..std::f64::consts::TAU),
                rng.random_range(0.5..5.0),
            );
            let d = (beta * (q.x * q.x + q.y * q.y) + q.z * q.z).sqrt();
            let den = alpha * d + (1.0 - alpha) * q.z;
            let expected = Vector2::new(k[0] * q.x / den + k[2], k[1] * q.y / den + k[3]);
            let uv = cam.project(&q).unwrap();
            assert!(
                (uv - expected).norm() < 1e-9 * expected.norm().max(1.0),
                "{uv} {expected}"
            );
            // The limit is the unified model's Z = −w d.
            let w = if alpha <= 0.5 {
                alpha / (1.0 - alpha)
            } else {
                (1.0 - alpha) / alpha
            };
            let edge = wide_check::direction(limit, 0.0, 1.0);
            let d_edge = (beta * edge.x * edge.x + edge.z * edge.z).sqrt();
            if limit < std::f64::consts::PI - 1e-6 {
                assert!(
                    (edge.z + w * d_edge).abs() < 1e-9,
                    "α = {alpha}, β = {beta}"
                );
            }
        }
    }

    #[test]
    fn points_beyond_the_limit_and_pixels_beyond_the_image_circle_are_reported() {
        let cam = Eucm::from_params(&[300.0, 300.0, 320.0, 240.0, 0.6, 1.1]).unwrap();
        let limit = cam.distortion().max_angle();
        let at = |theta: f64| wide_check::direction(theta, 0.0, 1.0);
        assert!(cam.project(&at(limit - 1e-6)).is_some());
        assert!(cam.project(&at(limit + 1e-6)).is_none());
        assert!(cam.project(&Vector3::new(0.0, 0.0, -1.0)).is_none());
        let edge = cam.project(&at(limit - 1e-9)).unwrap();
        let beyond = Vector2::new(320.0 + (edge.x - 320.0) * 1.01, 240.0);
        assert!(cam.unproject(&beyond).is_none());
        assert!(Eucm::from_params(&[300.0, 300.0, 320.0, 240.0, 1.2, 1.0]).is_err());
        assert!(Eucm::from_params(&[300.0, 300.0, 320.0, 240.0, 0.5, 0.0]).is_err());
    }

    #[test]
    fn noise_free_calibration_recovers_every_parameter() {
        let truth = Eucm::from_params(&[380.0, 381.0, 509.0, 514.0, 0.62, 1.08]).unwrap();
        wide_check::noise_free_recovery(&truth, "eucm", (1024, 1024), 85.0);
    }
}
