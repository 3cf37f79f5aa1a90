//! The new pinhole camera of an undistortion, as OpenCV's `getOptimalNewCameraMatrix`.
//!
//! ```text
//! border samples b_k of the source image (pixel centres on its four edges) ──undistort──▶ x_n,k
//! outer rectangle:  the bounding box of the undistorted border       (the whole field of view)
//! inner rectangle:  x0 = max over the left edge of x, x1 = min over the right edge,
//!                   y0 = max over the top edge of y,  y1 = min over the bottom edge,
//!                   (every extremum: the best sample, refined by golden-section search)
//!                   then shrunk about its centre until every sample of its boundary projects
//!                   into the source image (so it holds valid pixels only, for any distortion)
//! rectangle [x0, x1] × [y0, y1] onto the pixel centres 0 ..= W'−1, 0 ..= H'−1:
//!     fx = (W' − 1)/(x1 − x0),  cx = −fx x0,   fy = (H' − 1)/(y1 − y0),  cy = −fy y0
//! K'(alpha) = (1 − alpha) K'(inner) + alpha K'(outer)    (each of fx, fy, cx, cy)
//! ```
//! `alpha = 0` keeps only valid pixels, `alpha = 1` keeps every source pixel (with invalid,
//! filled pixels where the distorted image does not reach). The valid region of interest is the
//! inner rectangle in the new camera's pixels, rounded inwards. Like OpenCV, `fx` and `fy` are
//! chosen independently, so the new pixels need not be square. A border pixel that cannot be
//! undistorted (a distortion that folds inside the image) makes the field of view undefined:
//! that is an error naming the pixel, not a guess.

use nalgebra::{Vector2, Vector3};

use super::balance::Balance;
use super::points::normalized;
use super::projection::OutputProjection;
use crate::camera::{Camera, CameraModel, Pinhole};
use crate::{Error, Result};

/// Border samples per edge of the source image (at least; one every 4 pixels on long edges).
const MIN_EDGE_SAMPLES: u32 = 64;
/// Bisection steps when shrinking the inner rectangle.
const SHRINK_STEPS: usize = 50;
/// Golden-section steps refining an extremum of an undistorted edge (0.618⁶⁰ ≈ 3e-13).
const GOLDEN_STEPS: usize = 60;
/// Rounding error (pixels) forgiven when the valid region is rounded to whole pixels.
const ROUNDING_PX: f64 = 1e-6;

/// A rectangle `[x0, x1] × [y0, y1]` (normalised coordinates or pixels, as documented where it
/// is used).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PixelRect {
    /// Left edge.
    pub x0: f64,
    /// Top edge.
    pub y0: f64,
    /// Right edge.
    pub x1: f64,
    /// Bottom edge.
    pub y1: f64,
}

impl PixelRect {
    fn width(&self) -> f64 {
        self.x1 - self.x0
    }

    fn height(&self) -> f64 {
        self.y1 - self.y0
    }

    /// The pinhole camera that maps this rectangle (normalised coordinates) onto the pixel
    /// centres of a `width × height` image.
    fn camera_onto(&self, width: u32, height: u32) -> [f64; 4] {
        let fx = (f64::from(width) - 1.0) / self.width();
        let fy = (f64::from(height) - 1.0) / self.height();
        [fx, fy, -fx * self.x0, -fy * self.y0]
    }
}

/// The new camera of an undistortion and what it keeps.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NewCamera {
    /// The ideal pinhole camera `[fx, fy, cx, cy]` of the undistorted image.
    pub camera: Pinhole,
    /// Width of the undistorted image, pixels.
    pub width: u32,
    /// Height of the undistorted image, pixels.
    pub height: u32,
    /// The `alpha` it was made with (`None`: the source camera's own `fx fy cx cy`, or
    /// [`NewCamera::balance`]).
    pub alpha: Option<f64>,
    /// The pixels of the new image that hold only valid (source) pixels: whole-pixel bounds,
    /// inclusive, inside the image (`x0 ≤ x1`, `y0 ≤ y1`), or `None` when no pixel is valid or
    /// (without `alpha`) the field of view is undefined.
    pub valid_roi: Option<PixelRect>,
    /// The projection of the new image ([`OutputProjection::Pinhole`] but for
    /// [`super::balance::balanced_new_camera`]); `camera` holds its `fx fy cx cy`.
    pub projection: OutputProjection,
    /// The balance and field-of-view scale it was made with
    /// ([`super::balance::balanced_new_camera`]), else `None`.
    pub balance: Option<Balance>,
}

/// The pinhole part `[fx, fy, cx, cy]` of a camera, from its registry entry: its own for
/// `pinhole` and `brown`, and `f/s, f/s, (W − 1)/2 + x0/s, (H − 1)/2 − y0/s` for
/// `photogrammetric` (see [`crate::camera::convert`]); `None` for `bal`.
pub fn pinhole_part(camera: &Camera) -> Option<Pinhole> {
    let part = camera.entry().pinhole_part?;
    let params = part(&camera.params(), &camera.constants());
    Pinhole::from_params(&params).ok()
}

/// Pixel centres along the four edges of a `width × height` image: `(left, right, top,
/// bottom)`, each including both corners.
fn border_samples(width: u32, height: u32) -> [Vec<Vector2<f64>>; 4] {
    let (w, h) = (f64::from(width) - 1.0, f64::from(height) - 1.0);
    let n = |len: u32| (len / 4).max(MIN_EDGE_SAMPLES);
    let along = |count: u32, len: f64| -> Vec<f64> {
        (0..=count)
            .map(|i| len * f64::from(i) / f64::from(count))
            .collect()
    };
    let ys = along(n(height), h);
    let xs = along(n(width), w);
    [
        ys.iter().map(|&y| Vector2::new(0.0, y)).collect(),
        ys.iter().map(|&y| Vector2::new(w, y)).collect(),
        xs.iter().map(|&x| Vector2::new(x, 0.0)).collect(),
        xs.iter().map(|&x| Vector2::new(x, h)).collect(),
    ]
}

/// Whether the normalised point projects into the source image (pixel centres `0 ..= W−1`)
/// from the inner branch of the distortion.
fn projects_inside(camera: &Camera, xn: &Vector2<f64>, width: u32, height: u32) -> bool {
    let Some(uv) = camera.project(&Vector3::new(xn.x, xn.y, 1.0)) else {
        return false;
    };
    let tol = 1e-9;
    let inside = uv.x >= -tol
        && uv.y >= -tol
        && uv.x <= f64::from(width) - 1.0 + tol
        && uv.y <= f64::from(height) - 1.0 + tol;
    // The inner-branch check: the pixel must undistort back to this very point.
    inside
        && normalized(camera, &uv).is_ok_and(|back| (back - xn).norm() <= 1e-8 * xn.norm().max(1.0))
}

/// Whether every boundary sample of `rect` (normalised) projects into the source image.
fn rect_is_valid(camera: &Camera, rect: &PixelRect, width: u32, height: u32) -> bool {
    let n = 4 * MIN_EDGE_SAMPLES;
    (0..=n).all(|i| {
        let t = f64::from(i) / f64::from(n);
        let x = rect.x0 + t * rect.width();
        let y = rect.y0 + t * rect.height();
        [
            Vector2::new(x, rect.y0),
            Vector2::new(x, rect.y1),
            Vector2::new(rect.x0, y),
            Vector2::new(rect.x1, y),
        ]
        .iter()
        .all(|p| projects_inside(camera, p, width, height))
    })
}

/// The largest (`maximise`) or smallest coordinate `coord` of the undistorted edge
/// `t ↦ edge(t)`, `t ∈ [0, 1]`, sampled at equal steps in `samples`: the best sample refined by a
/// golden-section search between its neighbours (the extremum of a smooth edge usually lies
/// between samples).
fn edge_extremum(
    camera: &Camera,
    samples: &[Vector2<f64>],
    edge: &dyn Fn(f64) -> Vector2<f64>,
    coord: usize,
    maximise: bool,
) -> f64 {
    let sign = if maximise { 1.0 } else { -1.0 };
    let score = |p: &Vector2<f64>| sign * p[coord];
    let (best, best_score) = samples
        .iter()
        .enumerate()
        .map(|(k, p)| (k, score(p)))
        .fold((0, f64::NEG_INFINITY), |a, b| if b.1 > a.1 { b } else { a });
    let n = (samples.len() - 1) as f64;
    let at = |t: f64| normalized(camera, &edge(t)).map_or(f64::NEG_INFINITY, |p| score(&p));
    let (mut a, mut b) = (
        (best as f64 - 1.0).max(0.0) / n,
        (best as f64 + 1.0).min(n) / n,
    );
    let ratio = 0.5 * (5.0_f64.sqrt() - 1.0);
    let (mut c, mut d) = (b - ratio * (b - a), a + ratio * (b - a));
    let (mut fc, mut fd) = (at(c), at(d));
    for _ in 0..GOLDEN_STEPS {
        if fc > fd {
            b = d;
            (d, fd) = (c, fc);
            c = b - ratio * (b - a);
            fc = at(c);
        } else {
            a = c;
            (c, fc) = (d, fd);
            d = a + ratio * (b - a);
            fd = at(d);
        }
    }
    sign * best_score.max(fc).max(fd)
}

/// The inner (valid pixels only) and outer (whole field of view) rectangles of the source
/// image in normalised coordinates; see the [module documentation](self).
pub fn undistorted_rectangles(
    camera: &Camera,
    width: u32,
    height: u32,
) -> Result<(PixelRect, PixelRect)> {
    if width < 2 || height < 2 {
        return Err(Error::Invalid(format!(
            "an image of {width}×{height} pixels is too small to undistort (at least 2×2)"
        )));
    }
    let mut edges: [Vec<Vector2<f64>>; 4] = Default::default();
    for (dst, src) in edges.iter_mut().zip(border_samples(width, height)) {
        for uv in src {
            let xn = normalized(camera, &uv).map_err(|e| {
                Error::Invalid(format!(
                    "the border pixel ({}, {}) of the {width}×{height} image cannot be undistorted \
                     ({e}): the field of view of this calibration is undefined",
                    uv.x, uv.y
                ))
            })?;
            dst.push(xn);
        }
    }
    let [left, right, top, bottom] = &edges;
    let (w, h) = (f64::from(width) - 1.0, f64::from(height) - 1.0);
    let paths: [&dyn Fn(f64) -> Vector2<f64>; 4] = [
        &|t| Vector2::new(0.0, t * h),
        &|t| Vector2::new(w, t * h),
        &|t| Vector2::new(t * w, 0.0),
        &|t| Vector2::new(t * w, h),
    ];
    let extreme = |coord: usize, maximise: bool| {
        let values = edges
            .iter()
            .zip(&paths)
            .map(|(e, p)| edge_extremum(camera, e, *p, coord, maximise));
        if maximise {
            values.fold(f64::NEG_INFINITY, f64::max)
        } else {
            values.fold(f64::INFINITY, f64::min)
        }
    };
    let outer = PixelRect {
        x0: extreme(0, false),
        x1: extreme(0, true),
        y0: extreme(1, false),
        y1: extreme(1, true),
    };
    let mut inner = PixelRect {
        x0: edge_extremum(camera, left, paths[0], 0, true),
        x1: edge_extremum(camera, right, paths[1], 0, false),
        y0: edge_extremum(camera, top, paths[2], 1, true),
        y1: edge_extremum(camera, bottom, paths[3], 1, false),
    };
    if !(inner.width() > 0.0 && inner.height() > 0.0) {
        return Err(Error::Invalid(format!(
            "the undistorted image has no valid rectangle (inner bounds {inner:?})"
        )));
    }
    if !rect_is_valid(camera, &inner, width, height) {
        let centre = Vector2::new(0.5 * (inner.x0 + inner.x1), 0.5 * (inner.y0 + inner.y1));
        let scaled = |s: f64| PixelRect {
            x0: centre.x + s * (inner.x0 - centre.x),
            x1: centre.x + s * (inner.x1 - centre.x),
            y0: centre.y + s * (inner.y0 - centre.y),
            y1: centre.y + s * (inner.y1 - centre.y),
        };
        let (mut lo, mut hi) = (0.0, 1.0);
        for _ in 0..SHRINK_STEPS {
            let mid = 0.5 * (lo + hi);
            if rect_is_valid(camera, &scaled(mid), width, height) {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        if lo <= 0.0 {
            return Err(Error::Invalid(
                "the undistorted image has no valid rectangle around its centre".into(),
            ));
        }
        inner = scaled(lo);
    }
    Ok((inner, outer))
}

/// The new camera of a `width × height` source image: with `alpha = Some(a)`, OpenCV's
/// optimal camera for an output of `new_size` (default: the source size); with `None`, the
/// source camera's own pinhole part ([`pinhole_part`]) at the source size (OpenCV's
/// `undistort(…, newCameraMatrix = K)`).
pub fn optimal_new_camera(
    camera: &Camera,
    width: u32,
    height: u32,
    alpha: Option<f64>,
    new_size: Option<(u32, u32)>,
) -> Result<NewCamera> {
    if matches!(camera, Camera::Bal(_)) {
        return Err(Error::Invalid(
            "the `bal` model (looking down −z) cannot be undistorted".into(),
        ));
    }
    let (new_w, new_h) = new_size.unwrap_or((width, height));
    if new_w < 2 || new_h < 2 {
        return Err(Error::Invalid(format!(
            "the undistorted image of {new_w}×{new_h} pixels is too small (at least 2×2)"
        )));
    }
    // With alpha the rectangles are needed (an undefined field of view is an error); without
    // it, only for the valid region, which is then unknown.
    let rectangles = undistorted_rectangles(camera, width, height);
    let (params, inner) = match alpha {
        Some(a) => {
            if !(a.is_finite() && (0.0..=1.0).contains(&a)) {
                return Err(Error::Invalid(format!("alpha = {a} must lie in [0, 1]")));
            }
            let (inner, outer) = rectangles?;
            let k0 = inner.camera_onto(new_w, new_h);
            let k1 = outer.camera_onto(new_w, new_h);
            (
                [0, 1, 2, 3].map(|i| (1.0 - a) * k0[i] + a * k1[i]),
                Some(inner),
            )
        }
        None => {
            let k = pinhole_part(camera).ok_or_else(|| {
                Error::Invalid("this camera model has no pinhole part to undistort into".into())
            })?;
            let p = k.params();
            ([p[0], p[1], p[2], p[3]], rectangles.ok().map(|r| r.0))
        }
    };
    let pinhole = Pinhole::from_params(&params)?;
    let valid_roi = inner.and_then(|inner| valid_roi_of(&params, &inner, new_w, new_h));
    Ok(NewCamera {
        camera: pinhole,
        width: new_w,
        height: new_h,
        alpha,
        valid_roi,
        projection: OutputProjection::Pinhole,
        balance: None,
    })
}

/// The inner rectangle `inner` (normalised) in the pixels of the pinhole `params`
/// (`[fx, fy, cx, cy]`) of a `new_w × new_h` image, rounded inwards (up to rounding error) and
/// clipped to the image; `None` when empty.
pub(crate) fn valid_roi_of(
    params: &[f64; 4],
    inner: &PixelRect,
    new_w: u32,
    new_h: u32,
) -> Option<PixelRect> {
    // `+ 0.0` turns a `-0.0` into `0.0`.
    let up = |x: f64| (x - ROUNDING_PX).ceil() + 0.0;
    let down = |x: f64| (x + ROUNDING_PX).floor() + 0.0;
    let (x0, x1) = (
        up(params[0] * inner.x0 + params[2]).max(0.0),
        down(params[0] * inner.x1 + params[2]).min(f64::from(new_w) - 1.0),
    );
    let (y0, y1) = (
        up(params[1] * inner.y0 + params[3]).max(0.0),
        down(params[1] * inner.y1 + params[3]).min(f64::from(new_h) - 1.0),
    );
    (x0 <= x1 && y0 <= y1).then_some(PixelRect { x0, y0, x1, y1 })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn brown(k1: f64, k2: f64) -> Camera {
        Camera::from_name_and_params(
            "brown",
            &[500.0, 505.0, 322.0, 236.0, k1, k2, 0.0, 1e-3, -8e-4],
            640,
            480,
            None,
        )
        .unwrap()
    }

    /// Every pixel centre of the new image, mapped back, lies in the source image (alpha = 0),
    /// and every source border pixel lands inside the new image (alpha = 1).
    #[test]
    fn alpha_zero_keeps_only_valid_pixels_and_alpha_one_keeps_everything() {
        for cam in [brown(-0.35, 0.12), brown(0.25, 0.05)] {
            let zero = optimal_new_camera(&cam, 640, 480, Some(0.0), None).unwrap();
            let k = zero.camera.params();
            for v in (0..480).step_by(7).chain([479]) {
                for u in (0..640).step_by(7).chain([639]) {
                    let xn =
                        Vector2::new((f64::from(u) - k[2]) / k[0], (f64::from(v) - k[3]) / k[1]);
                    assert!(
                        projects_inside(&cam, &xn, 640, 480),
                        "alpha 0: new pixel ({u}, {v}) has no source pixel"
                    );
                }
            }
            assert_eq!(
                zero.valid_roi,
                Some(PixelRect {
                    x0: 0.0,
                    y0: 0.0,
                    x1: 639.0,
                    y1: 479.0
                })
            );
            let one = optimal_new_camera(&cam, 640, 480, Some(1.0), None).unwrap();
            let k = one.camera.params();
            for edge in border_samples(640, 480) {
                for uv in edge {
                    let xn = normalized(&cam, &uv).unwrap();
                    let (u, v) = (k[0] * xn.x + k[2], k[1] * xn.y + k[3]);
                    assert!(
                        (-1e-6..=639.0 + 1e-6).contains(&u) && (-1e-6..=479.0 + 1e-6).contains(&v),
                        "alpha 1: source pixel {uv:?} lands at ({u}, {v})"
                    );
                }
            }
            let roi = one.valid_roi.unwrap();
            assert!(roi.x0 > 0.0 && roi.x1 < 639.0, "{roi:?}");
            // Halfway interpolates every parameter.
            let half = optimal_new_camera(&cam, 640, 480, Some(0.5), None).unwrap();
            let (a, b, c) = (
                zero.camera.params(),
                one.camera.params(),
                half.camera.params(),
            );
            for i in 0..4 {
                assert!((c[i] - 0.5 * (a[i] + b[i])).abs() < 1e-9 * a[i].abs().max(1.0));
            }
        }
    }

    #[test]
    fn no_distortion_gives_back_the_pinhole() {
        let cam =
            Camera::from_name_and_params("pinhole", &[500.0, 500.0, 319.5, 239.5], 640, 480, None)
                .unwrap();
        for alpha in [0.0, 1.0] {
            let new = optimal_new_camera(&cam, 640, 480, Some(alpha), None).unwrap();
            let k = new.camera.params();
            for (got, want) in k.iter().zip([500.0, 500.0, 319.5, 239.5]) {
                assert!((got - want).abs() < 1e-9, "{k:?}");
            }
        }
        let own = optimal_new_camera(&cam, 640, 480, None, Some((320, 240))).unwrap();
        assert_eq!(
            own.camera.params().as_slice(),
            &[500.0, 500.0, 319.5, 239.5]
        );
        assert_eq!((own.width, own.height), (320, 240));
    }

    #[test]
    fn photogrammetric_pinhole_part_matches_the_conversion() {
        let cam = Camera::from_name_and_params(
            "photogrammetric",
            &[0.5, -0.25, 4.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            640,
            480,
            Some(0.01),
        )
        .unwrap();
        let k = pinhole_part(&cam).unwrap().params();
        assert_eq!(k.as_slice(), &[400.0, 400.0, 319.5 + 50.0, 239.5 + 25.0]);
        // With no correction terms the camera is that pinhole.
        let p = Vector3::new(0.1, -0.2, 1.0);
        let uv = cam.project(&p).unwrap();
        assert!((uv - Vector2::new(400.0 * 0.1 + 369.5, -400.0 * 0.2 + 264.5)).norm() < 1e-9);
    }

    #[test]
    fn a_fold_inside_the_image_and_bad_alpha_are_errors() {
        let folded = brown(-0.9, 0.0);
        let err = optimal_new_camera(&folded, 640, 480, Some(1.0), None).unwrap_err();
        assert!(err.to_string().contains("cannot be undistorted"), "{err}");
        let cam = brown(-0.2, 0.0);
        assert!(optimal_new_camera(&cam, 640, 480, Some(1.5), None).is_err());
        assert!(optimal_new_camera(&cam, 640, 480, Some(f64::NAN), None).is_err());
        assert!(optimal_new_camera(&cam, 640, 480, Some(0.5), Some((1, 10))).is_err());
    }
}
