//! Initial intrinsics and per-view poses of each camera, without user guesses.
//!
//! Per camera, [`crate::init::calibration::initialise`] on all its views: the DLT decomposed
//! (`K`, centre, rotation: for a photogrammetric camera that is `x0 y0 f` and ω φ κ) when a
//! view sees non-coplanar control points, else Zhang's method on the planar views (coplanarity
//! is detected there and reported by [`IntrinsicsSource`]); then every view's pose by PnP with
//! that `K`. Distortion starts at zero. A view that cannot be initialised is excluded with a
//! warning naming it; a camera with no usable view is an error naming it.
//!
//! Gross errors (a corner hundreds of pixels off) would spoil a view's homography and with it
//! Zhang's `K`: before the linear estimate, each planar view's points whose homography
//! transfer error `e_i = ‖H(x_i) − u_i‖` exceeds `max(GROSS_FACTOR · median e, GROSS_MIN_PX)`
//! are left out of it, worst first with a refit after each (at most a third of the view).
//! They stay in the data: the fit's outlier screening ([`super::outliers`]) names them.
//!
//! `K` becomes the model's parameters:
//! ```text
//! pinhole / brown:  fx = K₁₁, fy = K₂₂, cx = K₁₃, cy = K₂₃, distortion 0
//! photogrammetric:  f = s (fx + fy)/2,  x0 = s (cx − (W − 1)/2),  y0 = s ((H − 1)/2 − cy)
//! ```
//! with `s` the pixel size (plane units per pixel), the inverse of the model's pixel mapping
//! (see [`crate::camera::photogrammetric`]).

use nalgebra::{Matrix3, Vector2, Vector3};

use super::data::CalibrationData;
use super::model::Family;
use crate::geometry::Pose;
use crate::init::calibration::{InitOptions, IntrinsicsSource, TargetView, initialise};
use crate::init::{dlt, homography, normalize, planarity};
use crate::{Error, Result};

/// The initial state of one camera.
#[derive(Debug, Clone)]
pub struct CameraStart {
    /// `K` of the linear estimate.
    pub k: Matrix3<f64>,
    /// How it was found (a sentence for the log, [`describe_source`]).
    pub description: String,
    /// Per `(frame, view)` of this camera: its `cam_from_target`, or why it was excluded.
    pub views: Vec<((usize, usize), std::result::Result<Pose, String>)>,
}

/// Initialises camera `camera` from its views in `data`.
pub fn camera_start(data: &CalibrationData, camera: usize) -> Result<CameraStart> {
    let info = &data.cameras[camera];
    let mut keys = Vec::new();
    let mut cleaned = Vec::new();
    for (f, frame) in data.frames.iter().enumerate() {
        for (v, view) in frame.views.iter().enumerate() {
            if view.camera == camera {
                keys.push((f, v));
                cleaned.push(without_gross_errors(&view.points, &view.pixels));
            }
        }
    }
    let views: Vec<TargetView<'_>> = keys
        .iter()
        .zip(&cleaned)
        .map(|(&(f, v), c)| {
            let view = &data.frames[f].views[v];
            match c {
                Some((points, pixels)) => TargetView { points, pixels },
                None => TargetView {
                    points: &view.points,
                    pixels: &view.pixels,
                },
            }
        })
        .collect();
    if views.is_empty() {
        return Err(Error::Invalid(format!(
            "camera \"{}\" has no views of a target",
            info.name
        )));
    }
    let options = InitOptions {
        image_size: Some((info.width, info.height)),
        zero_skew: true,
    };
    let init = initialise(&views, &options).map_err(|e| {
        let why: Vec<String> = keys
            .iter()
            .zip(&views)
            .filter_map(|(&(f, v), tv)| {
                view_problem(tv).map(|p| format!("{}: {p}", data.describe_view(f, v)))
            })
            .collect();
        let cause = match e {
            Error::Degenerate(crate::init::Degeneracy::NotPositiveDefinite) => {
                Error::Numerical(format!("{e}; {FRONTO_PARALLEL}"))
            }
            e => e,
        };
        Error::Uninitialisable {
            camera: info.name.clone(),
            cause: Box::new(cause),
            view_problems: why,
        }
    })?;
    let views = keys
        .into_iter()
        .zip(init.views)
        .map(|(key, r)| (key, r.map_err(|e| e.error.to_string())))
        .collect();
    Ok(CameraStart {
        k: init.k,
        description: describe_source(&init.source),
        views,
    })
}

/// What a Zhang failure on usable views means, in words.
pub const FRONTO_PARALLEL: &str = "the board views are too close to parallel to the image or \
     to one another: fx, fy and the board distances are not separable; tilt the board more \
     (20° or more) in some views, or give the intrinsics (--fix fx=…,fy=…,cx=…,cy=…)";

/// The start of camera `camera` from a known `K` (the intrinsics the user fixed): every view's
/// pose by PnP with `K`.
pub fn camera_start_with_k(
    data: &CalibrationData,
    camera: usize,
    k: &Matrix3<f64>,
    why: &str,
) -> CameraStart {
    let mut views = Vec::new();
    for (f, frame) in data.frames.iter().enumerate() {
        for (v, view) in frame.views.iter().enumerate() {
            if view.camera == camera {
                let pose = crate::init::pnp::estimate_with_k(k, &view.points, &view.pixels)
                    .map_err(|e| e.to_string());
                views.push(((f, v), pose));
            }
        }
    }
    CameraStart {
        k: *k,
        description: format!("the fixed intrinsics as K, poses by PnP ({why})"),
        views,
    }
}

/// A transfer error above this many times the view's median is a gross error (module doc).
pub const GROSS_FACTOR: f64 = 10.0;

/// ... and above this many pixels.
pub const GROSS_MIN_PX: f64 = 3.0;

/// A planar view's points and pixels without its gross errors (module doc); `None` when it has
/// none, is not planar or has no homography.
#[allow(clippy::type_complexity)]
fn without_gross_errors(
    points: &[Vector3<f64>],
    pixels: &[Vector2<f64>],
) -> Option<(Vec<Vector3<f64>>, Vec<Vector2<f64>>)> {
    if points.len() < 8 || planarity::spread(points).shape() == planarity::Shape::Volume {
        return None;
    }
    let fit = planarity::fit_plane(points, "target points").ok()?;
    let mut keep: Vec<usize> = (0..points.len()).collect();
    while 3 * keep.len() > 2 * points.len() {
        let plane: Vec<Vector2<f64>> = keep.iter().map(|&i| fit.points[i]).collect();
        let image: Vec<Vector2<f64>> = keep.iter().map(|&i| pixels[i]).collect();
        let h = homography::estimate(&plane, &image).ok()?;
        let errors: Vec<f64> = plane
            .iter()
            .zip(&image)
            .map(|(x, u)| {
                let y = h * x.push(1.0);
                (y.xy() / y.z - u).norm()
            })
            .collect();
        let mut sorted = errors.clone();
        sorted.sort_by(f64::total_cmp);
        let median = sorted[sorted.len() / 2];
        let (worst, e) = errors
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))?;
        if e.is_nan() || *e <= (GROSS_FACTOR * median).max(GROSS_MIN_PX) {
            break;
        }
        keep.remove(worst);
    }
    (keep.len() < points.len()).then(|| {
        (
            keep.iter().map(|&i| points[i]).collect(),
            keep.iter().map(|&i| pixels[i]).collect(),
        )
    })
}

/// Why a view cannot help to determine intrinsics, if it cannot: the DLT's error for
/// non-coplanar points, else the homography's for planar ones (too few points, collinear
/// points, non-finite coordinates, …).
fn view_problem(view: &TargetView<'_>) -> Option<String> {
    if view.points.is_empty() {
        return Some("the view has no points".into());
    }
    if let Err(e) = normalize::check_finite3(view.points, "target point")
        .and_then(|()| normalize::check_finite2(view.pixels, "image point"))
    {
        return Some(e.to_string());
    }
    let result = match planarity::spread(view.points).shape() {
        planarity::Shape::Volume => dlt::estimate(view.points, view.pixels).map(|_| ()),
        _ => planarity::fit_plane(view.points, "target points")
            .and_then(|fit| homography::estimate(&fit.points, view.pixels))
            .map(|_| ()),
    };
    result.err().map(|e| e.to_string())
}

/// The parameter block of `family` for the linear estimate `k` (module doc), distortion zero
/// (the family's registry entry maps it).
pub fn params_from_k(
    family: Family,
    k: &Matrix3<f64>,
    width: u32,
    height: u32,
    pixel_size: f64,
) -> Vec<f64> {
    (family.calibration().from_pinhole)(k, width, height, pixel_size)
}

/// The principal point at the image centre, in the family's coordinates: `(cx, cy)` for
/// pinhole and brown, `(x0, y0) = (0, 0)` for photogrammetric.
pub fn image_centre(family: Family, width: u32, height: u32) -> [f64; 2] {
    family.image_centre(width, height)
}

/// A human sentence about how the intrinsics were initialised.
pub fn describe_source(source: &IntrinsicsSource) -> String {
    match source {
        IntrinsicsSource::Dlt { views } => format!(
            "non-coplanar control points: DLT on {views} view{} decomposed into K (x0 y0 f), \
             centre and rotation (ω φ κ)",
            if *views == 1 { "" } else { "s" }
        ),
        IntrinsicsSource::Zhang { views } => format!(
            "coplanar target points: Zhang's method on {views} planar view{}",
            if *views == 1 { "" } else { "s" }
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{Camera, CameraModel, Photogrammetric};

    #[test]
    fn photogrammetric_parameters_invert_the_pixel_mapping() {
        // A photogrammetric camera without distortion is the pinhole K of its parameters.
        let k = Matrix3::new(1200.0, 0.0, 1749.5, 0.0, 1200.0, 999.5, 0.0, 0.0, 1.0);
        let p = params_from_k(Family::PHOTOGRAMMETRIC, &k, 3000, 2400, 0.001);
        let cam =
            Camera::from_name_and_params("photogrammetric", &p, 3000, 2400, Some(0.001)).unwrap();
        let Camera::Photogrammetric(m) = cam else {
            panic!("photogrammetric");
        };
        let x = nalgebra::Vector3::new(0.1, -0.2, 1.0);
        let uv = <Photogrammetric as CameraModel<8>>::project(&m, &x).unwrap();
        let expect = (k * x).xy() / (k * x).z;
        assert!((uv - expect).norm() < 1e-9, "{uv} {expect}");
        assert_eq!(image_centre(Family::BROWN, 640, 480), [319.5, 239.5]);
    }
}
