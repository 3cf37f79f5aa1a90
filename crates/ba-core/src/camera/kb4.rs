//! `kb4`: the Kannala–Brandt fisheye model `[fx, fy, cx, cy, k1, k2, k3, k4]`, identical to
//! OpenCV's `cv::fisheye` and Kalibr's `pinhole-equi`: the projection [`Equidistant`], the
//! distortion [`KannalaBrandt`] and the affine map [`super::FocalCentre`].
//!
//! ```text
//! p = (X, Y, Z),  ρ = √(X² + Y²),  θ = atan2(ρ, Z)  (the angle from the optical axis, 0…π)
//! x_e = θ · (X, Y)/ρ                                  Equidistant       (|x_e| = θ)
//! x_d = x_e · d(θ²),  d(q) = 1 + k1 q + k2 q² + k3 q³ + k4 q⁴
//!                     (so |x_d| = θ_d = θ (1 + k1 θ² + k2 θ⁴ + k3 θ⁶ + k4 θ⁸))
//! u = fx x_d + cx,   v = fy y_d + cy
//! ```
//! Jacobians: with `s = θ/ρ` (`x_e = s (X, Y)`), `n² = ρ² + Z²`,
//! `ds/dρ = (Zρ/n² − θ)/ρ²` and `ds/dZ = −1/n²`:
//! `dx_e/d(X, Y) = s I + (X, Y)ᵀ (X, Y) · g` with `g = (ds/dρ)/ρ`, `dx_e/dZ = (X, Y) ds/dZ`.
//! Near the axis (`ρ < 10⁻³ Z`) `s` and `g` are their series in `t = ρ/Z`
//! (`s = (1 − t²/3 + t⁴/5 − t⁶/7 + t⁸/9)/Z`, `g = (−2/3 + 4t²/5 − 6t⁴/7 + 8t⁶/9 − 10t⁸/11)/Z³`),
//! exact to rounding, so the map is smooth through `θ = 0`.
//! `dx_d/dx_e = d I + 2 d'(q) x_e x_eᵀ`, `dx_d/dk_i = x_e qⁱ`.
//!
//! Validity: a point is projected when it is more than [`MIN_DEPTH`] from the camera centre
//! and its angle is below the model's limit `θ_max`: the first angle where `dθ_d/dθ` stops
//! being positive (the radial mapping folds there), or `π` (straight behind the camera)
//! if it never does. Beyond `θ_max`, `project` returns `None` (never NaN); `unproject` solves
//! `θ_d(θ) = |x_d|` by Newton on `[0, θ_max)` and fails (returns `None`) outside its range.
//! See [`crate::conventions`].

use nalgebra::{Matrix2, Matrix2x3, Vector2, Vector3};

use super::registry::{
    CalibrationEntry, Camera, ModelEntry, OpenCvCamera, OpenCvFlavour, first_four,
    focal_centre_then_zeros, k_from_params, pixel_centre,
};
use super::{
    CameraModel, Composed, DistortionMap, FocalCentre, MIN_DEPTH, ParamColumns, ProjectionMap,
    expect_len, finite,
};
use crate::Result;

/// The Kannala–Brandt camera `[fx, fy, cx, cy, k1, k2, k3, k4]` (see the [module
/// documentation](self)).
pub type Kb4 = Composed<Equidistant, KannalaBrandt, FocalCentre, 8>;

/// The registry entry of `kb4`.
pub const ENTRY: ModelEntry = ModelEntry {
    name: "kb4",
    summary: "fx fy cx cy k1 k2 k3 k4: Kannala–Brandt fisheye (OpenCV's cv::fisheye, Kalibr's \
              pinhole-equi)",
    param_names: &<Kb4 as CameraModel<8>>::PARAM_NAMES,
    build: |p, _| Ok(Camera::Kb4(Kb4::from_params(p)?)),
    wide_angle: true,
    calibration: Some(CalibrationEntry {
        terms: &[4, 5, 6, 7],
        // k4, k3, k2, k1
        rank_fallback: &[3, 2, 1, 0],
        principal_point: [2, 3],
        image_centre: pixel_centre,
        focal_pair: Some([0, 1]),
        from_pinhole: |k, _, _, _| focal_centre_then_zeros(k, 4),
    }),
    pinhole_part: Some(first_four),
    opencv: Some(|c| {
        let p = c.params();
        Ok(OpenCvCamera {
            k: k_from_params(&p),
            d: p[4..8].to_vec(),
            flavour: OpenCvFlavour::Fisheye,
            note: None,
        })
    }),
};

/// Below this `t = ρ/Z` the equidistant scale factors are evaluated by their series.
const SERIES_T: f64 = 1e-3;

/// The equidistant projection `x_e = θ (X, Y)/ρ` (`|x_e| = θ`, the angle from the axis).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Equidistant;

impl Equidistant {
    /// `(s, g, ds/dZ)` with `x_e = s (X, Y)` and `g = (ds/dρ)/ρ`, or `None` outside the domain.
    #[inline]
    fn scales(p: &Vector3<f64>) -> Option<(f64, f64, f64)> {
        let rho2 = p.x * p.x + p.y * p.y;
        let n2 = rho2 + p.z * p.z;
        let far_enough = n2 > MIN_DEPTH * MIN_DEPTH; // false for NaN
        if !far_enough {
            return None;
        }
        let rho = rho2.sqrt();
        let ds_dz = -1.0 / n2;
        if p.z > 0.0 && rho < SERIES_T * p.z {
            let t2 = rho2 / (p.z * p.z);
            let inv_z = 1.0 / p.z;
            let s = inv_z * (1.0 + t2 * (-1.0 / 3.0 + t2 * (0.2 + t2 * (-1.0 / 7.0 + t2 / 9.0))));
            let g = inv_z
                * inv_z
                * inv_z
                * (-2.0 / 3.0
                    + t2 * (0.8 + t2 * (-6.0 / 7.0 + t2 * (8.0 / 9.0 - t2 * 10.0 / 11.0))));
            return Some((s, g, ds_dz));
        }
        if rho == 0.0 {
            // Straight behind the camera: the direction of x_e is undefined.
            return None;
        }
        let theta = rho.atan2(p.z);
        let s = theta / rho;
        let g = (p.z * rho / n2 - theta) / (rho2 * rho);
        Some((s, g, ds_dz))
    }
}

impl ProjectionMap for Equidistant {
    const N: usize = 0;
    const PARAM_NAMES: &'static [&'static str] = &[];

    fn write_params(&self, _out: &mut [f64]) {}

    fn from_params(params: &[f64]) -> Result<Self> {
        expect_len(params, Self::PARAM_NAMES)?;
        Ok(Equidistant)
    }

    #[inline]
    fn project(&self, p: &Vector3<f64>) -> Option<Vector2<f64>> {
        let (s, _, _) = Self::scales(p)?;
        Some(Vector2::new(s * p.x, s * p.y))
    }

    #[inline]
    fn project_with_jacobians(
        &self,
        p: &Vector3<f64>,
        _dxn_dparams: ParamColumns<'_>,
    ) -> Option<(Vector2<f64>, Matrix2x3<f64>)> {
        let (s, g, ds_dz) = Self::scales(p)?;
        let (x, y) = (p.x, p.y);
        #[rustfmt::skip]
        let dxe_dp = Matrix2x3::new(
            s + x * x * g, x * y * g, x * ds_dz,
            x * y * g, s + y * y * g, y * ds_dz,
        );
        Some((Vector2::new(s * x, s * y), dxe_dp))
    }

    fn unproject(&self, xe: &Vector2<f64>) -> Option<Vector3<f64>> {
        let theta = xe.norm();
        if !(theta.is_finite() && theta < std::f64::consts::PI) {
            return None;
        }
        // sin θ / θ → 1 on the axis.
        let k = if theta > 1e-8 {
            theta.sin() / theta
        } else {
            1.0 - theta * theta / 6.0
        };
        Some(Vector3::new(k * xe.x, k * xe.y, theta.cos()))
    }
}

/// The Kannala–Brandt radial distortion `x_d = x_e (1 + k1 θ² + k2 θ⁴ + k3 θ⁶ + k4 θ⁸)`,
/// `θ = |x_e|`, parameters `[k1, k2, k3, k4]` (any finite values; the angle limit `θ_max`
/// follows from them).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KannalaBrandt {
    /// The coefficients `k1 … k4`.
    pub k: [f64; 4],
    /// The largest angle the map is valid for: the first fold of `θ_d(θ)` or `π`.
    theta_max: f64,
}

impl KannalaBrandt {
    /// The map with coefficients `k` (finite), its angle limit computed.
    pub fn new(k: [f64; 4]) -> Self {
        KannalaBrandt {
            k,
            theta_max: fold_angle(&k),
        }
    }

    /// The largest angle from the optical axis the model images (radians): the first root
    /// of `dθ_d/dθ` in `(0, π)`, or `π`.
    pub fn theta_max(&self) -> f64 {
        self.theta_max
    }

    /// `d(q) = 1 + k1 q + k2 q² + k3 q³ + k4 q⁴` and `d'(q)`.
    #[inline]
    fn factor(&self, q: f64) -> (f64, f64) {
        let [k1, k2, k3, k4] = self.k;
        let d = 1.0 + q * (k1 + q * (k2 + q * (k3 + q * k4)));
        let dd = k1 + q * (2.0 * k2 + q * (3.0 * k3 + q * 4.0 * k4));
        (d, dd)
    }

    /// `θ_d(θ)` and `dθ_d/dθ`.
    #[inline]
    pub fn theta_d(&self, theta: f64) -> (f64, f64) {
        let q = theta * theta;
        let (d, dd) = self.factor(q);
        (theta * d, d + 2.0 * q * dd)
    }
}

/// `dθ_d/dθ = 1 + 3k1θ² + 5k2θ⁴ + 7k3θ⁶ + 9k4θ⁸`.
fn slope(k: &[f64; 4], theta: f64) -> f64 {
    let q = theta * theta;
    1.0 + q * (3.0 * k[0] + q * (5.0 * k[1] + q * (7.0 * k[2] + q * 9.0 * k[3])))
}

/// The first root of [`slope`] in `(0, π)` (bracketed on a grid, then bisected), or `π`.
fn fold_angle(k: &[f64; 4]) -> f64 {
    const STEPS: usize = 64;
    let pi = std::f64::consts::PI;
    let mut lo = 0.0;
    for i in 1..=STEPS {
        let hi = pi * i as f64 / STEPS as f64;
        if slope(k, hi) <= 0.0 {
            let (mut a, mut b) = (lo, hi);
            for _ in 0..60 {
                let m = 0.5 * (a + b);
                if slope(k, m) > 0.0 {
                    a = m;
                } else {
                    b = m;
                }
            }
            return a;
        }
        lo = hi;
    }
    pi
}

impl DistortionMap for KannalaBrandt {
    const N: usize = 4;
    const PARAM_NAMES: &'static [&'static str] = &["k1", "k2", "k3", "k4"];

    fn write_params(&self, out: &mut [f64]) {
        out[..4].copy_from_slice(&self.k);
    }

    fn from_params(params: &[f64]) -> Result<Self> {
        expect_len(params, Self::PARAM_NAMES)?;
        Ok(KannalaBrandt::new([
            finite("k1", params[0])?,
            finite("k2", params[1])?,
            finite("k3", params[2])?,
            finite("k4", params[3])?,
        ]))
    }

    #[inline]
    fn distort(&self, xe: &Vector2<f64>) -> Option<Vector2<f64>> {
        let q = xe.norm_squared();
        let inside = q < self.theta_max * self.theta_max; // false for NaN
        if !inside {
            return None;
        }
        Some(xe * self.factor(q).0)
    }

    #[inline]
    fn distort_with_jacobians(
        &self,
        xe: &Vector2<f64>,
        mut dxd_dparams: ParamColumns<'_>,
    ) -> Option<(Vector2<f64>, Matrix2<f64>)> {
        let q = xe.norm_squared();
        let inside = q < self.theta_max * self.theta_max; // false for NaN
        if !inside {
            return None;
        }
        let (d, dd) = self.factor(q);
        let mut qi = q;
        for i in 0..4 {
            dxd_dparams.set_column(i, &(xe * qi));
            qi *= q;
        }
        let dxd_dxe = Matrix2::identity() * d + (xe * xe.transpose()) * (2.0 * dd);
        Some((xe * d, dxd_dxe))
    }

    fn undistort(&self, xd: &Vector2<f64>) -> Option<Vector2<f64>> {
        let theta_d = xd.norm();
        if !theta_d.is_finite() {
            return None;
        }
        if theta_d == 0.0 {
            return Some(*xd);
        }
        let theta = solve_theta(self, theta_d)?;
        Some(xd * (theta / theta_d))
    }
}

/// The `θ ∈ [0, θ_max)` with `θ_d(θ) = theta_d`: Newton from `θ_d` (kept inside the
/// bracket by bisection), polished by one more step; `None` when `theta_d` is beyond the
/// image of `[0, θ_max)`.
fn solve_theta(kb: &KannalaBrandt, theta_d: f64) -> Option<f64> {
    let limit = kb.theta_max;
    let (at_limit, _) = kb.theta_d(limit);
    let reachable = theta_d < at_limit; // false for NaN
    if !reachable {
        return None;
    }
    let (mut lo, mut hi) = (0.0_f64, limit);
    let mut theta = theta_d.min(0.5 * limit);
    for _ in 0..100 {
        let (value, slope) = kb.theta_d(theta);
        let r = value - theta_d;
        if r > 0.0 {
            hi = hi.min(theta);
        } else {
            lo = lo.max(theta);
        }
        let newton = theta - r / slope;
        if r.abs() <= 1e-15 * theta_d {
            // Converged: one polishing step (it stays within rounding of θ).
            return Some(if newton.is_finite() { newton } else { theta });
        }
        theta = if newton > lo && newton < hi {
            newton
        } else {
            0.5 * (lo + hi)
        };
    }
    None
}

#[cfg(test)]
pub(crate) mod tests {
    use nalgebra::{SVector, Vector2, Vector3};
    use rand::Rng;

    use super::super::check::{self, Region, Sampler, TestRng};
    use super::*;

    /// A 1280×960 fisheye of about 200° across its diagonal.
    pub(crate) fn draw(rng: &mut TestRng) -> Kb4 {
        let fx = rng.random_range(280.0..420.0);
        Kb4::from_params(&[
            fx,
            fx * rng.random_range(0.98..1.02),
            640.0 + rng.random_range(-30.0..30.0),
            480.0 + rng.random_range(-30.0..30.0),
            rng.random_range(-0.05..0.05),
            rng.random_range(-0.02..0.02),
            rng.random_range(-0.005..0.005),
            rng.random_range(-0.001..0.001),
        ])
        .unwrap()
    }

    /// Random realistic kb4 cameras, invertible over the whole 1280×960 image.
    pub(crate) fn random_kb4(rng: &mut TestRng) -> Kb4 {
        check::realistic(rng, draw, Region::image(1280, 960))
    }

    fn scales(_c: &Kb4) -> SVector<f64, 8> {
        SVector::<f64, 8>::from([1.0, 1.0, 1.0, 1.0, 0.1, 0.1, 0.1, 0.1])
    }

    #[test]
    fn kb4_passes_the_model_checks() {
        check::model(
            "kb4",
            Sampler {
                camera: random_kb4,
                region: Region::image(1280, 960),
                param_scales: scales,
            },
        );
    }

    #[test]
    fn kb4_round_trips_over_the_whole_image() {
        let mut rng = crate::testing::rng(21);
        for i in 0..3 {
            check::round_trip(
                &random_kb4(&mut rng),
                Region::image(1280, 960),
                &format!("kb4 #{i}"),
            );
        }
    }

    #[test]
    fn jacobians_near_the_axis_and_near_the_limit() {
        let cam =
            Kb4::from_params(&[350.0, 352.0, 640.0, 480.0, 0.02, -0.01, 0.003, -0.0005]).unwrap();
        let s = scales(&cam);
        // θ → 0: on both sides of the series switch and at the axis itself.
        for t in [0.0, 1e-12, 1e-7, 1e-4, 0.999e-3, 1.001e-3, 1e-2] {
            let p = Vector3::new(t * 0.6, -t * 0.8, 1.0) * 2.5;
            check::jacobians_at(&cam, &p, &s, &format!("t = {t}"));
        }
        // Beyond 90° and near the limit: this camera folds at θ_max.
        let folding =
            Kb4::from_params(&[350.0, 350.0, 640.0, 480.0, -0.12, 0.0, 0.0, 0.0]).unwrap();
        let limit = folding.distortion().theta_max();
        assert!(
            limit > 1.6 && limit < 1.7,
            "θ_max = {limit}: 1 − 0.36 θ² = 0"
        );
        for theta in [1.2, std::f64::consts::FRAC_PI_2 - 1e-7, 1.6, limit - 1e-3] {
            let p = Vector3::new(theta.sin() * 0.8, theta.sin() * 0.6, theta.cos()) * 3.0;
            check::jacobians_at(&folding, &p, &s, &format!("θ = {theta}"));
        }
        // θ up to 170° for a lens that does not fold.
        let wide = Kb4::from_params(&[350.0, 352.0, 640.0, 480.0, 0.01, 0.0, 0.0, 0.0]).unwrap();
        assert_eq!(wide.distortion().theta_max(), std::f64::consts::PI);
        for theta in [2.0_f64, 2.6, 2.97] {
            let p = Vector3::new(-theta.sin(), 0.0, theta.cos()) * 2.0;
            check::jacobians_at(&wide, &p, &s, &format!("θ = {theta}"));
        }
    }

    #[test]
    fn validity_is_reported_never_nan() {
        let folding =
            Kb4::from_params(&[350.0, 350.0, 640.0, 480.0, -0.12, 0.0, 0.0, 0.0]).unwrap();
        let limit = folding.distortion().theta_max();
        let beyond = Vector3::new((limit + 1e-3).sin(), 0.0, (limit + 1e-3).cos());
        assert!(folding.project(&beyond).is_none());
        assert!(folding.project_with_jacobians(&beyond).is_none());
        let cam = Kb4::from_params(&[350.0, 350.0, 640.0, 480.0, 0.0, 0.0, 0.0, 0.0]).unwrap();
        for p in [
            Vector3::zeros(),
            Vector3::new(0.0, 0.0, -1.0),
            Vector3::new(f64::NAN, 0.0, 1.0),
            Vector3::new(0.0, 0.0, 1e-7),
        ] {
            assert!(cam.project(&p).is_none(), "{p:?}");
        }
        // 179°: projects, finite.
        let t = 179f64.to_radians();
        let uv = cam.project(&Vector3::new(t.sin(), 0.0, t.cos())).unwrap();
        assert!(uv.iter().all(|x| x.is_finite()));
        // Unprojection fails beyond the image of [0, θ_max), and beyond θ = π.
        let edge = folding.project(&Vector3::new(
            (limit - 1e-3).sin(),
            0.0,
            (limit - 1e-3).cos(),
        ));
        let edge = edge.unwrap();
        assert!(folding.unproject(&edge).is_some());
        assert!(
            folding
                .unproject(&Vector2::new(640.0 + 2000.0, 480.0))
                .is_none()
        );
        assert!(
            cam.unproject(&Vector2::new(640.0 + 350.0 * 3.2, 480.0))
                .is_none()
        );
        assert!(cam.unproject(&Vector2::new(f64::NAN, 480.0)).is_none());
    }

    #[test]
    fn matches_opencv_fisheye_formula_by_hand() {
        // cv::fisheye::projectPoints written out for one point (a = x/z, r² = a² + b²,
        // θ = atan(r), θd = θ(1 + k1θ² + k2θ⁴ + k3θ⁶ + k4θ⁸), x' = (θd/r) a).
        let (fx, fy, cx, cy) = (380.0, 381.0, 640.5, 479.5);
        let k = [0.021, -0.013, 0.004, -0.0007];
        let cam = Kb4::from_params(&[fx, fy, cx, cy, k[0], k[1], k[2], k[3]]).unwrap();
        let p = Vector3::new(0.9, -0.4, 0.7);
        let (a, b): (f64, f64) = (p.x / p.z, p.y / p.z);
        let r = a.hypot(b);
        let th = r.atan();
        let th2 = th * th;
        let thd =
            th * (1.0 + k[0] * th2 + k[1] * th2 * th2 + k[2] * th2.powi(3) + k[3] * th2.powi(4));
        let expect = Vector2::new(fx * thd / r * a + cx, fy * thd / r * b + cy);
        assert!((cam.project(&p).unwrap() - expect).norm() < 1e-10);
    }
}
