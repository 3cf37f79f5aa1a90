//! Ray intersection for N rays: the point nearest to all rays in the least-squares sense (seed
//! 001 §5.3.1, generalised from two rays).
//!
//! ```text
//! minimise  Σ_i |(I − d_i d_iᵀ)(X − C_i)|²        (squared distances from X to the lines)
//! ⇔  A X = Σ_i P_i C_i,   P_i = I − d_i d_iᵀ,   A = Σ_i P_i   (P_i symmetric idempotent)
//! ```
//!
//! `A` is positive definite unless every ray is parallel to one direction. For two rays the
//! eigenvalues of `A` are `2`, `1 − |cos θ|` and `1 + |cos θ|`, so the smallest one measures
//! how far the rays are from parallel; below `n · PARALLEL_SIN2` (two rays about 1e-8 rad apart)
//! the point is not determined and [`intersect_rays`] returns [`Error::RankDeficient`]. For two
//! rays the solution is the midpoint of the common perpendicular
//! ([`super::ray::closest_approach`]). The system is solved about the mean camera centre `c`
//! (`A (X − c) = Σ P_i (C_i − c)`), so large rig coordinates cost no precision.

use nalgebra::{Matrix3, SymmetricEigen, Vector3};

use super::ray::{PARALLEL_SIN2, Ray, max_skew_gap};
use crate::{Error, Result};

/// The least-squares intersection of N rays.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RayIntersection {
    /// The point in the rig frame.
    pub point: Vector3<f64>,
    /// The largest skew-line gap between two rays (length units; 0 for consistent rays).
    pub max_skew_gap: f64,
    /// `sqrt(mean_i dist(X, ray_i)²)`, the cost at the solution (length units).
    pub rms_ray_distance: f64,
}

/// The point closest to every ray (see the [module documentation](self)); needs two rays
/// that are not parallel.
pub fn intersect_rays(rays: &[Ray]) -> Result<RayIntersection> {
    if rays.len() < 2 {
        return Err(Error::Invalid(format!(
            "ray intersection needs at least 2 rays, got {}",
            rays.len()
        )));
    }
    let n = rays.len() as f64;
    let centre = rays.iter().map(|r| r.origin).sum::<Vector3<f64>>() / n;
    let mut a = Matrix3::zeros();
    let mut b = Vector3::zeros();
    for ray in rays {
        let p = Matrix3::identity() - ray.direction * ray.direction.transpose();
        a += p;
        b += p * (ray.origin - centre);
    }
    let eig = SymmetricEigen::new(a);
    let lambda_min = eig.eigenvalues.min();
    if lambda_min.is_nan() || lambda_min < n * PARALLEL_SIN2 {
        return Err(Error::rank_deficient(format!(
            "the {} rays are parallel (smallest eigenvalue of Σ(I − d dᵀ) is {lambda_min:e})",
            rays.len()
        )));
    }
    let coeffs = eig.eigenvectors.transpose() * b;
    let local = eig.eigenvectors * coeffs.component_div(&eig.eigenvalues);
    let point = centre + local;
    if !point.iter().all(|v| v.is_finite()) {
        return Err(Error::Numerical(format!(
            "ray intersection produced a non-finite point {point:?}"
        )));
    }
    let sum_sq: f64 = rays.iter().map(|r| r.distance_to(&point).powi(2)).sum();
    Ok(RayIntersection {
        point,
        max_skew_gap: max_skew_gap(rays),
        rms_ray_distance: (sum_sq / n).sqrt(),
    })
}

#[cfg(test)]
mod tests {
    use super::super::ray::closest_approach;
    use super::*;
    use crate::testing::rng;
    use rand::Rng;

    fn rays_through(x: &Vector3<f64>, centres: &[Vector3<f64>]) -> Vec<Ray> {
        centres
            .iter()
            .map(|c| Ray::try_new(*c, x - c).unwrap())
            .collect()
    }

    #[test]
    fn two_rays_give_the_closest_approach_midpoint() {
        let mut rng = rng(3);
        for _ in 0..1000 {
            let mut v = || {
                Vector3::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                )
            };
            let a = Ray::try_new(v(), v()).unwrap();
            let b = Ray::try_new(v(), v()).unwrap();
            let (Ok(ca), Ok(ri)) = (closest_approach(&a, &b), intersect_rays(&[a, b])) else {
                continue;
            };
            let scale = 1.0 + ca.midpoint.norm();
            assert!((ca.midpoint - ri.point).norm() < 1e-9 * scale);
            assert!((ri.max_skew_gap - ca.gap).abs() < 1e-12 * scale);
            // Each foot is gap/2 from the midpoint.
            assert!((ri.rms_ray_distance - ca.gap / 2.0).abs() < 1e-9 * scale);
        }
    }

    #[test]
    fn consistent_rays_meet_far_from_the_origin() {
        let x = Vector3::new(1e4 + 0.3, -2e4 - 0.2, 5.0);
        let offset = Vector3::new(1e4, -2e4, 0.0);
        let centres: Vec<_> = [
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(1.0, 0.0, 0.0),
            Vector3::new(0.0, 2.0, 0.5),
        ]
        .iter()
        .map(|c| c + offset)
        .collect();
        let ri = intersect_rays(&rays_through(&x, &centres)).unwrap();
        assert!((ri.point - x).norm() < 1e-9 * x.norm());
        assert!(ri.max_skew_gap < 1e-9);
    }

    #[test]
    fn the_solution_minimises_the_sum_of_squared_distances() {
        let mut rng = rng(4);
        let rays: Vec<Ray> = (0..5)
            .map(|_| {
                let c = Vector3::new(rng.random_range(-1.0..1.0), 0.0, 0.0);
                let target = Vector3::new(
                    rng.random_range(-0.1..0.1),
                    rng.random_range(-0.1..0.1),
                    3.0,
                );
                Ray::try_new(c, target - c).unwrap()
            })
            .collect();
        let ri = intersect_rays(&rays).unwrap();
        let cost = |x: &Vector3<f64>| rays.iter().map(|r| r.distance_to(x).powi(2)).sum::<f64>();
        let c0 = cost(&ri.point);
        for k in 0..3 {
            for h in [1e-4, -1e-4] {
                let mut x = ri.point;
                x[k] += h;
                assert!(cost(&x) > c0);
            }
        }
        assert!(ri.max_skew_gap > 0.0);
    }

    #[test]
    fn degenerate_inputs_are_errors() {
        let a = Ray::try_new(Vector3::zeros(), Vector3::z()).unwrap();
        assert!(matches!(intersect_rays(&[a]), Err(Error::Invalid(_))));
        assert!(matches!(intersect_rays(&[]), Err(Error::Invalid(_))));
        let b = Ray::try_new(Vector3::new(1.0, 0.0, 0.0), Vector3::z()).unwrap();
        let c = Ray::try_new(Vector3::new(0.0, 1.0, 0.0), -Vector3::z()).unwrap();
        assert!(matches!(
            intersect_rays(&[a, b, c]),
            Err(Error::RankDeficient { .. })
        ));
    }
}
