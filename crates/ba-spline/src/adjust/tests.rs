//! Tests of the engine integration: residual Jacobians on random valid inputs, the assembled
//! Jacobian of small problems of every model, the natural-spline structure of seed 000 §5 at
//! the problem level, and small solves against a simulated truth.

use ba_core::camera::Camera;
use ba_core::geometry::{Pose, so3};
use ba_core::sim::{self, Preset, SimOptions, VehicleOptions};
use ba_core::solver::{Manifold, Residual, SolveOptions};
use ba_core::testing::{
    assert_dyn_jacobian_close, numeric_jacobian_dyn, numeric_jacobian_dyn_with_spread, rng,
};
use nalgebra::{DMatrix, DVector, UnitQuaternion, Vector2, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::*;
use crate::natural_trajectory::NaturalSplineTrajectory;
use crate::trajectory::segment_pose;

const REL: f64 = 1e-6;
const ABS: f64 = 1e-9;
const RANDOM_INPUTS: usize = 1000;

fn vec3(r: &mut ChaCha8Rng, half: f64) -> Vector3<f64> {
    Vector3::new(
        r.random_range(-half..half),
        r.random_range(-half..half),
        r.random_range(-half..half),
    )
}

/// A realistic pinhole or Brown camera.
fn random_camera(r: &mut ChaCha8Rng) -> Camera {
    let (w, h) = (1280u32, 720u32);
    let f = r.random_range(400.0..1500.0);
    let base = [
        f,
        f * r.random_range(0.98..1.02),
        639.5 + r.random_range(-20.0..20.0),
        359.5 + r.random_range(-20.0..20.0),
    ];
    if r.random_bool(0.3) {
        return Camera::from_name_and_params("pinhole", &base, w, h, None).unwrap();
    }
    let params = [
        base[0],
        base[1],
        base[2],
        base[3],
        r.random_range(-0.2..0.1),
        r.random_range(-0.05..0.05),
        r.random_range(-0.01..0.01),
        r.random_range(-1e-3..1e-3),
        r.random_range(-1e-3..1e-3),
    ];
    Camera::from_name_and_params("brown", &params, w, h, None).unwrap()
}

/// A world point in front of `pose`, inside a ±0.5 normalised field of view at depth 1–20,
/// no farther from the world origin than from the camera (see `output_scale`).
fn point_in_front(r: &mut ChaCha8Rng, pose: &Pose) -> Vector3<f64> {
    let z = r.random_range(1.0..20.0);
    let p_cam = Vector3::new(
        r.random_range(-0.5..0.5) * z,
        r.random_range(-0.4..0.4) * z,
        z,
    );
    pose.inverse().transform_point(&p_cam)
}

/// A pose whose centre is within 3 of the origin.
fn random_pose(r: &mut ChaCha8Rng) -> Pose {
    let q = so3::exp(&vec3(r, 3.0));
    let c = vec3(r, 3.0);
    Pose::new(q, -(q * c))
}

fn plus(manifold: Manifold, x: &[f64], delta: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; x.len()];
    manifold.plus(x, delta, &mut out);
    out
}

fn evaluate(res: &dyn Residual, params: &[Vec<f64>]) -> Option<DVector<f64>> {
    let refs: Vec<&[f64]> = params.iter().map(Vec::as_slice).collect();
    let mut r = DVector::zeros(res.dim());
    let mut none: Vec<Option<&mut [f64]>> = (0..params.len()).map(|_| None).collect();
    res.evaluate(&refs, r.as_mut_slice(), &mut none)
        .then_some(r)
}

/// Checks every block Jacobian of `res` at `params` against central differences through the
/// blocks' own `⊞`. Both are divided by the output's rounding scale `out` (as the camera
/// tests do): evaluating pixels of size ~1000 rounds them by `ε·1000`, which the central
/// difference divides by `2h`; `out = max(1, ‖uv‖∞, max|dr/dX|·‖X‖∞)` makes the absolute
/// tolerance relative to that scale and leaves the relative one unchanged.
///
/// `scales[b]` (empty for 1) scales block `b`'s tangent: the differences are taken in
/// `δ̃ = diag(scales) δ` and compared with `J · diag(scales)⁻¹`, so a coefficient with a large
/// weight `W[k, m]` is stepped by `1e-6/W` and moves the pose by `1e-6`, as the other blocks
/// do. Scaling a column scales analytic and numeric entries alike.
fn check_residual_scaled(
    res: &dyn Residual,
    uv: &Vector2<f64>,
    params: &[Vec<f64>],
    manifolds: &[Manifold],
    scales: &[Vec<f64>],
    context: &str,
) {
    let refs: Vec<&[f64]> = params.iter().map(Vec::as_slice).collect();
    let tangent: Vec<usize> = params
        .iter()
        .zip(manifolds)
        .map(|(p, m)| m.tangent_dim(p.len()))
        .collect();
    let mut storage: Vec<Vec<f64>> = tangent.iter().map(|t| vec![0.0; res.dim() * t]).collect();
    let mut r = DVector::zeros(res.dim());
    {
        let mut jacs: Vec<Option<&mut [f64]>> =
            storage.iter_mut().map(|s| Some(s.as_mut_slice())).collect();
        assert!(
            res.evaluate(&refs, r.as_mut_slice(), &mut jacs),
            "{context}: not evaluated"
        );
    }
    let point_block = manifolds.len() - 2;
    let point_scale = params[point_block]
        .iter()
        .fold(0.0f64, |m, v| m.max(v.abs()));
    let dpoint = storage[point_block]
        .iter()
        .fold(0.0f64, |m, v| m.max(v.abs()));
    let out = (uv.amax() + r.amax()).max(dpoint * point_scale).max(1.0);
    // The cost-only path rounds differently (e.g. the spline's product of exponentials is
    // associated in another order), by a few ulps of the pixel coordinates.
    let value = evaluate(res, params).unwrap();
    assert!(
        (&value - &r).amax() <= 1e-12 * out,
        "{context}: value {value:?} differs without Jacobians from {r:?}"
    );
    for (b, m) in manifolds.iter().enumerate() {
        let scale: Vec<f64> = match scales.get(b) {
            Some(s) if !s.is_empty() => s.clone(),
            _ => vec![1.0; tangent[b]],
        };
        let mut analytic = DMatrix::from_row_slice(res.dim(), tangent[b], &storage[b]);
        for (j, sj) in scale.iter().enumerate() {
            analytic.column_mut(j).scale_mut(1.0 / sj);
        }
        let f = |scaled: &DVector<f64>| {
            let delta: Vec<f64> = scaled.iter().zip(&scale).map(|(d, sj)| d / sj).collect();
            let mut moved = params.to_vec();
            moved[b] = plus(*m, &params[b], &delta);
            evaluate(res, &moved).unwrap()
        };
        // The spread against twice the step bounds the differences' rounding noise (about
        // 1e-9 of the output scale with the default step, more through the spline's product
        // of exponentials), which a block whose entries are all small (a control weighing
        // ~1e-6 at u → 1) would otherwise fail on. A wrong entry differs by far more.
        let (numeric, spread) = numeric_jacobian_dyn_with_spread(f, &DVector::zeros(tangent[b]));
        let noise = spread.amax() / out;
        assert_dyn_jacobian_close(
            &(analytic / out),
            &(numeric / out),
            REL,
            ABS + 2.0 * noise,
            &format!("{context}: block {b} / {out} (noise floor {noise:.1e})"),
        );
    }
}

fn check_residual(
    res: &dyn Residual,
    uv: &Vector2<f64>,
    params: &[Vec<f64>],
    manifolds: &[Manifold],
    context: &str,
) {
    check_residual_scaled(res, uv, params, manifolds, &[], context);
}

/// Per-column scales `max(1, |W[k, m]|)` of the chunk blocks of a natural-spline residual.
fn chunk_scales(weights: &[f64], chunk_starts: &[usize]) -> Vec<Vec<f64>> {
    chunk_starts
        .windows(2)
        .map(|w| {
            (w[0]..w[1])
                .flat_map(|m| {
                    let s = weights.get(m).map_or(1.0, |x| x.abs().max(1.0));
                    std::iter::repeat_n(s, 7)
                })
                .collect()
        })
        .collect()
}

fn observed(camera: &Camera, pose: &Pose, x: &Vector3<f64>, r: &mut ChaCha8Rng) -> Vector2<f64> {
    camera.project(&pose.transform_point(x)).unwrap()
        + Vector2::new(r.random_range(-2.0..2.0), r.random_range(-2.0..2.0))
}

#[test]
fn per_frame_residual_jacobians_match_central_differences() {
    let mut r = rng(200);
    for case in 0..RANDOM_INPUTS {
        let camera = random_camera(&mut r);
        let pose = random_pose(&mut r);
        let x = point_in_front(&mut r, &pose);
        let res = PerFrameReprojection {
            camera,
            uv_px: observed(&camera, &pose, &x, &mut r),
        };
        let params = vec![
            pose.to_array().to_vec(),
            x.as_slice().to_vec(),
            camera.params(),
        ];
        let manifolds = [Manifold::Pose, Manifold::Euclidean, Manifold::Euclidean];
        check_residual(
            &res,
            &res.uv_px,
            &params,
            &manifolds,
            &format!("per-frame case {case}"),
        );
    }
}

use super::residuals::{BSplineReprojection, NaturalSplineReprojection, PerFrameReprojection};

#[test]
fn bspline_residual_jacobians_match_central_differences() {
    let mut r = rng(201);
    for case in 0..RANDOM_INPUTS {
        let camera = random_camera(&mut r);
        let first = random_pose(&mut r);
        let c0 = -(first.rotation.inverse() * first.translation);
        let rotations: [UnitQuaternion<f64>; 4] =
            std::array::from_fn(|_| so3::exp(&vec3(&mut r, 0.3)) * first.rotation);
        let centres: [Vector3<f64>; 4] = std::array::from_fn(|_| c0 + vec3(&mut r, 1.0));
        // u = 0 and u = 1 (the segments' ends) as named edge cases, for either curve.
        let mut u = || match case % 10 {
            0 => 0.0,
            1 => 1.0,
            _ => r.random_range(0.0..1.0),
        };
        let (u_rot, u_pos) = (u(), u());
        let pose = segment_pose(&rotations, u_rot, &centres, u_pos);
        let x = point_in_front(&mut r, &pose);
        let res = BSplineReprojection {
            camera,
            uv_px: observed(&camera, &pose, &x, &mut r),
            u_rot,
            u_pos,
        };
        let mut params: Vec<Vec<f64>> =
            rotations.iter().map(|q| vec![q.w, q.i, q.j, q.k]).collect();
        params.extend(centres.iter().map(|c| c.as_slice().to_vec()));
        params.push(x.as_slice().to_vec());
        params.push(camera.params());
        let mut manifolds = vec![Manifold::Rotation; 4];
        manifolds.extend([Manifold::Euclidean; 6]);
        check_residual(
            &res,
            &res.uv_px,
            &params,
            &manifolds,
            &format!("bspline case {case}, u = {u_rot} (rotation), {u_pos} (position)"),
        );
    }
}

/// A natural-spline trajectory through `m` random nearby poses, its coefficients moved off
/// the interpolating ones (so `|q| ≠ 1` at the frames).
fn random_natural(r: &mut ChaCha8Rng, m: usize) -> NaturalSplineTrajectory {
    let mut pose = random_pose(r);
    let mut poses = vec![pose];
    for _ in 1..m {
        let q = so3::exp(&vec3(r, 0.1)) * pose.rotation;
        pose = Pose::new(q, pose.translation + vec3(r, 0.3));
        poses.push(pose);
    }
    let mut traj = NaturalSplineTrajectory::interpolating(&poses).unwrap();
    let moved = traj
        .coefficients()
        .iter()
        .map(|x| x + r.random_range(-0.02..0.02))
        .collect();
    traj.set_coefficients(moved).unwrap();
    traj
}

/// The residual blocks of frame `k` of `traj` split into the chunks of [`build`].
fn natural_blocks(
    traj: &NaturalSplineTrajectory,
    k: usize,
) -> (Vec<f64>, Vec<usize>, Vec<Vec<f64>>) {
    let layout = traj.layout();
    let count = layout.dependency_count(k).unwrap();
    let starts = build::natural_chunk_starts(traj.frames());
    let last = starts.partition_point(|&s| s < count) - 1;
    let chunk_starts = starts[..=last + 1].to_vec();
    let chunks = (0..=last)
        .map(|j| traj.coefficients()[starts[j] * 7..starts[j + 1] * 7].to_vec())
        .collect();
    (
        layout.frame_weights(k).unwrap()[..count].to_vec(),
        chunk_starts,
        chunks,
    )
}

#[test]
fn natural_spline_residual_jacobians_match_central_differences() {
    let mut r = rng(202);
    for case in 0..RANDOM_INPUTS {
        let camera = random_camera(&mut r);
        let m = r.random_range(2..12);
        let traj = random_natural(&mut r, m);
        let k = r.random_range(0..m);
        let pose = traj.pose(k).unwrap();
        let x = point_in_front(&mut r, &pose);
        let (weights, chunk_starts, mut params) = natural_blocks(&traj, k);
        let chunks = params.len();
        let scales = chunk_scales(&weights, &chunk_starts);
        let res = NaturalSplineReprojection {
            camera,
            uv_px: observed(&camera, &pose, &x, &mut r),
            weights,
            chunk_starts,
        };
        params.push(x.as_slice().to_vec());
        params.push(camera.params());
        let mut manifolds = vec![Manifold::Euclidean; chunks];
        manifolds.extend([Manifold::Euclidean, Manifold::Euclidean]);
        let context = format!("natural case {case}, M = {m}, frame {k}");
        check_residual_scaled(&res, &res.uv_px, &params, &manifolds, &scales, &context);
    }
}

#[test]
fn quaternion_norm_jacobian_matches_central_differences() {
    let mut r = rng(203);
    for case in 0..RANDOM_INPUTS {
        let m = r.random_range(2..12);
        let traj = random_natural(&mut r, m);
        let k = r.random_range(0..m);
        let (weights, chunk_starts, params) = natural_blocks(&traj, k);
        let res = norm::QuaternionNorm {
            weights,
            chunk_starts,
        };
        let refs: Vec<&[f64]> = params.iter().map(Vec::as_slice).collect();
        let mut storage: Vec<Vec<f64>> = params.iter().map(|p| vec![0.0; p.len()]).collect();
        let mut value = [0.0];
        {
            let mut jacs: Vec<Option<&mut [f64]>> =
                storage.iter_mut().map(|s| Some(s.as_mut_slice())).collect();
            assert!(res.evaluate(&refs, &mut value, &mut jacs));
        }
        let q = traj.frame_params(k).unwrap();
        let want = q[..4].iter().map(|v| v * v).sum::<f64>() - 1.0;
        assert!((value[0] - want).abs() < 1e-12, "case {case}");
        for (b, p) in params.iter().enumerate() {
            let f = |x: &DVector<f64>| {
                let mut moved = params.clone();
                moved[b] = x.as_slice().to_vec();
                let refs: Vec<&[f64]> = moved.iter().map(Vec::as_slice).collect();
                let mut v = [0.0];
                let mut none: Vec<Option<&mut [f64]>> = (0..moved.len()).map(|_| None).collect();
                res.evaluate(&refs, &mut v, &mut none);
                DVector::from_column_slice(&v)
            };
            let numeric = numeric_jacobian_dyn(f, &DVector::from_column_slice(p));
            let analytic = DMatrix::from_row_slice(1, p.len(), &storage[b]);
            assert_dyn_jacobian_close(
                &analytic,
                &numeric,
                REL,
                ABS,
                &format!("norm case {case}, block {b}"),
            );
        }
    }
}

/// A simulated vehicle problem.
fn vehicle(frames: usize, points: usize, sparse: bool, seed: u64) -> (MovingCamera, Vec<Pose>) {
    let scene = sim::generate(
        &Preset::Vehicle(VehicleOptions {
            frames,
            points,
            sparse,
            ..VehicleOptions::default()
        }),
        &SimOptions {
            noise_px: 0.5,
            seed,
        },
    )
    .unwrap();
    let truth = scene.frames.iter().map(|f| f.rig_from_world).collect();
    (MovingCamera::from_scene(&scene, true).unwrap(), truth)
}

fn refine_all() -> Intrinsics {
    Intrinsics::Refine { fixed: vec![] }
}

#[test]
fn assembled_jacobians_match_finite_differences() {
    let (data, _) = vehicle(12, 80, false, 3);
    for model in [
        Model::PerFrame,
        Model::bspline(0.25),
        Model::BSpline {
            knot_spacing_s: 0.25,
            position_knot_spacing_s: 0.6,
        },
        Model::NaturalSpline,
    ] {
        let mut options = BuildOptions::new(model);
        options.intrinsics = refine_all();
        let built = build(&data, &options).unwrap();
        let check = ba_core::solver::check::jacobian(&built.problem).unwrap();
        assert!(check.passed(), "{}: {check:?}", model.name());
        assert!(
            check.entries > 1000,
            "{}: {} entries",
            model.name(),
            check.entries
        );
    }
}

#[test]
fn natural_spline_problem_has_the_structure_of_seed_example() {
    // Seed 000 §5: one point seen in three frames.
    let camera =
        Camera::from_name_and_params("pinhole", &[800.0, 800.0, 320.0, 240.0], 640, 480, None)
            .unwrap();
    let x = Vector3::new(0.2, -0.1, 10.0);
    let frames: Vec<FrameData> = (0..3)
        .map(|k| FrameData {
            name: format!("{}", k + 1),
            time_s: Some(k as f64 * 0.5),
            cam_from_world: Pose::new(
                so3::exp(&Vector3::new(0.0, 0.02 * k as f64, 0.0)),
                Vector3::new(-0.3 * k as f64, 0.0, 0.0),
            ),
        })
        .collect();
    let observations = frames
        .iter()
        .enumerate()
        .map(|(f, frame)| Observation {
            frame: f,
            point: 0,
            uv_px: camera
                .project(&frame.cam_from_world.transform_point(&x))
                .unwrap(),
            sigma_px: 1.0,
        })
        .collect();
    let data = MovingCamera {
        camera,
        frames,
        points: vec![PointData { id: 0, xyz: x }],
        observations,
    };
    let built = build(&data, &BuildOptions::new(Model::NaturalSpline)).unwrap();
    let PoseBlocks::NaturalSpline {
        chunks,
        chunk_starts,
        ..
    } = &built.poses
    else {
        panic!("not a natural spline");
    };
    // 3 coefficients (a, b, d_1) per channel, one chunk each: 7 · 3 = 21 coefficients, plus
    // the point's 3: the seed's 24-entry state vector without its homogeneous coordinates.
    assert_eq!(chunk_starts, &vec![0, 1, 2, 3]);
    let coefficients: usize = chunks
        .iter()
        .map(|c| built.problem.values(*c).unwrap().len())
        .sum();
    assert_eq!(coefficients, 21);
    assert_eq!(coefficients + 3, 24);
    // Reprojection residuals come first, one per frame: frame 1 depends on `a` only, frames 2
    // and 3 on `a, b, d_1`.
    let point = built.points[0].unwrap();
    let p = &built.problem;
    let blocks = |k: u32| {
        p.residual_blocks(ba_core::solver::ResidualId(k))
            .unwrap()
            .to_vec()
    };
    assert_eq!(blocks(0), vec![chunks[0], point, built.intrinsics]);
    assert_eq!(
        blocks(1),
        vec![chunks[0], chunks[1], chunks[2], point, built.intrinsics]
    );
    assert_eq!(
        blocks(2),
        vec![chunks[0], chunks[1], chunks[2], point, built.intrinsics]
    );
    // Then the three unit-norm residuals of the quaternion channels.
    assert_eq!(p.num_residuals(), 6);
    assert_eq!(blocks(3), vec![chunks[0]]);
    // The gauge holds frame 1's seven `a` coefficients and one translation coefficient.
    let free: usize = chunks.iter().map(|c| p.free_dim(*c).unwrap()).sum();
    assert_eq!(free, 21 - 8);
}

#[test]
fn oversized_natural_spline_is_refused_with_the_reason() {
    let (data, _) = vehicle(crate::natural::MAX_FRAMES + 1, 60, false, 4);
    let err = build(&data, &BuildOptions::new(Model::NaturalSpline))
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("dense") && err.contains("B-spline"), "{err}");
}

fn quiet_options() -> SolveOptions {
    SolveOptions {
        max_iterations: 100,
        ..SolveOptions::default()
    }
}

#[test]
fn every_model_solves_a_small_vehicle_problem() {
    let (data, truth) = vehicle(24, 150, false, 5);
    for model in [Model::PerFrame, Model::bspline(0.2), Model::NaturalSpline] {
        let out = adjust(&data, &BuildOptions::new(model), &quiet_options(), |_| {}).unwrap();
        assert!(out.problem.excluded.frames.is_empty(), "{:?}", out.warnings);
        // σ = 0.5 px per coordinate: the RMS of the 2-D residual is about 0.5·√2.
        assert!(
            out.reprojection.rms_px < 0.8,
            "{}: {:?}",
            model.name(),
            out.reprojection
        );
        let times: Vec<Option<f64>> = data.frames.iter().map(|f| f.time_s).collect();
        let estimated: Vec<Option<Pose>> = (0..data.frames.len())
            .map(|k| out.solution.trajectory.frame_pose(k, times[k]).unwrap())
            .collect();
        let e = pose_errors(&estimated, &truth, None).unwrap();
        assert!(
            e.position_rms < 0.05 && e.angle_rms_rad < 1e-3,
            "{}: {e:?}",
            model.name()
        );
    }
}

#[test]
fn sparse_vehicle_spline_estimates_the_frames_per_frame_ba_drops() {
    // The `vehicle --sparse` scene of `bacal simulate` with its defaults (seed 1).
    let (data, truth) = vehicle(120, 600, true, 1);
    let counts = data.points_per_frame();
    let starved: Vec<usize> = (0..counts.len()).filter(|&f| counts[f] < 3).collect();
    assert!(!starved.is_empty());
    let per_frame = adjust(
        &data,
        &BuildOptions::new(Model::PerFrame),
        &quiet_options(),
        |_| {},
    )
    .unwrap();
    for f in &starved {
        assert!(per_frame.problem.excluded.frames.contains(f));
        let named = format!("`{}` ({} point", data.frames[*f].name, counts[*f]);
        assert!(
            per_frame.warnings.iter().any(|w| w.contains(&named)),
            "{named}: {:?}",
            per_frame.warnings
        );
    }
    let spline = adjust(
        &data,
        &BuildOptions::new(Model::bspline(0.5)),
        &quiet_options(),
        |_| {},
    )
    .unwrap();
    assert!(spline.problem.excluded.frames.is_empty());
    let times: Vec<Option<f64>> = data.frames.iter().map(|f| f.time_s).collect();
    let poses = |t: &Trajectory| -> Vec<Option<Pose>> {
        (0..data.frames.len())
            .map(|k| t.frame_pose(k, times[k]).unwrap())
            .collect()
    };
    let spline_poses = poses(&spline.solution.trajectory);
    assert!(spline_poses.iter().all(Option::is_some));
    let frame_poses = poses(&per_frame.solution.trajectory);
    let common: Vec<usize> = (0..data.frames.len())
        .filter(|&k| frame_poses[k].is_some())
        .collect();
    let e_frame = pose_errors(&frame_poses, &truth, None).unwrap();
    let on_common: Vec<Option<Pose>> = (0..spline_poses.len())
        .map(|k| spline_poses[k].filter(|_| common.contains(&k)))
        .collect();
    let e_spline = pose_errors(&on_common, &truth, None).unwrap();
    // At least 30 % lower on the frames both estimate (measured: 0.129 m vs 0.269 m and
    // 2.6e-3 vs 4.4e-3 rad).
    assert!(
        e_spline.position_rms < 0.7 * e_frame.position_rms,
        "{e_spline:?} vs {e_frame:?}"
    );
    assert!(
        e_spline.angle_rms_rad < 0.7 * e_frame.angle_rms_rad,
        "{e_spline:?} vs {e_frame:?}"
    );
}

#[test]
fn per_frame_poses_are_interpolated_between_estimated_frames() {
    let q = |z: f64| so3::exp(&Vector3::new(0.0, 0.0, z));
    let at = |z: f64, c: f64| Pose::new(q(z), -(q(z) * Vector3::new(c, 0.0, 0.0)));
    let traj = Trajectory::PerFrame(vec![Some(at(0.0, 0.0)), None, Some(at(0.2, 2.0))]);
    let times = [0.0, 1.0, 2.0];
    assert_eq!(traj.pose_at(0.0, &times).unwrap(), at(0.0, 0.0));
    assert!(
        traj.pose_at(2.0, &times)
            .unwrap()
            .boxminus(&at(0.2, 2.0))
            .amax()
            < 1e-15
    );
    // Frame 1 is excluded: t = 1 is halfway between frames 0 and 2.
    let mid = traj.pose_at(1.0, &times).unwrap();
    assert!(mid.boxminus(&at(0.1, 1.0)).amax() < 1e-12, "{mid}");
    assert!(traj.pose_at(-0.1, &times).is_err());
    assert!(traj.pose_at(2.1, &times).is_err());
    assert_eq!(traj.frame_pose(1, Some(1.0)).unwrap(), None);
}

#[test]
fn natural_spline_poses_between_frames_follow_the_splines() {
    let mut r = rng(204);
    let traj = random_natural(&mut r, 6);
    let wrapped = Trajectory::NaturalSpline {
        spline: traj.clone(),
        t0_s: 10.0,
        dt_s: 0.5,
    };
    let times: Vec<f64> = (0..6).map(|k| 10.0 + 0.5 * k as f64).collect();
    for (k, &t) in times.iter().enumerate() {
        let want = traj.pose(k).unwrap();
        assert!(wrapped.pose_at(t, &times).unwrap().boxminus(&want).amax() < 1e-12);
        assert_eq!(wrapped.frame_pose(k, Some(t)).unwrap(), Some(want));
    }
    assert!(wrapped.pose_at(9.9, &times).is_err());
    assert!(wrapped.pose_at(12.6, &times).is_err());
    // Between frames: the channel splines at the frame coordinate, normalised.
    let p = wrapped.pose_at(11.25, &times).unwrap();
    assert_eq!(p, traj.pose_at_coordinate(2.5).unwrap());
}

#[test]
fn sparse_vehicle_bspline_reaches_the_same_minimum_from_the_truth() {
    // Issue #6 diagnosis: on seeds 1 and 8 of `vehicle --sparse` the B-spline at 0.4 s has a
    // larger pose error than per-frame BA. Not a local minimum of the start: started from the
    // truth (true points, the spline fitted to the true poses) the solve reaches the same
    // cost and the same poses as from the perturbed start, and the truth's fit has a clearly
    // higher cost, so the data themselves prefer the drifted solution (measured, seed 1:
    // 179.5 at the truth's fit, 108.834 at the minimum from either start).
    let model = Model::bspline(0.4);
    for seed in [1, 8] {
        let scene = sim::generate(
            &Preset::Vehicle(VehicleOptions {
                sparse: true,
                ..VehicleOptions::default()
            }),
            &SimOptions {
                noise_px: 0.5,
                seed,
            },
        )
        .unwrap();
        let truth: Vec<Pose> = scene.frames.iter().map(|f| f.rig_from_world).collect();
        let perturbed = MovingCamera::from_scene(&scene, true).unwrap();
        let from_truth_data = MovingCamera::from_scene(&scene, false).unwrap();
        let options = BuildOptions::new(model);
        let a = adjust(&perturbed, &options, &quiet_options(), |_| {}).unwrap();
        let b = adjust(&from_truth_data, &options, &quiet_options(), |_| {}).unwrap();
        // Seed 1's frames after the track break at frame 83 are named as weakly linked.
        let weak = a.warnings.iter().any(|w| {
            w.contains("weakly determined") && w.contains("`0083`") && w.contains("`0119`")
        });
        assert_eq!(weak, seed == 1, "seed {seed}: {:?}", a.warnings);
        let (ca, cb) = (a.report.final_cost, b.report.final_cost);
        assert!((ca - cb).abs() < 1e-6 * cb, "seed {seed}: {ca} vs {cb}");
        assert!(
            b.report.initial_cost > 1.3 * cb,
            "seed {seed}: the truth's fit costs {} against the minimum {cb}",
            b.report.initial_cost
        );
        let times: Vec<Option<f64>> = perturbed.frames.iter().map(|f| f.time_s).collect();
        let poses = |t: &Trajectory| -> Vec<Option<Pose>> {
            (0..times.len())
                .map(|k| t.frame_pose(k, times[k]).unwrap())
                .collect()
        };
        let ea = pose_errors(&poses(&a.solution.trajectory), &truth, None).unwrap();
        let eb = pose_errors(&poses(&b.solution.trajectory), &truth, None).unwrap();
        // The solves stop on the cost; along the drift direction the cost is so flat that the
        // two stopping points differ by ~0.1 % in position error (seed 8: 0.3548 vs 0.3543 m),
        // against ±50 % between knot spacings or noise draws.
        assert!(
            (ea.position_rms - eb.position_rms).abs() < 1e-2 * eb.position_rms
                && (ea.angle_rms_rad - eb.angle_rms_rad).abs() < 1e-2 * eb.angle_rms_rad,
            "seed {seed}: {ea:?} vs {eb:?}"
        );
    }
}

#[test]
fn acceleration_prior_jacobians_match_central_differences() {
    let mut r = rng(205);
    for case in 0..RANDOM_INPUTS {
        let first = random_pose(&mut r);
        // Nearby controls as along a trajectory, and some far apart (up to 1.5 rad).
        let spread = if case % 5 == 0 { 1.5 } else { 0.2 };
        let c0 = -(first.rotation.inverse() * first.translation);
        let rotations: Vec<Vec<f64>> = (0..3)
            .map(|_| {
                let q = so3::exp(&vec3(&mut r, spread)) * first.rotation;
                vec![q.w, q.i, q.j, q.k]
            })
            .collect();
        let centres: Vec<Vec<f64>> = (0..3)
            .map(|_| (c0 + vec3(&mut r, 5.0)).as_slice().to_vec())
            .collect();
        let angular = AngularAccelerationPrior {
            knot_spacing_s: r.random_range(0.05..2.0),
            sigma: r.random_range(0.1..5.0),
        };
        let linear = LinearAccelerationPrior {
            knot_spacing_s: r.random_range(0.05..2.0),
            sigma: r.random_range(0.1..5.0),
        };
        // Rounding scale of the output: the rotation vectors (size ≤ π) enter scaled by
        // 1/(Δt² σ_α), the centres (size |c|) by 1/(Δt² σ_a).
        let rot_scale = std::f64::consts::PI / (angular.knot_spacing_s.powi(2) * angular.sigma);
        let centre = centres
            .iter()
            .flatten()
            .fold(0.0_f64, |m, x| m.max(x.abs()));
        let pos_scale = centre / (linear.knot_spacing_s.powi(2) * linear.sigma);
        let context = format!("case {case}");
        check_prior(
            &angular,
            &rotations,
            Manifold::Rotation,
            rot_scale,
            &context,
        );
        check_prior(&linear, &centres, Manifold::Euclidean, pos_scale, &context);
    }
}

/// FD check of a 3-row prior residual on three blocks; `scale` is the output's rounding scale.
fn check_prior(
    res: &dyn Residual,
    params: &[Vec<f64>],
    manifold: Manifold,
    scale: f64,
    context: &str,
) {
    let refs: Vec<&[f64]> = params.iter().map(Vec::as_slice).collect();
    let mut storage = vec![vec![0.0; 9]; 3];
    let mut value = DVector::zeros(3);
    {
        let mut jacs: Vec<Option<&mut [f64]>> =
            storage.iter_mut().map(|s| Some(s.as_mut_slice())).collect();
        assert!(res.evaluate(&refs, value.as_mut_slice(), &mut jacs));
    }
    let plain = evaluate(res, params).unwrap();
    assert_eq!(plain, value, "{context}: value differs without Jacobians");
    let out = scale.max(value.amax()).max(1.0);
    for b in 0..3 {
        let analytic = DMatrix::from_row_slice(3, 3, &storage[b]);
        let f = |delta: &DVector<f64>| {
            let mut moved = params.to_vec();
            moved[b] = plus(manifold, &params[b], delta.as_slice());
            evaluate(res, &moved).unwrap()
        };
        let numeric = numeric_jacobian_dyn(f, &DVector::zeros(3));
        assert_dyn_jacobian_close(
            &(analytic / out),
            &(numeric / out),
            REL,
            ABS,
            &format!("{context}: {manifold:?} prior block {b} / {out}"),
        );
    }
}

#[test]
fn acceleration_prior_is_zero_on_uniform_motion_and_gaussian_in_units() {
    // Constant velocity and constant angular rate: zero. A centre acceleration a over Δt²
    // gives a / σ_a; an angular one about a fixed axis α / σ_α.
    let dt = 0.4;
    let prior = MotionPrior {
        sigma_acc: 2.0,
        sigma_angacc: 0.5,
    };
    let angular = AngularAccelerationPrior {
        knot_spacing_s: dt,
        sigma: prior.sigma_angacc,
    };
    let linear = LinearAccelerationPrior {
        knot_spacing_s: dt,
        sigma: prior.sigma_acc,
    };
    let axis = Vector3::new(0.0, 0.0, 1.0);
    let (a, alpha, w0, v0) = (3.0, 0.2, 0.1, Vector3::new(10.0, 1.0, 0.0));
    for (acc, angacc) in [(0.0, 0.0), (a, alpha)] {
        let times = [0.0, dt, 2.0 * dt];
        let rotations: Vec<Vec<f64>> = times
            .iter()
            .map(|t| {
                let q = so3::exp(&(axis * (w0 * t + 0.5 * angacc * t * t)));
                vec![q.w, q.i, q.j, q.k]
            })
            .collect();
        let centres: Vec<Vec<f64>> = times
            .iter()
            .map(|t| {
                (v0 * *t + Vector3::new(0.5 * acc * t * t, 0.0, 0.0))
                    .as_slice()
                    .to_vec()
            })
            .collect();
        let rot = evaluate(&angular, &rotations).unwrap();
        let pos = evaluate(&linear, &centres).unwrap();
        let expected_rot = [0.0, 0.0, angacc / 0.5];
        let expected_pos = [acc / 2.0, 0.0, 0.0];
        for (v, e) in rot
            .iter()
            .chain(pos.iter())
            .zip(expected_rot.iter().chain(&expected_pos))
        {
            assert!((v - e).abs() < 1e-9, "{rot:?} {pos:?}");
        }
    }
    assert_eq!(MotionPrior::parse("2").unwrap().sigma_angacc, 2.0);
    assert_eq!(MotionPrior::parse("2,0.5").unwrap(), prior);
    assert!(MotionPrior::parse("2,0").is_err());
    assert!(MotionPrior::parse("a").is_err());
    assert!(MotionPrior::parse("1,2,3").is_err());
}

#[test]
fn bspline_with_motion_prior_has_checked_jacobians_and_solves_the_sparse_vehicle() {
    let (data, _) = vehicle(12, 80, false, 3);
    let mut options = BuildOptions::new(Model::bspline(0.25));
    options.intrinsics = refine_all();
    options.motion_prior = Some(MotionPrior::parse("2,1").unwrap());
    let plain = build(&data, &BuildOptions::new(options.model)).unwrap();
    let built = build(&data, &options).unwrap();
    let check = ba_core::solver::check::jacobian(&built.problem).unwrap();
    assert!(check.passed(), "{check:?}");
    let PoseBlocks::BSpline {
        rotations, centres, ..
    } = &built.poses
    else {
        panic!("not a B-spline")
    };
    assert_eq!(
        built.problem.num_residuals(),
        plain.problem.num_residuals() + rotations.len() - 2 + centres.len() - 2
    );
    assert_eq!(built.gauge, plain.gauge);

    // The sparse vehicle: the rank check passes with the prior and every frame, including
    // those with fewer than 3 points, is estimated.
    let (data, _) = vehicle(60, 400, true, 1);
    let mut options = BuildOptions::new(Model::bspline(0.4));
    options.motion_prior = Some(MotionPrior::parse("2,1").unwrap());
    let out = adjust(&data, &options, &quiet_options(), |_| {}).unwrap();
    assert!(out.problem.excluded.frames.is_empty());
    let counts = data.points_per_frame();
    assert!(counts.iter().any(|&c| c < 3));
    for (k, frame) in data.frames.iter().enumerate() {
        assert!(
            out.solution
                .trajectory
                .frame_pose(k, frame.time_s)
                .unwrap()
                .is_some(),
            "frame {k} ({} points) not estimated",
            counts[k]
        );
    }
}

#[test]
fn spacing_candidates_are_multiples_up_to_the_span() {
    let times: Vec<f64> = (0..25).map(|k| k as f64 * 0.1).collect();
    let span = times[24] - times[0];
    let c = spacing::default_candidates(&times).unwrap();
    assert!((c[0] - 0.1).abs() < 1e-12 && (c[1] - 0.15).abs() < 1e-12);
    assert!(c.windows(2).all(|w| w[1] > w[0]));
    // The last candidate is the first that spans the 2.4 s.
    assert!(*c.last().unwrap() >= span && c[c.len() - 2] < span);
    let p = spacing::position_candidates(&times, 0.3).unwrap();
    assert_eq!(p[0], 0.3);
    assert!(
        p.iter()
            .zip(spacing::POSITION_MULTIPLES)
            .all(|(x, m)| (x - m * 0.3).abs() < 1e-12)
    );
    assert!(*p.last().unwrap() >= span && p[p.len() - 2] < span);
    assert!(spacing::default_candidates(&[1.0]).is_err());
    assert!(spacing::position_candidates(&times, 0.0).is_err());
    assert!(spacing::position_candidates(&[1.0], 0.3).is_err());
}

#[test]
fn position_spacing_search_keeps_the_rotations_and_takes_the_best_held_out_rms() {
    let (data, _) = vehicle(30, 150, false, 5);
    let base = BuildOptions::new(Model::PerFrame);
    let rotation_spacing = 0.3;
    let mut options = SpacingOptions::for_positions(&data, rotation_spacing).unwrap();
    options.folds = 2;
    assert_eq!(options.tolerance, spacing::POSITION_TOLERANCE);
    let choice =
        choose_position_knot_spacing(&data, &base, &quiet_options(), &options, rotation_spacing)
            .unwrap();
    assert_eq!(choice.trials[0].knot_spacing_s, rotation_spacing);
    let evaluated: Vec<&SpacingTrial> = choice
        .trials
        .iter()
        .filter(|t| t.refused.is_none())
        .collect();
    assert!(evaluated.len() >= 3, "{:?}", choice.trials);
    // The curve being chosen is the centres': their count falls with the spacing, while the
    // pose parameters keep the 3 per control rotation of the fixed rotation spacing.
    let span = data.times("B-spline").unwrap();
    let span = span[span.len() - 1] - span[0];
    for t in &evaluated {
        let centres = crate::knots::controls_needed(0.0, span, t.knot_spacing_s).unwrap();
        assert_eq!(t.controls, centres, "{t:?}");
    }
    let best = evaluated
        .iter()
        .map(|t| t.heldout_rms_px)
        .fold(f64::INFINITY, f64::min);
    assert_eq!(choice.trials[choice.chosen].heldout_rms_px, best);

    // The first search's rule: the largest spacing within the tolerance of its best.
    let mut first = SpacingOptions::for_data(&data).unwrap();
    first.folds = 2;
    let c = choose_knot_spacing(&data, &base, &quiet_options(), &first).unwrap();
    let best = c
        .trials
        .iter()
        .filter(|t| t.refused.is_none())
        .map(|t| t.heldout_rms_px)
        .fold(f64::INFINITY, f64::min);
    let chosen = &c.trials[c.chosen];
    assert!(chosen.heldout_rms_px <= best * (1.0 + first.tolerance));
    assert!(
        c.trials[c.chosen + 1..]
            .iter()
            .all(|t| t.refused.is_some() || t.heldout_rms_px > best * (1.0 + first.tolerance))
    );
}
