//! The radial maps of the wide-angle models [`super::double_sphere`] and [`super::eucm`]:
//! functions `r(θ)` of the angle off the axis alone, applied on the equidistant projection
//! [`super::Equidistant`] (`x_e = θ (X, Y)/ρ`, `|x_e| = θ`, defined beyond 90°). `radial`
//! writes their chain rule once:
//! ```text
//! x_d = q x_e,   q = r(θ)/θ
//! dxd_dxe = q I + (r'(θ) − q) u uᵀ,   u = x_e/θ   (q I on the axis, where r' = q)
//! dxd_dparam = (dr/dparam / θ) x_e
//! ```
//! Both terms are computed from well-conditioned quantities (`sin θ / θ`, and `r' − q`, whose
//! absolute rounding is a few ulp of `q`), so the Jacobians stay accurate as `θ → 0`. The
//! models decide which angles they image (their validity predicate) and report the others
//! (`None`), so a lens of more than 180° is one [`super::Composed`] like any other.

use nalgebra::{Matrix2, Vector2};

/// `sin θ / θ`, 1 at `θ = 0` (accurate for every `θ ≥ 0`).
#[inline]
pub(crate) fn sinc(theta: f64) -> f64 {
    if theta == 0.0 {
        1.0
    } else {
        theta.sin() / theta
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
    use nalgebra::SMatrix;
    use rand::Rng;

    /// `r(θ) = a sin θ + b θ³`, a radial map with two parameters `[a, b]`.
    fn at(theta: f64, a: f64, b: f64) -> RadialAt<2> {
        RadialAt {
            q: a * sinc(theta) + b * theta * theta,
            slope: a * theta.cos() + 3.0 * b * theta * theta,
            dr_dparams_over_theta: [sinc(theta), theta * theta],
        }
    }

    #[test]
    fn the_chain_rule_matches_finite_differences_down_to_the_axis() {
        let mut rng = rng(31);
        for i in 0..500 {
            let (a, b) = (rng.random_range(0.5..2.0), rng.random_range(-0.1..0.1));
            let theta = [0.0, 1e-12, 1e-6, rng.random_range(0.0..3.0)][i % 4];
            let phi = rng.random_range(0.0..std::f64::consts::TAU);
            let xe = Vector2::new(phi.cos(), phi.sin()) * theta;
            let mut dparams = SMatrix::<f64, 2, 2>::zeros();
            let (xd, dxd_dxe) = radial(&xe, &at(xe.norm(), a, b), dparams.columns_mut(0, 2));
            let value = |x: &Vector2<f64>, a: f64, b: f64| x * at(x.norm(), a, b).q;
            assert_eq!(xd, value(&xe, a, b));
            let num = numeric_jacobian(|x| value(x, a, b), &xe);
            assert_jacobian_close(&dxd_dxe, &num, 1e-6, 1e-9, "dxd_dxe");
            let num = numeric_jacobian(|c| value(&xe, c[0], c[1]), &Vector2::new(a, b));
            assert_jacobian_close(&dparams, &num, 1e-6, 1e-9, "dxd_dparams");
        }
    }
}
