//! Engine tests on simulated problems with known truth, with a test-only pinhole
//! reprojection residual (the camera models live in `camera/`; these tests must not depend
//! on them).

use super::*;
use crate::Error;
use crate::testing::rng;
use nalgebra::{Matrix2x3, Matrix3, UnitQuaternion, Vector2, Vector3};
use rand::Rng;
use rand_distr::{Distribution, Normal};

/// `uv = [fx x/z + cx, fy y/z + cy]` of `p_c = R X + t`; blocks `[pose, intrinsics, point]`.
struct Reprojection {
    uv: Vector2<f64>,
}

fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

fn pose_parts(p: &[f64]) -> (UnitQuaternion<f64>, Vector3<f64>) {
    let q = UnitQuaternion::new_normalize(nalgebra::Quaternion::new(p[0], p[1], p[2], p[3]));
    (q, Vector3::new(p[4], p[5], p[6]))
}

impl Residual for Reprojection {
    fn dim(&self) -> usize {
        2
    }
    fn evaluate(
        &self,
        params: &[&[f64]],
        residual: &mut [f64],
        jacobians: &mut [Option<&mut [f64]>],
    ) -> bool {
        let (q, t) = pose_parts(params[0]);
        let k = params[1];
        let x = Vector3::new(params[2][0], params[2][1], params[2][2]);
        let pc = q * x + t;
        if pc.z < 1e-6 {
            return false;
        }
        let (fx, fy, cx, cy) = (k[0], k[1], k[2], k[3]);
        residual[0] = fx * pc.x / pc.z + cx - self.uv.x;
        residual[1] = fy * pc.y / pc.z + cy - self.uv.y;
        let iz = 1.0 / pc.z;
        let duv_dpc = Matrix2x3::new(
            fx * iz,
            0.0,
            -fx * pc.x * iz * iz,
            0.0,
            fy * iz,
            -fy * pc.y * iz * iz,
        );
        if let Some(j) = jacobians[0].as_deref_mut() {
            let dr = duv_dpc * (-skew(&pc));
            for row in 0..2 {
                for c in 0..3 {
                    j[row * 6 + c] = dr[(row, c)];
                    j[row * 6 + 3 + c] = duv_dpc[(row, c)];
                }
            }
        }
        if let Some(j) = jacobians[1].as_deref_mut() {
            j.copy_from_slice(&[pc.x * iz, 0.0, 1.0, 0.0, 0.0, pc.y * iz, 0.0, 1.0]);
        }
        if let Some(j) = jacobians[2].as_deref_mut() {
            let d = duv_dpc * q.to_rotation_matrix().matrix();
            for row in 0..2 {
                for c in 0..3 {
                    j[row * 3 + c] = d[(row, c)];
                }
            }
        }
        true
    }
}

struct Scene {
    problem: Problem,
    poses: Vec<BlockId>,
    intrinsics: BlockId,
    points: Vec<BlockId>,
    true_points: Vec<Vector3<f64>>,
    outliers: usize,
    /// Per point: how many of its observations are outliers.
    point_outliers: Vec<usize>,
}

struct SceneSpec {
    cameras: usize,
    points: usize,
    noise_px: f64,
    outlier_fraction: f64,
    loss: Loss,
    perturb: bool,
    fix_gauge: bool,
    /// 0: every camera sees every point; else point `j` is seen by the `window` consecutive
    /// cameras starting at `j mod (cameras − window + 1)` (a banded camera graph, so the
    /// reduced matrix has zero blocks).
    window: usize,
    /// Scale of the start's perturbation (1 = the default).
    perturb_scale: f64,
}

impl Default for SceneSpec {
    fn default() -> Self {
        SceneSpec {
            cameras: 6,
            points: 120,
            noise_px: 0.5,
            outlier_fraction: 0.0,
            loss: Loss::TRIVIAL,
            perturb: true,
            fix_gauge: true,
            window: 0,
            perturb_scale: 1.0,
        }
    }
}

fn pose_values(q: &UnitQuaternion<f64>, t: &Vector3<f64>) -> [f64; 7] {
    [q.w, q.i, q.j, q.k, t.x, t.y, t.z]
}

/// Camera `i` of `n` on an arc of radius 3.5 m looking at the origin (`cam_from_world`).
fn arc_pose(i: usize, n: usize) -> (UnitQuaternion<f64>, Vector3<f64>) {
    let angle = -0.8 + 1.6 * i as f64 / (n.max(2) - 1) as f64;
    let centre = Vector3::new(
        3.5 * angle.sin(),
        0.3 * (i as f64).cos(),
        -3.5 * angle.cos(),
    );
    // Look at the origin: camera z axis towards −centre.
    let z = (-centre).normalize();
    let x = Vector3::y().cross(&z).normalize();
    let y = z.cross(&x);
    let r_cw = Matrix3::from_columns(&[x, y, z]).transpose();
    (UnitQuaternion::from_matrix(&r_cw), -(r_cw * centre))
}

/// The pose perturbed by up to `scale` × 0.01 rad and `scale` × 0.05 m per axis.
fn perturbed_pose(
    scale: f64,
    q: &UnitQuaternion<f64>,
    t: &Vector3<f64>,
    g: &mut impl Rng,
) -> (UnitQuaternion<f64>, Vector3<f64>) {
    let dq = UnitQuaternion::from_scaled_axis(
        scale
            * Vector3::new(
                g.random_range(-0.01..0.01),
                g.random_range(-0.01..0.01),
                g.random_range(-0.01..0.01),
            ),
    );
    let dt = scale
        * Vector3::new(
            g.random_range(-0.05..0.05),
            g.random_range(-0.05..0.05),
            g.random_range(-0.05..0.05),
        );
    (dq * q, t + dt)
}

/// Point `j` perturbed by up to `scale` × 0.1 per axis; point 0 fixes the scale, so its x
/// stays at the truth.
fn perturbed_point(scale: f64, j: usize, x: &Vector3<f64>, g: &mut impl Rng) -> Vector3<f64> {
    if j == 0 {
        x + scale * Vector3::new(0.0, g.random_range(-0.1..0.1), g.random_range(-0.1..0.1))
    } else {
        x + scale
            * Vector3::new(
                g.random_range(-0.1..0.1),
                g.random_range(-0.1..0.1),
                g.random_range(-0.1..0.1),
            )
    }
}

/// The pinhole projection with `k = [fx, fy, cx, cy]`.
fn pinhole(k: &[f64; 4], pc: &Vector3<f64>) -> Vector2<f64> {
    Vector2::new(k[0] * pc.x / pc.z + k[2], k[1] * pc.y / pc.z + k[3])
}

/// Cameras on an arc looking at points in a 2 m cube around the origin, 6 m away.
fn scene(seed: u64, spec: &SceneSpec) -> Scene {
    let mut g = rng(seed);
    // Outliers from their own stream, so a scene with outliers has the same inliers.
    let mut g_out = rng(seed + 1_000_000);
    let noise = Normal::new(0.0, spec.noise_px.max(1e-300)).unwrap();
    let k_true = [500.0, 500.0, 320.0, 240.0];
    let mut problem = Problem::new();
    let k_init = if spec.perturb {
        [510.0, 510.0, 322.0, 237.0]
    } else {
        k_true
    };
    let intrinsics = problem
        .add_block(
            "camera intrinsics",
            BlockKind::Intrinsics,
            Manifold::Euclidean,
            &k_init,
        )
        .unwrap();
    let mut poses = Vec::new();
    let mut true_poses = Vec::new();
    for i in 0..spec.cameras {
        let (q, t) = arc_pose(i, spec.cameras);
        true_poses.push((q, t));
        let (qi, ti) = if spec.perturb && i > 0 {
            perturbed_pose(spec.perturb_scale, &q, &t, &mut g)
        } else {
            (q, t)
        };
        let id = problem
            .add_block(
                format!("camera {i}"),
                BlockKind::CameraPose,
                Manifold::Pose,
                &pose_values(&qi, &ti),
            )
            .unwrap();
        poses.push(id);
    }
    if spec.fix_gauge {
        problem.set_fixed(poses[0], true).unwrap();
    }
    let mut points = Vec::new();
    let mut true_points = Vec::new();
    let mut outliers = 0;
    let mut point_outliers = Vec::new();
    for j in 0..spec.points {
        point_outliers.push(0);
        let x = Vector3::new(
            g.random_range(-1.0..1.0),
            g.random_range(-1.0..1.0),
            g.random_range(-1.0..1.0),
        );
        true_points.push(x);
        let xi = if spec.perturb {
            perturbed_point(spec.perturb_scale, j, &x, &mut g)
        } else {
            x
        };
        let id = problem
            .add_block(
                format!("point {j}"),
                BlockKind::Point,
                Manifold::Euclidean,
                xi.as_slice(),
            )
            .unwrap();
        points.push(id);
        if spec.fix_gauge && j == 0 {
            // Scale: hold the x coordinate of point 0.
            problem.fix_coordinates(id, &[0]).unwrap();
        }
        let seen_by = if spec.window == 0 {
            0..spec.cameras
        } else {
            let first = j % (spec.cameras - spec.window + 1);
            first..first + spec.window
        };
        for (i, (q, t)) in true_poses.iter().enumerate() {
            if !seen_by.contains(&i) {
                continue;
            }
            let mut uv = pinhole(&k_true, &(q * x + t));
            uv += Vector2::new(noise.sample(&mut g), noise.sample(&mut g));
            if spec.noise_px == 0.0 {
                uv = pinhole(&k_true, &(q * x + t));
            }
            if g_out.random::<f64>() < spec.outlier_fraction {
                let a = g_out.random_range(0.0..std::f64::consts::TAU);
                uv += g_out.random_range(20.0..60.0) * Vector2::new(a.cos(), a.sin());
                outliers += 1;
                point_outliers[j] += 1;
            }
            problem
                .add_residual(
                    Reprojection { uv },
                    &[poses[i], intrinsics, id],
                    ResidualOptions {
                        sigma: spec.noise_px.max(0.1),
                        loss: spec.loss,
                    },
                )
                .unwrap();
        }
    }
    Scene {
        problem,
        poses,
        intrinsics,
        points,
        true_points,
        outliers,
        point_outliers,
    }
}

fn tight(solver: LinearSolver) -> SolveOptions {
    SolveOptions {
        linear_solver: solver,
        function_tolerance: 1e-14,
        gradient_tolerance: 1e-14,
        parameter_tolerance: 1e-14,
        pcg_tolerance: 1e-12,
        max_iterations: 100,
        ..Default::default()
    }
}

#[test]
fn converges_to_the_truth_within_the_noise() {
    let mut s = scene(1, &SceneSpec::default());
    let mut seen = Vec::new();
    let report = solve(&mut s.problem, &SolveOptions::default(), |it| {
        seen.push(it.iteration)
    })
    .unwrap();
    assert_eq!(
        report.termination,
        Termination::Converged,
        "{}",
        report.message
    );
    assert_eq!(seen.len(), report.history.len());
    assert_eq!(seen[0], 0);
    assert!(report.initial_cost > 100.0 * report.final_cost);
    // RMS of 2-D residuals with σ = 0.5 px per axis: E[rms²] = σ²·2·(m − n)/m.
    let m = report.residual_rows as f64;
    let expect = 0.5 * (2.0 * (m - report.parameters as f64) / m).sqrt();
    assert!(
        (report.final_rms - expect).abs() < 0.05 * expect,
        "rms {} vs {expect}",
        report.final_rms
    );
    // Every estimate within the noise: |x − truth| ≤ 4.5 σ (σ from the covariance; 360
    // point coordinates, so a 4.5σ bound fails by chance with probability ~2e-3).
    let mut blocks = s.points.clone();
    blocks.push(s.intrinsics);
    let cov =
        crate::stats::covariance::marginals(&s.problem, &blocks, &SolveOptions::default()).unwrap();
    let mut worst = 0.0f64;
    for (k, (id, truth)) in s.points.iter().zip(&s.true_points).enumerate() {
        let v = s.problem.values(*id).unwrap();
        for i in 0..3 {
            let var = cov.blocks[k][(i, i)];
            if var > 0.0 {
                worst = worst.max((v[i] - truth[i]).abs() / var.sqrt());
            }
        }
    }
    let k = s.problem.values(s.intrinsics).unwrap();
    let ck = cov.blocks.last().unwrap();
    for (i, truth) in [500.0, 500.0, 320.0, 240.0].iter().enumerate() {
        worst = worst.max((k[i] - truth).abs() / ck[(i, i)].sqrt());
    }
    assert!(worst < 4.5, "worst deviation from the truth: {worst} σ");
    let history_costs: Vec<f64> = report.history.iter().map(|h| h.cost).collect();
    assert!(history_costs.windows(2).all(|w| w[1] <= w[0]));
}

#[test]
fn zero_noise_recovers_the_truth_exactly() {
    let spec = SceneSpec {
        noise_px: 0.0,
        ..Default::default()
    };
    let mut s = scene(2, &spec);
    let report = solve(&mut s.problem, &tight(LinearSolver::Dense), |_| {}).unwrap();
    assert!(report.final_cost < 1e-16, "{}", report.final_cost);
    let k = s.problem.values(s.intrinsics).unwrap();
    assert!(
        (k[0] - 500.0).abs() < 1e-6 && (k[3] - 240.0).abs() < 1e-6,
        "{k:?}"
    );
    for (id, truth) in s.points.iter().zip(&s.true_points) {
        let v = s.problem.values(*id).unwrap();
        assert!((Vector3::new(v[0], v[1], v[2]) - truth).norm() < 1e-8);
    }
}

#[test]
fn dense_sparse_and_iterative_agree() {
    let mut costs = Vec::new();
    for solver in [
        LinearSolver::Dense,
        LinearSolver::Sparse,
        LinearSolver::Iterative,
    ] {
        let mut s = scene(3, &SceneSpec::default());
        let report = solve(&mut s.problem, &tight(solver), |_| {}).unwrap();
        assert_eq!(report.linear_solver, solver);
        costs.push(report.final_cost);
    }
    for c in &costs[1..] {
        assert!(((c - costs[0]) / costs[0]).abs() < 1e-8, "{costs:?}");
    }
}

/// A banded camera graph: the reduced matrix has zero blocks (cameras 0 and 9 share no
/// point), and a poor start makes the trust region reject steps.
fn banded(perturb_scale: f64) -> SceneSpec {
    SceneSpec {
        cameras: 10,
        points: 200,
        window: 3,
        perturb_scale,
        ..Default::default()
    }
}

#[test]
fn dense_and_sparse_agree_at_every_iteration_on_a_banded_graph() {
    // Regression: the dense factor was overwritten in place and refilled only on the pattern
    // of `S`, so from the second factorisation on, the fill-in of the previous Cholesky
    // factor stayed in the zero blocks and every later step was wrong.
    let opts = |solver| SolveOptions {
        linear_solver: solver,
        max_iterations: 30,
        ..Default::default()
    };
    let mut a = scene(16, &banded(3.0));
    let mut b = scene(16, &banded(3.0));
    let ra = solve(&mut a.problem, &opts(LinearSolver::Dense), |_| {}).unwrap();
    let rb = solve(&mut b.problem, &opts(LinearSolver::Sparse), |_| {}).unwrap();
    assert!(ra.iterations > 3);
    assert_eq!(ra.history.len(), rb.history.len());
    for (x, y) in ra.history.iter().zip(&rb.history) {
        assert!(
            (x.cost - y.cost).abs() <= 1e-9 * y.cost,
            "iteration {}: dense {} sparse {}",
            x.iteration,
            x.cost,
            y.cost
        );
        assert!(
            (x.step_norm - y.step_norm).abs() <= 1e-6 * y.step_norm.max(1e-12),
            "iteration {}: |step| dense {} sparse {}",
            x.iteration,
            x.step_norm,
            y.step_norm
        );
    }
}

#[test]
fn after_a_rejected_step_the_next_step_is_shorter() {
    for solver in [
        LinearSolver::Dense,
        LinearSolver::Sparse,
        LinearSolver::Iterative,
    ] {
        let mut s = scene(17, &banded(6.0));
        let opts = SolveOptions {
            linear_solver: solver,
            initial_trust_region_radius: 1e8,
            pcg_tolerance: 1e-10,
            ..Default::default()
        };
        let report = solve(&mut s.problem, &opts, |_| {}).unwrap();
        let h = &report.history;
        let mut rejected = 0;
        for w in h[1..].windows(2) {
            if !w[0].step_is_successful {
                rejected += 1;
                assert!(
                    w[1].step_norm < w[0].step_norm,
                    "{solver:?}: iteration {} rejected |step| {}, iteration {} tried {}",
                    w[0].iteration,
                    w[0].step_norm,
                    w[1].iteration,
                    w[1].step_norm
                );
            }
        }
        assert!(rejected > 0, "{solver:?}: no step was rejected");
        assert_eq!(report.termination, Termination::Converged, "{solver:?}");
    }
}

#[test]
fn full_normal_equations_agree_with_the_schur_complement() {
    let mut a = scene(4, &SceneSpec::default());
    let mut b = scene(4, &SceneSpec::default());
    let ra = solve(&mut a.problem, &tight(LinearSolver::Dense), |_| {}).unwrap();
    let opts = SolveOptions {
        elimination: Elimination::None,
        ..tight(LinearSolver::Sparse)
    };
    let rb = solve(&mut b.problem, &opts, |_| {}).unwrap();
    assert_eq!(rb.eliminated_parameters, 0);
    assert!(ra.eliminated_parameters > 0);
    assert!(((ra.final_cost - rb.final_cost) / ra.final_cost).abs() < 1e-8);
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let mut costs = Vec::new();
    for threads in [1, 2, 3] {
        for solver in [LinearSolver::Dense, LinearSolver::Iterative] {
            let mut s = scene(5, &SceneSpec::default());
            let opts = SolveOptions {
                threads,
                linear_solver: solver,
                ..Default::default()
            };
            costs.push((
                solver,
                solve(&mut s.problem, &opts, |_| {}).unwrap().final_cost,
            ));
        }
    }
    for (solver, c) in &costs {
        let first = costs.iter().find(|(s, _)| s == solver).unwrap().1;
        assert_eq!(*c, first, "{solver:?}");
    }
}

/// Largest `|d_i| / σ_i` over the diagonal of `cov` (coordinates with zero variance skipped).
fn worst_sigma(d: &[f64], cov: &nalgebra::DMatrix<f64>) -> f64 {
    let mut worst = 0.0f64;
    for i in 0..cov.nrows() {
        if cov[(i, i)] > 0.0 {
            worst = worst.max(d[i].abs() / cov[(i, i)].sqrt());
        }
    }
    worst
}

/// Deviation (in σ of the clean solution) of the cameras, intrinsics and of the points whose
/// observations are mostly inliers (a point with half its views corrupted cannot be told
/// apart by any loss).
fn deviation_from_clean(
    clean: &Scene,
    cov: &crate::stats::covariance::Covariance,
    other: &Scene,
) -> f64 {
    let mut worst = 0.0f64;
    for (k, id) in cov.joint_blocks.iter().enumerate() {
        let (o0, o1) = (cov.joint_offsets[k], cov.joint_offsets[k + 1]);
        let c = cov.joint.view((o0, o0), (o1 - o0, o1 - o0)).into_owned();
        let (a, b) = (
            clean.problem.values(*id).unwrap(),
            other.problem.values(*id).unwrap(),
        );
        let d = if a.len() == 7 {
            // Pose: the tangent δ with b = a ⊞ δ (left perturbation).
            let (qa, ta) = pose_parts(a);
            let (qb, tb) = pose_parts(b);
            let dq = qb * qa.inverse();
            let w = dq.scaled_axis();
            let v = tb - dq * ta;
            vec![w.x, w.y, w.z, v.x, v.y, v.z]
        } else {
            a.iter().zip(b).map(|(x, y)| y - x).collect()
        };
        worst = worst.max(worst_sigma(&d, &c));
    }
    let n_views = clean.poses.len();
    for (j, (pc, po)) in clean.points.iter().zip(&other.points).enumerate() {
        if 3 * other.point_outliers[j] <= n_views {
            let c = &cov.blocks[cov.joint_blocks.len() + j];
            let (a, b) = (
                clean.problem.values(*pc).unwrap(),
                other.problem.values(*po).unwrap(),
            );
            let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| y - x).collect();
            worst = worst.max(worst_sigma(&d, c));
        }
    }
    worst
}

#[test]
fn a_robust_loss_recovers_the_clean_solution() {
    let spec = |outlier_fraction, loss| SceneSpec {
        cameras: 10,
        points: 150,
        outlier_fraction,
        loss,
        ..Default::default()
    };
    let mut clean = scene(6, &spec(0.0, Loss::TRIVIAL));
    solve(&mut clean.problem, &tight(LinearSolver::Dense), |_| {}).unwrap();
    let mut blocks: Vec<BlockId> = clean.poses[1..].to_vec();
    blocks.push(clean.intrinsics);
    blocks.extend_from_slice(&clean.points);
    let cov =
        crate::stats::covariance::marginals(&clean.problem, &blocks, &SolveOptions::default())
            .unwrap();
    assert_eq!(cov.joint_blocks.len(), clean.poses.len());

    let mut cauchy = None;
    for loss in [LossKind::Cauchy, LossKind::Huber] {
        let mut dirty = scene(6, &spec(0.2, Loss::try_new(loss, 2.0).unwrap()));
        assert!(dirty.outliers > 250, "{}", dirty.outliers);
        let report = solve(&mut dirty.problem, &tight(LinearSolver::Dense), |_| {}).unwrap();
        assert_ne!(
            report.termination,
            Termination::Failed,
            "{loss:?}: {}",
            report.message
        );
        let robust = report.robust[0];
        assert_eq!(robust.loss, loss);
        // Every gross outlier (≥ 20 px = 40σ) lies beyond the scale, and of the inliers about
        // the χ²₂ tail P(s > 4) = e⁻² do.
        let inliers = (robust.residuals - dirty.outliers) as f64;
        assert!(
            robust.downweighted >= dirty.outliers,
            "{} < {}",
            robust.downweighted,
            dirty.outliers
        );
        let extra = (robust.downweighted - dirty.outliers) as f64;
        let tail = inliers * (-2f64).exp();
        assert!((extra - tail).abs() < 0.5 * tail, "{robust:?}");
        let worst = deviation_from_clean(&clean, &cov, &dirty);
        eprintln!("{loss:?}: {worst} σ");
        match loss {
            // A loss whose influence decays recovers the clean solution.
            LossKind::Cauchy => assert!(worst < 3.0, "{loss:?}: {worst} σ"),
            // Huber bounds each outlier's pull but does not remove it: measured, not required.
            _ => assert!(worst < 5.0, "{loss:?}: {worst} σ"),
        }
        if loss == LossKind::Cauchy {
            cauchy = Some(dirty);
        }
    }
    // Tukey (zero influence beyond the scale, with the Triggs correction) from the Cauchy
    // solution, as usually done for a redescending loss.
    let mut tukey = scene(6, &spec(0.2, Loss::try_new(LossKind::Tukey, 4.0).unwrap()));
    let start = cauchy.unwrap();
    for b in 0..tukey.problem.num_blocks() {
        let id = BlockId(b as u32);
        tukey
            .problem
            .set_values(id, start.problem.values(id).unwrap())
            .unwrap();
    }
    let report = solve(&mut tukey.problem, &tight(LinearSolver::Dense), |_| {}).unwrap();
    assert_ne!(
        report.termination,
        Termination::Failed,
        "{}",
        report.message
    );
    let r = report.robust[0];
    assert!(
        r.downweighted >= tukey.outliers && r.downweighted < tukey.outliers + tukey.outliers / 20,
        "{r:?}"
    );
    let worst = deviation_from_clean(&clean, &cov, &tukey);
    eprintln!("Tukey: {worst} σ");
    assert!(worst < 3.0, "Tukey: {worst} σ");

    // Without a robust loss the outliers drag the solution far away.
    let mut plain = scene(6, &spec(0.2, Loss::TRIVIAL));
    solve(&mut plain.problem, &SolveOptions::default(), |_| {}).unwrap();
    let worst = deviation_from_clean(&clean, &cov, &plain);
    eprintln!("plain: {worst} σ");
    assert!(
        worst > 10.0,
        "plain least squares unexpectedly robust ({worst} σ)"
    );
}

#[test]
fn an_unfixed_gauge_is_reported_with_block_names() {
    let spec = SceneSpec {
        fix_gauge: false,
        ..Default::default()
    };
    let mut s = scene(8, &spec);
    match solve(&mut s.problem, &SolveOptions::default(), |_| {}) {
        Err(Error::RankDeficient { blocks, .. }) => {
            assert!(
                blocks.iter().any(|b| b.starts_with("camera ")),
                "{blocks:?}"
            )
        }
        other => panic!("expected a rank deficiency, got {other:?}"),
    }
    // The same problem with the gauge left to the damping solves.
    let mut s = scene(8, &spec);
    let opts = SolveOptions {
        gauge: Gauge::FreeDamped,
        ..Default::default()
    };
    let report = solve(&mut s.problem, &opts, |_| {}).unwrap();
    assert!(report.final_rms < 1.0);
}

#[test]
fn a_point_seen_once_and_an_unobserved_block_are_named() {
    let mut s = scene(9, &SceneSpec::default());
    let lonely = s
        .problem
        .add_block(
            "point lonely",
            BlockKind::Point,
            Manifold::Euclidean,
            &[0.1, 0.2, 0.3],
        )
        .unwrap();
    s.problem
        .add_residual(
            Reprojection {
                uv: Vector2::new(300.0, 200.0),
            },
            &[s.poses[2], s.intrinsics, lonely],
            ResidualOptions::default(),
        )
        .unwrap();
    match solve(&mut s.problem, &SolveOptions::default(), |_| {}) {
        Err(Error::RankDeficient { blocks, .. }) => {
            assert!(blocks.iter().any(|b| b == "point lonely"), "{blocks:?}")
        }
        other => panic!("expected a rank deficiency, got {other:?}"),
    }
    let mut s = scene(9, &SceneSpec::default());
    s.problem
        .add_block(
            "camera spare",
            BlockKind::CameraPose,
            Manifold::Pose,
            &[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
        .unwrap();
    match solve(&mut s.problem, &SolveOptions::default(), |_| {}) {
        Err(Error::RankDeficient { blocks, .. }) => {
            assert!(blocks.iter().any(|b| b == "camera spare"), "{blocks:?}")
        }
        other => panic!("expected a rank deficiency, got {other:?}"),
    }
}

#[test]
fn the_assembled_jacobian_matches_finite_differences() {
    let mut s = scene(
        10,
        &SceneSpec {
            cameras: 3,
            points: 8,
            ..Default::default()
        },
    );
    s.problem.tie_coordinates(s.intrinsics, &[0, 1]).unwrap();
    let c = check::jacobian(&s.problem).unwrap();
    assert!(c.passed(), "{c:?}");
    assert!(c.entries > 100);
    assert!(c.max_rel_error < 1e-6);
}

/// The reprojection with a wrong sign in the rotation part of the pose Jacobian.
struct WrongJacobian(Reprojection);

impl Residual for WrongJacobian {
    fn dim(&self) -> usize {
        2
    }
    fn evaluate(
        &self,
        params: &[&[f64]],
        residual: &mut [f64],
        jacobians: &mut [Option<&mut [f64]>],
    ) -> bool {
        let ok = self.0.evaluate(params, residual, jacobians);
        if let Some(j) = jacobians[0].as_deref_mut() {
            j[1] = -j[1];
        }
        ok
    }
}

/// Adds a point at `point` (world) seen by camera 2 through [`WrongJacobian`].
fn add_wrong_residual(s: &mut Scene, point: [f64; 3]) -> ResidualId {
    let extra = s
        .problem
        .add_block("point extra", BlockKind::Point, Manifold::Euclidean, &point)
        .unwrap();
    s.problem
        .add_residual(
            WrongJacobian(Reprojection {
                uv: Vector2::new(320.0, 240.0),
            }),
            &[s.poses[2], s.intrinsics, extra],
            ResidualOptions::default(),
        )
        .unwrap()
}

#[test]
fn a_wrong_jacobian_is_caught_and_located() {
    let mut s = scene(
        11,
        &SceneSpec {
            cameras: 3,
            points: 4,
            ..Default::default()
        },
    );
    let bad = add_wrong_residual(&mut s, [0.0, 0.1, 0.2]);
    let c = check::jacobian(&s.problem).unwrap();
    assert!(!c.passed());
    let w = c.worst.unwrap();
    assert_eq!(w.residual, bad);
    assert_eq!(w.block, s.poses[2]);
    assert_eq!(w.coordinate, 1);
}

/// Moves the whole scene by `offset` in the world (points `+ offset`, `t ← t − R·offset`):
/// the same residuals, computed through world coordinates far larger than themselves.
fn shift_world(s: &mut Scene, offset: Vector3<f64>) {
    for &p in &s.points {
        let v: Vec<f64> = s.problem.values(p).unwrap().to_vec();
        let moved = [v[0] + offset.x, v[1] + offset.y, v[2] + offset.z];
        s.problem.set_values(p, &moved).unwrap();
    }
    for &b in &s.poses {
        let v = s.problem.values(b).unwrap().to_vec();
        let (q, t) = pose_parts(&v);
        let t = t - q * offset;
        s.problem
            .set_values(b, &[v[0], v[1], v[2], v[3], t.x, t.y, t.z])
            .unwrap();
    }
}

#[test]
fn the_jacobian_check_sees_rounding_far_from_the_origin_and_still_catches_errors() {
    // 10 km from the origin the residuals carry rounding of ε·10⁴ m per evaluation, far above
    // the bound from |r| alone: the spread of the two step sizes must absorb it…
    let mut s = scene(
        10,
        &SceneSpec {
            cameras: 3,
            points: 8,
            ..Default::default()
        },
    );
    shift_world(&mut s, Vector3::new(1e4, -5e3, 2e3));
    let c = check::jacobian(&s.problem).unwrap();
    assert!(c.passed(), "{c:?}");
    // …and a wrong entry is still found there.
    let bad = add_wrong_residual(&mut s, [1e4, -5e3 + 0.1, 2e3 + 0.2]);
    let c = check::jacobian(&s.problem).unwrap();
    let w = c.worst.expect("the wrong Jacobian is caught");
    assert_eq!((w.residual, w.block, w.coordinate), (bad, s.poses[2], 1));
}

#[test]
fn fixed_and_tied_coordinates_are_respected() {
    let mut s = scene(12, &SceneSpec::default());
    s.problem.tie_coordinates(s.intrinsics, &[0, 1]).unwrap();
    s.problem.fix_coordinates(s.intrinsics, &[3]).unwrap();
    let cy0 = s.problem.values(s.intrinsics).unwrap()[3];
    let fixed_pose = s.problem.values(s.poses[0]).unwrap().to_vec();
    let report = solve(&mut s.problem, &SolveOptions::default(), |_| {}).unwrap();
    assert_eq!(report.termination, Termination::Converged);
    let k = s.problem.values(s.intrinsics).unwrap();
    assert_eq!(k[0], k[1]);
    assert_eq!(k[3], cy0);
    assert_ne!(k[0], 510.0);
    assert_eq!(s.problem.values(s.poses[0]).unwrap(), &fixed_pose[..]);
    // 6 cameras: 5 free poses; fx = fy and cx free; points, one with a fixed coordinate.
    assert_eq!(report.parameters, 5 * 6 + 2 + 3 * s.points.len() - 1);
    assert_eq!(report.pose_parameters, 5 * 6);
}

#[test]
fn gauss_newton_converges_on_a_good_start() {
    let mut s = scene(13, &SceneSpec::default());
    let opts = SolveOptions {
        strategy: Strategy::GaussNewton,
        ..Default::default()
    };
    let report = solve(&mut s.problem, &opts, |_| {}).unwrap();
    assert!(report.final_rms < 1.0, "{report:?}");
}

#[test]
fn calibration_eliminates_target_poses() {
    // Known target: fixed points; per-view target poses are the eliminated blocks.
    let mut s = scene(
        14,
        &SceneSpec {
            cameras: 8,
            points: 30,
            ..Default::default()
        },
    );
    for (p, t) in s.points.clone().iter().zip(s.true_points.clone()) {
        s.problem.set_values(*p, t.as_slice()).unwrap();
        s.problem.set_fixed(*p, true).unwrap();
    }
    // Poses are now per-view target poses (and the gauge is fixed by the target).
    let mut calib = Problem::new();
    let _ = &mut calib;
    for id in s.poses.clone() {
        s.problem.set_fixed(id, false).unwrap();
    }
    let mut s2 = s;
    let ids: Vec<BlockId> = s2.poses.clone();
    for id in &ids {
        s2.problem.blocks[id.0 as usize].kind = BlockKind::TargetPose;
        s2.problem.blocks[id.0 as usize]
            .fixed_coords
            .iter_mut()
            .for_each(|f| *f = false);
    }
    let report = solve(&mut s2.problem, &SolveOptions::default(), |_| {}).unwrap();
    assert_eq!(report.eliminated_parameters, 8 * 6);
    assert_eq!(report.termination, Termination::Converged);
    let k = s2.problem.values(s2.intrinsics).unwrap();
    assert!((k[0] - 500.0).abs() < 3.0, "{k:?}");
}

#[test]
fn a_point_behind_the_camera_at_the_start_is_an_error() {
    let mut s = scene(15, &SceneSpec::default());
    s.problem
        .set_values(s.points[0], &[0.0, 0.0, -100.0])
        .unwrap();
    assert!(matches!(
        solve(&mut s.problem, &SolveOptions::default(), |_| {}),
        Err(Error::Numerical(_))
    ));
}

#[test]
fn long_tracks_eliminate_the_poses_and_reach_the_same_minimum() {
    // A camera followed through a few long tracks: every point is seen by all 60 poses, so
    // eliminating the points leaves a dense 358-coordinate system, eliminating the poses one
    // of 27 (the intrinsics and the points).
    let long = SceneSpec {
        cameras: 60,
        points: 8,
        ..Default::default()
    };
    let options = tight(LinearSolver::Auto);
    let s = scene(21, &long);
    assert_eq!(
        super::elimination::auto(&s.problem, &options),
        Some(BlockKind::CameraPose)
    );
    // Many short tracks (the default scene): the points, as in structure from motion.
    let short = scene(21, &SceneSpec::default());
    assert_eq!(
        super::elimination::auto(&short.problem, &options),
        Some(BlockKind::Point)
    );
    let mut by_pose = scene(21, &long);
    let mut by_point = scene(21, &long);
    let a = solve(&mut by_pose.problem, &options, |_| {}).unwrap();
    let points_eliminated = SolveOptions {
        elimination: Elimination::Kind(BlockKind::Point),
        ..options.clone()
    };
    let b = solve(&mut by_point.problem, &points_eliminated, |_| {}).unwrap();
    assert_eq!(a.eliminated_parameters, 59 * 6);
    assert_eq!(b.eliminated_parameters, 8 * 3 - 1);
    assert_eq!(a.termination, Termination::Converged);
    assert!(
        (a.final_cost - b.final_cost).abs() <= 1e-9 * b.final_cost,
        "{} vs {}",
        a.final_cost,
        b.final_cost
    );
    for (p, q) in by_pose.points.iter().zip(&by_point.points) {
        let (x, y) = (
            by_pose.problem.values(*p).unwrap(),
            by_point.problem.values(*q).unwrap(),
        );
        for (u, v) in x.iter().zip(y) {
            assert!((u - v).abs() < 1e-7, "{x:?} vs {y:?}");
        }
    }
}
