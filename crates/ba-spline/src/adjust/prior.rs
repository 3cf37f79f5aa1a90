//! An optional motion prior of the B-spline model: Gaussian residuals on the trajectory's
//! angular and linear acceleration at the interior controls.
//!
//! For three consecutive control rotations `Q_{k−1}, Q_k, Q_{k+1}` (`cam_from_world`, rotation
//! knot spacing `Δt_r`) and three consecutive control centres `c_{k−1}, c_k, c_{k+1}` (world
//! frame, position knot spacing `Δt_p`):
//!
//! ```text
//! d_j     = Log(Q_{j+1} Q_jᵀ)                         rotation from control j to j+1 (rad);
//!                                                     its axis is the same in cam_j and cam_{j+1}
//! r_rot   = (d_k − d_{k−1}) / (Δt_r² σ_α)             angular acceleration in camera k's axes
//! r_pos   = (c_{k+1} − 2 c_k + c_{k−1}) / (Δt_p² σ_a)  linear acceleration of the centre (world)
//! ```
//!
//! For a Euclidean uniform cubic B-spline `c_{k+1} − 2c_k + c_{k−1}` over `Δt²` is exactly the
//! curve's second derivative at the knot where control `k` weighs most; on SO(3) the same
//! holds to first order. `σ_a` (m/s², the data's length unit) and `σ_α` (rad/s²) are standard
//! deviations per axis, so each residual is `N(0, I₃)` under the prior: a proper Gaussian on
//! the acceleration at every interior knot. The residuals are built with σ = 1 (the scaling is
//! inside) and the trivial loss.
//!
//! Jacobians with respect to the left update `Q ⊞ ω = Exp(ω) Q` of the rotations and plain
//! addition on the centres: `Log(Exp(ω) D)` moves by `J_l⁻¹(d) ω` and `Log(D Exp(−ω))` by
//! `−J_r⁻¹(d) ω`:
//!
//! ```text
//! dr_rot/dω_{k+1} =  J_l⁻¹(d_k)                 / (Δt_r² σ_α)
//! dr_rot/dω_k     = −(J_r⁻¹(d_k) + J_l⁻¹(d_{k−1})) / (Δt_r² σ_α)
//! dr_rot/dω_{k−1} =  J_r⁻¹(d_{k−1})             / (Δt_r² σ_α)
//! dr_pos/dc_j     =  w_j I₃                     / (Δt_p² σ_a),   w = (1, −2, 1)
//! ```
//!
//! The prior is invariant to a rotation and translation of the world (the gauge's first
//! control stays where it is) and adds information the images do not hold; it is off unless
//! asked for.

use ba_core::geometry::so3;
use ba_core::solver::{Residual, write_row_major};
use ba_core::{Error, Result};
use nalgebra::{Matrix3, UnitQuaternion, Vector3};

use ba_core::geometry::quaternion::quat_from_block;

/// The standard deviations of the motion prior.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionPrior {
    /// Linear acceleration σ per axis, the data's length unit per s² (m/s²).
    pub sigma_acc: f64,
    /// Angular acceleration σ per axis, rad/s².
    pub sigma_angacc: f64,
}

impl MotionPrior {
    /// Parses `SIGMA_ACC[,SIGMA_ANGACC]` (m/s², rad/s²); one value sets both.
    pub fn parse(s: &str) -> Result<Self> {
        let values: Vec<&str> = s.split(',').map(str::trim).collect();
        let parse = |x: &str| -> Result<f64> {
            match x.parse::<f64>() {
                Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
                _ => Err(Error::invalid_argument(
                    "motion prior",
                    format!("`{x}` is not a standard deviation > 0"),
                )),
            }
        };
        match values.as_slice() {
            [a] => {
                let a = parse(a)?;
                Ok(MotionPrior {
                    sigma_acc: a,
                    sigma_angacc: a,
                })
            }
            [a, b] => Ok(MotionPrior {
                sigma_acc: parse(a)?,
                sigma_angacc: parse(b)?,
            }),
            _ => Err(Error::invalid_argument(
                format!("motion prior `{s}`"),
                "expected SIGMA_ACC[,SIGMA_ANGACC]",
            )),
        }
    }
}

/// The angular-acceleration residual on control rotations `[k−1, k, k+1]` (see the
/// [module documentation](self)).
#[derive(Debug, Clone, Copy)]
pub struct AngularAccelerationPrior {
    /// Rotation knot spacing `Δt_r`, seconds.
    pub knot_spacing_s: f64,
    /// Angular acceleration σ per axis, rad/s².
    pub sigma: f64,
}

impl Residual for AngularAccelerationPrior {
    fn dim(&self) -> usize {
        3
    }

    fn evaluate(
        &self,
        params: &[&[f64]],
        residual: &mut [f64],
        jacobians: &mut [Option<&mut [f64]>],
    ) -> bool {
        let q: [UnitQuaternion<f64>; 3] = std::array::from_fn(|j| quat_from_block(params[j]));
        let d0 = so3::log(&(q[1] * q[0].inverse()));
        let d1 = so3::log(&(q[2] * q[1].inverse()));
        let scale = 1.0 / (self.knot_spacing_s * self.knot_spacing_s * self.sigma);
        residual.copy_from_slice(((d1 - d0) * scale).as_slice());
        if jacobians.iter().all(Option::is_none) {
            return true;
        }
        let drot = [
            so3::right_jacobian_inverse(&d0) * scale,
            -(so3::right_jacobian_inverse(&d1) + so3::left_jacobian_inverse(&d0)) * scale,
            so3::left_jacobian_inverse(&d1) * scale,
        ];
        for (j, jac) in jacobians.iter_mut().enumerate() {
            if let Some(jac) = jac.as_deref_mut() {
                write_row_major(&drot[j], jac);
            }
        }
        true
    }
}

/// The linear-acceleration residual on control centres `[k−1, k, k+1]` (see the
/// [module documentation](self)).
#[derive(Debug, Clone, Copy)]
pub struct LinearAccelerationPrior {
    /// Position knot spacing `Δt_p`, seconds.
    pub knot_spacing_s: f64,
    /// Linear acceleration σ per axis, the data's length unit per s².
    pub sigma: f64,
}

impl Residual for LinearAccelerationPrior {
    fn dim(&self) -> usize {
        3
    }

    fn evaluate(
        &self,
        params: &[&[f64]],
        residual: &mut [f64],
        jacobians: &mut [Option<&mut [f64]>],
    ) -> bool {
        let c: [Vector3<f64>; 3] =
            std::array::from_fn(|j| Vector3::new(params[j][0], params[j][1], params[j][2]));
        let scale = 1.0 / (self.knot_spacing_s * self.knot_spacing_s * self.sigma);
        residual.copy_from_slice(((c[2] - c[1] * 2.0 + c[0]) * scale).as_slice());
        let w = [1.0, -2.0, 1.0];
        for (j, jac) in jacobians.iter_mut().enumerate() {
            if let Some(jac) = jac.as_deref_mut() {
                write_row_major(&(Matrix3::identity() * (w[j] * scale)), jac);
            }
        }
        true
    }
}
