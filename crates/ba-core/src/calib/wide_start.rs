//! The start of a wide-angle camera (a registry family with `wide_angle`): an equidistant
//! lens `r = f θ` found from the planar views themselves, where a pinhole (Zhang) start fails.
//!
//! ```text
//! principal point c = the image centre ((W − 1)/2, (H − 1)/2)
//! for a focal length f: each pixel's ray b = (sin θ · e, cos θ), θ = |uv − c|/f, e its direction
//!     (rays beyond 90° are fine: the sphere, not the image plane, carries the homography)
//!   per planar view: H (3×3) from b_i × (H x̃_i) = 0 (DLT on the unit sphere, plane points
//!     normalised), its residual Σ |b_i × H x̃_i|² / |H x̃_i|² (squared sines of the angles)
//!     divided by the view's extent Σ |b_i × b̄|² (b̄ the mean ray): scale-free in f
//!   cost(f) = the sum over views
//! f = argmin cost: a log-spaced scan over [0.05, 2] · max(W, H), then golden-section search
//! per view: cam_from_plane from H = λ [r1 r2 t] (λ from |r1| = |r2| = 1 on average, its sign
//!   putting the points on the rays' side), the nearest rotation to [r1 r2 r1 × r2]
//! ```
//! The start's `K` is `[[f, 0, cx], [0, f, cy], [0, 0, 1]]` with the equidistant meaning: the
//! family's `from_pinhole` (registry) turns it into its parameters (for `kb4`: k1…k4 = 0,
//! which *is* the equidistant lens).

use nalgebra::{DMatrix, Matrix3, Vector2, Vector3};

use super::data::CalibrationData;
use super::initial::CameraStart;
use crate::geometry::Pose;
use crate::geometry::quaternion::quat_from_matrix;
use crate::init::{linear, normalize, planarity};
use crate::{Error, Result};

/// Steps of the log-spaced focal scan.
const SCAN_STEPS: usize = 80;
/// Focal range of the scan, as fractions of the larger image side.
const SCAN_RANGE: (f64, f64) = (0.05, 2.0);

/// One planar view: its plane points (normalised), the transform back, its pixels.
struct PlaneView {
    key: (usize, usize),
    /// `plane_from_target`.
    plane_from_target: Pose,
    /// Plane points.
    plane: Vec<Vector2<f64>>,
    pixels: Vec<Vector2<f64>>,
}

/// The equidistant ray of pixel `uv` for focal `f` and centre `c`, or `None` beyond 180°.
fn ray(uv: &Vector2<f64>, f: f64, c: &Vector2<f64>) -> Option<Vector3<f64>> {
    let d = (uv - c) / f;
    let theta = d.norm();
    let below = theta < std::f64::consts::PI; // false for NaN
    if !below {
        return None;
    }
    let s = if theta > 1e-12 {
        theta.sin() / theta
    } else {
        1.0
    };
    Some(Vector3::new(d.x * s, d.y * s, theta.cos()))
}

/// `H` with `b_i ∥ H x̃_i` by the DLT on the sphere, and its residual (module doc).
fn sphere_homography(plane: &[Vector2<f64>], rays: &[Vector3<f64>]) -> Result<(Matrix3<f64>, f64)> {
    // Normalise the plane points: centroid to 0, mean distance √2.
    let n = plane.len() as f64;
    let mean = plane.iter().fold(Vector2::zeros(), |a, p| a + p) / n;
    let spread = plane.iter().map(|p| (p - mean).norm()).sum::<f64>() / n;
    let spread_ok = spread > 0.0; // false for NaN
    if !spread_ok {
        return Err(Error::Invalid("the plane points coincide".into()));
    }
    let s = std::f64::consts::SQRT_2 / spread;
    let t = Matrix3::new(s, 0.0, -s * mean.x, 0.0, s, -s * mean.y, 0.0, 0.0, 1.0);
    let mut a = DMatrix::<f64>::zeros(3 * plane.len(), 9);
    for (i, (p, b)) in plane.iter().zip(rays).enumerate() {
        let x = t * Vector3::new(p.x, p.y, 1.0);
        // b × (H x) = 0: rows [0, −b_z xᵀ, b_y xᵀ], [b_z xᵀ, 0, −b_x xᵀ], [−b_y xᵀ, b_x xᵀ, 0].
        for k in 0..3 {
            a[(3 * i, 3 + k)] = -b.z * x[k];
            a[(3 * i, 6 + k)] = b.y * x[k];
            a[(3 * i + 1, k)] = b.z * x[k];
            a[(3 * i + 1, 6 + k)] = -b.x * x[k];
            a[(3 * i + 2, k)] = -b.y * x[k];
            a[(3 * i + 2, 3 + k)] = b.x * x[k];
        }
    }
    let h = linear::null_vector(&a, "sphere homography")?;
    let hn = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]);
    let hm = hn * t;
    let mut residual = 0.0;
    for (p, b) in plane.iter().zip(rays) {
        let y = hm * Vector3::new(p.x, p.y, 1.0);
        let norm2 = y.norm_squared();
        let norm_ok = norm2 > 0.0; // false for NaN
        if !norm_ok {
            return Err(Error::Invalid("degenerate sphere homography".into()));
        }
        residual += b.cross(&y).norm_squared() / norm2;
    }
    // Relative to the view's angular extent (the squared sines about the mean ray), so that a
    // long focal length, which shrinks every angle, does not shrink the cost with them.
    let mean_ray = rays.iter().fold(Vector3::zeros(), |a, b| a + b).normalize();
    let extent: f64 = rays.iter().map(|b| b.cross(&mean_ray).norm_squared()).sum();
    let extent_ok = extent > 0.0; // false for NaN
    if !extent_ok {
        return Err(Error::Invalid("the rays of the view coincide".into()));
    }
    Ok((hm, residual / extent))
}

/// The total residual of every view for focal `f` (`∞` when a ray or a view fails).
fn cost(views: &[PlaneView], f: f64, c: &Vector2<f64>) -> f64 {
    let mut total = 0.0;
    for v in views {
        let Some(rays) = v
            .pixels
            .iter()
            .map(|uv| ray(uv, f, c))
            .collect::<Option<Vec<_>>>()
        else {
            return f64::INFINITY;
        };
        match sphere_homography(&v.plane, &rays) {
            Ok((_, r)) => total += r,
            Err(_) => return f64::INFINITY,
        }
    }
    total
}

/// `cam_from_plane` from the sphere homography `h` of a view (module doc).
fn decompose(h: &Matrix3<f64>, plane: &[Vector2<f64>], rays: &[Vector3<f64>]) -> Result<Pose> {
    let (c1, c2, c3) = (h.column(0), h.column(1), h.column(2));
    let denom = c1.norm() + c2.norm();
    if !(denom > 0.0 && denom.is_finite()) {
        return Err(Error::Numerical("degenerate sphere homography".into()));
    }
    let mut lambda = 2.0 / denom;
    let along: usize = plane
        .iter()
        .zip(rays)
        .filter(|(p, b)| b.dot(&(h * Vector3::new(p.x, p.y, 1.0))) > 0.0)
        .count();
    if 2 * along < plane.len() {
        lambda = -lambda;
    }
    let r1 = c1 * lambda;
    let r2 = c2 * lambda;
    let r = linear::nearest_rotation(&Matrix3::from_columns(&[r1, r2, r1.cross(&r2)]))?;
    Ok(Pose::new(quat_from_matrix(&r)?, c3 * lambda))
}

/// The wide-angle start of camera `camera` (module doc).
pub fn equidistant_start(data: &CalibrationData, camera: usize) -> Result<CameraStart> {
    let info = &data.cameras[camera];
    let c = Vector2::new(
        (f64::from(info.width) - 1.0) / 2.0,
        (f64::from(info.height) - 1.0) / 2.0,
    );
    let mut planes = Vec::new();
    let mut views: Vec<((usize, usize), std::result::Result<Pose, String>)> = Vec::new();
    for (f, frame) in data.frames.iter().enumerate() {
        for (v, view) in frame.views.iter().enumerate() {
            if view.camera != camera {
                continue;
            }
            let fit = normalize::check_finite3(&view.points, "target point")
                .and_then(|()| normalize::check_finite2(&view.pixels, "image point"))
                .and_then(|()| planarity::fit_plane(&view.points, "target points"));
            match fit {
                Ok(fit) if fit.points.len() >= 4 => planes.push(PlaneView {
                    key: (f, v),
                    plane_from_target: Pose::new(quat_from_matrix(&fit.rotation)?, fit.translation),
                    plane: fit.points,
                    pixels: view.pixels.clone(),
                }),
                Ok(_) => views.push((
                    (f, v),
                    Err("fewer than 4 points: no homography for the wide-angle start".into()),
                )),
                Err(e) => views.push((
                    (f, v),
                    Err(format!(
                        "the wide-angle start needs a planar target here: {e}"
                    )),
                )),
            }
        }
    }
    if planes.is_empty() {
        return Err(Error::Invalid(format!(
            "camera \"{}\": no planar view with 4 points or more for the wide-angle start",
            info.name
        )));
    }
    let side = f64::from(info.width.max(info.height));
    let (lo, hi) = (SCAN_RANGE.0 * side, SCAN_RANGE.1 * side);
    let at = |i: usize| lo * (hi / lo).powf(i as f64 / SCAN_STEPS as f64);
    let costs: Vec<f64> = (0..=SCAN_STEPS).map(|i| cost(&planes, at(i), &c)).collect();
    let best = (0..=SCAN_STEPS)
        .filter(|&i| costs[i].is_finite())
        .min_by(|&a, &b| costs[a].total_cmp(&costs[b]))
        .ok_or_else(|| {
            Error::Invalid(format!(
                "camera \"{}\": no focal length makes the views' rays consistent (wide-angle \
                 start)",
                info.name
            ))
        })?;
    // Golden-section search on [at(best − 1), at(best + 1)], in log f.
    let (mut a, mut b) = (
        at(best.saturating_sub(1)).ln(),
        at((best + 1).min(SCAN_STEPS)).ln(),
    );
    let g = (5f64.sqrt() - 1.0) / 2.0;
    let eval = |x: f64| cost(&planes, x.exp(), &c);
    let (mut x1, mut x2) = (b - g * (b - a), a + g * (b - a));
    let (mut f1, mut f2) = (eval(x1), eval(x2));
    for _ in 0..60 {
        if f1 <= f2 {
            b = x2;
            x2 = x1;
            f2 = f1;
            x1 = b - g * (b - a);
            f1 = eval(x1);
        } else {
            a = x1;
            x1 = x2;
            f1 = f2;
            x2 = a + g * (b - a);
            f2 = eval(x2);
        }
    }
    let focal = (0.5 * (a + b)).exp();
    for v in &planes {
        let pose = v
            .pixels
            .iter()
            .map(|uv| ray(uv, focal, &c))
            .collect::<Option<Vec<_>>>()
            .ok_or_else(|| "a corner lies beyond 180° for the start's focal length".to_string())
            .and_then(|rays| {
                sphere_homography(&v.plane, &rays)
                    .and_then(|(h, _)| decompose(&h, &v.plane, &rays))
                    .map_err(|e| e.to_string())
            })
            .map(|cam_from_plane| cam_from_plane * v.plane_from_target);
        views.push((v.key, pose));
    }
    views.sort_by_key(|(key, _)| *key);
    Ok(CameraStart {
        k: Matrix3::new(focal, 0.0, c.x, 0.0, focal, c.y, 0.0, 0.0, 1.0),
        description: format!(
            "wide-angle start: an equidistant lens r = f θ (f = {focal:.1} px, principal point \
             at the image centre) from the homographies of {} planar view{} on the unit sphere",
            planes.len(),
            if planes.len() == 1 { "" } else { "s" }
        ),
        views,
    })
}
