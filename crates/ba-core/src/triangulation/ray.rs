//! Rays in the rig frame, and the geometry of two rays (seed 001 §5.3.1, derived anew).
//!
//! A view `(cam_from_rig = (R, t), bearing b_cam)` is the ray
//!
//! ```text
//! X(s) = C + s d,   C = −Rᵀ t (the camera centre),   d = Rᵀ b_cam / |b_cam|
//! ```
//!
//! Closest approach of two rays `a`, `b` (minimise `|C_a + s_a d_a − C_b − s_b d_b|²`): with
//! `w = C_a − C_b`, `c = d_a·d_b`, `n = d_a × d_b` (`|n|² = 1 − c²` for unit directions), the
//! two normal equations `s_a − c s_b = −d_a·w` and `c s_a − s_b = −d_b·w` give
//!
//! ```text
//! s_a = (c (d_b·w) − d_a·w) / |n|²,    s_b = ((d_b·w) − c (d_a·w)) / |n|²
//! gap = |w·n| / |n|   (the skew-line distance; |w × d_a| when the rays are parallel)
//! midpoint = ½ (C_a + s_a d_a + C_b + s_b d_b)
//! ```
//!
//! The seed's version has three typos that the tests here would catch: the sign of the
//! `(C_1y − C_2y) cos β_2` term in `dD²/dρ₂` (4.34), stray factors 2 inside `B` (5.3.29), and
//! `P = C₁ + ρ₁L₁ + ½Δ` (5.3.32), which with `Δ = P₁ − P₂` must be `P₁ − ½Δ`. Its determinant
//! `4(1 − f²)` is `4|n|²`; this code uses `|n|²` from the cross product, which stays accurate
//! for nearly parallel rays where `1 − c²` cancels.

use nalgebra::Vector3;

use crate::geometry::Pose;
use crate::{Error, Result};

/// A ray `X(s) = origin + s · direction` in the rig frame, with a unit direction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ray {
    /// The camera centre in the rig frame.
    pub origin: Vector3<f64>,
    /// Unit direction towards the scene, in the rig frame.
    pub direction: Vector3<f64>,
}

/// A camera pose and a bearing: the input of the linear methods.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NormalizedView {
    /// The camera's pose in the rig.
    pub cam_from_rig: Pose,
    /// The homogeneous normalised image point `(x_n, y_n, 1)`, or any camera-frame vector
    /// along the ray (the output of `unproject`, whatever its length or sign convention).
    pub bearing_cam: Vector3<f64>,
}

impl Ray {
    /// A ray from a finite origin along a finite, non-zero direction (normalised here).
    pub fn try_new(origin: Vector3<f64>, direction: Vector3<f64>) -> Result<Ray> {
        if !(origin.iter().all(|v| v.is_finite()) && direction.iter().all(|v| v.is_finite())) {
            return Err(Error::Invalid(format!(
                "ray origin {origin:?} or direction {direction:?} is not finite"
            )));
        }
        let norm = direction.norm();
        if norm <= f64::MIN_POSITIVE || !norm.is_finite() {
            return Err(Error::Invalid(format!(
                "ray direction {direction:?} has no length"
            )));
        }
        Ok(Ray {
            origin,
            direction: direction / norm,
        })
    }

    /// The rig-frame ray of a view: origin `−Rᵀ t`, direction `Rᵀ b / |b|`.
    pub fn from_view(view: &NormalizedView) -> Result<Ray> {
        let rig_from_cam = view.cam_from_rig.inverse();
        Ray::try_new(
            rig_from_cam.translation,
            rig_from_cam.rotation * view.bearing_cam,
        )
    }

    /// The point `origin + s · direction`.
    pub fn at(&self, s: f64) -> Vector3<f64> {
        self.origin + self.direction * s
    }

    /// Signed distance of the foot of `x` along the ray: `d·(x − C)`; negative behind the
    /// camera.
    pub fn depth_of(&self, x: &Vector3<f64>) -> f64 {
        self.direction.dot(&(x - self.origin))
    }

    /// Distance from `x` to the (infinite) line: `|(I − d dᵀ)(x − C)| = |d × (x − C)|`.
    pub fn distance_to(&self, x: &Vector3<f64>) -> f64 {
        self.direction.cross(&(x - self.origin)).norm()
    }
}

/// The angle between two directions in `[0, π]` radians, `atan2(|a × b|, a·b)` (accurate at
/// both ends, unlike `acos`).
pub fn angle_between_rad(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    a.cross(b).norm().atan2(a.dot(b))
}

/// The largest angle between any two ray directions, in radians (0 for fewer than two rays).
pub fn max_ray_angle_rad(rays: &[Ray]) -> f64 {
    let mut max: f64 = 0.0;
    for (i, a) in rays.iter().enumerate() {
        for b in &rays[i + 1..] {
            max = max.max(angle_between_rad(&a.direction, &b.direction));
        }
    }
    max
}

/// The closest approach of two rays, see the [module documentation](self).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClosestApproach {
    /// Parameter of the closest point on ray `a`.
    pub s_a: f64,
    /// Parameter of the closest point on ray `b`.
    pub s_b: f64,
    /// The closest point on ray `a`.
    pub point_a: Vector3<f64>,
    /// The closest point on ray `b`.
    pub point_b: Vector3<f64>,
    /// The midpoint of the common perpendicular, the two-ray triangulation.
    pub midpoint: Vector3<f64>,
    /// `|point_a − point_b|`, the skew-line gap.
    pub gap: f64,
}

/// `|n|²` below this (an angle of about 1e-8 rad) makes two rays parallel for
/// [`closest_approach`]: the closest points are then not determined.
pub const PARALLEL_SIN2: f64 = 1e-16;

/// The closest points of two rays; [`Error::RankDeficient`] when they are parallel
/// (`|d_a × d_b|² < PARALLEL_SIN2`).
pub fn closest_approach(a: &Ray, b: &Ray) -> Result<ClosestApproach> {
    let n = a.direction.cross(&b.direction);
    let n2 = n.norm_squared();
    if n2.is_nan() || n2 < PARALLEL_SIN2 {
        return Err(Error::rank_deficient(format!(
            "the two rays are parallel (sin² of their angle {n2:e} < {PARALLEL_SIN2:e})"
        )));
    }
    let w = a.origin - b.origin;
    let c = a.direction.dot(&b.direction);
    let (da_w, db_w) = (a.direction.dot(&w), b.direction.dot(&w));
    let s_a = (c * db_w - da_w) / n2;
    let s_b = (db_w - c * da_w) / n2;
    let point_a = a.at(s_a);
    let point_b = b.at(s_b);
    Ok(ClosestApproach {
        s_a,
        s_b,
        point_a,
        point_b,
        midpoint: (point_a + point_b) * 0.5,
        gap: (point_a - point_b).norm(),
    })
}

/// The distance between the two lines: `|w·n|/|n|`, or `|w × d_a|` when they are parallel.
pub fn skew_gap(a: &Ray, b: &Ray) -> f64 {
    let w = a.origin - b.origin;
    let n = a.direction.cross(&b.direction);
    let n_norm = n.norm();
    if n_norm * n_norm >= PARALLEL_SIN2 {
        (w.dot(&n) / n_norm).abs()
    } else {
        w.cross(&a.direction).norm()
    }
}

/// The largest [`skew_gap`] over all pairs of rays (0 for fewer than two rays).
pub fn max_skew_gap(rays: &[Ray]) -> f64 {
    let mut max: f64 = 0.0;
    for (i, a) in rays.iter().enumerate() {
        for b in &rays[i + 1..] {
            max = max.max(skew_gap(a, b));
        }
    }
    max
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::rng;
    use rand::Rng;

    fn random_ray(rng: &mut impl Rng) -> Ray {
        let o = Vector3::new(
            rng.random_range(-2.0..2.0),
            rng.random_range(-2.0..2.0),
            rng.random_range(-2.0..2.0),
        );
        let d = Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        Ray::try_new(o, d).unwrap()
    }

    #[test]
    fn closest_approach_is_stationary_and_perpendicular() {
        let mut rng = rng(1);
        for _ in 0..1000 {
            let (a, b) = (random_ray(&mut rng), random_ray(&mut rng));
            let Ok(ca) = closest_approach(&a, &b) else {
                continue;
            };
            // The connecting segment is perpendicular to both rays (the normal equations).
            let delta = ca.point_a - ca.point_b;
            let scale = 1.0 + ca.s_a.abs() + ca.s_b.abs();
            assert!(delta.dot(&a.direction).abs() < 1e-12 * scale);
            assert!(delta.dot(&b.direction).abs() < 1e-12 * scale);
            assert!((ca.gap - skew_gap(&a, &b)).abs() < 1e-12 * scale);
            // Moving either foot increases the distance.
            for (da, db) in [(1e-3, 0.0), (-1e-3, 0.0), (0.0, 1e-3), (0.0, -1e-3)] {
                let d = (a.at(ca.s_a + da) - b.at(ca.s_b + db)).norm();
                assert!(d >= ca.gap);
            }
        }
    }

    #[test]
    fn intersecting_rays_meet_at_the_point() {
        let x = Vector3::new(0.3, -0.4, 5.0);
        let a = Ray::try_new(Vector3::zeros(), x).unwrap();
        let cb = Vector3::new(1.0, 0.1, 0.0);
        let b = Ray::try_new(cb, x - cb).unwrap();
        let ca = closest_approach(&a, &b).unwrap();
        assert!((ca.midpoint - x).norm() < 1e-14 * x.norm());
        assert!(ca.gap < 1e-14);
        assert!((ca.s_a - x.norm()).abs() < 1e-13);
    }

    #[test]
    fn known_skew_lines() {
        // x-axis and a line parallel to y through (0, 0, 2): gap 2, feet at the origins.
        let a = Ray::try_new(Vector3::zeros(), Vector3::x()).unwrap();
        let b = Ray::try_new(Vector3::new(0.0, 0.0, 2.0), Vector3::y()).unwrap();
        let ca = closest_approach(&a, &b).unwrap();
        assert!((ca.gap - 2.0).abs() < 1e-15);
        assert!((ca.midpoint - Vector3::new(0.0, 0.0, 1.0)).norm() < 1e-15);
    }

    #[test]
    fn parallel_rays_are_rank_deficient_but_have_a_gap() {
        let a = Ray::try_new(Vector3::zeros(), Vector3::z()).unwrap();
        let b = Ray::try_new(Vector3::new(3.0, 4.0, 1.0), Vector3::z() * 2.0).unwrap();
        assert!(matches!(
            closest_approach(&a, &b),
            Err(Error::RankDeficient { .. })
        ));
        assert!((skew_gap(&a, &b) - 5.0).abs() < 1e-15);
    }

    #[test]
    fn invalid_rays_are_errors() {
        assert!(Ray::try_new(Vector3::zeros(), Vector3::zeros()).is_err());
        assert!(Ray::try_new(Vector3::new(f64::NAN, 0.0, 0.0), Vector3::z()).is_err());
        assert!(Ray::try_new(Vector3::zeros(), Vector3::new(0.0, f64::INFINITY, 1.0)).is_err());
    }

    #[test]
    fn angles_are_accurate_at_both_ends() {
        let a = Vector3::new(1.0, 0.0, 0.0);
        let tiny = Vector3::new(1.0, 1e-12, 0.0);
        assert!((angle_between_rad(&a, &tiny) - 1e-12).abs() < 1e-24);
        assert!((angle_between_rad(&a, &(-tiny)) - (std::f64::consts::PI - 1e-12)).abs() < 1e-15);
    }

    #[test]
    fn view_ray_starts_at_the_camera_centre() {
        let mut rng = rng(2);
        let pose = Pose::from_angle_axis(
            &Vector3::new(0.1, -0.3, 0.2),
            &Vector3::new(rng.random_range(-1.0..1.0), 0.5, -0.2),
        );
        let x = Vector3::new(0.2, 0.1, 4.0);
        let p_cam = pose.transform_point(&x);
        let ray = Ray::from_view(&NormalizedView {
            cam_from_rig: pose,
            bearing_cam: p_cam / p_cam.z,
        })
        .unwrap();
        assert!(pose.transform_point(&ray.origin).norm() < 1e-15);
        assert!(ray.distance_to(&x) < 1e-14);
        assert!((ray.depth_of(&x) - (x - ray.origin).norm()).abs() < 1e-14);
    }
}
