//! Moving-camera bundle adjustment on bacal's engine ([`ba_core::solver`]): one camera, static
//! unknown points, and the camera's pose over time given by one of three models.
//!
//! # The models as engine blocks
//!
//! ```text
//! model            pose blocks (kind ControlPose/CameraPose)      residual blocks of one observation
//! per-frame        one Pose block per frame                       [pose_f, X, K]
//! bspline          one Pose block per control (crate::trajectory)  [c_i, c_i+1, c_i+2, c_i+3, X, K]
//! natural-spline   Euclidean chunks of the 7·M coefficients        [chunk_0 .. chunk_j, X, K]
//!                  (crate::natural, ≤ 8 chunks of positions)       (the chunks of frame k's prefix)
//! ```
//!
//! `X` are the points (kind `Point`, eliminated by the Schur complement as usual) and `K` the
//! intrinsics shared by every frame (fixed, or refined with chosen coordinates held). A B-spline
//! residual touches 6 blocks and a natural-spline one at most 10, within
//! [`ba_core::solver::problem::MAX_BLOCKS_PER_RESIDUAL`]. The reduced system of the B-spline is
//! block-banded (controls `i..i+3` couple); that of the natural spline is dense, because the
//! last two frames depend on every coefficient ([`crate::natural`]), and the reference model is
//! refused above [`crate::natural::MAX_FRAMES`] frames or
//! [`crate::natural::MAX_COEFFICIENTS`] coefficients with that explanation. The natural
//! splines interpolate every frame, so that model has one extra free direction per frame (the
//! scale of the splined quaternion), removed by one residual `|q_k|² − 1` per frame
//! ([`norm`]).
//!
//! # Gauge
//!
//! Unknown points seen by one moving camera fix the motion only up to a similarity of the
//! world (7 dof), whether or not the intrinsics are known. [`build()`] fixes it once, exactly:
//!
//! - the first pose block (first kept frame, control 0, or frame 0's coefficients `a`) is held
//!   constant: the world frame;
//! - one translation coordinate of the pose that moves most along the scale direction (the
//!   frame or control farthest from the first in that axis; for the natural spline the
//!   translation coefficient that moves most) is held: the scale, taken from the start.
//!
//! So every model reaches the same minimum in the same world and scale, and
//! [`ba_core::solver::Gauge::Fixed`]'s rank check stays on to catch everything else. Poses are
//! compared with a truth after a similarity alignment ([`align`]).
//!
//! # Undetermined frames
//!
//! A per-frame pose needs at least 3 points, and the per-frame poses must be rigidly linked by
//! shared points. The per-frame model excludes the frames that are not ([`exclusions`]), plus
//! whatever the rank check names, with warnings naming the frames ([`solve`]); the spline
//! models estimate those frames from the curve.
//!
//! The knot spacing can be chosen by held-out frames ([`spacing`]).
//!
//! # Motion prior
//!
//! Optionally ([`BuildOptions::motion_prior`], off by default), the B-spline gets one
//! [`prior::AngularAccelerationPrior`] on `[Q_k−1, Q_k, Q_k+1]` per interior control rotation
//! and one [`prior::LinearAccelerationPrior`] on `[c_k−1, c_k, c_k+1]` per interior control
//! centre: Gaussians on the angular (rad/s²) and linear (m/s²) acceleration. It adds information that is not in the
//! images and leaves the gauge unchanged ([`prior`]).

pub mod align;
pub(crate) mod build;
pub mod compare;
pub(crate) mod data;
pub mod exclusions;
pub mod input;
pub mod norm;
pub mod output;
pub mod prior;
pub mod report;
pub(crate) mod residuals;
pub(crate) mod solution;
pub mod solve;
pub mod spacing;

#[cfg(test)]
mod tests;

pub use align::{PoseErrors, Similarity, pose_errors};
pub use build::{BuildOptions, Intrinsics, Model, PoseBlocks, TrajectoryProblem, build};
pub use data::{FrameData, MovingCamera, Observation, PointData};
pub use exclusions::{Exclusions, FrameExclusion};
pub use input::{InputKind, LoadOptions, Loaded, truth_poses};
pub use prior::{AngularAccelerationPrior, LinearAccelerationPrior, MotionPrior};
pub use solution::{Reprojection, Solution, Trajectory};
pub use solve::{Adjusted, adjust};
pub use spacing::{
    SpacingChoice, SpacingOptions, SpacingTrial, choose_knot_spacing, choose_position_knot_spacing,
};
