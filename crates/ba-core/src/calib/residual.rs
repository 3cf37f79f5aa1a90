//! The reprojection residual of a known target point, for the engine.
//!
//! Blocks: the camera's intrinsics (`N` values, Euclidean), its `rig_from_camera` (a pose,
//! absent for the reference camera, whose frame is the rig frame) and the frame's
//! `rig_from_target` (a pose, eliminated by the Schur complement).
//! ```text
//! X_rig = R_t X + t_t                     (rig_from_target, X the target point)
//! X_cam = R_cᵀ (X_rig − t_c)              (camera_from_rig = rig_from_camera⁻¹)
//! r     = π(X_cam; intrinsics) − uv
//! ```
//! With the left perturbations of [`crate::conventions`], `(R, t) ⊞ [ω, v] = (Exp(ω)R, Exp(ω)t + v)`:
//! ```text
//! dX_cam/dδ_target = R_cᵀ · [−[X_rig]×, I]
//! dX_cam/dδ_camera = [R_cᵀ [X_rig]×, −R_cᵀ]
//!     (R_cᵀ Exp(−ω)(X_rig − Exp(ω)t_c − v) = X_cam + R_cᵀ[X_rig]× ω − R_cᵀ v + O(δ²))
//! dr/dδ = duv_dp · dX_cam/dδ,    dr/dintrinsics = duv_dparams
//! ```

use nalgebra::{Matrix3, Matrix3x6, Vector2, Vector3};

use crate::camera::CameraModel;
use crate::geometry::Pose;
use crate::geometry::skew::skew;
use crate::solver::{Residual, write_row_major};

/// Reprojection of one target point by a camera of model `C` (`N` intrinsics).
#[derive(Debug, Clone, Copy)]
pub struct TargetReprojection<C: CameraModel<N>, const N: usize> {
    /// The model's constants (the image geometry of `photogrammetric`).
    pub constants: C::Constants,
    /// The point in the target frame.
    pub point: Vector3<f64>,
    /// The measured pixel.
    pub uv: Vector2<f64>,
    /// Whether the residual has a `rig_from_camera` block (not the reference camera).
    pub has_extrinsics: bool,
}

impl<C: CameraModel<N>, const N: usize> TargetReprojection<C, N> {
    /// The camera-frame point and the rotation `R_cᵀ` from the blocks' values.
    fn camera_point(&self, params: &[&[f64]]) -> (Vector3<f64>, Vector3<f64>, Matrix3<f64>) {
        let Pose {
            rotation: q_t,
            translation: t_t,
        } = Pose::from_block(params[params.len() - 1]);
        let x_rig = q_t * self.point + t_t;
        if self.has_extrinsics {
            let Pose {
                rotation: q_c,
                translation: t_c,
            } = Pose::from_block(params[1]);
            let rct = q_c.inverse().to_rotation_matrix().into_inner();
            (rct * (x_rig - t_c), x_rig, rct)
        } else {
            (x_rig, x_rig, Matrix3::identity())
        }
    }
}

impl<C, const N: usize> Residual for TargetReprojection<C, N>
where
    C: CameraModel<N> + Send + Sync,
    C::Constants: Send + Sync,
{
    fn dim(&self) -> usize {
        2
    }

    fn evaluate(
        &self,
        params: &[&[f64]],
        residual: &mut [f64],
        jacobians: &mut [Option<&mut [f64]>],
    ) -> bool {
        let Ok(camera) = C::from_constants_and_params(self.constants, params[0]) else {
            return false;
        };
        let (x_cam, x_rig, rct) = self.camera_point(params);
        let wants_jacobians = jacobians.iter().any(Option::is_some);
        if !wants_jacobians {
            let Some(uv) = camera.project(&x_cam) else {
                return false;
            };
            residual[0] = uv.x - self.uv.x;
            residual[1] = uv.y - self.uv.y;
            return true;
        }
        let Some(proj) = camera.project_with_jacobians(&x_cam) else {
            return false;
        };
        residual[0] = proj.uv.x - self.uv.x;
        residual[1] = proj.uv.y - self.uv.y;
        let duv_dxcam = proj.duv_dp;
        let last = jacobians.len() - 1;
        if let Some(j) = jacobians[0].as_deref_mut() {
            proj.write_duv_dparams_row_major(j);
        }
        if let Some(j) = jacobians[last].as_deref_mut() {
            let mut dx_dtarget = Matrix3x6::zeros();
            dx_dtarget
                .fixed_view_mut::<3, 3>(0, 0)
                .copy_from(&(-rct * skew(&x_rig)));
            dx_dtarget.fixed_view_mut::<3, 3>(0, 3).copy_from(&rct);
            write_row_major(&(duv_dxcam * dx_dtarget), j);
        }
        if self.has_extrinsics {
            if let Some(j) = jacobians[1].as_deref_mut() {
                let mut dx_dcamera = Matrix3x6::zeros();
                dx_dcamera
                    .fixed_view_mut::<3, 3>(0, 0)
                    .copy_from(&(rct * skew(&x_rig)));
                dx_dcamera.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-rct));
                write_row_major(&(duv_dxcam * dx_dcamera), j);
            }
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{Brown, ImageGeometry, Photogrammetric, Pinhole};
    use crate::solver::Manifold;
    use crate::testing::{assert_dyn_jacobian_close, numeric_jacobian_dyn, rng};
    use nalgebra::{DMatrix, DVector, UnitQuaternion};
    use rand::Rng;

    /// Random valid inputs: a target pose 0.5–3 m in front of a rig camera, a point on the
    /// target near its origin, a camera pose a few decimetres from the rig origin.
    fn random_blocks(r: &mut impl Rng, extr: bool) -> (Vec<Vec<f64>>, Vector3<f64>) {
        let rot = |r: &mut dyn rand::RngCore, a: f64| {
            UnitQuaternion::from_scaled_axis(Vector3::new(
                rand::Rng::random_range(r, -a..a),
                rand::Rng::random_range(r, -a..a),
                rand::Rng::random_range(r, -a..a),
            ))
        };
        let rig_from_camera = if extr {
            Pose::new(
                rot(r, 0.2),
                Vector3::new(
                    r.random_range(-0.3..0.3),
                    r.random_range(-0.1..0.1),
                    r.random_range(-0.1..0.1),
                ),
            )
        } else {
            Pose::identity()
        };
        let rig_from_target = Pose::new(
            rot(r, 0.8),
            rig_from_camera.transform_point(&Vector3::new(
                r.random_range(-0.2..0.2),
                r.random_range(-0.2..0.2),
                r.random_range(0.5..3.0),
            )),
        );
        let point = Vector3::new(
            r.random_range(-0.1..0.1),
            r.random_range(-0.1..0.1),
            r.random_range(-0.05..0.05),
        );
        let mut blocks = vec![rig_from_target.to_array().to_vec()];
        if extr {
            blocks.insert(0, rig_from_camera.to_array().to_vec());
        }
        (blocks, point)
    }

    /// `r(x ⊞ δ)` for every block, differentiated at δ = 0 against the analytic Jacobians.
    fn check_model<C, const N: usize>(
        camera: &C,
        param_scales: &[f64; N],
        r: &mut impl Rng,
        extr: bool,
    ) where
        C: CameraModel<N> + Send + Sync,
        C::Constants: Send + Sync,
    {
        let (poses, point) = random_blocks(r, extr);
        let intr = camera.params().as_slice().to_vec();
        let mut blocks = vec![intr];
        blocks.extend(poses);
        let res = TargetReprojection::<C, N> {
            constants: camera.constants(),
            point,
            uv: Vector2::new(320.0, 240.0),
            has_extrinsics: extr,
        };
        let manifolds: Vec<Manifold> = (0..blocks.len())
            .map(|k| {
                if k == 0 {
                    Manifold::Euclidean
                } else {
                    Manifold::Pose
                }
            })
            .collect();
        let tangent: Vec<usize> = blocks
            .iter()
            .zip(&manifolds)
            .map(|(b, m)| m.tangent_dim(b.len()))
            .collect();
        let eval = |vals: &[Vec<f64>], jac: bool| {
            let refs: Vec<&[f64]> = vals.iter().map(Vec::as_slice).collect();
            let mut out = [0.0; 2];
            let mut bufs: Vec<Vec<f64>> = tangent.iter().map(|&t| vec![0.0; 2 * t]).collect();
            let ok = {
                let mut slots: Vec<Option<&mut [f64]>> = bufs
                    .iter_mut()
                    .map(|b| if jac { Some(b.as_mut_slice()) } else { None })
                    .collect();
                res.evaluate(&refs, &mut out, &mut slots)
            };
            assert!(ok, "residual must evaluate at valid inputs");
            (out, bufs)
        };
        let (value, analytic) = eval(&blocks, true);
        let (value_only, _) = eval(&blocks, false);
        assert_eq!(value, value_only, "value with and without Jacobians");
        // The output's rounding scale, as in the camera checks (camera/check.rs): evaluating
        // uv rounds it by ε‖uv‖ and rounding the camera-frame point moves it by
        // ε‖duv_dp‖‖p‖; both Jacobians are divided by it, so the absolute tolerance is
        // relative to the output's scale and the relative tolerance is unchanged.
        let refs: Vec<&[f64]> = blocks.iter().map(Vec::as_slice).collect();
        let (x_cam, _, _) = res.camera_point(&refs);
        let proj = camera.project_with_jacobians(&x_cam).unwrap();
        let out = proj
            .uv
            .amax()
            .max(proj.duv_dp.amax() * x_cam.amax())
            .max(1.0);
        for k in 0..blocks.len() {
            let n = tangent[k];
            let a = DMatrix::from_row_slice(2, n, &analytic[k]);
            // The intrinsics are differentiated in scaled parameters θ = D θ̃ with D their
            // natural sizes (as in camera/check.rs): the step 1e-6 is then relative to each
            // parameter's size, and J·D is compared (scaling a column scales analytic and
            // numeric entries alike). Pose blocks: D = 1 (radians and metres).
            let scale: Vec<f64> = if k == 0 {
                param_scales.to_vec()
            } else {
                vec![1.0; n]
            };
            let f = |d: &DVector<f64>| {
                let mut vals = blocks.clone();
                let mut moved = vec![0.0; blocks[k].len()];
                let step: Vec<f64> = d.iter().zip(&scale).map(|(x, s)| x * s).collect();
                manifolds[k].plus(&blocks[k], &step, &mut moved);
                vals[k] = moved;
                let (v, _) = eval(&vals, false);
                DVector::from_row_slice(&v)
            };
            let numeric = numeric_jacobian_dyn(f, &DVector::zeros(n)) / out;
            let scaled = DMatrix::from_fn(2, n, |r, c| a[(r, c)] * scale[c] / out);
            assert_dyn_jacobian_close(&scaled, &numeric, 1e-6, 1e-9, &format!("block {k} / {out}"));
        }
    }

    #[test]
    fn jacobians_match_finite_differences_for_every_model() {
        let mut r = rng(7101);
        for i in 0..1000 {
            let extr = i % 2 == 0;
            let fx = r.random_range(400.0..1500.0);
            let pin = Pinhole::from_params(&[
                fx,
                fx * r.random_range(0.95..1.05),
                r.random_range(250.0..400.0),
                r.random_range(200.0..280.0),
            ])
            .unwrap();
            check_model(&pin, &[1.0; 4], &mut r, extr);
            let brown = Brown::from_params(&[
                fx,
                fx * r.random_range(0.95..1.05),
                r.random_range(250.0..400.0),
                r.random_range(200.0..280.0),
                r.random_range(-0.3..0.1),
                r.random_range(-0.1..0.1),
                r.random_range(-0.05..0.05),
                r.random_range(-0.002..0.002),
                r.random_range(-0.002..0.002),
            ])
            .unwrap();
            check_model(&brown, &[1.0; 9], &mut r, extr);
            let geometry = ImageGeometry::try_new(3000, 2400, Some(0.001)).unwrap();
            let f = r.random_range(1.0..1.5);
            let photo = Photogrammetric::from_constants_and_params(
                geometry,
                &[
                    r.random_range(-0.3..0.3),
                    r.random_range(-0.3..0.3),
                    f,
                    r.random_range(-0.02..0.02),
                    r.random_range(-0.001..0.001),
                    r.random_range(-1e-4..1e-4),
                    r.random_range(-0.005..0.005),
                    r.random_range(-0.005..0.005),
                ],
            )
            .unwrap();
            // Natural sizes in plane units: x0, y0 a pixel, f itself, K_k = 1/R^(2k) and
            // P = 1/R with R the half-diagonal of the image plane (so K_k R^(2k) ~ 1).
            let rr = 0.001 * (3000.0_f64.powi(2) + 2400.0_f64.powi(2)).sqrt() / 2.0;
            let scales = [
                0.001,
                0.001,
                f,
                rr.powi(-2),
                rr.powi(-4),
                rr.powi(-6),
                1.0 / rr,
                1.0 / rr,
            ];
            check_model(&photo, &scales, &mut r, extr);
        }
    }

    #[test]
    fn a_point_behind_the_camera_or_bad_intrinsics_do_not_evaluate() {
        let res = TargetReprojection::<Pinhole, 4> {
            constants: (),
            point: Vector3::new(0.0, 0.0, 0.0),
            uv: Vector2::zeros(),
            has_extrinsics: false,
        };
        let behind = Pose::new(UnitQuaternion::identity(), Vector3::new(0.0, 0.0, -1.0));
        let intr = [500.0, 500.0, 320.0, 240.0];
        let pose = behind.to_array();
        let mut out = [0.0; 2];
        assert!(!res.evaluate(&[&intr, &pose], &mut out, &mut [None, None]));
        let front = Pose::new(UnitQuaternion::identity(), Vector3::new(0.0, 0.0, 1.0)).to_array();
        let bad = [-500.0, 500.0, 320.0, 240.0];
        assert!(!res.evaluate(&[&bad, &front], &mut out, &mut [None, None]));
        assert!(res.evaluate(&[&intr, &front], &mut out, &mut [None, None]));
        assert_eq!(out, [0.0 + 320.0, 240.0]);
    }
}
