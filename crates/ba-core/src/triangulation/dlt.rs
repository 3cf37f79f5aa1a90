//! The linear (DLT) triangulation on normalised image coordinates: the homogeneous point
//! `X_h` that best satisfies every collinearity constraint, by SVD.
//!
//! With `P_i = [R_i | t_i]` (the camera matrix of normalised coordinates) and the unit bearing
//! `b_i` (the homogeneous normalised point `(x_n, y_n, 1)` scaled to unit length), the bearing
//! and `P_i X_h` are parallel:
//!
//! ```text
//! [b_i]× P_i X_h = 0        (3 rows of rank 2 per view; the classic rows x P³ − P¹, y P³ − P²
//!                            are two combinations of them)
//! X_h = argmin |A X_h|, |X_h| = 1   → right singular vector of the smallest singular value
//! ```
//!
//! The result depends on the rig frame, so it is computed in a preconditioned frame
//! (Hartley's normalisation applied to 3-D): `X = c + s X'` with `c` the mean camera centre and
//! `s` the RMS distance of the centres from it (1 for a single centre), so
//! `P'_i = [R_i | (R_i c + t_i)/s]`. Unit bearings make every view weigh alike whatever its
//! field angle; the same rows, rotated by `R_iᵀ`, are `[d_i]× (X − C_i)` in the rig frame, so
//! the least-squares problem is the one of [`super::midpoint`] up to the homogeneous scaling.
//!
//! Errors: fewer than two views ([`Error::Invalid`]); a second-smallest singular value below
//! `1e-8 σ₁` (the null space is not one direction: [`Error::RankDeficient`]); a solution with
//! `|w| ≤ 1e-12` in the preconditioned frame (a point at infinity, e.g. parallel rays:
//! [`Error::RankDeficient`]).

use nalgebra::{DMatrix, Vector3};

use super::ray::NormalizedView;
use crate::geometry::skew::skew;
use crate::{Error, Result};

/// Relative size of the second-smallest singular value below which the DLT is degenerate.
const MIN_SECOND_SINGULAR: f64 = 1e-8;
/// Smallest `|w|` of the unit homogeneous solution (preconditioned) of a finite point.
const MIN_HOMOGENEOUS_W: f64 = 1e-12;

/// The DLT point in the rig frame from views `(cam_from_rig, bearing)`, see the
/// [module documentation](self).
pub fn triangulate_dlt(views: &[NormalizedView]) -> Result<Vector3<f64>> {
    if views.len() < 2 {
        return Err(Error::Invalid(format!(
            "DLT triangulation needs at least 2 views, got {}",
            views.len()
        )));
    }
    let mut centres = Vec::with_capacity(views.len());
    for (i, v) in views.iter().enumerate() {
        let b = v.bearing_cam;
        if !b.iter().all(|x| x.is_finite()) || b.norm() <= f64::MIN_POSITIVE {
            return Err(Error::invalid_argument(
                format!("view {i}"),
                format!("bearing {b:?} is not a finite non-zero vector"),
            ));
        }
        let c = v.cam_from_rig.inverse().translation;
        if !c.iter().all(|x| x.is_finite()) {
            return Err(Error::invalid_argument(
                format!("view {i}"),
                format!("camera centre {c:?} is not finite"),
            ));
        }
        centres.push(c);
    }
    let n = views.len() as f64;
    let centre = centres.iter().sum::<Vector3<f64>>() / n;
    let rms = (centres
        .iter()
        .map(|c| (c - centre).norm_squared())
        .sum::<f64>()
        / n)
        .sqrt();
    let scale = if rms > 0.0 { rms } else { 1.0 };

    let mut a = DMatrix::<f64>::zeros(3 * views.len(), 4);
    for (i, v) in views.iter().enumerate() {
        let r = v.cam_from_rig.rotation.to_rotation_matrix().into_inner();
        let t = (r * centre + v.cam_from_rig.translation) / scale;
        let bx = skew(&v.bearing_cam.normalize());
        a.fixed_view_mut::<3, 3>(3 * i, 0).copy_from(&(bx * r));
        a.fixed_view_mut::<3, 1>(3 * i, 3).copy_from(&(bx * t));
    }
    let svd = a.svd(false, true);
    let Some(v_t) = svd.v_t else {
        return Err(Error::Numerical("DLT: SVD returned no V".into()));
    };
    let sv = &svd.singular_values;
    let mut order: Vec<usize> = (0..sv.len()).collect();
    order.sort_by(|&i, &j| sv[j].total_cmp(&sv[i]));
    let (first, third, fourth) = (sv[order[0]], sv[order[2]], order[3]);
    if third.is_nan() || third < MIN_SECOND_SINGULAR * first {
        return Err(Error::rank_deficient(format!(
            "DLT: singular values {:?} leave more than one solution (rays parallel or too few)",
            sv.as_slice()
        )));
    }
    let x_h = v_t.row(fourth);
    let w = x_h[3];
    if w.is_nan() || w.abs() <= MIN_HOMOGENEOUS_W {
        return Err(Error::rank_deficient(format!(
            "DLT: the rays meet at infinity (homogeneous w = {w:e}; parallel rays)"
        )));
    }
    let local = Vector3::new(x_h[0], x_h[1], x_h[2]) / w;
    let point = centre + local * scale;
    if !point.iter().all(|x| x.is_finite()) {
        return Err(Error::Numerical(format!(
            "DLT produced a non-finite point {point:?}"
        )));
    }
    Ok(point)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Pose;

    fn view(pose: Pose, x: &Vector3<f64>) -> NormalizedView {
        let p = pose.transform_point(x);
        NormalizedView {
            cam_from_rig: pose,
            bearing_cam: p / p.z,
        }
    }

    #[test]
    fn recovers_a_point_with_large_rig_coordinates() {
        let x = Vector3::new(5e3 + 0.2, 1e4 - 0.3, 3.0);
        let cam = |c: Vector3<f64>, aa: Vector3<f64>| {
            let rot = crate::geometry::so3::exp(&aa);
            Pose::new(rot, -(rot * c))
        };
        let views = [
            view(
                cam(Vector3::new(5e3, 1e4, 0.0), Vector3::new(0.0, 0.0, 0.0)),
                &x,
            ),
            view(
                cam(
                    Vector3::new(5e3 + 0.5, 1e4, 0.0),
                    Vector3::new(0.0, -0.1, 0.0),
                ),
                &x,
            ),
            view(
                cam(
                    Vector3::new(5e3, 1e4 + 0.4, 0.1),
                    Vector3::new(0.1, 0.0, 0.05),
                ),
                &x,
            ),
        ];
        let p = triangulate_dlt(&views).unwrap();
        assert!((p - x).norm() < 1e-9 * x.norm(), "{p:?} vs {x:?}");
    }

    #[test]
    fn the_bearing_length_and_sign_do_not_matter() {
        let x = Vector3::new(0.1, 0.2, 4.0);
        let p1 = Pose::identity();
        let p2 = Pose::from_angle_axis(&Vector3::new(0.0, 0.1, 0.0), &Vector3::new(-0.5, 0.0, 0.0));
        let mut views = [view(p1, &x), view(p2, &x)];
        let a = triangulate_dlt(&views).unwrap();
        views[0].bearing_cam *= -3.0;
        let b = triangulate_dlt(&views).unwrap();
        assert!((a - b).norm() < 1e-12);
        assert!((a - x).norm() < 1e-12);
    }

    #[test]
    fn degenerate_inputs_are_errors() {
        let x = Vector3::new(0.0, 0.0, 4.0);
        let p1 = Pose::identity();
        let v1 = view(p1, &x);
        assert!(matches!(
            triangulate_dlt(&[v1]),
            Err(Error::Invalid(_) | Error::InvalidArgument { .. } | Error::In { .. })
        ));
        // Parallel rays from two centres meet at infinity.
        let p2 = Pose::new(p1.rotation, Vector3::new(-1.0, 0.0, 0.0));
        let v2 = NormalizedView {
            cam_from_rig: p2,
            bearing_cam: Vector3::z(),
        };
        assert!(matches!(
            triangulate_dlt(&[v1, v2]),
            Err(Error::RankDeficient { .. })
        ));
        let bad = NormalizedView {
            cam_from_rig: p2,
            bearing_cam: Vector3::new(f64::NAN, 0.0, 1.0),
        };
        assert!(matches!(
            triangulate_dlt(&[v1, bad]),
            Err(Error::Invalid(_) | Error::InvalidArgument { .. } | Error::In { .. })
        ));
    }
}
