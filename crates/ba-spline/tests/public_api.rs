//! ba-spline through its public API only: trajectories fitted to and evaluated against a known
//! smooth motion, and their Jacobians against central differences.
#![allow(clippy::unwrap_used)]

use ba_core::Pose;
use ba_core::diff::{numeric_jacobian_dyn, worst_jacobian_entry};
use ba_spline::{BSplineTrajectory, UniformKnots, controls_needed};
use nalgebra::{DMatrix, DVector, UnitQuaternion, Vector3};

/// `cam_from_world` of a camera turning slowly while its centre moves along a gentle curve.
fn truth(t: f64) -> Pose {
    let rotation = UnitQuaternion::from_scaled_axis(Vector3::new(0.02 * t, 0.1 * t, 0.0));
    let centre = Vector3::new(t, 0.2 * (0.5 * t).sin(), 0.05 * t * t);
    Pose::new(rotation, -(rotation * centre))
}

fn samples() -> (Vec<f64>, Vec<Pose>) {
    let times: Vec<f64> = (0..=60).map(|i| i as f64 * 0.05).collect();
    let poses = times.iter().map(|&t| truth(t)).collect();
    (times, poses)
}

#[test]
fn a_fitted_spline_follows_a_smooth_motion_between_its_samples() {
    let (times, poses) = samples();
    let spline = BSplineTrajectory::fit(&times, &poses, 0.25).unwrap();
    let (t0, t1) = spline.time_range();
    assert!(t0 <= 0.0 && t1 >= 3.0, "{t0} {t1}");
    for k in 0..30 {
        let t = 0.025 + k as f64 * 0.1;
        let (fit, want) = (spline.pose(t).unwrap(), truth(t));
        let angle = (fit.rotation.inverse() * want.rotation).angle();
        let centre = |p: &Pose| -(p.rotation.inverse() * p.translation);
        let distance = (centre(&fit) - centre(&want)).norm();
        assert!(
            angle < 1e-4 && distance < 1e-3,
            "t {t}: {angle} rad, {distance}"
        );
    }
}

#[test]
fn the_spline_needs_the_controls_its_knots_say() {
    let knots = UniformKnots::new(0.0, 0.5, controls_needed(0.0, 3.0, 0.5).unwrap()).unwrap();
    let (times, poses) = samples();
    let spline = BSplineTrajectory::fit(&times, &poses, 0.5).unwrap();
    assert_eq!(spline.rotation_knots().n_controls(), knots.n_controls());
    assert_eq!(spline.rotations().len(), knots.n_controls());
}

#[test]
fn the_position_is_the_centre_and_the_velocity_its_derivative() {
    let (times, poses) = samples();
    let spline = BSplineTrajectory::fit(&times, &poses, 0.25).unwrap();
    let t = 1.3;
    let position = |x: &DVector<f64>| {
        let p = spline.position(x[0]).unwrap();
        DVector::from_vec(vec![p.x, p.y, p.z])
    };
    let numeric = numeric_jacobian_dyn(position, &DVector::from_vec(vec![t]));
    let v = spline.velocity(t).unwrap();
    let analytic = DMatrix::from_column_slice(3, 1, v.as_slice());
    assert_eq!(
        worst_jacobian_entry(&analytic, &numeric, 1e-6, 1e-8),
        None,
        "{analytic} vs {numeric}"
    );
    let want = Vector3::new(1.0, 0.1 * (0.5 * t).cos(), 0.1 * t);
    assert!((v - want).norm() < 1e-2, "{v} vs {want}");
}
