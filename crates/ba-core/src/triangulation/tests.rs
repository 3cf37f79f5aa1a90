//! End-to-end tests of triangulation on synthetic rigs.

use nalgebra::{DMatrix, DVector, Matrix3, SVector, Vector2, Vector3, Vector6};

use super::covariance::{calibration_covariance, dpoint_dcalibration};
use super::ray::closest_approach;
use super::refine::refine;
use super::test_support::{RadialPinhole, normal, observe, scene};
use super::*;
use crate::Error;
use crate::geometry::Pose;
use crate::testing::{
    assert_dyn_jacobian_close, assert_jacobian_close, numeric_jacobian, numeric_jacobian_dyn, rng,
};

fn no_refine(linear: LinearMethod) -> TriangulationOptions {
    TriangulationOptions {
        linear,
        refine: None,
        ..Default::default()
    }
}

fn rel_err(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    (a - b).norm() / b.norm()
}

#[test]
fn noise_free_rigs_recover_the_point_with_every_method() {
    let mut rng = rng(10);
    let mut worst = [0.0_f64; 3];
    for n in 2..=6 {
        for _ in 0..200 {
            let (cams, poses, x) = scene(&mut rng, n, 0.5, 5.0);
            let obs = observe(&mut rng, &cams, &poses, &x, 0.0);
            let mid = triangulate(&obs, &no_refine(LinearMethod::RayIntersection), None).unwrap();
            let dlt = triangulate(&obs, &no_refine(LinearMethod::Dlt), None).unwrap();
            // Refine from a start 5% off, so the refinement has to do the work.
            let start = x + Vector3::new(normal(&mut rng), normal(&mut rng), normal(&mut rng))
                * 0.05
                * x.norm()
                / 3f64.sqrt();
            let refined = refine(&obs, &start, &RefineOptions::default()).unwrap();
            assert!(refined.termination.converged(), "{refined:?}");
            for (k, p) in [mid.point_rig, dlt.point_rig, refined.point]
                .iter()
                .enumerate()
            {
                let e = rel_err(p, &x);
                worst[k] = worst[k].max(e);
                assert!(e < 1e-9, "method {k}, {n} cameras: rel err {e:e}");
            }
            assert!(!mid.diagnostics.behind_camera);
            assert_eq!(mid.diagnostics.n_views, n);
            assert!(mid.diagnostics.rms_reprojection_px.unwrap() < 1e-6);
        }
    }
    eprintln!(
        "worst relative errors (midpoint, dlt, refined): {:.3e} {:.3e} {:.3e}",
        worst[0], worst[1], worst[2]
    );
}

#[test]
fn refined_point_covariance_is_honest() {
    // NEES (X̂ − X)ᵀ Σ⁻¹ (X̂ − X) is χ²₃ for an honest Σ: mean 3, standard error √(6/n).
    let mut rng = rng(11);
    let trials = 2000;
    let sigma = 0.5;
    let mut sum = 0.0;
    for t in 0..trials {
        let n = 2 + t % 5;
        let (cams, poses, x) = scene(&mut rng, n, 0.6, 4.0);
        let obs = observe(&mut rng, &cams, &poses, &x, sigma);
        let tri = triangulate(&obs, &TriangulationOptions::default(), None).unwrap();
        assert!(tri.refinement.unwrap().termination.converged());
        let cov = tri.covariance.unwrap();
        assert_eq!(tri.covariance, tri.covariance_noise);
        let e = tri.point_rig - x;
        sum += (e.transpose() * cov.try_inverse().unwrap() * e)[0];
    }
    let mean = sum / trials as f64;
    eprintln!("mean NEES over {trials} trials: {mean:.4} (expected 3)");
    assert!((mean - 3.0).abs() < 0.3, "mean NEES {mean}");
}

#[test]
fn refinement_lowers_the_reprojection_error() {
    let mut rng = rng(12);
    for t in 0..500 {
        let n = 2 + t % 5;
        let (cams, poses, x) = scene(&mut rng, n, 0.5, 5.0);
        let obs = observe(&mut rng, &cams, &poses, &x, 1.0);
        let lin = triangulate(&obs, &no_refine(LinearMethod::RayIntersection), None).unwrap();
        let tri = triangulate(&obs, &TriangulationOptions::default(), None).unwrap();
        let r = tri.refinement.unwrap();
        assert!(r.termination.converged());
        assert!(r.iterations <= 10, "{r:?}");
        let (lin_rms, ref_rms) = (
            lin.diagnostics.rms_reprojection_px.unwrap(),
            tri.diagnostics.rms_reprojection_px.unwrap(),
        );
        assert!(ref_rms <= lin_rms * (1.0 + 1e-12));
        assert!((r.final_rms_px - ref_rms).abs() < 1e-12);
        assert!((r.initial_rms_px - lin_rms).abs() < 1e-12);
        // At the minimum the gradient vanishes: every small move raises the cost.
        let cost = |p: &Vector3<f64>| super::refine::normal_equations(&obs, p).unwrap().cost;
        for k in 0..3 {
            for h in [1e-5, -1e-5] {
                let mut p = tri.point_rig;
                p[k] += h;
                assert!(cost(&p) >= cost(&tri.point_rig));
            }
        }
    }
}

/// The magnitude of the whitened residual's terms, `max(1, |uv|∞) / σ`: a residual is a
/// difference of pixel values of that size, so its central difference carries a rounding
/// floor of `ε |uv| / (σ h)` (about 1e-7 for 1000 px, σ = 1, h = 1e-6) that no correct
/// Jacobian can beat at abs 1e-9. Dividing both sides by it makes the absolute tolerance
/// relative to the output, as `testing` assumes ("well-scaled"), and leaves `rel` unchanged.
/// (The camera module's check does the same.)
fn output_scale<C>(o: &Observation<C>) -> f64 {
    o.uv_px.amax().max(1.0) / o.sigma_px
}

#[test]
fn residual_point_jacobian_matches_finite_differences() {
    let mut rng = rng(13);
    for _ in 0..1000 {
        let (cams, poses, x) = scene(&mut rng, 2, 0.5, 5.0);
        let obs = observe(&mut rng, &cams, &poses, &x, 0.7);
        for o in &obs {
            let (r, j) = o.whitened_residual(&x).unwrap();
            let f = |p: &SVector<f64, 3>| o.whitened_residual(p).unwrap().0;
            let out = output_scale(o);
            assert_jacobian_close(
                &(j / out),
                &(numeric_jacobian(f, &x) / out),
                1e-6,
                1e-9,
                "dr_dx / output scale",
            );
            let rj = o.whitened_residual_with_calibration_jacobians(&x).unwrap();
            assert_eq!(r, rj.r);
            assert_jacobian_close(&rj.dr_dx, &j, 1e-12, 1e-12, "dr_dx both paths");
        }
    }
}

#[test]
fn residual_calibration_jacobians_match_finite_differences() {
    let mut rng = rng(14);
    for _ in 0..1000 {
        let (cams, poses, x) = scene(&mut rng, 2, 0.5, 5.0);
        let obs = observe(&mut rng, &cams, &poses, &x, 0.7);
        for o in &obs {
            let rj = o.whitened_residual_with_calibration_jacobians(&x).unwrap();
            let (dr_dintr, dr_dpose) = (rj.dr_dintrinsics, rj.dr_dpose);
            let f_intr = |p: &DVector<f64>| {
                let mut cam: RadialPinhole = *o.camera;
                cam.params.copy_from_slice(p.as_slice());
                let moved = Observation { camera: &cam, ..*o };
                let (r, _) = moved.whitened_residual(&x).unwrap();
                DVector::from_column_slice(r.as_slice())
            };
            let p0 = DVector::from_column_slice(&o.camera.params);
            let out = output_scale(o);
            assert_dyn_jacobian_close(
                &(dr_dintr / out),
                &(numeric_jacobian_dyn(f_intr, &p0) / out),
                1e-6,
                1e-9,
                "dr_dintrinsics / output scale",
            );
            let f_pose = |d: &SVector<f64, 6>| {
                let moved = Observation {
                    cam_from_rig: o.cam_from_rig.boxplus(d),
                    ..*o
                };
                moved.whitened_residual(&x).unwrap().0
            };
            assert_jacobian_close(
                &(dr_dpose / out),
                &(numeric_jacobian(f_pose, &Vector6::zeros()) / out),
                1e-6,
                1e-9,
                "dr_dpose / output scale",
            );
        }
    }
}

/// Blocks for a rig whose every camera has its own intrinsics and (except camera 0) pose:
/// θ = [intr_0, intr_1, …, δ_1, δ_2, …].
fn rig_blocks(n: usize) -> (Vec<ParameterBlocks>, usize) {
    let blocks = (0..n)
        .map(|i| ParameterBlocks {
            intrinsics: Some(5 * i),
            cam_from_rig: (i > 0).then(|| 5 * n + 6 * (i - 1)),
        })
        .collect();
    (blocks, 5 * n + 6 * (n - 1))
}

/// `θ ↦ (cameras, poses)` for [`rig_blocks`].
fn apply_theta(
    cams: &[RadialPinhole],
    poses: &[Pose],
    theta: &DVector<f64>,
) -> (Vec<RadialPinhole>, Vec<Pose>) {
    let n = cams.len();
    let cams = (0..n)
        .map(|i| {
            let mut c = cams[i];
            for k in 0..5 {
                c.params[k] += theta[5 * i + k];
            }
            c
        })
        .collect();
    let poses = (0..n)
        .map(|i| {
            if i == 0 {
                poses[0]
            } else {
                let o = 5 * n + 6 * (i - 1);
                poses[i].boxplus(&Vector6::from_fn(|k, _| theta[o + k]))
            }
        })
        .collect();
    (cams, poses)
}

#[test]
fn dpoint_dcalibration_matches_finite_differences_of_the_solve() {
    // Noise-free, so the Gauss–Newton implicit derivative is exact. The numeric side
    // differentiates a solve converged to its rounding floor.
    let mut rng = rng(15);
    let tight = RefineOptions {
        max_iterations: 50,
        step_tolerance: 1e-15,
        gradient_tolerance: 0.0,
        ..Default::default()
    };
    for n in 2..=4 {
        for _ in 0..20 {
            let (cams, poses, x) = scene(&mut rng, n, 0.5, 5.0);
            let obs = observe(&mut rng, &cams, &poses, &x, 0.0);
            let obs: Vec<_> = obs
                .into_iter()
                .map(|o| Observation { sigma_px: 0.5, ..o })
                .collect();
            let (blocks, dim) = rig_blocks(n);
            let (cols, d) = dpoint_dcalibration(&obs, &x, &blocks).unwrap();
            assert_eq!(cols, (0..dim).collect::<Vec<_>>());
            // Differentiate in scaled parameters θ = diag(scales) θ̃ (intrinsics by their own
            // size, so a 1e-6 step is relative to fx ≈ 800 px rather than 1e-6 px), and
            // divide by |X|∞: the solve is exact to ε|X|, so the FD floor is ε|X|/h.
            let mut scales = DVector::from_element(dim, 1.0);
            for (i, c) in cams.iter().enumerate() {
                for k in 0..4 {
                    scales[5 * i + k] = c.params[k];
                }
            }
            let out = x.amax().max(1.0);
            let solve = |theta_scaled: &DVector<f64>| {
                let theta = theta_scaled.component_mul(&scales);
                let (c2, p2) = apply_theta(&cams, &poses, &theta);
                let o2: Vec<_> = obs
                    .iter()
                    .enumerate()
                    .map(|(i, o)| Observation {
                        camera: &c2[i],
                        cam_from_rig: p2[i],
                        ..*o
                    })
                    .collect();
                let r = refine(&o2, &x, &tight).unwrap();
                DVector::from_column_slice(r.point.as_slice()) / out
            };
            let numeric = numeric_jacobian_dyn(solve, &DVector::zeros(dim));
            let analytic = &d * DMatrix::from_diagonal(&scales) / out;
            assert_dyn_jacobian_close(&analytic, &numeric, 1e-6, 1e-9, "dX/dθ scaled");
        }
    }
}

#[test]
fn propagated_calibration_covariance_is_honest() {
    // Truth θ; the calibration is off by e ~ N(0, Σ_θ); pixels carry σ noise. The error of the
    // point triangulated with the wrong calibration must be explained by Σ_noise + Σ_cal.
    let mut rng = rng(16);
    let trials = 1500;
    let sigma = 0.3;
    let (mut sum_total, mut sum_noise_only) = (0.0, 0.0);
    for t in 0..trials {
        let n = 2 + t % 3;
        let (cams, poses, x) = scene(&mut rng, n, 0.6, 4.0);
        let (blocks, dim) = rig_blocks(n);
        // Σ_θ: per camera σ(fx, fy) = 3 px, σ(cx, cy) = 2 px, σ(k1) = 0.005 with a correlation
        // of 0.5 between fx and fy; poses σ(ω) = 1 mrad, σ(v) = 2 mm.
        let mut cov = DMatrix::<f64>::zeros(dim, dim);
        for i in 0..n {
            let o = 5 * i;
            for (k, s) in [3.0, 3.0, 2.0, 2.0, 0.005].iter().enumerate() {
                cov[(o + k, o + k)] = s * s;
            }
            cov[(o, o + 1)] = 0.5 * 9.0;
            cov[(o + 1, o)] = 0.5 * 9.0;
        }
        for i in 1..n {
            let o = 5 * n + 6 * (i - 1);
            for k in 0..6 {
                let s: f64 = if k < 3 { 1e-3 } else { 2e-3 };
                cov[(o + k, o + k)] = s * s;
            }
        }
        let chol = cov.clone().cholesky().unwrap();
        let e = chol.l() * DVector::from_fn(dim, |_, _| normal(&mut rng));
        let obs_true = observe(&mut rng, &cams, &poses, &x, sigma);
        let (c_est, p_est) = apply_theta(&cams, &poses, &e);
        let obs: Vec<_> = obs_true
            .iter()
            .enumerate()
            .map(|(i, o)| Observation {
                camera: &c_est[i],
                cam_from_rig: p_est[i],
                ..*o
            })
            .collect();
        let cal = CalibrationCovariance {
            covariance: &cov,
            blocks: &blocks,
        };
        let tri = triangulate(&obs, &TriangulationOptions::default(), Some(&cal)).unwrap();
        let total = tri.covariance.unwrap();
        let noise = tri.covariance_noise.unwrap();
        assert!(
            (total - noise - tri.covariance_calibration.unwrap()).norm() < 1e-12 * total.norm()
        );
        let err = tri.point_rig - x;
        sum_total += (err.transpose() * total.try_inverse().unwrap() * err)[0];
        sum_noise_only += (err.transpose() * noise.try_inverse().unwrap() * err)[0];
    }
    let (mean, mean_noise) = (sum_total / trials as f64, sum_noise_only / trials as f64);
    eprintln!("mean NEES with calibration {mean:.3}, noise only {mean_noise:.3} (expected 3)");
    assert!((mean - 3.0).abs() < 0.3, "mean NEES {mean}");
    // The calibration term matters here: without it the covariance is overconfident.
    assert!(mean_noise > 4.5, "noise-only NEES {mean_noise}");
}

#[test]
fn calibration_covariance_ignores_untouched_parameters() {
    let mut rng = rng(17);
    let (cams, poses, x) = scene(&mut rng, 2, 0.5, 5.0);
    let obs = observe(&mut rng, &cams, &poses, &x, 0.5);
    let (blocks, dim) = rig_blocks(2);
    // Embed θ in a larger vector at offset 7 with junk elsewhere: same answer.
    let mut small = DMatrix::<f64>::identity(dim, dim) * 1e-4;
    small[(0, 0)] = 4.0;
    let big_dim = dim + 20;
    let mut big = DMatrix::<f64>::identity(big_dim, big_dim) * 123.0;
    big.view_mut((7, 7), (dim, dim)).copy_from(&small);
    let shifted: Vec<_> = blocks
        .iter()
        .map(|b| ParameterBlocks {
            intrinsics: b.intrinsics.map(|o| o + 7),
            cam_from_rig: b.cam_from_rig.map(|o| o + 7),
        })
        .collect();
    let a = calibration_covariance(
        &obs,
        &x,
        &CalibrationCovariance {
            covariance: &small,
            blocks: &blocks,
        },
    )
    .unwrap();
    let b = calibration_covariance(
        &obs,
        &x,
        &CalibrationCovariance {
            covariance: &big,
            blocks: &shifted,
        },
    )
    .unwrap();
    assert!((a - b).norm() <= 1e-12 * a.norm());
    assert!(a.symmetric_eigenvalues().min() >= 0.0);
    // Bad shapes are errors.
    let bad = [ParameterBlocks {
        intrinsics: Some(dim - 2),
        cam_from_rig: None,
    }; 2];
    assert!(matches!(
        calibration_covariance(
            &obs,
            &x,
            &CalibrationCovariance {
                covariance: &small,
                blocks: &bad
            }
        ),
        Err(Error::Invalid(_) | Error::InvalidArgument { .. } | Error::In { .. })
    ));
    let overlap = [ParameterBlocks {
        intrinsics: Some(0),
        cam_from_rig: Some(3),
    }; 2];
    assert!(
        CalibrationCovariance {
            covariance: &small,
            blocks: &overlap
        }
        .validate(&obs)
        .is_err()
    );
    assert!(
        CalibrationCovariance {
            covariance: &small,
            blocks: &blocks[..1]
        }
        .validate(&obs)
        .is_err()
    );
}

#[test]
fn near_parallel_rays_are_flagged() {
    let mut rng = rng(18);
    let cam = RadialPinhole::new(800.0, 800.0, 640.0, 480.0, 0.0);
    let cams = [cam, cam];
    let x = Vector3::new(0.1, -0.05, 5.0);
    for (baseline, flagged) in [(0.02, true), (0.08, true), (0.5, false)] {
        let poses = [
            Pose::identity(),
            Pose::new(Default::default(), Vector3::new(-baseline, 0.0, 0.0)),
        ];
        let obs = observe(&mut rng, &cams, &poses, &x, 0.0);
        let tri = triangulate(&obs, &TriangulationOptions::default(), None).unwrap();
        let d = tri.diagnostics;
        let expected = (baseline / 5.0_f64).atan().to_degrees();
        assert!((d.max_ray_angle_deg - expected).abs() < 0.02 * expected);
        assert_eq!(d.near_parallel, flagged, "baseline {baseline}: {d:?}");
        assert!(!d.behind_camera);
        // A near-parallel point is still recovered and its depth variance dwarfs the lateral.
        assert!(rel_err(&tri.point_rig, &x) < 1e-9);
        let cov = tri.covariance.unwrap();
        assert!(cov[(2, 2)] > 10.0 * cov[(0, 0)]);
    }
    // The threshold is configurable.
    let poses = [
        Pose::identity(),
        Pose::new(Default::default(), Vector3::new(-0.5, 0.0, 0.0)),
    ];
    let obs = observe(&mut rng, &cams, &poses, &x, 0.0);
    let opts = TriangulationOptions {
        near_parallel_deg: 10.0,
        ..Default::default()
    };
    assert!(
        triangulate(&obs, &opts, None)
            .unwrap()
            .diagnostics
            .near_parallel
    );
}

#[test]
fn points_behind_a_camera_are_flagged_not_refined() {
    let cam = RadialPinhole::new(800.0, 800.0, 640.0, 480.0, -0.05);
    // Camera 1 sits 10 units ahead of camera 0, looking the same way; the point is between.
    let c1 = Vector3::new(0.0, 0.0, 10.0);
    let pose1 = Pose::new(Default::default(), -c1);
    let x = Vector3::new(0.5, 0.2, 5.0);
    // Camera 1's pixel is that of the mirror point 2C₁ − X, on the same line through C₁.
    let mirror = pose1.transform_point(&(2.0 * c1 - x));
    let uv1 = cam.project_with_point_jacobian(&mirror).unwrap().0;
    let uv0 = cam.project_with_point_jacobian(&x).unwrap().0;
    let obs = [
        Observation::try_new(&cam, Pose::identity(), uv0, 0.5).unwrap(),
        Observation::try_new(&cam, pose1, uv1, 0.5).unwrap(),
    ];
    for linear in [LinearMethod::RayIntersection, LinearMethod::Dlt] {
        let opts = TriangulationOptions {
            linear,
            ..Default::default()
        };
        let tri = triangulate(&obs, &opts, None).unwrap();
        assert!(tri.diagnostics.behind_camera);
        assert!((tri.diagnostics.min_depth + 5.0_f64.hypot(0.5_f64.hypot(0.2))).abs() < 1e-9);
        assert!(tri.refinement.is_none());
        assert!(tri.covariance.is_none());
        assert!(tri.diagnostics.rms_reprojection_px.is_none());
        assert!(rel_err(&tri.point_rig, &x) < 1e-9);
    }
}

#[test]
fn two_ray_skew_gap_is_reported() {
    let mut rng = rng(19);
    for _ in 0..200 {
        let (cams, poses, x) = scene(&mut rng, 2, 0.5, 5.0);
        let obs = observe(&mut rng, &cams, &poses, &x, 2.0);
        let tri = triangulate(&obs, &no_refine(LinearMethod::RayIntersection), None).unwrap();
        let (_, rays) = super::triangulate::observation_rays(&obs).unwrap();
        let ca = closest_approach(&rays[0], &rays[1]).unwrap();
        assert!((tri.diagnostics.max_skew_gap - ca.gap).abs() < 1e-12);
        assert!((tri.point_rig - ca.midpoint).norm() < 1e-9 * x.norm());
        assert!(ca.gap > 0.0);
    }
}

#[test]
fn mixed_models_through_dyn() {
    let mut rng = rng(20);
    let (cams, poses, x) = scene(&mut rng, 3, 0.5, 5.0);
    let dyn_cams: Vec<&dyn TriangulationCamera> = cams.iter().map(|c| c as _).collect();
    let obs: Vec<Observation<&dyn TriangulationCamera>> = dyn_cams
        .iter()
        .zip(&poses)
        .map(|(c, p)| {
            let uv = c
                .project_with_point_jacobian(&p.transform_point(&x))
                .unwrap()
                .0;
            Observation::try_new(*c, *p, uv, 1.0).unwrap()
        })
        .collect();
    let tri = triangulate(&obs, &TriangulationOptions::default(), None).unwrap();
    assert!(rel_err(&tri.point_rig, &x) < 1e-9);
}

#[test]
fn degenerate_input_is_an_error_not_a_panic() {
    let mut rng = rng(21);
    let (cams, poses, x) = scene(&mut rng, 2, 0.5, 5.0);
    let obs = observe(&mut rng, &cams, &poses, &x, 0.5);
    let opts = TriangulationOptions::default();
    assert!(matches!(
        triangulate(&obs[..1], &opts, None),
        Err(Error::Invalid(_) | Error::InvalidArgument { .. } | Error::In { .. })
    ));
    assert!(matches!(
        triangulate(&obs[..0], &opts, None),
        Err(Error::Invalid(_) | Error::InvalidArgument { .. } | Error::In { .. })
    ));
    for bad in [
        Observation {
            uv_px: Vector2::new(f64::NAN, 3.0),
            ..obs[1]
        },
        Observation {
            sigma_px: f64::NAN,
            ..obs[1]
        },
        Observation {
            sigma_px: 0.0,
            ..obs[1]
        },
        Observation {
            cam_from_rig: Pose {
                translation: Vector3::new(0.0, f64::INFINITY, 0.0),
                ..obs[1].cam_from_rig
            },
            ..obs[1]
        },
    ] {
        for linear in [LinearMethod::RayIntersection, LinearMethod::Dlt] {
            let o = TriangulationOptions { linear, ..opts };
            assert!(matches!(
                triangulate(&[obs[0], bad], &o, None),
                Err(Error::Invalid(_) | Error::InvalidArgument { .. } | Error::In { .. })
            ));
        }
        assert!(refine(&[obs[0], bad], &x, &RefineOptions::default()).is_err());
    }
    // Two views from one centre along one ray: parallel, rank deficient.
    let same = [
        obs[0],
        Observation {
            sigma_px: 2.0,
            ..obs[0]
        },
    ];
    for linear in [LinearMethod::RayIntersection, LinearMethod::Dlt] {
        let o = TriangulationOptions { linear, ..opts };
        assert!(matches!(
            triangulate(&same, &o, None),
            Err(Error::RankDeficient { .. })
        ));
    }
    // Invalid options.
    let bad_opts = TriangulationOptions {
        near_parallel_deg: f64::NAN,
        ..opts
    };
    assert!(triangulate(&obs, &bad_opts, None).is_err());
    let bad_refine = RefineOptions {
        max_iterations: 0,
        ..Default::default()
    };
    assert!(refine(&obs, &x, &bad_refine).is_err());
    assert!(
        refine(
            &obs,
            &Vector3::new(f64::NAN, 0.0, 1.0),
            &RefineOptions::default()
        )
        .is_err()
    );
    // A start behind the cameras cannot be refined.
    assert!(matches!(
        refine(
            &obs,
            &Vector3::new(0.0, 0.0, -5.0),
            &RefineOptions::default()
        ),
        Err(Error::Invalid(_) | Error::InvalidArgument { .. } | Error::In { .. })
    ));
    // The information matrix of a single view is singular.
    assert!(matches!(
        super::covariance::noise_covariance(&obs[..1], &x),
        Err(Error::RankDeficient { .. })
    ));
}

#[test]
fn covariance_matches_its_definition() {
    // Σ_noise = (Σ J_iᵀ J_i)⁻¹ assembled from the FD-checked residual Jacobians.
    let mut rng = rng(22);
    let (cams, poses, x) = scene(&mut rng, 4, 0.5, 5.0);
    let obs = observe(&mut rng, &cams, &poses, &x, 0.5);
    let tri = triangulate(&obs, &TriangulationOptions::default(), None).unwrap();
    let mut h = Matrix3::zeros();
    for o in &obs {
        let f = |p: &SVector<f64, 3>| o.whitened_residual(p).unwrap().0;
        let j = numeric_jacobian(f, &tri.point_rig);
        h += j.transpose() * j;
    }
    let cov = h.try_inverse().unwrap();
    let got = tri.covariance.unwrap();
    assert!((got - cov).norm() < 1e-6 * cov.norm());
    // Halving σ quarters the covariance.
    let half: Vec<_> = obs
        .iter()
        .map(|o| Observation {
            sigma_px: o.sigma_px / 2.0,
            ..*o
        })
        .collect();
    let c2 = super::covariance::noise_covariance(&half, &tri.point_rig).unwrap();
    assert!((c2 * 4.0 - got).norm() < 1e-12 * got.norm());
}
