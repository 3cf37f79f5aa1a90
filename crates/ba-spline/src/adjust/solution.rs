//! Reading an adjusted problem back: the trajectory, the points, the intrinsics, poses at any
//! time, and reprojection errors.

use ba_core::camera::Camera;
use ba_core::geometry::quaternion::quat_from_block;
use ba_core::geometry::{Pose, so3};
use ba_core::{Error, Result};
use nalgebra::Vector3;

use super::build::{PoseBlocks, TrajectoryProblem};
use super::data::MovingCamera;
use crate::natural_trajectory::NaturalSplineTrajectory;
use crate::trajectory::BSplineTrajectory;

/// The adjusted camera motion.
#[derive(Debug, Clone, PartialEq)]
pub enum Trajectory {
    /// One `cam_from_world` pose per frame (`None`: excluded frame).
    PerFrame(Vec<Option<Pose>>),
    /// A B-spline.
    BSpline(BSplineTrajectory),
    /// The natural splines, with frame `k` at `t0 + k·Δt`.
    NaturalSpline {
        /// The splines.
        spline: NaturalSplineTrajectory,
        /// Time of frame 0, seconds.
        t0_s: f64,
        /// Frame spacing, seconds.
        dt_s: f64,
    },
}

/// The adjusted values of a [`TrajectoryProblem`].
#[derive(Debug, Clone, PartialEq)]
pub struct Solution {
    /// The camera with its adjusted intrinsics.
    pub camera: Camera,
    /// The motion.
    pub trajectory: Trajectory,
    /// Adjusted points (`None`: excluded).
    pub points: Vec<Option<Vector3<f64>>>,
}

impl TrajectoryProblem {
    /// The problem's current values as a [`Solution`].
    pub fn solution(&self) -> Result<Solution> {
        let p = &self.problem;
        let camera = self.camera.with_params(p.values(self.intrinsics)?)?;
        let points = self
            .points
            .iter()
            .map(|b| {
                b.map(|b| p.values(b).map(|v| Vector3::new(v[0], v[1], v[2])))
                    .transpose()
            })
            .collect::<Result<Vec<_>>>()?;
        let trajectory = match &self.poses {
            PoseBlocks::PerFrame(blocks) => Trajectory::PerFrame(
                blocks
                    .iter()
                    .map(|b| b.map(|b| p.values(b).map(Pose::from_block)).transpose())
                    .collect::<Result<Vec<_>>>()?,
            ),
            PoseBlocks::BSpline {
                rotation_knots,
                rotations,
                position_knots,
                centres,
            } => {
                let rotations = rotations
                    .iter()
                    .map(|b| p.values(*b).map(quat_from_block))
                    .collect::<Result<Vec<_>>>()?;
                let centres = centres
                    .iter()
                    .map(|b| p.values(*b).map(|v| Vector3::new(v[0], v[1], v[2])))
                    .collect::<Result<Vec<_>>>()?;
                Trajectory::BSpline(BSplineTrajectory::split(
                    *rotation_knots,
                    rotations,
                    *position_knots,
                    centres,
                )?)
            }
            PoseBlocks::NaturalSpline {
                frames,
                t0_s,
                dt_s,
                chunks,
                ..
            } => {
                let mut coefficients = Vec::new();
                for b in chunks {
                    coefficients.extend_from_slice(p.values(*b)?);
                }
                Trajectory::NaturalSpline {
                    spline: NaturalSplineTrajectory::new(*frames, coefficients)?,
                    t0_s: *t0_s,
                    dt_s: *dt_s,
                }
            }
        };
        Ok(Solution {
            camera,
            trajectory,
            points,
        })
    }
}

impl Trajectory {
    /// The `cam_from_world` pose of frame `k` at time `time_s` (`None` when the model has no
    /// estimate for it: an excluded per-frame pose).
    pub fn frame_pose(&self, k: usize, time_s: Option<f64>) -> Result<Option<Pose>> {
        match self {
            Trajectory::PerFrame(poses) => Ok(poses.get(k).copied().flatten()),
            Trajectory::BSpline(s) => {
                let t = time_s.ok_or_else(|| {
                    Error::Invalid(format!("frame {k} has no time for the B-spline"))
                })?;
                s.pose(t).map(Some)
            }
            Trajectory::NaturalSpline { spline, .. } => spline.pose(k).map(Some),
        }
    }

    /// Number of pose parameters of the model before gauge fixing.
    pub fn raw_pose_parameters(&self) -> usize {
        match self {
            Trajectory::PerFrame(poses) => 6 * poses.iter().flatten().count(),
            Trajectory::BSpline(s) => 3 * (s.rotations().len() + s.centres().len()),
            Trajectory::NaturalSpline { spline, .. } => spline.coefficients().len(),
        }
    }

    /// The `cam_from_world` pose at time `t_s`. Per-frame poses are interpolated between the
    /// two estimated frames around `t_s` (geodesic rotation, linear centre; `times` are the
    /// frame times); the splines are evaluated. Errors outside the time range.
    pub fn pose_at(&self, t_s: f64, times: &[f64]) -> Result<Pose> {
        match self {
            Trajectory::BSpline(s) => s.pose(t_s),
            Trajectory::NaturalSpline { spline, t0_s, dt_s } => {
                // Rounding may put the last frame's time a hair past M − 1.
                let last = (spline.frames() - 1) as f64;
                let s = (t_s - t0_s) / dt_s;
                if !(s >= -1e-9 && s <= last + 1e-9) {
                    return Err(Error::Invalid(format!(
                        "time {t_s} s is outside the natural spline's frames [{t0_s}, {}] s",
                        t0_s + last * dt_s
                    )));
                }
                spline.pose_at_coordinate(s.clamp(0.0, last))
            }
            Trajectory::PerFrame(poses) => {
                let known: Vec<(f64, Pose)> = times
                    .iter()
                    .zip(poses)
                    .filter_map(|(t, p)| p.map(|p| (*t, p)))
                    .collect();
                let after = known.partition_point(|(t, _)| *t <= t_s);
                if after == 0 || (after == known.len() && known.last().is_none_or(|k| k.0 < t_s)) {
                    return Err(Error::Invalid(format!(
                        "time {t_s} s is outside the estimated frames"
                    )));
                }
                if after == known.len() {
                    return Ok(known[after - 1].1);
                }
                let ((ta, a), (tb, b)) = (known[after - 1], known[after]);
                let s = (t_s - ta) / (tb - ta);
                let q = so3::exp(&(so3::boxminus(&b.rotation, &a.rotation) * s)) * a.rotation;
                let (ca, cb) = (
                    -(a.rotation.inverse() * a.translation),
                    -(b.rotation.inverse() * b.translation),
                );
                let c = ca + (cb - ca) * s;
                Ok(Pose::new(q, -(q * c)))
            }
        }
    }
}

/// Reprojection statistics over a set of observations.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reprojection {
    /// Observations evaluated.
    pub count: usize,
    /// `√(mean ‖r‖²)` in pixels.
    pub rms_px: f64,
    /// Observations that could not be evaluated (no pose or point, behind the camera).
    pub skipped: usize,
}

impl Solution {
    /// Reprojection of each frame's observations (all of them; unestimated frames count as
    /// skipped).
    pub fn per_frame_reprojection(&self, data: &MovingCamera) -> Result<Vec<Reprojection>> {
        let mut by_frame: Vec<Vec<usize>> = vec![Vec::new(); data.frames.len()];
        for (k, o) in data.observations.iter().enumerate() {
            if let Some(v) = by_frame.get_mut(o.frame) {
                v.push(k);
            }
        }
        by_frame
            .iter()
            .map(|w| self.reprojection(data, w))
            .collect()
    }

    /// Reprojection of each point's observations.
    pub fn per_point_reprojection(&self, data: &MovingCamera) -> Result<Vec<Reprojection>> {
        let mut by_point: Vec<Vec<usize>> = vec![Vec::new(); data.points.len()];
        for (k, o) in data.observations.iter().enumerate() {
            if let Some(v) = by_point.get_mut(o.point) {
                v.push(k);
            }
        }
        by_point
            .iter()
            .map(|w| self.reprojection(data, w))
            .collect()
    }

    /// Reprojection RMS of the observations `which` of `data`.
    pub fn reprojection(&self, data: &MovingCamera, which: &[usize]) -> Result<Reprojection> {
        let times: Vec<Option<f64>> = data.frames.iter().map(|f| f.time_s).collect();
        let mut poses: Vec<Option<Option<Pose>>> = vec![None; data.frames.len()];
        let (mut sum, mut count, mut skipped) = (0.0, 0, 0);
        for &k in which {
            let o = data
                .observations
                .get(k)
                .ok_or_else(|| Error::Invalid(format!("observation {k} out of range")))?;
            let pose = match poses[o.frame] {
                Some(p) => p,
                None => {
                    let p = self.trajectory.frame_pose(o.frame, times[o.frame])?;
                    poses[o.frame] = Some(p);
                    p
                }
            };
            let point = self.points.get(o.point).copied().flatten();
            let uv = pose
                .zip(point)
                .and_then(|(pose, x)| self.camera.project(&pose.transform_point(&x)));
            match uv {
                Some(uv) => {
                    sum += (uv - o.uv_px).norm_squared();
                    count += 1;
                }
                None => skipped += 1,
            }
        }
        Ok(Reprojection {
            count,
            rms_px: if count > 0 {
                (sum / count as f64).sqrt()
            } else {
                f64::NAN
            },
            skipped,
        })
    }
}
