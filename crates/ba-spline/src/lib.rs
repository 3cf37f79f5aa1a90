//! # ba-spline
//!
//! Moving-camera trajectories (splines over time) for bacal's bundle adjustment engine.
//!
//! Two models of a moving camera's `cam_from_world` pose as a function of time:
//!
//! - [`BSplineTrajectory`] ([`trajectory`]): a uniform cumulative cubic B-spline on
//!   SO(3) × R³ with local support, control rotations and control centres each on their own
//!   knots. The pose at any time `t` depends on four of each, so the Jacobian and the normal equations stay block-banded and it scales to any length.
//!   Built on [`basis`] (the basis functions), [`knots`] (segments, valid range,
//!   [`controls_needed`]), [`so3`] and [`r3`] (the two halves of the curve) and [`fit`]
//!   (initialisation from per-frame poses).
//! - [`NaturalSplineTrajectory`] ([`natural_trajectory`], on [`natural`]): the seed's model
//!   (Tordable 2009, §4–5), natural cubic splines through the pose parameters at equally
//!   spaced frames with the spline coefficients as unknowns. Kept as the faithful reference;
//!   every coefficient reaches every later frame, so it is dense and refused beyond
//!   [`natural::MAX_FRAMES`] frames.
//!
//! [`adjust`] puts the three pose models (per-frame, B-spline, natural spline) on bacal's
//! engine as camera-side blocks, with the gauge, exclusions, knot-spacing choice and pose
//! errors against a truth.
//!
//! Conventions (frames, quaternion order, the left update `⊞`) are those of
//! [`ba_core::conventions`].
//!
//! Fitting a B-spline to sampled poses and reading it between the samples:
//!
//! ```
//! use ba_core::Pose;
//! use ba_spline::BSplineTrajectory;
//! use nalgebra::{UnitQuaternion, Vector3};
//!
//! // A camera turning about its y axis while it moves along x, sampled at 10 Hz for 3 s.
//! let truth = |t: f64| {
//!     let rotation = UnitQuaternion::from_scaled_axis(Vector3::new(0.0, 0.1 * t, 0.0));
//!     Pose::new(rotation, -(rotation * Vector3::new(t, 0.0, 0.0)))
//! };
//! let times: Vec<f64> = (0..=30).map(|i| i as f64 * 0.1).collect();
//! let poses: Vec<Pose> = times.iter().map(|&t| truth(t)).collect();
//! let spline = BSplineTrajectory::fit(&times, &poses, 0.5)?;
//! let centre = spline.position(1.25)?;
//! assert!((centre - Vector3::new(1.25, 0.0, 0.0)).norm() < 1e-3, "{centre}");
//! # Ok::<(), ba_core::Error>(())
//! ```

pub mod adjust;
mod band;
pub mod basis;
pub mod fit;
pub mod knots;
pub mod natural;
pub mod natural_trajectory;
pub mod r3;
pub mod so3;
pub mod trajectory;

pub use adjust::{
    Adjusted, BuildOptions, Model, MovingCamera, PoseErrors, Solution, Trajectory, pose_errors,
};
pub use fit::{FitReport, fit_with_report};
pub use knots::{UniformKnots, controls_needed};
pub use natural::{Coefficient, NaturalSplineLayout};
pub use natural_trajectory::NaturalSplineTrajectory;
pub use trajectory::{BSplineTrajectory, MAX_CONTROL_STEP_RAD};
