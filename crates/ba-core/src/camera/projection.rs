//! The projection pieces: camera-frame point to normalized image point.
//!
//! ```text
//! Perspective:     x_n = ( X/Z,  Y/Z),   valid for Z > MIN_DEPTH
//!                  dxn_dp = 1/Z · [[1, 0, −x], [0, 1, −y]]
//! BalPerspective:  x_n = (−X/Z, −Y/Z),   valid for −Z > MIN_DEPTH (the camera looks down −z)
//!                  dxn_dp = 1/(−Z) · [[1, 0, x], [0, 1, y]]        with (x, y) = x_n
//! ```
//! See [`crate::conventions`] for the frames.

use nalgebra::{Matrix2x3, Vector2, Vector3};

use super::{MIN_DEPTH, ParamColumns, ProjectionMap, expect_len};
use crate::Result;

/// The perspective projection `x_n = (X/Z, Y/Z)` of a camera looking down `+z`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Perspective;

impl ProjectionMap for Perspective {
    const N: usize = 0;
    const PARAM_NAMES: &'static [&'static str] = &[];

    fn write_params(&self, _out: &mut [f64]) {}

    fn from_params(params: &[f64]) -> Result<Self> {
        expect_len(params, Self::PARAM_NAMES)?;
        Ok(Perspective)
    }

    #[inline]
    fn project(&self, p: &Vector3<f64>) -> Option<Vector2<f64>> {
        let in_front = p.z > MIN_DEPTH; // false for NaN
        if !in_front {
            return None;
        }
        let inv_z = 1.0 / p.z;
        Some(Vector2::new(p.x * inv_z, p.y * inv_z))
    }

    #[inline]
    fn project_with_jacobians(
        &self,
        p: &Vector3<f64>,
        _dxn_dparams: ParamColumns<'_>,
    ) -> Option<(Vector2<f64>, Matrix2x3<f64>)> {
        let xn = self.project(p)?;
        let inv_z = 1.0 / p.z;
        #[rustfmt::skip]
        let dxn_dp = Matrix2x3::new(
            inv_z, 0.0, -xn.x * inv_z,
            0.0, inv_z, -xn.y * inv_z,
        );
        Some((xn, dxn_dp))
    }

    #[inline]
    fn unproject(&self, xn: &Vector2<f64>) -> Option<Vector3<f64>> {
        Some(Vector3::new(xn.x, xn.y, 1.0))
    }
}

/// BAL's projection `x_n = −(X, Y)/Z` of a camera looking down `−z`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BalPerspective;

impl ProjectionMap for BalPerspective {
    const N: usize = 0;
    const PARAM_NAMES: &'static [&'static str] = &[];

    fn write_params(&self, _out: &mut [f64]) {}

    fn from_params(params: &[f64]) -> Result<Self> {
        expect_len(params, Self::PARAM_NAMES)?;
        Ok(BalPerspective)
    }

    #[inline]
    fn project(&self, p: &Vector3<f64>) -> Option<Vector2<f64>> {
        let in_front = -p.z > MIN_DEPTH; // false for NaN
        if !in_front {
            return None;
        }
        let inv_depth = -1.0 / p.z;
        Some(Vector2::new(p.x * inv_depth, p.y * inv_depth))
    }

    #[inline]
    fn project_with_jacobians(
        &self,
        p: &Vector3<f64>,
        _dxn_dparams: ParamColumns<'_>,
    ) -> Option<(Vector2<f64>, Matrix2x3<f64>)> {
        let xn = self.project(p)?;
        let inv_depth = -1.0 / p.z;
        #[rustfmt::skip]
        let dxn_dp = Matrix2x3::new(
            inv_depth, 0.0, xn.x * inv_depth,
            0.0, inv_depth, xn.y * inv_depth,
        );
        Some((xn, dxn_dp))
    }

    #[inline]
    fn unproject(&self, xn: &Vector2<f64>) -> Option<Vector3<f64>> {
        Some(Vector3::new(xn.x, xn.y, -1.0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::{assert_jacobian_close, numeric_jacobian, rng};
    use rand::Rng;

    fn check<P: ProjectionMap>(proj: P, z_sign: f64) {
        let mut rng = rng(11);
        for _ in 0..1000 {
            let z = z_sign * rng.random_range(0.3..20.0);
            let p = Vector3::new(
                rng.random_range(-1.0..1.0) * z,
                rng.random_range(-1.0..1.0) * z,
                z,
            );
            let mut none = nalgebra::Matrix2x6::<f64>::zeros();
            let (xn, dxn_dp) = proj
                .project_with_jacobians(&p, none.columns_mut(0, 0))
                .unwrap();
            assert_eq!(Some(xn), proj.project(&p));
            let num = numeric_jacobian(|q| proj.project(q).unwrap(), &p);
            assert_jacobian_close(&dxn_dp, &num, 1e-6, 1e-9, "dxn_dp");
            let back = proj.unproject(&xn).unwrap();
            assert!((back * (p.z / back.z) - p).norm() < 1e-12 * p.norm());
        }
    }

    #[test]
    fn perspective_jacobian_matches_finite_differences() {
        check(Perspective, 1.0);
    }

    #[test]
    fn bal_perspective_jacobian_matches_finite_differences() {
        check(BalPerspective, -1.0);
    }

    #[test]
    fn points_behind_or_at_the_camera_are_rejected() {
        for z in [0.0, -1.0, MIN_DEPTH, f64::NAN] {
            assert!(
                Perspective.project(&Vector3::new(0.1, 0.2, z)).is_none(),
                "z = {z}"
            );
            assert!(
                BalPerspective
                    .project(&Vector3::new(0.1, 0.2, -z))
                    .is_none(),
                "z = {z}"
            );
        }
        assert!(
            Perspective
                .project(&Vector3::new(0.0, 0.0, 2.0 * MIN_DEPTH))
                .is_some()
        );
        assert!(
            BalPerspective
                .project(&Vector3::new(0.0, 0.0, 1.0))
                .is_none()
        );
    }
}
