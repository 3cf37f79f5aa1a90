//! The projection piece of the wide-angle models: a camera-frame point to its *angle point*
//! `x_e = θ · (X, Y)/ρ`, and the radial maps `x_d = (r(θ)/θ) · x_e` that turn it into a lens.
//!
//! ```text
//! ρ = √(X² + Y²),   n² = ρ² + Z²,   θ = atan2(ρ, Z) ∈ [0, π)     (the angle off the axis)
//! x_e = θ e,   e = (X, Y)/ρ                                      (x_e = (X, Y)/Z as θ → 0)
//! dxe_d(X, Y) = k I + (Z/n² − k) e eᵀ,   k = θ/ρ   (k = 1/Z on the axis)
//! dxe_dZ      = −(ρ/n²) e
//! ```
//! Unlike [`super::Perspective`], the angle point is defined on the whole sphere of
//! directions except straight behind (`ρ = 0, Z < 0`), so a lens seeing more than 180° is one
//! [`super::Composed`] like any other: its radial map (a [`super::DistortionMap`]) decides
//! which angles it images and reports the others (`None`). A point is projected when it is
//! farther than [`MIN_DEPTH`] from the centre (a distance, not a depth, for these models).
//!
//! The radial maps of [`super::double_sphere`] and [`super::eucm`] are functions `r(θ)` of the
//! angle only; [`radial`] writes their chain rule once:
//! ```text
//! x_d = q x_e,   q = r(θ)/θ
//! dxd_dxe = q I + (r'(θ) − q) u uᵀ,   u = x_e/θ   (q I on the axis, where r' = q)
//! dxd_dparam = (dr/dparam / θ) x_e
//! ```
//! Both terms are computed from well-conditioned quantities (`sin θ / θ`, and `r' − q`, whose
//! absolute rounding is a few ulp of `q`), so the Jacobians stay accurate as `θ → 0`.
//! `unproject` returns the *unit* ray `(sin θ u, cos θ)` (`z` may be ≤ 0 beyond 90°).

use nalgebra::{Matrix2, Matrix2x3, Vector2, Vector3};

use super::{MIN_DEPTH, ProjectionMap};

/// The angle projection `x_e = θ (X, Y)/ρ` of the wide-angle models (see the module docs).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct AngleProjection;

/// `sin θ / θ`, 1 at `θ = 0` (accurate for every `θ ≥ 0`).
#[inline]
pub(crate) fn sinc(theta: f64) -> f64 {
    if theta == 0.0 {
        1.0
    } else {
        theta.sin() / theta
    }
}

impl ProjectionMap for AngleProjection {
    #[inline]
    fn project(&self, p: &Vector3<f64>) -> Option<Vector2<f64>> {
        let rho = p.x.hypot(p.y);
        let far_enough = rho.hypot(p.z) > MIN_DEPTH; // false for NaN
        if !far_enough || (rho == 0.0 && p.z < 0.0) || !rho.is_finite() {
            return None;
        }
        if rho == 0.0 {
            return Some(Vector2::zeros());
        }
        let k = rho.atan2(p.z) / rho;
        Some(Vector2::new(p.x * k, p.y * k))
    }

    #[inline]
    fn project_with_jacobian(&self, p: &Vector3<f64>) -> Option<(Vector2<f64>, Matrix2x3<f64>)> {
        let xe = self.project(p)?;
        let rho = p.x.hypot(p.y);
        if rho == 0.0 {
            let inv_z = 1.0 / p.z;
            #[rustfmt::skip]
            let dxe_dp = Matrix2x3::new(
                inv_z, 0.0, 0.0,
                0.0, inv_z, 0.0,
            );
            return Some((xe, dxe_dp));
        }
        let n2 = rho * rho + p.z * p.z;
        let k = rho.atan2(p.z) / rho;
        let e = Vector2::new(p.x / rho, p.y / rho);
        let radial = p.z / n2 - k;
        let dz = -rho / n2;
        #[rustfmt::skip]
        let dxe_dp = Matrix2x3::new(
            k + radial * e.x * e.x, radial * e.x * e.y, dz * e.x,
            radial * e.x * e.y, k + radial * e.y * e.y, dz * e.y,
        );
        Some((xe, dxe_dp))
    }

    /// The unit ray `(sin θ u, cos θ)` with `θ = ‖x_e‖`, `u = x_e/θ`.
    #[inline]
    fn unproject(&self, xe: &Vector2<f64>) -> Vector3<f64> {
        let theta = xe.norm();
        let s = sinc(theta);
        Vector3::new(xe.x * s, xe.y * s, theta.cos())
    }
}

/// A radial map `r(θ)` evaluated at one angle: `q = r/θ`, the slope `r'(θ)` and
/// `dr/dparam / θ` for its `M` parameters.
#[derive(Clone, Copy, Debug)]
pub(crate) struct RadialAt<const M: usize> {
    pub q: f64,
    pub slope: f64,
    pub dr_dparams_over_theta: [f64; M],
}

/// `x_d = q x_e`, `dxd_dxe` and the parameter columns `dxd_dparam = (dr/dparam/θ) x_e`
/// (written into `dxd_dparams`), from the radial map at `θ = ‖x_e‖`.
#[inline]
pub(crate) fn radial<const M: usize>(
    xe: &Vector2<f64>,
    at: &RadialAt<M>,
    mut dxd_dparams: super::ParamColumns<'_>,
) -> (Vector2<f64>, Matrix2<f64>) {
    let theta = xe.norm();
    let mut dxd_dxe = Matrix2::identity() * at.q;
    if theta > 0.0 {
        let u = xe / theta;
        dxd_dxe += u * u.transpose() * (at.slope - at.q);
    }
    for (c, d) in at.dr_dparams_over_theta.iter().enumerate() {
        dxd_dparams.set_column(c, &(xe * *d));
    }
    (xe * at.q, dxd_dxe)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::{assert_jacobian_close, numeric_jacobian, rng};
    use rand::Rng;

    #[test]
    fn jacobian_matches_finite_differences_over_the_sphere() {
        let mut rng = rng(21);
        for _ in 0..2000 {
            // Directions up to 175° off the axis, at distances 0.3 … 20.
            let theta = rng.random_range(0.0..175.0_f64).to_radians();
            let phi = rng.random_range(0.0..std::f64::consts::TAU);
            let dist = rng.random_range(0.3..20.0);
            let p = Vector3::new(
                theta.sin() * phi.cos(),
                theta.sin() * phi.sin(),
                theta.cos(),
            ) * dist;
            let (xe, dxe_dp) = AngleProjection.project_with_jacobian(&p).unwrap();
            assert_eq!(Some(xe), AngleProjection.project(&p));
            assert!((xe.norm() - theta).abs() < 1e-12);
            let num = numeric_jacobian(|q| AngleProjection.project(q).unwrap(), &p);
            assert_jacobian_close(&dxe_dp, &num, 1e-6, 1e-9, "dxe_dp");
            let ray = AngleProjection.unproject(&xe);
            assert!((ray * dist - p).norm() < 1e-12 * dist);
        }
    }

    #[test]
    fn near_the_axis_the_jacobian_is_the_perspective_one() {
        for rho in [0.0, 1e-300, 1e-12, 1e-8, 1e-5] {
            let p = Vector3::new(rho * 0.6, -rho * 0.8, 2.0);
            let (xe, dxe_dp) = AngleProjection.project_with_jacobian(&p).unwrap();
            assert!((xe - Vector2::new(p.x, p.y) / 2.0).norm() <= 1e-10 * rho.max(1e-300));
            let persp = Matrix2x3::new(0.5, 0.0, -xe.x / 2.0, 0.0, 0.5, -xe.y / 2.0);
            assert!((dxe_dp - persp).amax() < 1e-9, "rho = {rho}: {dxe_dp}");
            let num = numeric_jacobian(|q| AngleProjection.project(q).unwrap(), &p);
            assert_jacobian_close(&dxe_dp, &num, 1e-6, 1e-9, "on axis");
        }
    }

    #[test]
    fn straight_behind_and_the_centre_are_not_projected() {
        for p in [
            Vector3::new(0.0, 0.0, -1.0),
            Vector3::zeros(),
            Vector3::new(0.0, 0.0, MIN_DEPTH),
            Vector3::new(f64::NAN, 0.0, 1.0),
            Vector3::new(f64::INFINITY, 0.0, 1.0),
        ] {
            assert!(AngleProjection.project(&p).is_none(), "{p:?}");
        }
        // Just off the backward axis is a valid angle point near θ = π.
        let xe = AngleProjection
            .project(&Vector3::new(1e-9, 0.0, -1.0))
            .unwrap();
        assert!((xe.x - std::f64::consts::PI).abs() < 1e-8);
    }
}
