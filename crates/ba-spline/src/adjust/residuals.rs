//! The reprojection residuals of the three pose models, for [`ba_core::solver`].
//!
//! Every residual is `r = π_K(pose · X) − uv` (pixels; the engine divides by σ), with the pose
//! given by the model:
//!
//! ```text
//! PerFrameReprojection      blocks [pose_f, X, K]                      pose = pose_f
//! BSplineReprojection       blocks [Q_i..Q_i+3, c_j..c_j+3, X, K]       pose = segment_pose(Q, u_rot, c, u_pos)
//! NaturalSplineReprojection blocks [chunk_0 .. chunk_j, X, K]         pose = (q/|q|, t),
//!                                                                      p_c = Σ_m W[k, m] x[m·7 + c]
//! ```
//!
//! Jacobians are with respect to the blocks' tangents ([`ba_core::solver::residual`]): the pose
//! blocks use the left update `[ω, v]` of [`ba_core::conventions`], the B-spline's control
//! rotations its rotation part `φ`; control centres, points and intrinsics plain addition, the
//! natural-spline coefficient chunks are Euclidean. With `P = pose · X` and
//! `duv_dP` from the camera model:
//!
//! ```text
//! dr/dδ_pose     = duv_dP · [−[P]×, I₃]                          (2 × 6)
//! dr/dφ_k        = dr/dω · dω/dφ_k,   dr/dδc_k = dr/dv · dv/dδc_k   (crate::trajectory)
//! dr/dx[m·7 + c] = W[k, m] · (dr/dδ_pose · dpose_dparams)[:, c]   (crate::natural_trajectory)
//! dr/dX          = duv_dP · R,     dr/dK = duv_dparams
//! ```

// Index loops over the chunk blocks read like the formulas they implement.
#![allow(clippy::needless_range_loop)]

use ba_core::camera::Camera;
use ba_core::geometry::Pose;
use ba_core::geometry::quaternion::quat_from_block;
use ba_core::solver::{Residual, write_row_major};
use nalgebra::{Matrix2x6, UnitQuaternion, Vector2, Vector3};

use crate::natural_trajectory::pose_from_params_with_jacobian;
use crate::trajectory::{segment_pose, segment_pose_with_jacobians};

/// Projection of a world point through a pose, with what the residuals chain.
struct Projected {
    residual: Vector2<f64>,
    duv_dpose: Matrix2x6<f64>,
    duv_dpw: nalgebra::Matrix2x3<f64>,
}

/// `r = π_K(pose · X) − uv`; writes `dr/dK` into `dintr` when given; `None` when the point
/// does not project or the intrinsics are invalid.
fn project(
    camera: &Camera,
    intrinsics: &[f64],
    pose: &Pose,
    xyz: &[f64],
    uv: &Vector2<f64>,
    dintr: Option<&mut [f64]>,
    want_jacobians: bool,
) -> Option<Projected> {
    let camera = camera.with_params(intrinsics).ok()?;
    let pw = Vector3::new(xyz[0], xyz[1], xyz[2]);
    if !want_jacobians {
        let uv_hat = camera.project(&pose.transform_point(&pw))?;
        return Some(Projected {
            residual: uv_hat - uv,
            duv_dpose: Matrix2x6::zeros(),
            duv_dpw: nalgebra::Matrix2x3::zeros(),
        });
    }
    let (p_cam, dpc_ddelta, dpc_dpw) = pose.transform_point_with_jacobians(&pw);
    let mut scratch = [0.0; 2 * 16];
    let n = 2 * camera.num_params();
    let buffer: &mut [f64] = match dintr {
        Some(b) => b,
        None => scratch.get_mut(..n)?,
    };
    let (uv_hat, duv_dp) = camera.project_with_jacobians(&p_cam, buffer).ok()??;
    Some(Projected {
        residual: uv_hat - uv,
        duv_dpose: duv_dp * dpc_ddelta,
        duv_dpw: duv_dp * dpc_dpw,
    })
}

fn write_residual(p: &Projected, residual: &mut [f64]) {
    residual[0] = p.residual.x;
    residual[1] = p.residual.y;
}

/// Per-frame bundle adjustment: blocks `[cam_from_world, point, intrinsics]`.
#[derive(Debug, Clone)]
pub struct PerFrameReprojection {
    /// The camera model (its parameters come from the intrinsics block).
    pub camera: Camera,
    /// The measurement in pixels.
    pub uv_px: Vector2<f64>,
}

impl Residual for PerFrameReprojection {
    fn dim(&self) -> usize {
        2
    }

    fn evaluate(
        &self,
        params: &[&[f64]],
        residual: &mut [f64],
        jacobians: &mut [Option<&mut [f64]>],
    ) -> bool {
        let pose = Pose::from_block(params[0]);
        let want = jacobians.iter().any(Option::is_some);
        let Some(p) = project(
            &self.camera,
            params[2],
            &pose,
            params[1],
            &self.uv_px,
            jacobians[2].as_deref_mut(),
            want,
        ) else {
            return false;
        };
        write_residual(&p, residual);
        if let Some(j) = jacobians[0].as_deref_mut() {
            write_row_major(&p.duv_dpose, j);
        }
        if let Some(j) = jacobians[1].as_deref_mut() {
            write_row_major(&p.duv_dpw, j);
        }
        true
    }
}

/// B-spline trajectory: blocks `[rotation i, …, i+3, centre j, …, j+3, point, intrinsics]`,
/// the frame at normalised time `u_rot` of rotation segment `i` and `u_pos` of position
/// segment `j`.
#[derive(Debug, Clone)]
pub struct BSplineReprojection {
    /// The camera model.
    pub camera: Camera,
    /// The measurement in pixels.
    pub uv_px: Vector2<f64>,
    /// Normalised time of the frame in its rotation segment, `u ∈ [0, 1]`.
    pub u_rot: f64,
    /// Normalised time of the frame in its position segment, `u ∈ [0, 1]`.
    pub u_pos: f64,
}

impl Residual for BSplineReprojection {
    fn dim(&self) -> usize {
        2
    }

    fn evaluate(
        &self,
        params: &[&[f64]],
        residual: &mut [f64],
        jacobians: &mut [Option<&mut [f64]>],
    ) -> bool {
        let rotations: [UnitQuaternion<f64>; 4] =
            std::array::from_fn(|m| quat_from_block(params[m]));
        let centres: [Vector3<f64>; 4] = std::array::from_fn(|m| {
            let c = params[4 + m];
            Vector3::new(c[0], c[1], c[2])
        });
        let want = jacobians.iter().any(Option::is_some);
        let (pose, dpose) = if want {
            let (pose, j) =
                segment_pose_with_jacobians(&rotations, self.u_rot, &centres, self.u_pos);
            (pose, Some(j))
        } else {
            (
                segment_pose(&rotations, self.u_rot, &centres, self.u_pos),
                None,
            )
        };
        let Some(p) = project(
            &self.camera,
            params[9],
            &pose,
            params[8],
            &self.uv_px,
            jacobians[9].as_deref_mut(),
            want,
        ) else {
            return false;
        };
        write_residual(&p, residual);
        let Some(dpose) = dpose else {
            return true;
        };
        let dr_domega = p.duv_dpose.fixed_view::<2, 3>(0, 0).into_owned();
        let dr_dv = p.duv_dpose.fixed_view::<2, 3>(0, 3).into_owned();
        for m in 0..4 {
            if let Some(j) = jacobians[m].as_deref_mut() {
                write_row_major(&(dr_domega * dpose.domega_drotation[m]), j);
            }
            if let Some(j) = jacobians[4 + m].as_deref_mut() {
                write_row_major(&(dr_dv * dpose.dv_dcentre[m]), j);
            }
        }
        if let Some(j) = jacobians[8].as_deref_mut() {
            write_row_major(&p.duv_dpw, j);
        }
        true
    }
}

/// Natural-spline trajectory (seed 000): blocks `[chunk 0, …, chunk J, point, intrinsics]`
/// where chunk `j` holds the coefficient positions `chunk_starts[j] .. chunk_starts[j + 1]`
/// (7 channels each, coefficient-major as in [`crate::natural`]).
#[derive(Debug, Clone)]
pub struct NaturalSplineReprojection {
    /// The camera model.
    pub camera: Camera,
    /// The measurement in pixels.
    pub uv_px: Vector2<f64>,
    /// `W[k, m]` for the coefficient positions `m` this frame depends on (a prefix).
    pub weights: Vec<f64>,
    /// First coefficient position of each chunk the residual touches, and one past the last.
    pub chunk_starts: Vec<usize>,
}

/// Channels of the natural-spline pose.
const CHANNELS: usize = 7;

impl Residual for NaturalSplineReprojection {
    fn dim(&self) -> usize {
        2
    }

    fn evaluate(
        &self,
        params: &[&[f64]],
        residual: &mut [f64],
        jacobians: &mut [Option<&mut [f64]>],
    ) -> bool {
        let chunks = self.chunk_starts.len() - 1;
        let mut values = [0.0; CHANNELS];
        for j in 0..chunks {
            let start = self.chunk_starts[j];
            for m in start..self.chunk_starts[j + 1] {
                let w = self.weights.get(m).copied().unwrap_or(0.0);
                for (c, v) in values.iter_mut().enumerate() {
                    *v += w * params[j][(m - start) * CHANNELS + c];
                }
            }
        }
        let Ok((pose, dpose_dparams)) = pose_from_params_with_jacobian(&values) else {
            return false;
        };
        let want = jacobians.iter().any(Option::is_some);
        let Some(p) = project(
            &self.camera,
            params[chunks + 1],
            &pose,
            params[chunks],
            &self.uv_px,
            jacobians[chunks + 1].as_deref_mut(),
            want,
        ) else {
            return false;
        };
        write_residual(&p, residual);
        let duv_dparams = p.duv_dpose * dpose_dparams;
        for j in 0..chunks {
            let Some(jac) = jacobians[j].as_deref_mut() else {
                continue;
            };
            let start = self.chunk_starts[j];
            let cols = (self.chunk_starts[j + 1] - start) * CHANNELS;
            for m in start..self.chunk_starts[j + 1] {
                let w = self.weights.get(m).copied().unwrap_or(0.0);
                for c in 0..CHANNELS {
                    let col = (m - start) * CHANNELS + c;
                    for r in 0..2 {
                        jac[r * cols + col] = w * duv_dparams[(r, c)];
                    }
                }
            }
        }
        if let Some(j) = jacobians[chunks].as_deref_mut() {
            write_row_major(&p.duv_dpw, j);
        }
        true
    }
}
