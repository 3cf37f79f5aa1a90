//! Rigid poses `b_from_a = (R, t)`, SE(3) as SO(3) × R³, with the left update of
//! [`crate::conventions`].
//!
//! ```text
//! X_b = R X_a + t                                         transform_point
//! (R, t)⁻¹ = (Rᵀ, −Rᵀ t)                                  inverse
//! b_from_c = b_from_a · a_from_c = (R₁R₂, R₁t₂ + t₁)      Mul
//! (R, t) ⊞ [ω, v] = (Exp(ω) R, Exp(ω) t + v)              boxplus   (δ = [ω (rad), v (length)])
//! y ⊟ x = [ω, v],  ω = Log(R_y R_xᵀ),  v = t_y − Exp(ω) t_x   boxminus: x ⊞ (y ⊟ x) = y
//! array = [qw, qx, qy, qz, tx, ty, tz]                    to_array / from_slice
//! ```
//!
//! Point Jacobians at `δ = 0`: `(x ⊞ δ)` maps `X_a` to `Exp(ω) X_b + v`, so
//!
//! ```text
//! dX_b/dδ   = [ −[X_b]×   I₃ ]      (3 × 6, rotation columns first)
//! dX_b/dX_a = R
//! ```
//!
//! Every update and composition renormalises the quaternion, so a pose stays exactly unit
//! (to a few ulp) under any number of steps.

use super::quaternion::{quat_from_block, quat_from_wxyz, quat_to_wxyz};
use super::{skew::skew, so3};
use crate::{Error, Result};
use nalgebra::{Matrix3, Matrix3x6, UnitQuaternion, Vector3, Vector6};
use std::fmt;
use std::ops::Mul;

/// A rigid transform `b_from_a`: `X_b = rotation · X_a + translation`.
///
/// Name variables by what they map, `cam_from_world`, so that compositions read
/// `cam_from_world = cam_from_rig * rig_from_world`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    /// The rotation `R` (unit quaternion, Hamilton).
    pub rotation: UnitQuaternion<f64>,
    /// The translation `t`: the origin of frame `a` expressed in frame `b`.
    pub translation: Vector3<f64>,
}

impl Default for Pose {
    fn default() -> Self {
        Self::identity()
    }
}

impl Pose {
    /// Length of the tangent vector `δ = [ω, v]`.
    pub const TANGENT_DIM: usize = 6;
    /// Length of [`Pose::to_array`]: `[qw, qx, qy, qz, tx, ty, tz]`.
    pub const ARRAY_LEN: usize = 7;

    /// The identity transform.
    #[inline]
    pub fn identity() -> Self {
        Self {
            rotation: UnitQuaternion::identity(),
            translation: Vector3::zeros(),
        }
    }

    /// The pose `(rotation, translation)`.
    #[inline]
    pub fn new(rotation: UnitQuaternion<f64>, translation: Vector3<f64>) -> Self {
        Self {
            rotation,
            translation,
        }
    }

    /// The pose `(Exp(angle_axis), translation)`.
    #[inline]
    pub fn from_angle_axis(angle_axis: &Vector3<f64>, translation: &Vector3<f64>) -> Self {
        Self::new(so3::exp(angle_axis), *translation)
    }

    /// `X_b = R X_a + t`.
    #[inline]
    pub fn transform_point(&self, p_a: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * p_a + self.translation
    }

    /// `X_b` with its Jacobians `dpb_ddelta = [−[X_b]×, I₃]` (with respect to the update
    /// `δ = [ω, v]` of [`Pose::boxplus`] at `δ = 0`) and `dpb_dp = R`.
    #[inline]
    pub fn transform_point_with_jacobians(
        &self,
        p_a: &Vector3<f64>,
    ) -> (Vector3<f64>, Matrix3x6<f64>, Matrix3<f64>) {
        let r = self.rotation.to_rotation_matrix().into_inner();
        let p_b = r * p_a + self.translation;
        let mut dpb_ddelta = Matrix3x6::zeros();
        dpb_ddelta
            .fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&(-skew(&p_b)));
        dpb_ddelta
            .fixed_view_mut::<3, 3>(0, 3)
            .copy_from(&Matrix3::identity());
        (p_b, dpb_ddelta, r)
    }

    /// The inverse `a_from_b = (Rᵀ, −Rᵀ t)`.
    #[inline]
    pub fn inverse(&self) -> Pose {
        let rotation = self.rotation.inverse();
        Pose {
            rotation,
            translation: -(rotation * self.translation),
        }
    }

    /// `(R, t) ⊞ [ω, v] = (Exp(ω) R, Exp(ω) t + v)`, the solver's update.
    #[inline]
    pub fn boxplus(&self, delta: &Vector6<f64>) -> Pose {
        let omega = delta.fixed_rows::<3>(0).into_owned();
        let v = delta.fixed_rows::<3>(3).into_owned();
        let step = so3::exp(&omega);
        Pose {
            rotation: UnitQuaternion::new_normalize(step.into_inner() * self.rotation.into_inner()),
            translation: step * self.translation + v,
        }
    }

    /// `self ⊟ other`: the `δ` with `other ⊞ δ = self` and `|ω| ≤ π`.
    #[inline]
    pub fn boxminus(&self, other: &Pose) -> Vector6<f64> {
        let omega = so3::boxminus(&self.rotation, &other.rotation);
        let v = self.translation - so3::exp(&omega) * other.translation;
        Vector6::new(omega.x, omega.y, omega.z, v.x, v.y, v.z)
    }

    /// `[qw, qx, qy, qz, tx, ty, tz]`, the order of files and parameter blocks.
    #[inline]
    pub fn to_array(&self) -> [f64; 7] {
        let [qw, qx, qy, qz] = quat_to_wxyz(&self.rotation);
        let t = &self.translation;
        [qw, qx, qy, qz, t.x, t.y, t.z]
    }

    /// A pose from an engine pose block `[qw, qx, qy, qz, tx, ty, tz]` (at least 7 values),
    /// for residuals on the hot path: no validation (the pose manifold keeps `|q| = 1`; the
    /// quaternion is renormalised against rounding). Use [`Pose::from_slice`] for input.
    #[inline]
    pub fn from_block(v: &[f64]) -> Pose {
        Pose::new(quat_from_block(v), Vector3::new(v[4], v[5], v[6]))
    }

    /// Reads `[qw, qx, qy, qz, tx, ty, tz]`; the quaternion is checked and renormalised as
    /// by [`quat_from_wxyz`]. Rejects a slice that is not 7 long or a non-finite entry.
    pub fn from_slice(values: &[f64]) -> Result<Pose> {
        let &[qw, qx, qy, qz, tx, ty, tz] = values else {
            return Err(Error::Invalid(format!(
                "a pose [qw, qx, qy, qz, tx, ty, tz] needs 7 numbers, got {}",
                values.len()
            )));
        };
        let rotation = quat_from_wxyz(&[qw, qx, qy, qz])?;
        if ![tx, ty, tz].iter().all(|v| v.is_finite()) {
            return Err(Error::Invalid(format!(
                "pose translation [{tx}, {ty}, {tz}] has a non-finite entry"
            )));
        }
        Ok(Pose::new(rotation, Vector3::new(tx, ty, tz)))
    }
}

impl Mul<Pose> for Pose {
    type Output = Pose;

    /// `b_from_c = b_from_a * a_from_c`.
    #[inline]
    fn mul(self, rhs: Pose) -> Pose {
        &self * &rhs
    }
}

impl Mul<&Pose> for &Pose {
    type Output = Pose;

    /// `b_from_c = b_from_a * a_from_c`.
    #[inline]
    fn mul(self, rhs: &Pose) -> Pose {
        Pose {
            rotation: UnitQuaternion::new_normalize(
                self.rotation.into_inner() * rhs.rotation.into_inner(),
            ),
            translation: self.rotation * rhs.translation + self.translation,
        }
    }
}

impl fmt::Display for Pose {
    /// `q_wxyz [w, x, y, z] t [x, y, z]`; a precision (`{:.6}`) applies to every number.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let a = self.to_array();
        let list = |f: &mut fmt::Formatter<'_>, values: &[f64]| -> fmt::Result {
            for (i, v) in values.iter().enumerate() {
                if i > 0 {
                    f.write_str(", ")?;
                }
                match f.precision() {
                    Some(p) => write!(f, "{v:.p$}")?,
                    None => write!(f, "{v}")?,
                }
            }
            Ok(())
        };
        f.write_str("q_wxyz [")?;
        list(f, &a[..4])?;
        f.write_str("] t [")?;
        list(f, &a[4..])?;
        f.write_str("]")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::test_support;
    use crate::testing::{assert_jacobian_close, numeric_jacobian, rng};
    use rand::Rng;
    use std::f64::consts::PI;

    const REL: f64 = 1e-6;
    const ABS: f64 = 1e-9;

    fn random_pose(rng: &mut impl Rng) -> Pose {
        Pose::new(test_support::rotation(rng), test_support::vector(rng, 2.0))
    }

    fn random_delta(rng: &mut impl Rng, max_angle: f64, half_width: f64) -> Vector6<f64> {
        let w = test_support::rotation_vector(rng, max_angle);
        let v = test_support::vector(rng, half_width);
        Vector6::new(w.x, w.y, w.z, v.x, v.y, v.z)
    }

    fn delta(omega: Vector3<f64>, v: Vector3<f64>) -> Vector6<f64> {
        Vector6::new(omega.x, omega.y, omega.z, v.x, v.y, v.z)
    }

    /// Named edge-case poses: rotation angles 0, 1e-12, 1e-8, π − 1e-6.
    fn edge_poses() -> Vec<(&'static str, Pose)> {
        let axis = Vector3::new(1.0, -2.0, 3.0).normalize();
        let t = Vector3::new(0.4, -0.7, 1.5);
        vec![
            ("identity", Pose::identity()),
            ("angle 0", Pose::from_angle_axis(&Vector3::zeros(), &t)),
            ("angle 1e-12", Pose::from_angle_axis(&(axis * 1e-12), &t)),
            ("angle 1e-8", Pose::from_angle_axis(&(axis * 1e-8), &t)),
            (
                "angle pi - 1e-6",
                Pose::from_angle_axis(&(axis * (PI - 1e-6)), &t),
            ),
        ]
    }

    #[test]
    fn point_jacobians_match_finite_differences() {
        let mut rng = rng(40);
        let mut cases: Vec<(String, Pose, Vector3<f64>)> = (0..1000)
            .map(|i| {
                (
                    format!("random #{i}"),
                    random_pose(&mut rng),
                    test_support::vector(&mut rng, 2.0),
                )
            })
            .collect();
        for (name, pose) in edge_poses() {
            cases.push((name.to_string(), pose, Vector3::new(0.3, -1.2, 0.8)));
            cases.push((format!("{name}, p = 0"), pose, Vector3::zeros()));
        }
        for (name, pose, p) in cases {
            let (p_b, dpb_ddelta, dpb_dp) = pose.transform_point_with_jacobians(&p);
            assert!((p_b - pose.transform_point(&p)).norm() <= 1e-14, "{name}");
            let numeric_delta = numeric_jacobian(
                |d: &Vector6<f64>| pose.boxplus(d).transform_point(&p),
                &Vector6::zeros(),
            );
            let numeric_p = numeric_jacobian(|q: &Vector3<f64>| pose.transform_point(q), &p);
            assert_jacobian_close(
                &dpb_ddelta,
                &numeric_delta,
                REL,
                ABS,
                &format!("ddelta {name}"),
            );
            assert_jacobian_close(&dpb_dp, &numeric_p, REL, ABS, &format!("dp {name}"));
        }
    }

    #[test]
    fn boxminus_inverts_boxplus() {
        let mut rng = rng(41);
        let axis = Vector3::new(1.0, -2.0, 3.0).normalize();
        let v = Vector3::new(0.5, 5.0, -3.0);
        let mut cases: Vec<(String, Pose, Vector6<f64>)> = (0..1000)
            .map(|i| {
                let d = random_delta(&mut rng, PI - 1e-6, 5.0);
                (format!("random #{i}"), random_pose(&mut rng), d)
            })
            .collect();
        for (theta_name, theta) in [
            ("0", 0.0),
            ("1e-12", 1e-12),
            ("1e-8", 1e-8),
            ("pi - 1e-6", PI - 1e-6),
        ] {
            for (pose_name, pose) in edge_poses() {
                cases.push((
                    format!("δ angle {theta_name}, {pose_name}"),
                    pose,
                    delta(axis * theta, v),
                ));
            }
        }
        for (name, x, d) in cases {
            let back = x.boxplus(&d).boxminus(&x);
            assert!((back - d).amax() <= 1e-12, "{name}: {d} -> {back}");
            // The Jacobian of δ ↦ (x ⊞ δ) ⊟ x is the identity, not only its value. FD
            // rounding is ~ε·(|t| + |v|)/h, so keep |t|, |v| ≤ 1 there to stay below 1e-9.
            if d.fixed_rows::<3>(0).norm() < PI - 1e-3 {
                let (mut d, mut x) = (d, x);
                d.fixed_rows_mut::<3>(3).unscale_mut(5.0);
                x.translation.unscale_mut(2.0);
                let numeric = numeric_jacobian(|e: &Vector6<f64>| x.boxplus(e).boxminus(&x), &d);
                let id = nalgebra::Matrix6::identity();
                assert_jacobian_close(&id, &numeric, REL, ABS, &format!("d(x⊞δ⊟x)/dδ {name}"));
            }
        }
        for _ in 0..1000 {
            let (x, y) = (random_pose(&mut rng), random_pose(&mut rng));
            let z = x.boxplus(&y.boxminus(&x));
            assert!(z.rotation.angle_to(&y.rotation) <= 1e-14);
            assert!((z.translation - y.translation).norm() <= 1e-14);
        }
    }

    #[test]
    fn boxplus_keeps_the_quaternion_unit() {
        let mut rng = rng(42);
        let mut x = random_pose(&mut rng);
        let mut worst: f64 = 0.0;
        for _ in 0..10_000 {
            x = x.boxplus(&random_delta(&mut rng, 3.0 * PI, 1.0));
            worst = worst.max((x.rotation.into_inner().norm() - 1.0).abs());
        }
        assert!(worst < 1e-15, "| |q| − 1 | reached {worst:e}");
        let mut y = random_pose(&mut rng);
        for _ in 0..10_000 {
            y = random_pose(&mut rng) * y;
            worst = worst.max((y.rotation.into_inner().norm() - 1.0).abs());
        }
        assert!(
            worst < 1e-15,
            "| |q| − 1 | after composition reached {worst:e}"
        );
    }

    #[test]
    fn composition_and_inverse() {
        let mut rng = rng(43);
        for _ in 0..1000 {
            let (b_from_a, a_from_c) = (random_pose(&mut rng), random_pose(&mut rng));
            let p_c = test_support::vector(&mut rng, 3.0);
            let b_from_c = b_from_a * a_from_c;
            let expected = b_from_a.transform_point(&a_from_c.transform_point(&p_c));
            assert!((b_from_c.transform_point(&p_c) - expected).norm() <= 1e-14);
            assert_eq!(Mul::mul(&b_from_a, &a_from_c), b_from_c);
            let a_from_b = b_from_a.inverse();
            let round = a_from_b.transform_point(&b_from_a.transform_point(&p_c));
            assert!((round - p_c).norm() <= 1e-14);
            let id = b_from_a * a_from_b;
            assert!(id.rotation.angle() <= 1e-15 && id.translation.norm() <= 1e-14);
        }
    }

    #[test]
    fn array_round_trips_and_is_scalar_first() {
        let mut rng = rng(44);
        for _ in 0..1000 {
            let x = random_pose(&mut rng);
            let a = x.to_array();
            assert_eq!(a[0], x.rotation.w);
            assert_eq!(a[4..], *x.translation.as_slice());
            let back = Pose::from_slice(&a).unwrap();
            assert!((back.rotation.into_inner() - x.rotation.into_inner()).norm() <= 1e-15);
            assert_eq!(back.translation, x.translation);
        }
    }

    #[test]
    fn from_slice_rejects_bad_input() {
        let bad: [&[f64]; 5] = [
            &[1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            &[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            &[1.0, 0.0, 0.0, 0.0, 0.0, f64::NAN, 0.0],
            &[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, f64::NEG_INFINITY],
            &[0.3, 0.2, 0.1, 0.0, 0.0, 0.0, 0.0],
        ];
        for s in bad {
            assert!(
                matches!(Pose::from_slice(s), Err(Error::Invalid(_))),
                "{s:?}"
            );
        }
    }

    #[test]
    fn display_is_wxyz_then_translation() {
        let x = Pose::new(UnitQuaternion::identity(), Vector3::new(1.0, -2.5, 3.0));
        assert_eq!(x.to_string(), "q_wxyz [1, 0, 0, 0] t [1, -2.5, 3]");
        assert_eq!(
            format!("{x:.2}"),
            "q_wxyz [1.00, 0.00, 0.00, 0.00] t [1.00, -2.50, 3.00]"
        );
    }
}
