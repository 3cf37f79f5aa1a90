//! The update `x ⊞ δ` of a parameter block (see [`crate::conventions`]).
//!
//! ```text
//! Euclidean:  x ⊞ δ = x + δ                                   (tangent dim = ambient dim)
//! Pose:       x = [qw, qx, qy, qz, tx, ty, tz, e_0 .. e_k]      (tangent dim = ambient dim − 1)
//!             δ = [ω, v, d_0 .. d_k]
//!             (q, t, e) ⊞ δ = (Exp(ω)·q, Exp(ω)·t + v, e + d)
//! Rotation:   x = [qw, qx, qy, qz]                              (tangent dim = 3)
//!             δ = ω,   q ⊞ δ = Exp(ω)·q
//! ```
//! The pose part is the left perturbation of the whole pose that `conventions.rs` defines, so
//! for `X_b = R X_a + t` the derivative at `δ = 0` is `dX_b/dδ = [−[X_b]×, I₃]`. Trailing
//! Euclidean coordinates let one block carry a pose and its intrinsics (a BAL camera is
//! `[q, t, f, k1, k2]`, tangent `[ω, v, f, k1, k2]`), so the reduced camera system has one
//! 9 × 9 block per camera instead of four smaller ones.

use nalgebra::{UnitQuaternion, Vector3};

/// How a block's ambient values move along its tangent vector.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Manifold {
    /// Plain addition.
    Euclidean,
    /// A pose `[qw, qx, qy, qz, tx, ty, tz]` (unit quaternion, scalar first) followed by any
    /// number of Euclidean coordinates; tangent `[ω, v, …]`, left perturbation.
    Pose,
    /// A rotation `[qw, qx, qy, qz]` (unit quaternion, scalar first); tangent `ω`, left
    /// perturbation (the rotation part of [`Manifold::Pose`]).
    Rotation,
}

impl Manifold {
    /// Smallest ambient size the manifold accepts.
    pub fn min_ambient(self) -> usize {
        match self {
            Manifold::Euclidean => 1,
            Manifold::Pose => 7,
            Manifold::Rotation => 4,
        }
    }

    /// Tangent dimension of a block with `ambient` values.
    pub fn tangent_dim(self, ambient: usize) -> usize {
        match self {
            Manifold::Euclidean => ambient,
            Manifold::Pose => ambient - 1,
            Manifold::Rotation => 3,
        }
    }

    /// Writes `x ⊞ delta` into `out` (all three slices sized for this block).
    pub fn plus(self, x: &[f64], delta: &[f64], out: &mut [f64]) {
        match self {
            Manifold::Euclidean => {
                for ((o, a), d) in out.iter_mut().zip(x).zip(delta) {
                    *o = a + d;
                }
            }
            Manifold::Pose => {
                let q = crate::geometry::quaternion::quat_from_block(x);
                let dq = exp_so3(&Vector3::new(delta[0], delta[1], delta[2]));
                let t = Vector3::new(x[4], x[5], x[6]);
                let q_new = dq * q;
                let t_new = dq * t + Vector3::new(delta[3], delta[4], delta[5]);
                out[0] = q_new.w;
                out[1] = q_new.i;
                out[2] = q_new.j;
                out[3] = q_new.k;
                out[4] = t_new.x;
                out[5] = t_new.y;
                out[6] = t_new.z;
                for ((o, a), d) in out[7..].iter_mut().zip(&x[7..]).zip(&delta[6..]) {
                    *o = a + d;
                }
            }
            Manifold::Rotation => {
                let q = crate::geometry::quaternion::quat_from_block(x);
                let q_new = exp_so3(&Vector3::new(delta[0], delta[1], delta[2])) * q;
                out[0] = q_new.w;
                out[1] = q_new.i;
                out[2] = q_new.j;
                out[3] = q_new.k;
            }
        }
    }

    /// Checks that `values` are a valid point of the manifold (finite; unit quaternion to 1e-6).
    pub fn validate(self, values: &[f64]) -> Result<(), String> {
        if values.len() < self.min_ambient() {
            return Err(format!(
                "needs at least {} values, got {}",
                self.min_ambient(),
                values.len()
            ));
        }
        if let Some(i) = values.iter().position(|v| !v.is_finite()) {
            return Err(format!("value {i} is not finite"));
        }
        if self == Manifold::Rotation && values.len() != 4 {
            return Err(format!("a rotation has 4 values, got {}", values.len()));
        }
        if matches!(self, Manifold::Pose | Manifold::Rotation) {
            let n2: f64 = values[..4].iter().map(|v| v * v).sum();
            if (n2.sqrt() - 1.0).abs() > 1e-6 {
                return Err(format!("quaternion norm is {}, not 1", n2.sqrt()));
            }
        }
        Ok(())
    }
}

/// `Exp(ω)` as a unit quaternion.
fn exp_so3(omega: &Vector3<f64>) -> UnitQuaternion<f64> {
    crate::geometry::so3::exp(omega)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pose_plus_is_left_perturbation() {
        let q = UnitQuaternion::from_euler_angles(0.3, -0.2, 0.9);
        let x = [q.w, q.i, q.j, q.k, 1.0, 2.0, 3.0, 500.0];
        let d = [0.01, -0.02, 0.03, 0.1, 0.2, 0.3, 4.0];
        let mut out = [0.0; 8];
        Manifold::Pose.plus(&x, &d, &mut out);
        let dq = UnitQuaternion::from_scaled_axis(Vector3::new(0.01, -0.02, 0.03));
        let expect_q = dq * q;
        let expect_t = dq * Vector3::new(1.0, 2.0, 3.0) + Vector3::new(0.1, 0.2, 0.3);
        assert!((out[0] - expect_q.w).abs() < 1e-15);
        assert!((out[3] - expect_q.k).abs() < 1e-15);
        assert!((out[4] - expect_t.x).abs() < 1e-14);
        assert!((out[6] - expect_t.z).abs() < 1e-14);
        assert_eq!(out[7], 504.0);
        assert_eq!(Manifold::Pose.tangent_dim(8), 7);
    }

    #[test]
    fn rotation_plus_is_left_perturbation() {
        let q = UnitQuaternion::from_euler_angles(-0.7, 0.4, 2.1);
        let d = [0.02, 0.01, -0.05];
        let mut out = [0.0; 4];
        Manifold::Rotation.plus(&[q.w, q.i, q.j, q.k], &d, &mut out);
        let want = UnitQuaternion::from_scaled_axis(Vector3::new(0.02, 0.01, -0.05)) * q;
        for (o, w) in out.iter().zip([want.w, want.i, want.j, want.k]) {
            assert!((o - w).abs() < 1e-15);
        }
        assert_eq!(Manifold::Rotation.tangent_dim(4), 3);
        assert!(Manifold::Rotation.validate(&[1.0, 0.0, 0.0, 0.0]).is_ok());
        assert!(
            Manifold::Rotation
                .validate(&[1.0, 0.0, 0.0, 0.0, 0.0])
                .is_err()
        );
        assert!(Manifold::Rotation.validate(&[0.5, 0.0, 0.0, 0.0]).is_err());
    }

    #[test]
    fn validate_rejects_bad_quaternion() {
        assert!(
            Manifold::Pose
                .validate(&[2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
                .is_err()
        );
        assert!(Manifold::Pose.validate(&[1.0, 0.0, 0.0]).is_err());
        assert!(Manifold::Euclidean.validate(&[f64::NAN]).is_err());
        assert!(Manifold::Euclidean.validate(&[1.0]).is_ok());
    }
}
