//! [`TriangulationCamera`] for the camera models of [`crate::camera`]: every statically typed
//! [`Composed`] model (so [`crate::camera::Pinhole`], [`crate::camera::Brown`],
//! [`crate::camera::Photogrammetric`], [`crate::camera::Bal`], every model of
//! [`crate::camera::registry`]) and the dynamic [`Camera`].
//! Each call forwards to the model's own `project_with_jacobians` / `unproject`.

use nalgebra::{Matrix2x3, Vector2, Vector3};

use super::observation::TriangulationCamera;
use crate::camera::registry::dispatch;
use crate::camera::{AffineMap, Camera, CameraModel, Composed, DistortionMap, ProjectionMap};

impl<P, D, A, const N: usize> TriangulationCamera for Composed<P, D, A, N>
where
    P: ProjectionMap,
    D: DistortionMap,
    A: AffineMap,
{
    fn param_count(&self) -> usize {
        N
    }

    fn project_with_point_jacobian(
        &self,
        p_cam: &Vector3<f64>,
    ) -> Option<(Vector2<f64>, Matrix2x3<f64>)> {
        CameraModel::project_with_jacobians(self, p_cam).map(|proj| (proj.uv, proj.duv_dp))
    }

    fn project_with_jacobians(
        &self,
        p_cam: &Vector3<f64>,
        duv_dparams: &mut [f64],
    ) -> Option<(Vector2<f64>, Matrix2x3<f64>)> {
        if duv_dparams.len() != 2 * N {
            // The buffer's size is a contract of the trait, never user input.
            debug_assert!(
                false,
                "duv_dparams holds {} values, not 2 × {N}",
                duv_dparams.len()
            );
            return None;
        }
        let proj = CameraModel::project_with_jacobians(self, p_cam)?;
        proj.write_duv_dparams_row_major(duv_dparams);
        Some((proj.uv, proj.duv_dp))
    }

    fn bearing(&self, uv: &Vector2<f64>) -> Option<Vector3<f64>> {
        CameraModel::unproject(self, uv)
    }
}

impl TriangulationCamera for Camera {
    fn param_count(&self) -> usize {
        self.num_params()
    }

    fn project_with_point_jacobian(
        &self,
        p_cam: &Vector3<f64>,
    ) -> Option<(Vector2<f64>, Matrix2x3<f64>)> {
        dispatch!(self, m => m.project_with_point_jacobian(p_cam))
    }

    fn project_with_jacobians(
        &self,
        p_cam: &Vector3<f64>,
        duv_dparams: &mut [f64],
    ) -> Option<(Vector2<f64>, Matrix2x3<f64>)> {
        Camera::project_with_jacobians(self, p_cam, duv_dparams)
            .ok()
            .flatten()
    }

    fn bearing(&self, uv: &Vector2<f64>) -> Option<Vector3<f64>> {
        self.unproject(uv)
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::{DVector, SVector, Vector6};

    use super::super::test_support::{normal, rig, scene};
    use super::super::*;
    use super::*;
    use crate::camera::brown::tests::random_brown;
    use crate::camera::photogrammetric::tests::{
        random_photogrammetric, scales as photogrammetric_scales,
    };
    use crate::camera::{Bal, Pinhole};
    use crate::geometry::Pose;
    use crate::testing::{
        assert_dyn_jacobian_close, assert_jacobian_close, numeric_jacobian, numeric_jacobian_dyn,
        rng,
    };

    /// `diag(1, −1, −1)`: turns a `+z`-looking camera frame into BAL's `−z`-looking one.
    fn bal_from_cv() -> Pose {
        Pose::new(
            nalgebra::UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
            Vector3::zeros(),
        )
    }

    /// A rig of `n` mixed real models (pinhole, brown, photogrammetric, bal in turn).
    fn mixed_rig(rng: &mut rand_chacha::ChaCha8Rng, n: usize) -> (Vec<Camera>, Vec<Pose>) {
        let poses = rig(rng, n, 0.5, 5.0);
        let cams: Vec<Camera> = (0..n)
            .map(|i| match i % 4 {
                0 => Pinhole::from_params(&[800.0, 810.0, 640.0, 480.0])
                    .unwrap()
                    .into(),
                1 => random_brown(rng).into(),
                2 => random_photogrammetric(rng).into(),
                _ => Bal::from_params(&[800.0, -0.05, 0.01]).unwrap().into(),
            })
            .collect();
        let poses = poses
            .iter()
            .zip(&cams)
            .map(|(p, c)| match c {
                Camera::Bal(_) => bal_from_cv() * *p,
                _ => *p,
            })
            .collect();
        (cams, poses)
    }

    fn point(rng: &mut impl rand::Rng) -> Vector3<f64> {
        Vector3::new(
            normal(rng) * 0.5,
            normal(rng) * 0.4,
            5.0 + normal(rng) * 0.5,
        )
    }

    fn observe(
        rng: &mut impl rand::Rng,
        cams: &[Camera],
        poses: &[Pose],
        x: &Vector3<f64>,
        sigma: f64,
    ) -> Option<Vec<Observation<Camera>>> {
        cams.iter()
            .zip(poses)
            .map(|(c, p)| {
                let uv = c.project(&p.transform_point(x))?;
                let noise = Vector2::new(normal(rng), normal(rng)) * sigma;
                Observation::try_new(*c, *p, uv + noise, sigma.max(0.1)).ok()
            })
            .collect()
    }

    #[test]
    fn real_models_recover_the_point_noise_free() {
        let mut rng = rng(40);
        let mut checked = 0;
        for t in 0..600 {
            let n = 2 + t % 5;
            let (cams, poses) = mixed_rig(&mut rng, n);
            let x = point(&mut rng);
            let Some(obs) = observe(&mut rng, &cams, &poses, &x, 0.0) else {
                continue;
            };
            for linear in [LinearMethod::RayIntersection, LinearMethod::Dlt] {
                let opts = TriangulationOptions {
                    linear,
                    refine: None,
                    ..Default::default()
                };
                let tri = triangulate(&obs, &opts, None).unwrap();
                let e = (tri.point_rig - x).norm() / x.norm();
                assert!(e < 1e-9, "{linear:?}, {n} cameras: {e:e}");
                assert!(!tri.diagnostics.behind_camera, "{:?}", tri.diagnostics);
            }
            let start = x * 1.03 + Vector3::new(0.05, -0.04, 0.0);
            let refined = refine::refine(&obs, &start, &RefineOptions::default()).unwrap();
            let e = (refined.point - x).norm() / x.norm();
            assert!(e < 1e-9, "refined, {n} cameras: {e:e}");
            checked += 1;
        }
        assert!(checked > 500, "{checked}");
    }

    #[test]
    fn real_models_give_an_honest_covariance() {
        let mut rng = rng(41);
        let (mut sum, mut count) = (0.0, 0);
        while count < 1200 {
            let n = 2 + count % 5;
            let (cams, poses) = mixed_rig(&mut rng, n);
            let x = point(&mut rng);
            let Some(obs) = observe(&mut rng, &cams, &poses, &x, 0.5) else {
                continue;
            };
            let tri = triangulate(&obs, &TriangulationOptions::default(), None).unwrap();
            let e = tri.point_rig - x;
            sum += (e.transpose() * tri.covariance.unwrap().try_inverse().unwrap() * e)[0];
            count += 1;
        }
        let mean = sum / count as f64;
        eprintln!("real models: mean NEES {mean:.4} over {count} trials (expected 3)");
        assert!((mean - 3.0).abs() < 0.3, "{mean}");
    }

    #[test]
    fn real_model_jacobians_match_finite_differences() {
        // As in the camera module's check: compare in units of the output's size, and step
        // each intrinsic relative to its own natural scale.
        let mut rng = rng(42);
        let mut checked = 0;
        while checked < 1000 {
            let (cams, poses) = mixed_rig(&mut rng, 4);
            let x = point(&mut rng);
            let Some(obs) = observe(&mut rng, &cams, &poses, &x, 0.5) else {
                continue;
            };
            for o in &obs {
                let rj = o.whitened_residual_with_calibration_jacobians(&x).unwrap();
                let out = o.uv_px.amax().max(1.0) / o.sigma_px;
                let f = |p: &SVector<f64, 3>| o.whitened_residual(p).unwrap().0;
                assert_jacobian_close(
                    &(rj.dr_dx / out),
                    &(numeric_jacobian(f, &x) / out),
                    1e-6,
                    1e-9,
                    o.camera.model_name(),
                );
                let f_pose = |d: &SVector<f64, 6>| {
                    let moved = Observation {
                        cam_from_rig: o.cam_from_rig.boxplus(d),
                        ..*o
                    };
                    moved.whitened_residual(&x).unwrap().0
                };
                assert_jacobian_close(
                    &(rj.dr_dpose / out),
                    &(numeric_jacobian(f_pose, &Vector6::zeros()) / out),
                    1e-6,
                    1e-9,
                    o.camera.model_name(),
                );
                let p0 = o.camera.params();
                let scales = match &o.camera {
                    // Plane units and f⁻² coefficients: the camera module's own scales.
                    Camera::Photogrammetric(m) => {
                        DVector::from_column_slice(photogrammetric_scales(m).as_slice())
                    }
                    _ => DVector::from_iterator(
                        p0.len(),
                        p0.iter().map(|v| if v.abs() > 1.0 { v.abs() } else { 1.0 }),
                    ),
                };
                let f_intr = |s: &DVector<f64>| {
                    let params: Vec<f64> = s.component_mul(&scales).iter().copied().collect();
                    let moved = Observation {
                        camera: o.camera.with_params(&params).unwrap(),
                        ..*o
                    };
                    DVector::from_column_slice(moved.whitened_residual(&x).unwrap().0.as_slice())
                };
                let s0 = DVector::from_column_slice(&p0).component_div(&scales);
                let analytic = &rj.dr_dintrinsics * nalgebra::DMatrix::from_diagonal(&scales) / out;
                assert_dyn_jacobian_close(
                    &analytic,
                    &(numeric_jacobian_dyn(f_intr, &s0) / out),
                    1e-6,
                    1e-9,
                    o.camera.model_name(),
                );
            }
            checked += 1;
        }
    }

    #[test]
    fn bal_depth_counts_along_minus_z() {
        // A BAL camera looks down −z: a point with negative camera z is in front of it.
        let bal: Camera = Bal::from_params(&[800.0, -0.05, 0.01]).unwrap().into();
        let pin: Camera = Pinhole::from_params(&[800.0, 800.0, 640.0, 480.0])
            .unwrap()
            .into();
        let x = Vector3::new(0.2, -0.1, 5.0);
        let cv1 = Pose::new(Default::default(), Vector3::new(-0.5, 0.0, 0.0));
        let bal_pose = bal_from_cv() * cv1;
        assert!(bal_pose.transform_point(&x).z < 0.0);
        let obs = [
            Observation::try_new(pin, Pose::identity(), pin.project(&x).unwrap(), 0.5).unwrap(),
            Observation::try_new(
                bal,
                bal_pose,
                bal.project(&bal_pose.transform_point(&x)).unwrap(),
                0.5,
            )
            .unwrap(),
        ];
        let tri = triangulate(&obs, &TriangulationOptions::default(), None).unwrap();
        assert!(!tri.diagnostics.behind_camera);
        assert!(tri.diagnostics.min_depth > 4.9);
        assert!((tri.point_rig - x).norm() < 1e-9 * x.norm());
        assert!(tri.refinement.is_some() && tri.covariance.is_some());
    }

    #[test]
    fn a_pixel_that_cannot_be_unprojected_is_an_error() {
        // A strong barrel lens folds over: pixels far outside its image have no inverse.
        let strong: Camera = crate::camera::brown::tests::strong(-0.5).into();
        let far = Vector2::new(1e5, 1e5);
        assert!(strong.unproject(&far).is_none());
        let mut rng = rng(43);
        let (_, poses, _) = scene(&mut rng, 2, 0.5, 5.0);
        let obs = [
            Observation::try_new(strong, poses[0], Vector2::new(640.0, 480.0), 0.5).unwrap(),
            Observation::try_new(strong, poses[1], far, 0.5).unwrap(),
        ];
        assert!(matches!(
            triangulate(&obs, &TriangulationOptions::default(), None),
            Err(crate::Error::Invalid(_)
                | crate::Error::InvalidArgument { .. }
                | crate::Error::In { .. })
        ));
    }
}
