//! A moving body's pose as a function of time: a uniform cumulative cubic B-spline on
//! SO(3) × R³ with local support.
//!
//! # Conventions
//!
//! The evaluated poses are **`body_from_world`** poses (`cam_from_world` when the body is a
//! camera): `X_body = Q X_world + t`, as the projection needs them. The controls are the
//! rotations `Q_k` of `body_from_world` and the body's centres `c_k` in the world frame. Updates
//! and the tangent of an evaluated pose follow bacal's left update (see
//! [`ba_core::conventions`]):
//!
//! ```text
//! pose      (Q, t) ⊞ [ω, v] = (Exp(ω) Q, Exp(ω) t + v)
//! rotation  Q_k ⊞ φ_k = Exp(φ_k) Q_k          centre  c_k ⊞ δc_k = c_k + δc_k
//! ```
//!
//! [`BSplineTrajectory::world_from_body`] gives the other convention (the inverse pose) and
//! [`BSplineTrajectory::position`] the body's centre in the world.
//!
//! # The curve
//!
//! Rotation and position are splined separately (a split SO(3) × R³ spline): the rotation
//! `Q` cumulatively in the Lie algebra ([`crate::so3`]), the centre `c = −Qᵀ t` as a standard
//! cubic B-spline of control centres in the world frame ([`crate::r3`]). For `t` in segment `i` with normalised
//! time `u` (below):
//!
//! ```text
//! b_0(u) = (1 − u)³ / 6                    B̃_1(u) = b_1 + b_2 + b_3 = 1 − (1 − u)³ / 6
//! b_1(u) = (4 − 6u² + 3u³) / 6             B̃_2(u) = b_2 + b_3      = (1 + 3u + 3u² − 2u³) / 6
//! b_2(u) = (1 + 3u + 3u² − 3u³) / 6        B̃_3(u) = b_3            = u³ / 6
//! b_3(u) = u³ / 6
//!
//! Q(t) = Exp(B̃_3(u) e_3) · Exp(B̃_2(u) e_2) · Exp(B̃_1(u) e_1) · Q_i,   e_j = Log(Q_{i+j} Q_{i+j−1}⁻¹)
//! c(t) = b_0(u) c_i + b_1(u) c_{i+1} + b_2(u) c_{i+2} + b_3(u) c_{i+3}
//! pose(t) = (Q(t), −Q(t) c(t))
//! ```
//!
//! Each pose depends on four control rotations and four control centres only. For
//! `world_from_body` rotations `R = Qᵀ` the rotation curve is Sommer et al.'s
//! `R_i Π Exp(B̃_j Log(R_{i+j−1}ᵀ R_{i+j}))`.
//!
//! # Knots, segments and the valid time range
//!
//! Rotations and centres each have their own uniform knots ([`crate::knots`]), the same ones
//! by default ([`BSplineTrajectory::new`]); [`BSplineTrajectory::split`] gives the centres a
//! different spacing (a vehicle's position is smoother than its orientation, which pitches and
//! rolls on its suspension). For each, with `n` controls, spacing `Δt` and start time `t0`:
//!
//! ```text
//! segment i uses controls i, i+1, i+2, i+3,   i = 0 .. n−4
//! u = (t − t0)/Δt − i ∈ [0, 1)
//! valid range [t0, t0 + (n − 3)·Δt]  (closed; t_end is segment n − 4 at u = 1)
//! controls needed for [t_first, t_last] with t0 = t_first:  n = 3 + max(1, ⌈(t_last − t_first)/Δt⌉)
//! ```
//!
//! The trajectory is defined on the intersection of the two ranges. In the formulas above,
//! `i, u` are the rotation segment for `Q(t)` and the position segment for `c(t)`.
//! Frames may be at any times inside the range; they need not be evenly spaced.
//!
//! # Jacobians
//!
//! [`BSplineTrajectory::pose_with_jacobians`] returns the derivatives of the evaluated pose's
//! tangent `[ω, v]` with respect to the four control rotations (tangent `φ_k`) and the four
//! control centres (`δc_k`) of its segments ([`PoseJacobians`]):
//!
//! ```text
//! d[ω, v]/dφ_k  = ⎡ dω/dφ_k ⎤          d[ω, v]/dδc_k = ⎡ 0               ⎤
//!                 ⎣ 0       ⎦                          ⎣ −b_m(u) · Q(t)  ⎦
//! ```
//!
//! with `dω/dφ_k` from [`crate::so3`]. A rotation update leaves the centre `c(t)` alone, and
//! `t = −Q c` with `Q ← Exp(ω) Q` is `Exp(ω) t`: no `v`. A centre update moves the curve's
//! centre by `dc = b_m(u) δc_k`, so `Exp(ω) t + v = −Q (c + dc)` gives `v = −b_m Q(t) δc_k`.
//!
//! This is why the controls are world-frame centres and the poses `body_from_world`: the left
//! update of `body_from_world` is a body-frame update of `world_from_body`, which leaves the
//! world-frame centres alone, so rotations and centres do not couple. With `world_from_body`
//! and the same left update, the centre blocks would gain the terms `[c(t)]× dω/dφ_k`.

use std::f64::consts::PI;
use std::ops::Range;

use ba_core::geometry::{Pose, so3};
use ba_core::{Error, Result};
use nalgebra::{Matrix3, UnitQuaternion, Vector3};

use crate::basis;
use crate::knots::UniformKnots;

/// Largest rotation between consecutive controls accepted by [`BSplineTrajectory::new`]
/// (0.9 π, 162°). The curve follows the shorter arc between controls; near a half turn the
/// arc's axis is ill-determined and a small change flips it, so the knot spacing is too coarse
/// for the motion.
pub const MAX_CONTROL_STEP_RAD: f64 = 0.9 * PI;

/// A uniform cumulative cubic B-spline trajectory of `body_from_world` poses: control
/// rotations on one set of knots, control centres on another (the same by default).
#[derive(Debug, Clone, PartialEq)]
pub struct BSplineTrajectory {
    rotation_knots: UniformKnots,
    rotations: Vec<UnitQuaternion<f64>>,
    position_knots: UniformKnots,
    centres: Vec<Vector3<f64>>,
}

/// The derivatives of an evaluated pose's tangent `[ω, v]` (see the module doc): `ω` depends
/// on the four control rotations only, `v` on the four control centres only.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseJacobians {
    /// `dω/dφ_{i+m}` for the rotation controls `i..i+4` of the rotation segment.
    pub domega_drotation: [Matrix3<f64>; 4],
    /// `dv/dc_{j+m} = −b_m(u) Q(t)` for the centre controls `j..j+4` of the position segment.
    pub dv_dcentre: [Matrix3<f64>; 4],
}

fn check_rotations(rotations: &[UnitQuaternion<f64>], dt_s: f64) -> Result<()> {
    for (k, q) in rotations.iter().enumerate() {
        if !q.coords.iter().all(|v| v.is_finite()) {
            return Err(Error::Invalid(format!(
                "B-spline control rotation {k} has a non-finite entry: {q}"
            )));
        }
    }
    for (k, w) in rotations.windows(2).enumerate() {
        let angle = so3::boxminus(&w[1], &w[0]).norm();
        if angle > MAX_CONTROL_STEP_RAD {
            return Err(Error::Invalid(format!(
                "B-spline control poses {k} and {} differ by a rotation of {:.1}° (more \
                 than {:.0}°): the knot spacing {dt_s} s is too coarse for the motion; \
                 use a smaller spacing",
                k + 1,
                angle.to_degrees(),
                MAX_CONTROL_STEP_RAD.to_degrees()
            )));
        }
    }
    Ok(())
}

fn check_centres(centres: &[Vector3<f64>]) -> Result<()> {
    match centres
        .iter()
        .position(|c| !c.iter().all(|v| v.is_finite()))
    {
        Some(k) => Err(Error::Invalid(format!(
            "B-spline control centre {k} has a non-finite entry: {:?}",
            centres[k].as_slice()
        ))),
        None => Ok(()),
    }
}

impl BSplineTrajectory {
    /// The trajectory with start time `t0_s`, knot spacing `dt_s` and `body_from_world`
    /// controls (at least 4), rotations and centres on the same knots.
    ///
    /// Errors for invalid knots ([`UniformKnots::new`]), a non-finite control, or consecutive
    /// controls whose rotations differ by more than [`MAX_CONTROL_STEP_RAD`].
    pub fn new(t0_s: f64, dt_s: f64, controls: Vec<Pose>) -> Result<Self> {
        let knots = UniformKnots::new(t0_s, dt_s, controls.len())?;
        for (k, c) in controls.iter().enumerate() {
            if !(c.rotation.coords.iter().all(|v| v.is_finite())
                && c.translation.iter().all(|v| v.is_finite()))
            {
                return Err(Error::Invalid(format!(
                    "B-spline control pose {k} has a non-finite entry: {c}"
                )));
            }
        }
        let rotations = controls.iter().map(|c| c.rotation).collect();
        let centres = controls.iter().map(centre_of).collect();
        Self::split(knots, rotations, knots, centres)
    }

    /// The trajectory with control rotations on `rotation_knots` and world-frame control
    /// centres on `position_knots` (one control per knot of each). Its valid time range is
    /// the intersection of the two ranges.
    ///
    /// Errors when the counts do not match the knots, the ranges do not overlap, for a
    /// non-finite control, or consecutive rotations more than [`MAX_CONTROL_STEP_RAD`] apart.
    pub fn split(
        rotation_knots: UniformKnots,
        rotations: Vec<UnitQuaternion<f64>>,
        position_knots: UniformKnots,
        centres: Vec<Vector3<f64>>,
    ) -> Result<Self> {
        if rotations.len() != rotation_knots.n_controls()
            || centres.len() != position_knots.n_controls()
        {
            return Err(Error::Invalid(format!(
                "a B-spline with {} rotation and {} position knots got {} rotations and {} centres",
                rotation_knots.n_controls(),
                position_knots.n_controls(),
                rotations.len(),
                centres.len()
            )));
        }
        check_rotations(&rotations, rotation_knots.dt())?;
        check_centres(&centres)?;
        let (lo, hi) = intersect(&rotation_knots, &position_knots);
        if lo > hi {
            return Err(Error::Invalid(format!(
                "the rotation knots cover [{}, {}] s and the position knots [{}, {}] s: no \
                 common time",
                rotation_knots.t0(),
                rotation_knots.t_end(),
                position_knots.t0(),
                position_knots.t_end()
            )));
        }
        Ok(BSplineTrajectory {
            rotation_knots,
            rotations,
            position_knots,
            centres,
        })
    }

    /// Least-squares fit to `body_from_world` poses at `times_s`; see [`crate::fit::fit`].
    pub fn fit(times_s: &[f64], poses: &[Pose], dt_s: f64) -> Result<Self> {
        crate::fit::fit(times_s, poses, dt_s)
    }

    /// The knots of the control rotations.
    pub fn rotation_knots(&self) -> &UniformKnots {
        &self.rotation_knots
    }

    /// The knots of the control centres.
    pub fn position_knots(&self) -> &UniformKnots {
        &self.position_knots
    }

    /// Whether rotations and centres share their knots (one control pose per knot).
    pub fn has_common_knots(&self) -> bool {
        self.rotation_knots == self.position_knots
    }

    /// The closed valid range in seconds: where both the rotation and the position curve are
    /// defined.
    pub fn time_range(&self) -> (f64, f64) {
        intersect(&self.rotation_knots, &self.position_knots)
    }

    /// The control rotations `Q_k` (`body_from_world`).
    pub fn rotations(&self) -> &[UnitQuaternion<f64>] {
        &self.rotations
    }

    /// The control centres `c_k` in the world frame.
    pub fn centres(&self) -> &[Vector3<f64>] {
        &self.centres
    }

    /// The `body_from_world` control poses `(Q_k, −Q_k c_k)` when the knots are common
    /// ([`BSplineTrajectory::has_common_knots`]), `None` otherwise.
    pub fn controls(&self) -> Option<Vec<Pose>> {
        self.has_common_knots().then(|| {
            self.rotations
                .iter()
                .zip(&self.centres)
                .map(|(q, c)| Pose::new(*q, -(q * c)))
                .collect()
        })
    }

    /// Replaces control rotation `k`. Errors for `k` out of range or a non-finite rotation;
    /// the step-size limit of [`BSplineTrajectory::new`] is not re-checked.
    pub fn set_rotation(&mut self, k: usize, rotation: UnitQuaternion<f64>) -> Result<()> {
        check_rotations(&[rotation], self.rotation_knots.dt())?;
        let n = self.rotations.len();
        let slot = self.rotations.get_mut(k).ok_or_else(|| {
            Error::Invalid(format!(
                "rotation control {k} out of range (the trajectory has {n})"
            ))
        })?;
        *slot = rotation;
        Ok(())
    }

    /// Replaces control centre `k`. Errors for `k` out of range or a non-finite centre.
    pub fn set_centre(&mut self, k: usize, centre: Vector3<f64>) -> Result<()> {
        check_centres(&[centre])?;
        let n = self.centres.len();
        let slot = self.centres.get_mut(k).ok_or_else(|| {
            Error::Invalid(format!(
                "centre control {k} out of range (the trajectory has {n})"
            ))
        })?;
        *slot = centre;
        Ok(())
    }

    /// The rotation segment and the position segment of `t_s`, each `(i, u)`
    /// ([`UniformKnots::segment`]). Errors outside [`BSplineTrajectory::time_range`].
    pub fn segments(&self, t_s: f64) -> Result<((usize, f64), (usize, f64))> {
        let (lo, hi) = self.time_range();
        if !(t_s >= lo && t_s <= hi) {
            return Err(Error::Invalid(format!(
                "time {t_s} s is outside the B-spline's valid range [{lo}, {hi}] s"
            )));
        }
        Ok((
            self.rotation_knots.segment(t_s)?,
            self.position_knots.segment(t_s)?,
        ))
    }

    /// The control rotations `i..i+4` and control centres `j..j+4` the pose at `t_s` depends
    /// on.
    pub fn control_indices(&self, t_s: f64) -> Result<(Range<usize>, Range<usize>)> {
        let ((i, _), (j, _)) = self.segments(t_s)?;
        Ok((i..i + 4, j..j + 4))
    }

    fn segment_controls(
        &self,
        i: usize,
        j: usize,
    ) -> ([UnitQuaternion<f64>; 4], [Vector3<f64>; 4]) {
        (
            std::array::from_fn(|m| self.rotations[i + m]),
            self.segment_centres(j),
        )
    }

    /// The control centres `j..j+4` of position segment `j`.
    fn segment_centres(&self, j: usize) -> [Vector3<f64>; 4] {
        std::array::from_fn(|m| self.centres[j + m])
    }

    /// The `body_from_world` pose at `t_s`. Errors outside [`BSplineTrajectory::time_range`].
    pub fn pose(&self, t_s: f64) -> Result<Pose> {
        let ((i, ur), (j, up)) = self.segments(t_s)?;
        let (q, c) = self.segment_controls(i, j);
        Ok(segment_pose(&q, ur, &c, up))
    }

    /// The `world_from_body` pose at `t_s`, the inverse of [`BSplineTrajectory::pose`].
    pub fn world_from_body(&self, t_s: f64) -> Result<Pose> {
        Ok(self.pose(t_s)?.inverse())
    }

    /// The body's centre in the world frame at `t_s`, `c(t)`.
    pub fn position(&self, t_s: f64) -> Result<Vector3<f64>> {
        let (_, (j, u)) = self.segments(t_s)?;
        Ok(crate::r3::evaluate(&self.segment_centres(j), u))
    }

    /// The body's velocity in the world frame at `t_s`, `dc/dt` (length units per second).
    pub fn velocity(&self, t_s: f64) -> Result<Vector3<f64>> {
        let (_, (j, u)) = self.segments(t_s)?;
        Ok(crate::r3::derivative(&self.segment_centres(j), u) / self.position_knots.dt())
    }

    /// The `body_from_world` pose at `t_s` and the derivatives of its tangent `[ω, v]` with
    /// respect to the controls of [`BSplineTrajectory::control_indices`] (see the module doc).
    pub fn pose_with_jacobians(&self, t_s: f64) -> Result<(Pose, PoseJacobians)> {
        let ((i, ur), (j, up)) = self.segments(t_s)?;
        let (q, c) = self.segment_controls(i, j);
        Ok(segment_pose_with_jacobians(&q, ur, &c, up))
    }
}

/// The intersection of two knot ranges (empty when `lo > hi`).
fn intersect(a: &UniformKnots, b: &UniformKnots) -> (f64, f64) {
    let ((a0, a1), (b0, b1)) = (a.time_range(), b.time_range());
    (a0.max(b0), a1.min(b1))
}

/// The `body_from_world` pose of one rotation segment at normalised time `u_rot ∈ [0, 1]` and
/// one position segment at `u_pos`, from their four controls each (what
/// [`BSplineTrajectory::pose`] evaluates once it has found the segments; the solver's
/// residuals call it with the control blocks they touch).
pub fn segment_pose(
    rotations: &[UnitQuaternion<f64>; 4],
    u_rot: f64,
    centres: &[Vector3<f64>; 4],
    u_pos: f64,
) -> Pose {
    let q = crate::so3::evaluate(rotations, u_rot);
    let c = crate::r3::evaluate(centres, u_pos);
    Pose::new(q, -(q * c))
}

/// [`segment_pose`] and its [`PoseJacobians`] (see the module doc).
pub fn segment_pose_with_jacobians(
    rotations: &[UnitQuaternion<f64>; 4],
    u_rot: f64,
    centres: &[Vector3<f64>; 4],
    u_pos: f64,
) -> (Pose, PoseJacobians) {
    let (q, domega_drotation) = crate::so3::evaluate_with_jacobians(rotations, u_rot);
    let c = crate::r3::evaluate(centres, u_pos);
    let b = basis::blending(u_pos);
    let q_mat = q.to_rotation_matrix().into_inner();
    let dv_dcentre = std::array::from_fn(|m| -q_mat * b[m]);
    (
        Pose::new(q, -(q * c)),
        PoseJacobians {
            domega_drotation,
            dv_dcentre,
        },
    )
}

/// The world-frame centre `c = −Qᵀ t` of a `body_from_world` pose.
fn centre_of(p: &Pose) -> Vector3<f64> {
    -(p.rotation.inverse() * p.translation)
}

#[cfg(test)]
mod tests {
    use super::*;
    use ba_core::testing::{assert_jacobian_close, numeric_jacobian, rng};
    use nalgebra::{Matrix6x3, Vector1};
    use rand::Rng;
    use rand_distr::StandardNormal;

    fn gaussian(r: &mut impl Rng) -> Vector3<f64> {
        Vector3::new(
            r.sample(StandardNormal),
            r.sample(StandardNormal),
            r.sample(StandardNormal),
        )
    }

    fn uniform(r: &mut impl Rng, half_width: f64) -> Vector3<f64> {
        Vector3::new(
            r.random_range(-half_width..half_width),
            r.random_range(-half_width..half_width),
            r.random_range(-half_width..half_width),
        )
    }

    /// A rotation step angle: zero, tiny, small, moderate or large (up to 2.8 rad).
    fn step_angle(r: &mut impl Rng) -> f64 {
        match r.random_range(0..5) {
            0 => 0.0,
            1 => 10f64.powf(r.random_range(-12.0..-6.0)),
            2 => r.random_range(1e-4..1e-2),
            3 => r.random_range(0.1..1.0),
            _ => r.random_range(1.0..2.8),
        }
    }

    /// `n` `body_from_world` controls with centres in a 1 m cube and random rotation steps.
    ///
    /// The Jacobians do not depend on the centres at all (see the module doc), but the
    /// central differences carry rounding noise of about `ε·|t|/h ≈ 2e-10·|t|`; a 1 m scene
    /// keeps that below the absolute tolerance of 1e-9.
    fn random_controls(r: &mut impl Rng, n: usize) -> Vec<Pose> {
        let mut q = so3::exp(&(gaussian(r) * 2.0));
        (0..n)
            .map(|k| {
                if k > 0 {
                    q = so3::exp(&(gaussian(r).normalize() * step_angle(r))) * q;
                }
                let c = uniform(r, 0.5);
                Pose::new(q, -(q * c))
            })
            .collect()
    }

    /// A trajectory on common knots, or (every other call on average) with the centres on
    /// knots of a different spacing and start that overlap the rotation knots.
    fn random_trajectory(r: &mut impl Rng) -> BSplineTrajectory {
        let n = r.random_range(4..10);
        let t0 = r.random_range(-10.0..10.0);
        let dt = r.random_range(0.05..2.0);
        let common = BSplineTrajectory::new(t0, dt, random_controls(r, n)).unwrap();
        if r.random_bool(0.5) {
            return common;
        }
        let dt_p = dt * r.random_range(0.5..4.0);
        let (lo, hi) = common.time_range();
        let np = crate::knots::controls_needed(lo, hi, dt_p).unwrap() + r.random_range(0..3);
        let t0_p = lo - r.random_range(0.0..1.0) * (np as f64 - 3.0) * dt_p * 0.2;
        let position_knots = UniformKnots::new(t0_p, dt_p, np).unwrap();
        let centres = (0..np).map(|_| uniform(r, 0.5)).collect();
        BSplineTrajectory::split(
            *common.rotation_knots(),
            common.rotations().to_vec(),
            position_knots,
            centres,
        )
        .unwrap()
    }

    /// A time at normalised time `u` of rotation segment `i`, clamped into the valid range.
    fn time_at(traj: &BSplineTrajectory, i: usize, u: f64) -> f64 {
        let k = traj.rotation_knots();
        let (lo, hi) = traj.time_range();
        (k.t0() + (i as f64 + u) * k.dt()).clamp(lo, hi)
    }

    fn check_jacobians(traj: &BSplineTrajectory, t: f64, context: &str) {
        let (pose, jac) = traj.pose_with_jacobians(t).unwrap();
        assert!(
            pose.boxminus(&traj.pose(t).unwrap()).amax() < 1e-12,
            "{context}"
        );
        let (rotations, centres) = traj.control_indices(t).unwrap();
        for (m, k) in rotations.enumerate() {
            let f = |phi: &Vector3<f64>| {
                let mut perturbed = traj.clone();
                let moved = so3::exp(phi) * traj.rotations()[k];
                perturbed.set_rotation(k, moved).unwrap();
                perturbed.pose(t).unwrap().boxminus(&pose)
            };
            let numeric = numeric_jacobian(f, &Vector3::zeros());
            let mut analytic = Matrix6x3::zeros();
            analytic
                .fixed_view_mut::<3, 3>(0, 0)
                .copy_from(&jac.domega_drotation[m]);
            assert_jacobian_close(
                &analytic,
                &numeric,
                1e-6,
                1e-9,
                &format!("{context}, rotation m = {m}"),
            );
        }
        for (m, k) in centres.enumerate() {
            let f = |dc: &Vector3<f64>| {
                let mut perturbed = traj.clone();
                perturbed.set_centre(k, traj.centres()[k] + dc).unwrap();
                perturbed.pose(t).unwrap().boxminus(&pose)
            };
            let numeric = numeric_jacobian(f, &Vector3::zeros());
            let mut analytic = Matrix6x3::zeros();
            analytic
                .fixed_view_mut::<3, 3>(3, 0)
                .copy_from(&jac.dv_dcentre[m]);
            assert_jacobian_close(
                &analytic,
                &numeric,
                1e-6,
                1e-9,
                &format!("{context}, centre m = {m}"),
            );
        }
    }

    #[test]
    fn pose_jacobians_match_central_differences() {
        let mut r = rng(71);
        for case in 0..1200 {
            let traj = random_trajectory(&mut r);
            let i = r.random_range(0..traj.rotation_knots().n_segments());
            let u = match case % 4 {
                0 => 0.0,
                1 => 1.0 - 1e-9,
                2 => 1.0,
                _ => r.random::<f64>(),
            };
            let t = time_at(&traj, i, u);
            let ((_, ur), (_, up)) = traj.segments(t).unwrap();
            check_jacobians(
                &traj,
                t,
                &format!("case {case}, t = {t}, u = {ur} (rotation), {up} (position)"),
            );
        }
    }

    #[test]
    fn pose_jacobians_at_position_segment_ends() {
        // u → 0 and u → 1 of the position segments, where the two knot sets disagree.
        let mut r = rng(78);
        let mut checked = 0;
        while checked < 300 {
            let traj = random_trajectory(&mut r);
            if traj.has_common_knots() {
                continue;
            }
            let k = traj.position_knots();
            let j = r.random_range(0..k.n_segments());
            let u = [0.0, 1e-9, 1.0 - 1e-9, 1.0][checked % 4];
            let t = k.t0() + (j as f64 + u) * k.dt();
            let (lo, hi) = traj.time_range();
            if !(lo..=hi).contains(&t) {
                continue;
            }
            check_jacobians(&traj, t, &format!("position segment {j}, u = {u}"));
            checked += 1;
        }
    }

    #[test]
    fn split_and_common_knots_agree() {
        // The same curve given as control poses and as rotations + centres on the same knots.
        let mut r = rng(79);
        for _ in 0..100 {
            let controls = random_controls(&mut r, 6);
            let common = BSplineTrajectory::new(0.5, 0.3, controls.clone()).unwrap();
            let split = BSplineTrajectory::split(
                *common.rotation_knots(),
                controls.iter().map(|c| c.rotation).collect(),
                *common.rotation_knots(),
                controls
                    .iter()
                    .map(|c| -(c.rotation.inverse() * c.translation))
                    .collect(),
            )
            .unwrap();
            assert!(split.has_common_knots());
            let t = r.random_range(0.5..1.4);
            assert!(
                split
                    .pose(t)
                    .unwrap()
                    .boxminus(&common.pose(t).unwrap())
                    .amax()
                    < 1e-12
            );
            let back = split.controls().unwrap();
            for (a, b) in back.iter().zip(&controls) {
                assert!(a.boxminus(b).amax() < 1e-12);
            }
        }
    }

    #[test]
    fn constant_velocity_motion_is_reproduced_exactly() {
        let mut r = rng(73);
        for _ in 0..500 {
            let (q0, c0) = (so3::exp(&gaussian(&mut r)), uniform(&mut r, 2.0));
            let e = gaussian(&mut r).normalize() * r.random_range(0.0..1.0);
            let v = uniform(&mut r, 1.0);
            let n = r.random_range(4..9);
            let controls = (0..n)
                .map(|k| {
                    let q = so3::exp(&(e * k as f64)) * q0;
                    Pose::new(q, -(q * (c0 + v * k as f64)))
                })
                .collect();
            let (t0, dt) = (r.random_range(-5.0..5.0), r.random_range(0.1..1.0));
            let traj = BSplineTrajectory::new(t0, dt, controls).unwrap();
            let (lo, hi) = traj.time_range();
            let t = r.random_range(lo..=hi);
            // Control k sits at t0 + (k − 1)Δt, so the motion parameter is s + 1.
            let s = (t - t0) / dt + 1.0;
            let q = so3::exp(&(e * s)) * q0;
            let want = Pose::new(q, -(q * (c0 + v * s)));
            assert!(traj.pose(t).unwrap().boxminus(&want).amax() < 1e-11);
            assert!((traj.velocity(t).unwrap() - v / dt).amax() < 1e-11);
        }
    }

    #[test]
    fn other_conventions_are_consistent() {
        let mut r = rng(74);
        for _ in 0..500 {
            let traj = random_trajectory(&mut r);
            let (lo, hi) = traj.time_range();
            let t = r.random_range(lo..=hi);
            let body_from_world = traj.pose(t).unwrap();
            let world_from_body = traj.world_from_body(t).unwrap();
            assert!(
                (body_from_world * world_from_body)
                    .boxminus(&Pose::identity())
                    .amax()
                    < 1e-12
            );
            assert!((world_from_body.translation - traj.position(t).unwrap()).amax() < 1e-12);
        }
    }

    #[test]
    fn velocity_matches_central_differences() {
        let mut r = rng(75);
        for _ in 0..1000 {
            let traj = random_trajectory(&mut r);
            let (lo, hi) = traj.time_range();
            // Inside one segment, away from the joints where FD would straddle two.
            let k = traj.position_knots();
            let i = r.random_range(0..k.n_segments());
            let t = k.t0() + (i as f64 + r.random_range(0.01..0.99)) * k.dt();
            if !(t - 1e-3 >= lo && t + 1e-3 <= hi) {
                continue;
            }
            // Differentiate in `x = t − t_sample` so the step is 1e-6 s whatever `t` is.
            let f = |x: &Vector1<f64>| traj.position(t + x[0]).unwrap();
            let numeric = numeric_jacobian(f, &Vector1::zeros());
            assert!(lo <= t && t <= hi);
            assert_jacobian_close(&traj.velocity(t).unwrap(), &numeric, 1e-6, 1e-9, "velocity");
        }
    }

    #[test]
    fn pose_is_continuous_across_knots() {
        let mut r = rng(76);
        for _ in 0..200 {
            let mut traj = random_trajectory(&mut r);
            // Knot times are exact for t0 = 0 and a power-of-two spacing.
            traj.rotation_knots = UniformKnots::new(0.0, 0.25, traj.rotations.len()).unwrap();
            traj.position_knots = UniformKnots::new(0.0, 0.25, traj.centres.len()).unwrap();
            let segments = traj
                .rotation_knots
                .n_segments()
                .min(traj.position_knots.n_segments());
            for j in 1..segments {
                let t = j as f64 * 0.25;
                let before = traj.pose(t - 1e-9).unwrap();
                let after = traj.pose(t + 1e-9).unwrap();
                assert_eq!(traj.segments(t - 1e-9).unwrap().0.0, j - 1);
                assert_eq!(traj.segments(t + 1e-9).unwrap().0.0, j);
                assert!(after.boxminus(&before).amax() < 1e-7, "knot {j}");
            }
        }
    }

    #[test]
    fn invalid_controls_and_times_are_refused() {
        let mut r = rng(77);
        assert!(BSplineTrajectory::new(0.0, 0.1, random_controls(&mut r, 3)).is_err());
        let mut bad = random_controls(&mut r, 5);
        bad[2].translation.x = f64::NAN;
        assert!(BSplineTrajectory::new(0.0, 0.1, bad).is_err());
        let q = UnitQuaternion::identity();
        let half_turn = so3::exp(&(Vector3::z() * 170f64.to_radians()));
        let spin = vec![
            Pose::new(q, Vector3::zeros()),
            Pose::new(q, Vector3::zeros()),
            Pose::new(half_turn, Vector3::zeros()),
            Pose::new(half_turn, Vector3::zeros()),
        ];
        let err = BSplineTrajectory::new(0.0, 0.1, spin)
            .unwrap_err()
            .to_string();
        assert!(err.contains("too coarse"), "{err}");

        let mut traj = BSplineTrajectory::new(1.0, 0.5, random_controls(&mut r, 6)).unwrap();
        assert_eq!(traj.time_range(), (1.0, 2.5));
        assert!(traj.pose(0.99).is_err());
        assert!(traj.pose_with_jacobians(2.51).is_err());
        assert!(traj.pose(f64::NAN).is_err());
        assert_eq!(traj.control_indices(2.5).unwrap(), (2..6, 2..6));
        assert!(traj.set_rotation(6, UnitQuaternion::identity()).is_err());
        assert!(traj.set_centre(6, Vector3::zeros()).is_err());
        assert!(
            traj.set_centre(0, Vector3::new(0.0, f64::INFINITY, 0.0))
                .is_err()
        );
        traj.set_rotation(0, UnitQuaternion::identity()).unwrap();
        traj.set_centre(0, Vector3::zeros()).unwrap();
        assert_eq!(traj.controls().unwrap()[0], Pose::identity());

        // Split knots: counts must match, ranges must overlap.
        let rk = UniformKnots::new(0.0, 0.5, 6).unwrap();
        let qs = vec![UnitQuaternion::identity(); 6];
        let far = UniformKnots::new(10.0, 1.0, 4).unwrap();
        let err = BSplineTrajectory::split(rk, qs.clone(), far, vec![Vector3::zeros(); 4])
            .unwrap_err()
            .to_string();
        assert!(err.contains("no common time"), "{err}");
        assert!(BSplineTrajectory::split(rk, qs.clone(), far, vec![Vector3::zeros(); 5]).is_err());
        let pk = UniformKnots::new(1.0, 1.0, 4).unwrap();
        let split = BSplineTrajectory::split(rk, qs, pk, vec![Vector3::zeros(); 4]).unwrap();
        assert_eq!(split.time_range(), (1.0, 1.5));
        assert!(split.controls().is_none());
        assert!(split.pose(0.9).is_err());
    }
}
