//! Initialising a [`BSplineTrajectory`] from per-frame poses.
//!
//! Given `body_from_world` poses `(Q_f, t_f)` at times `τ_f` (any order, any spacing) and a
//! knot spacing `Δt`, the fit chooses `t0 = min τ_f` and `n = controls_needed(min τ, max τ, Δt)`
//! controls ([`crate::knots`]), then determines rotations and centres separately, as the
//! spline splits them:
//!
//! 1. **Start.** Each control `k` is the per-frame motion interpolated at its time
//!    `t0 + (k − 1)Δt` (geodesic interpolation `Exp(s·Log(Q_b Q_a⁻¹))·Q_a` of the rotation and
//!    linear interpolation of the centre `c = −Qᵀ t` between the two frames around it; the
//!    nearest frame outside the data).
//! 2. **Centres: linear least squares.** With the weights `b_m(u_f)` of [`crate::basis`],
//!
//!    ```text
//!    min Σ_f ‖ Σ_m b_m(u_f) c_{i_f+m} − c_f ‖²  +  λ Σ_k ‖ c_k − c_k⁰ ‖²
//!    ```
//!
//!    The normal matrix is banded (half-bandwidth 3) and solved by a banded Cholesky in
//!    `O(n)`. The tiny damping `λ` ([`FIT_DAMPING`]) only matters for controls that no frame
//!    constrains (a gap longer than the spacing), which keep their starting value.
//! 3. **Rotations: Gauss–Newton** on `Σ_f ‖Log(Q(τ_f)·Q_f⁻¹)‖²` over the control rotations,
//!    with the left update and the Jacobians of [`crate::so3`] (`d Log/dω = J_l⁻¹`), the same
//!    damping, block-banded normal equations (half-bandwidth 11), and step halving whenever
//!    the cost does not decrease. It stops when the largest step is below 1e-12 rad, the cost
//!    stops decreasing, or after [`FIT_MAX_ITERATIONS`] iterations.
//! 4. The control translations are `t_k = −Q_k c_k`.
//!
//! The fit is an initialisation: it minimises the pose discrepancy, not the reprojection
//! error. For a smooth motion the residual falls as `Δt⁴` for the centres and as `Δt³` for the
//! rotations (measured; see [`crate::so3`]). [`fit_with_report`] also returns how far the spline is from the given poses, which
//! tells whether `Δt` is fine enough for the motion.

use ba_core::geometry::{Pose, so3};
use ba_core::{Error, Result};
use nalgebra::{Matrix3, UnitQuaternion, Vector3};

use crate::band::SymmetricBand;
use crate::knots::{UniformKnots, controls_needed};
use crate::trajectory::BSplineTrajectory;
use crate::{basis, r3};

/// Damping `λ` of the fit's normal equations (dimensionless: the data terms have weights
/// `b_m b_l ≤ 4/9` per frame).
pub const FIT_DAMPING: f64 = 1e-9;

/// Largest number of Gauss–Newton iterations for the rotations.
pub const FIT_MAX_ITERATIONS: usize = 20;

/// How well a fitted trajectory reproduces the poses it was fitted to.
#[derive(Debug, Clone, PartialEq)]
pub struct FitReport {
    /// Number of poses fitted.
    pub frames: usize,
    /// Number of control rotations of the trajectory.
    pub controls: usize,
    /// Root mean square of the rotation error `|Log(Q(τ_f) Q_f⁻¹)|`, radians.
    pub rms_rotation_rad: f64,
    /// Largest rotation error, radians.
    pub max_rotation_rad: f64,
    /// Root mean square of the centre error `|c(τ_f) − c_f|`, in the poses' length unit.
    pub rms_position: f64,
    /// Largest centre error, in the poses' length unit.
    pub max_position: f64,
    /// Gauss–Newton iterations used for the rotations.
    pub rotation_iterations: usize,
}

/// Fits a trajectory with spacing `dt_s` to `body_from_world` poses at `times_s`; see the
/// [module documentation](self).
pub fn fit(times_s: &[f64], poses: &[Pose], dt_s: f64) -> Result<BSplineTrajectory> {
    fit_with_report(times_s, poses, dt_s).map(|(trajectory, _)| trajectory)
}

/// A frame of the fit: its rotation segment `(ir, ur)`, its position segment `(ip, up)`, and
/// the target rotation and centre.
struct Sample {
    ir: usize,
    ur: f64,
    ip: usize,
    up: f64,
    rotation: UnitQuaternion<f64>,
    centre: Vector3<f64>,
}

/// [`fit`], also reporting the residual discrepancy.
///
/// Errors when `times_s` and `poses` differ in length or are empty, for a non-finite time or
/// pose, an invalid spacing ([`controls_needed`]), a numerical failure, or when the fitted
/// controls rotate more than [`crate::MAX_CONTROL_STEP_RAD`] between knots (the spacing is
/// too coarse).
pub fn fit_with_report(
    times_s: &[f64],
    poses: &[Pose],
    dt_s: f64,
) -> Result<(BSplineTrajectory, FitReport)> {
    validate(times_s, poses)?;
    let (t_first, t_last) = time_span(times_s)?;
    let n = controls_needed(t_first, t_last, dt_s)?;
    fit_on_knots(times_s, poses, &UniformKnots::new(t_first, dt_s, n)?, 0.0)
}

/// Equal lengths, at least one pose, finite times and poses.
fn validate(times_s: &[f64], poses: &[Pose]) -> Result<()> {
    if times_s.len() != poses.len() {
        return Err(Error::Invalid(format!(
            "{} times but {} poses given to the trajectory fit",
            times_s.len(),
            poses.len()
        )));
    }
    if poses.is_empty() {
        return Err(Error::Invalid(
            "no poses given to the trajectory fit".into(),
        ));
    }
    for (f, (t, p)) in times_s.iter().zip(poses).enumerate() {
        let finite = t.is_finite()
            && p.rotation.coords.iter().all(|v| v.is_finite())
            && p.translation.iter().all(|v| v.is_finite());
        if !finite {
            return Err(Error::Invalid(format!(
                "frame {f} of the trajectory fit has a non-finite time or pose ({t} s, {p})"
            )));
        }
    }
    Ok(())
}

/// The first and last finite time of `times_s` (errors when empty).
fn time_span(times_s: &[f64]) -> Result<(f64, f64)> {
    let finite = times_s.iter().copied().filter(|t| t.is_finite());
    let lo = finite.clone().fold(f64::INFINITY, f64::min);
    let hi = finite.fold(f64::NEG_INFINITY, f64::max);
    if lo.is_finite() {
        Ok((lo, hi))
    } else {
        Err(Error::Invalid(
            "no finite time given to the trajectory fit".into(),
        ))
    }
}

/// [`fit_with_report`] on given knots (e.g. [`UniformKnots::centred`]), whose range must
/// contain every time, with an optional prior pulling each control towards its start.
///
/// With `prior_weight = w > 0` the fit minimises the data terms plus
/// `w Σ_k (‖c_k − c_k⁰‖² + ‖Log(Q_k Q_k⁰⁻¹)‖²)`, the start `(Q⁰, c⁰)` being step 1's
/// interpolation of the per-frame motion (the refinement of step 2 is then not applied). The
/// data terms weigh `b_m b_l ≤ 4/9` per frame, so `w = 1e-3` leaves every direction the frames
/// determine well alone and holds the ones they barely see: a spacing close to the frame
/// interval makes the alternating pattern of the controls nearly invisible at the frames
/// (design condition numbers in the hundreds), and the exact least-squares fit of noisy poses
/// then swings the controls by tens of degrees. `w = 0` is [`fit_with_report`]'s exact fit.
pub fn fit_on_knots(
    times_s: &[f64],
    poses: &[Pose],
    knots: &UniformKnots,
    prior_weight: f64,
) -> Result<(BSplineTrajectory, FitReport)> {
    fit_on_split_knots(times_s, poses, knots, knots, prior_weight)
}

/// [`fit_on_knots`] with the rotations on `rotation_knots` and the centres on
/// `position_knots` ([`BSplineTrajectory::split`]); both ranges must contain every time. The
/// two fits are independent (step 2 for the centres, step 3 for the rotations).
pub fn fit_on_split_knots(
    times_s: &[f64],
    poses: &[Pose],
    rotation_knots: &UniformKnots,
    position_knots: &UniformKnots,
    prior_weight: f64,
) -> Result<(BSplineTrajectory, FitReport)> {
    if !(prior_weight.is_finite() && prior_weight >= 0.0) {
        return Err(Error::Invalid(format!(
            "the fit's prior weight must be finite and ≥ 0, got {prior_weight}"
        )));
    }
    validate(times_s, poses)?;
    let mut order: Vec<usize> = (0..poses.len()).collect();
    order.sort_by(|&a, &b| times_s[a].total_cmp(&times_s[b]));
    let times: Vec<f64> = order.iter().map(|&f| times_s[f]).collect();
    let frames: Vec<Pose> = order.iter().map(|&f| poses[f]).collect();

    let samples = times
        .iter()
        .zip(&frames)
        .map(|(&t, p)| {
            let (ir, ur) = rotation_knots.segment(t)?;
            let (ip, up) = position_knots.segment(t)?;
            Ok(Sample {
                ir,
                ur,
                ip,
                up,
                rotation: p.rotation,
                centre: -(p.rotation.inverse() * p.translation),
            })
        })
        .collect::<Result<Vec<_>>>()?;

    let mut rotations: Vec<UnitQuaternion<f64>> = (0..rotation_knots.n_controls())
        .map(|k| interpolate(&times, &samples, rotation_knots.control_time(k)).0)
        .collect();
    let start_centres: Vec<Vector3<f64>> = (0..position_knots.n_controls())
        .map(|k| interpolate(&times, &samples, position_knots.control_time(k)).1)
        .collect();
    let centres = fit_centres(&samples, &start_centres, prior_weight)?;
    let start_rotations = rotations.clone();
    let prior = (prior_weight > 0.0).then_some((prior_weight, start_rotations.as_slice()));
    let rotation_iterations = fit_rotations(&samples, &mut rotations, prior)?;

    let (mut sum_r, mut max_r, mut sum_p, mut max_p) = (0.0_f64, 0.0_f64, 0.0_f64, 0.0_f64);
    for s in &samples {
        let q = crate::so3::evaluate(&array4(&rotations, s.ir), s.ur);
        let c = r3::evaluate(&array4(&centres, s.ip), s.up);
        let er = so3::boxminus(&q, &s.rotation).norm();
        let ep = (c - s.centre).norm();
        sum_r += er * er;
        sum_p += ep * ep;
        max_r = max_r.max(er);
        max_p = max_p.max(ep);
    }
    let m = samples.len() as f64;
    let trajectory =
        BSplineTrajectory::split(*rotation_knots, rotations, *position_knots, centres)?;
    let report = FitReport {
        frames: samples.len(),
        controls: rotation_knots.n_controls(),
        rms_rotation_rad: (sum_r / m).sqrt(),
        max_rotation_rad: max_r,
        rms_position: (sum_p / m).sqrt(),
        max_position: max_p,
        rotation_iterations,
    };
    Ok((trajectory, report))
}

fn array4<T: Copy>(v: &[T], i: usize) -> [T; 4] {
    std::array::from_fn(|m| v[i + m])
}

/// Rotation and centre of the per-frame motion at time `t` (`times` sorted), interpolated
/// between the frames around `t`, or the nearest frame outside them.
fn interpolate(times: &[f64], samples: &[Sample], t: f64) -> (UnitQuaternion<f64>, Vector3<f64>) {
    let after = times.partition_point(|&x| x <= t);
    if after == 0 {
        return (samples[0].rotation, samples[0].centre);
    }
    if after == times.len() {
        let last = &samples[times.len() - 1];
        return (last.rotation, last.centre);
    }
    let (a, b) = (&samples[after - 1], &samples[after]);
    let span = times[after] - times[after - 1];
    // `span > 0` because times[after − 1] ≤ t < times[after].
    let s = (t - times[after - 1]) / span;
    let q = so3::exp(&(so3::boxminus(&b.rotation, &a.rotation) * s)) * a.rotation;
    (
        UnitQuaternion::new_normalize(q.into_inner()),
        a.centre + (b.centre - a.centre) * s,
    )
}

/// Refinement steps of the damped centre solve.
const CENTRE_REFINEMENTS: usize = 3;

/// The linear least-squares centres (step 2 of the module doc).
///
/// Solves `(A + λI) x₁ = b + λ x₀`, then refines `x ← x + (A + λI)⁻¹ (b − A x)`: each step
/// divides the error along an eigenvector of `A` with eigenvalue `σ` by `(σ + λ)/λ`, so the
/// data-determined directions converge to the undamped least-squares solution while the
/// directions no frame sees keep the start value.
///
/// With `prior_weight = w > 0`: one solve of `(A + wI) x = b + w x₀`, the prior's minimum.
fn fit_centres(
    samples: &[Sample],
    start: &[Vector3<f64>],
    prior_weight: f64,
) -> Result<Vec<Vector3<f64>>> {
    let n = start.len();
    let mut normal = SymmetricBand::zeros(n, 3);
    let mut rhs = vec![vec![0.0; n]; 3];
    for s in samples {
        let b = basis::blending(s.up);
        for m in 0..4 {
            for l in 0..=m {
                normal.add(s.ip + m, s.ip + l, b[m] * b[l]);
            }
            for (d, col) in rhs.iter_mut().enumerate() {
                col[s.ip + m] += b[m] * s.centre[d];
            }
        }
    }
    let lambda = if prior_weight > 0.0 {
        prior_weight
    } else {
        FIT_DAMPING
    };
    let mut damped = normal.clone();
    for k in 0..n {
        damped.add(k, k, lambda);
    }
    let chol = damped.factor()?;
    let mut x: Vec<Vec<f64>> = (0..3)
        .map(|d| start.iter().map(|c| c[d]).collect())
        .collect();
    let refinements = if prior_weight > 0.0 {
        0
    } else {
        CENTRE_REFINEMENTS
    };
    for _ in 0..=refinements {
        for (xd, bd) in x.iter_mut().zip(&rhs) {
            let ax = normal.mul_vec(xd);
            let mut step: Vec<f64> = bd.iter().zip(&ax).map(|(b, a)| b - a).collect();
            chol.solve(&mut step);
            xd.iter_mut().zip(&step).for_each(|(v, s)| *v += s);
        }
    }
    Ok((0..n)
        .map(|k| Vector3::new(x[0][k], x[1][k], x[2][k]))
        .collect())
}

/// The prior of the rotation fit: its weight and the start rotations.
type RotationPrior<'a> = Option<(f64, &'a [UnitQuaternion<f64>])>;

fn rotation_cost(
    samples: &[Sample],
    rotations: &[UnitQuaternion<f64>],
    prior: RotationPrior<'_>,
) -> f64 {
    let prior_cost = prior.map_or(0.0, |(w, start)| {
        rotations
            .iter()
            .zip(start)
            .map(|(q, q0)| w * so3::boxminus(q, q0).norm_squared())
            .sum::<f64>()
    });
    let data_cost: f64 = samples
        .iter()
        .map(|s| {
            let q = crate::so3::evaluate(&array4(rotations, s.ir), s.ur);
            so3::boxminus(&q, &s.rotation).norm_squared()
        })
        .sum();
    prior_cost + data_cost
}

/// Gauss–Newton on the control rotations (step 3 of the module doc); returns the number of
/// iterations.
fn fit_rotations(
    samples: &[Sample],
    rotations: &mut [UnitQuaternion<f64>],
    prior: RotationPrior<'_>,
) -> Result<usize> {
    let n = rotations.len();
    let mut cost = rotation_cost(samples, rotations, prior);
    for iteration in 0..FIT_MAX_ITERATIONS {
        let mut normal = SymmetricBand::zeros(3 * n, 11);
        // The Gauss–Newton right-hand side −Jᵀr, overwritten by the step.
        let mut step = vec![0.0; 3 * n];
        for s in samples {
            let (q, dq) = crate::so3::evaluate_with_jacobians(&array4(rotations, s.ir), s.ur);
            let r = so3::boxminus(&q, &s.rotation);
            let dr_domega = so3::left_jacobian_inverse(&r);
            let h: [Matrix3<f64>; 4] = std::array::from_fn(|m| dr_domega * dq[m]);
            for m in 0..4 {
                for l in 0..=m {
                    let block = h[m].transpose() * h[l];
                    for a in 0..3 {
                        for b in 0..3 {
                            let (row, col) = (3 * (s.ir + m) + a, 3 * (s.ir + l) + b);
                            if row >= col {
                                normal.add(row, col, block[(a, b)]);
                            }
                        }
                    }
                }
                let g = h[m].transpose() * r;
                for a in 0..3 {
                    step[3 * (s.ir + m) + a] -= g[a];
                }
            }
        }
        if let Some((w, start)) = prior {
            // √w·Log(Q_k Q_k⁰⁻¹) with d/dφ_k = J_l⁻¹(r_k) under the left update.
            for (k, (q, q0)) in rotations.iter().zip(start).enumerate() {
                let r = so3::boxminus(q, q0);
                let j = so3::left_jacobian_inverse(&r);
                let block = j.transpose() * j * w;
                let g = j.transpose() * r * w;
                for a in 0..3 {
                    for b in 0..=a {
                        normal.add(3 * k + a, 3 * k + b, block[(a, b)]);
                    }
                    step[3 * k + a] -= g[a];
                }
            }
        }
        for k in 0..3 * n {
            normal.add(k, k, FIT_DAMPING);
        }
        normal.factor()?.solve(&mut step);
        let mut scale = 1.0;
        let mut accepted = None;
        for _ in 0..30 {
            let trial: Vec<UnitQuaternion<f64>> = rotations
                .iter()
                .enumerate()
                .map(|(k, q)| {
                    let delta = Vector3::new(step[3 * k], step[3 * k + 1], step[3 * k + 2]);
                    so3::boxplus(q, &(delta * scale))
                })
                .collect();
            let trial_cost = rotation_cost(samples, &trial, prior);
            if trial_cost <= cost {
                accepted = Some((trial, trial_cost));
                break;
            }
            scale *= 0.5;
        }
        let Some((trial, trial_cost)) = accepted else {
            return Ok(iteration);
        };
        rotations.copy_from_slice(&trial);
        let largest = step.iter().fold(0.0_f64, |a, &x| a.max(x.abs())) * scale;
        let decrease = cost - trial_cost;
        cost = trial_cost;
        if largest < 1e-12 || decrease <= 1e-15 * cost {
            return Ok(iteration + 1);
        }
    }
    Ok(FIT_MAX_ITERATIONS)
}

#[cfg(test)]
mod tests {
    use super::*;
    use ba_core::testing::rng;
    use rand::Rng;

    fn uniform(r: &mut impl Rng, half_width: f64) -> Vector3<f64> {
        Vector3::new(
            r.random_range(-half_width..half_width),
            r.random_range(-half_width..half_width),
            r.random_range(-half_width..half_width),
        )
    }

    /// A smooth non-spline motion: rotation vector and centre built from sines.
    fn smooth_pose(t: f64) -> Pose {
        let omega = Vector3::new(0.8 * t.sin(), 0.5 * (1.3 * t).cos(), 0.3 * t);
        let c = Vector3::new(2.0 * (0.7 * t).sin(), (1.1 * t).cos(), 0.2 * t * t);
        let q = so3::exp(&omega);
        Pose::new(q, -(q * c))
    }

    fn smooth_frames(t_end: f64, step: f64) -> (Vec<f64>, Vec<Pose>) {
        let n = (t_end / step).round() as usize;
        let times: Vec<f64> = (0..=n).map(|f| f as f64 * step).collect();
        let poses = times.iter().map(|&t| smooth_pose(t)).collect();
        (times, poses)
    }

    #[test]
    fn fit_recovers_a_spline_trajectory() {
        let mut r = rng(81);
        for case in 0..50 {
            // dt and t0 exact in binary, so the fit picks the truth's knots.
            let n = r.random_range(4..12);
            let mut q = so3::exp(&uniform(&mut r, 3.0));
            let truth_controls: Vec<Pose> = (0..n)
                .map(|_| {
                    q = so3::exp(&uniform(&mut r, 0.6)) * q;
                    Pose::new(q, uniform(&mut r, 3.0))
                })
                .collect();
            let truth = BSplineTrajectory::new(0.0, 0.25, truth_controls).unwrap();
            let (lo, hi) = truth.time_range();
            let mut times = vec![lo, hi];
            times.extend((0..20 * n).map(|_| r.random_range(lo..hi)));
            let poses: Vec<Pose> = times.iter().map(|&t| truth.pose(t).unwrap()).collect();
            let (fitted, report) = fit_with_report(&times, &poses, 0.25).unwrap();
            assert_eq!(fitted.time_range(), (lo, hi), "case {case}");
            for (k, (a, b)) in fitted
                .controls()
                .unwrap()
                .iter()
                .zip(&truth.controls().unwrap())
                .enumerate()
            {
                assert!(a.boxminus(b).amax() < 1e-8, "case {case}, control {k}");
            }
            assert!(report.max_rotation_rad < 1e-10 && report.max_position < 1e-10);
            assert_eq!(report.frames, times.len());
            assert_eq!(report.controls, n);
        }
    }

    #[test]
    fn fit_error_falls_at_third_order_for_rotation_and_fourth_for_position() {
        let (times, poses) = smooth_frames(4.0, 0.005);
        let mut previous: Option<FitReport> = None;
        for dt in [0.2, 0.1, 0.05] {
            let (traj, report) = fit_with_report(&times, &poses, dt).unwrap();
            // The report is what the trajectory does at the frames.
            let worst = times
                .iter()
                .zip(&poses)
                .map(|(&t, p)| so3::boxminus(&traj.pose(t).unwrap().rotation, &p.rotation).norm())
                .fold(0.0, f64::max);
            assert!((worst - report.max_rotation_rad).abs() < 1e-12);
            if let Some(prev) = previous {
                // Halving Δt divides the position error by ≈ 16 (O(Δt⁴), a cubic spline in R³)
                // and the rotation error by ≈ 8 (O(Δt³); see the module doc).
                let rot = prev.rms_rotation_rad / report.rms_rotation_rad;
                let pos = prev.rms_position / report.rms_position;
                assert!(
                    (6.5..12.0).contains(&rot) && (12.0..20.0).contains(&pos),
                    "dt = {dt}: error ratios {rot} (rotation), {pos} (position)"
                );
            }
            previous = Some(report);
        }
    }

    #[test]
    fn fit_handles_unsorted_times_gaps_and_a_single_frame() {
        // A gap of 2 s with 0.1 s spacing leaves controls that no frame constrains.
        let (mut times, mut poses) = smooth_frames(1.0, 0.01);
        let (later_t, later_p) = smooth_frames(1.0, 0.01);
        times.extend(later_t.iter().map(|t| t + 3.0));
        poses.extend(later_t.iter().map(|t| smooth_pose(t + 3.0)));
        assert_eq!(later_p.len(), later_t.len());
        times.reverse();
        poses.reverse();
        let (traj, report) = fit_with_report(&times, &poses, 0.1).unwrap();
        assert_eq!(traj.time_range().0, 0.0);
        assert!(traj.time_range().1 >= 4.0);
        assert!(
            report.max_rotation_rad < 1e-4 && report.max_position < 1e-4,
            "{report:?}"
        );

        let one = smooth_pose(5.0);
        let traj = fit(&[5.0], &[one], 0.5).unwrap();
        assert_eq!(traj.controls().unwrap().len(), 4);
        assert!(traj.pose(5.0).unwrap().boxminus(&one).amax() < 1e-9);
    }

    #[test]
    fn fit_refuses_bad_input() {
        let p = Pose::identity();
        assert!(fit(&[], &[], 0.1).is_err());
        assert!(fit(&[0.0, 1.0], &[p], 0.1).is_err());
        assert!(fit(&[0.0, f64::NAN], &[p, p], 0.1).is_err());
        assert!(fit(&[0.0, 1.0], &[p, p], 0.0).is_err());
        let mut bad = p;
        bad.translation.z = f64::NAN;
        assert!(fit(&[0.0, 1.0], &[p, bad], 0.1).is_err());
        // Spinning at 3 rad/s about z with a knot every second: 172° per knot.
        let times: Vec<f64> = (0..=400).map(|f| f as f64 * 0.01).collect();
        let poses: Vec<Pose> = times
            .iter()
            .map(|&t| Pose::new(so3::exp(&(Vector3::z() * 3.0 * t)), Vector3::zeros()))
            .collect();
        let err = fit(&times, &poses, 1.0).unwrap_err().to_string();
        assert!(err.contains("too coarse"), "{err}");
        assert!(fit(&times, &poses, 0.1).is_ok());
    }
}
