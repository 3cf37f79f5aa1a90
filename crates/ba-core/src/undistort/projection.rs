//! Output projections of an undistortion: the ideal camera the undistorted image is drawn in.
//!
//! ```text
//! a ray d = (X, Y, Z) (camera frame, any length)  ──coordinates──▶  (a, b)  ──K'──▶  (fx' a + cx', fy' b + cy')
//! pinhole:          a = X/Z,              b = Y/Z                  Z > 0 (within 90° of the axis)
//! cylindrical:      a = atan2(X, Z),      b = Y/√(X² + Z²)         azimuth about the y axis, |a| ≤ π
//! equirectangular:  a = atan2(X, Z),      b = atan2(Y, √(X² + Z²)) longitude, latitude |b| ≤ π/2
//! inverse (ray of (a, b)):  pinhole (a, b, 1),  cylindrical (sin a, b, cos a),
//!                           equirectangular (cos b sin a, sin b, cos b cos a)
//! ```
//! A pinhole image holds only directions less than 90° off the axis (and needs an unbounded
//! image to approach 90°); the cylindrical image holds every azimuth (a full turn about the
//! camera's y axis, which points down the image) with a pinhole's straight verticals, the
//! equirectangular image every direction (longitude and latitude, in radians times `fx'`,
//! `fy'`). Both are the outputs for lenses that see 180° and more. The new camera keeps the
//! source camera's frame (no rotation).

use nalgebra::{Vector2, Vector3};

use super::points::{MAX_ROUND_TRIP_PX, PointFailure, normalized};
use crate::camera::{Camera, CameraModel, Pinhole};
use crate::{Error, Result};

/// The projection of an undistorted image; see the [module documentation](self).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum OutputProjection {
    /// The ideal pinhole camera (OpenCV's undistortion).
    #[default]
    Pinhole,
    /// Azimuth and height on the unit cylinder about the camera's y axis.
    Cylindrical,
    /// Longitude and latitude (the equidistant cylindrical projection).
    Equirectangular,
}

impl OutputProjection {
    /// Every projection, in the order of [`OutputProjection::name`]'s list.
    pub const ALL: [OutputProjection; 3] = [
        OutputProjection::Pinhole,
        OutputProjection::Cylindrical,
        OutputProjection::Equirectangular,
    ];

    /// The name as the CLI and the reports write it.
    pub fn name(self) -> &'static str {
        match self {
            OutputProjection::Pinhole => "pinhole",
            OutputProjection::Cylindrical => "cylindrical",
            OutputProjection::Equirectangular => "equirectangular",
        }
    }

    /// The projection called `name` (case-insensitive).
    pub fn from_name(name: &str) -> Result<Self> {
        Self::ALL
            .into_iter()
            .find(|p| p.name().eq_ignore_ascii_case(name.trim()))
            .ok_or_else(|| {
                Error::Invalid(format!(
                    "`{name}` is not an output projection (pinhole, cylindrical or equirectangular)"
                ))
            })
    }

    /// The coordinates `(a, b)` of the direction `d`, `None` when this projection does not
    /// hold it (pinhole: `Z ≤ 0`; the others: `d` on the y axis).
    pub fn coordinates(self, d: &Vector3<f64>) -> Option<Vector2<f64>> {
        let out = match self {
            OutputProjection::Pinhole => {
                if d.z.is_nan() || d.z <= 0.0 {
                    return None;
                }
                Vector2::new(d.x / d.z, d.y / d.z)
            }
            OutputProjection::Cylindrical | OutputProjection::Equirectangular => {
                let rho = d.x.hypot(d.z);
                if rho.is_nan() || rho <= 0.0 {
                    return None;
                }
                let b = if self == OutputProjection::Cylindrical {
                    d.y / rho
                } else {
                    d.y.atan2(rho)
                };
                Vector2::new(d.x.atan2(d.z), b)
            }
        };
        (out.x.is_finite() && out.y.is_finite()).then_some(out)
    }

    /// The direction of the coordinates `(a, b)`, `None` outside the projection's domain
    /// (`|a| > π` for the cylinder and the sphere, `|b| > π/2` for the sphere).
    pub fn ray(self, ab: &Vector2<f64>) -> Option<Vector3<f64>> {
        use std::f64::consts::{FRAC_PI_2, PI};
        let (a, b) = (ab.x, ab.y);
        if !(a.is_finite() && b.is_finite()) {
            return None;
        }
        match self {
            OutputProjection::Pinhole => Some(Vector3::new(a, b, 1.0)),
            OutputProjection::Cylindrical => {
                (a.abs() <= PI).then(|| Vector3::new(a.sin(), b, a.cos()))
            }
            OutputProjection::Equirectangular => (a.abs() <= PI && b.abs() <= FRAC_PI_2)
                .then(|| Vector3::new(b.cos() * a.sin(), b.sin(), b.cos() * a.cos())),
        }
    }
}

/// The direction (unit vector) of the ray through pixel `uv` of `camera`, checked by
/// projecting it back (within [`MAX_ROUND_TRIP_PX`]); any direction, also beyond 90°.
pub fn direction(
    camera: &Camera,
    uv: &Vector2<f64>,
) -> std::result::Result<Vector3<f64>, PointFailure> {
    if !(uv.x.is_finite() && uv.y.is_finite()) {
        return Err(PointFailure::NotFinite);
    }
    if matches!(camera, Camera::Bal(_)) {
        return Err(PointFailure::UnsupportedModel);
    }
    let p = camera.unproject(uv).ok_or(PointFailure::NotInvertible)?;
    let n = p.norm();
    if !(n > 0.0 && p.iter().all(|v| v.is_finite())) {
        return Err(PointFailure::NotInvertible);
    }
    let d = p / n;
    let back = camera.project(&d).ok_or(PointFailure::NotInvertible)?;
    let error_px = (back - uv).norm();
    if error_px.is_nan() || error_px > MAX_ROUND_TRIP_PX {
        return Err(PointFailure::Inaccurate { error_px });
    }
    Ok(d)
}

/// The coordinates `(a, b)` of `projection` of the ray through pixel `uv` of `camera`: the
/// checked inverse of [`normalized`] for the pinhole (unchanged), [`direction`] then
/// [`OutputProjection::coordinates`] for the others. A direction the projection does not hold
/// (a pinhole and a ray beyond 90°) is [`PointFailure::NotInvertible`].
pub fn output_coordinates(
    camera: &Camera,
    projection: OutputProjection,
    uv: &Vector2<f64>,
) -> std::result::Result<Vector2<f64>, PointFailure> {
    match projection {
        OutputProjection::Pinhole => normalized(camera, uv),
        _ => projection
            .coordinates(&direction(camera, uv)?)
            .ok_or(PointFailure::NotInvertible),
    }
}

/// The pixel of the new camera `k` in `projection` that sees the ray through `uv` of
/// `camera` (for the pinhole, [`super::to_pinhole`]).
pub fn to_output(
    camera: &Camera,
    projection: OutputProjection,
    k: &Pinhole,
    uv: &Vector2<f64>,
) -> std::result::Result<Vector2<f64>, PointFailure> {
    let ab = output_coordinates(camera, projection, uv)?;
    let k = k.params();
    Ok(Vector2::new(k[0] * ab.x + k[2], k[1] * ab.y + k[3]))
}

/// Tolerance (radians) of the inner-branch check of a map entry.
const BRANCH_TOLERANCE: f64 = 1e-8;

/// The map from the new camera `new` (its projection, `fx fy cx cy` and size) into the
/// `source_width × source_height` image of `camera`: for the pinhole
/// [`super::undistortion_map`]; otherwise output pixel `(u', v')` samples
/// `uv = project(ray((u' − cx')/fx', (v' − cy')/fy'))`, valid when `uv` lies in the image and
/// the model's inverse at `uv` returns that ray (its inner branch).
pub fn output_map(
    camera: &Camera,
    source_width: u32,
    source_height: u32,
    new: &super::NewCamera,
) -> Result<super::PixelMap> {
    use rayon::prelude::*;
    let (width, height) = (new.width, new.height);
    if new.projection == OutputProjection::Pinhole {
        return super::undistortion_map(
            camera,
            source_width,
            source_height,
            &new.camera,
            width,
            height,
        );
    }
    super::remap::check_map_request(camera, source_width, source_height, width, height)?;
    let k = new.camera.params();
    let (w_max, h_max) = (
        f64::from(source_width) - 1.0,
        f64::from(source_height) - 1.0,
    );
    let projection = new.projection;
    let entry = |u: u32, v: u32| -> Option<Vector2<f64>> {
        let ab = Vector2::new((f64::from(u) - k[2]) / k[0], (f64::from(v) - k[3]) / k[1]);
        let d = projection.ray(&ab)?.normalize();
        let uv = camera.project(&d)?;
        let inside = uv.x >= 0.0 && uv.y >= 0.0 && uv.x <= w_max && uv.y <= h_max;
        if !inside {
            return None;
        }
        let back = camera.unproject(&uv)?.try_normalize(0.0)?;
        ((back - d).norm() <= BRANCH_TOLERANCE).then_some(uv)
    };
    let mut source = vec![None; width as usize * height as usize];
    source
        .par_chunks_mut(width as usize)
        .enumerate()
        .for_each(|(v, row)| {
            for (u, dst) in row.iter_mut().enumerate() {
                *dst = entry(u as u32, v as u32);
            }
        });
    Ok(super::PixelMap {
        width,
        height,
        source_width,
        source_height,
        source,
    })
}

/// The largest angle off the optical axis (degrees) that `camera` sees on the border of its
/// `width × height` image, and the border pixel where it does (pixels whose ray cannot be
/// found are skipped); `None` when no border pixel has a ray.
pub fn border_field_angle(camera: &Camera, width: u32, height: u32) -> Option<(f64, Vector2<f64>)> {
    let (w, h) = (f64::from(width) - 1.0, f64::from(height) - 1.0);
    let n = 4 * (width.max(height) / 8).max(16);
    let mut best: Option<(f64, Vector2<f64>)> = None;
    for i in 0..=n {
        let t = f64::from(i) / f64::from(n);
        for uv in [
            Vector2::new(t * w, 0.0),
            Vector2::new(t * w, h),
            Vector2::new(0.0, t * h),
            Vector2::new(w, t * h),
        ] {
            let Ok(d) = direction(camera, &uv) else {
                continue;
            };
            let angle = d.x.hypot(d.y).atan2(d.z).to_degrees();
            if best.is_none_or(|(a, _)| angle > a) {
                best = Some((angle, uv));
            }
        }
    }
    best
}

/// The warning that the output `projection` cannot hold what `camera` sees, `None` when it
/// can: a pinhole whose source image border reaches 90° or more off the axis, a cylinder
/// whose source image sees straight up or down (the poles of the cylinder's axis). The
/// equirectangular image holds every direction.
pub fn crop_warning(
    camera: &Camera,
    width: u32,
    height: u32,
    projection: OutputProjection,
) -> Option<String> {
    match projection {
        OutputProjection::Pinhole => {
            let (angle, uv) = border_field_angle(camera, width, height)?;
            (angle >= 90.0).then(|| {
                format!(
                    "the lens sees {angle:.1}° off the axis (at the border pixel ({}, {})); a \
                     pinhole image cannot hold directions 90° or more off the axis, so they are \
                     left out: use --projection equirectangular or cylindrical to keep the whole \
                     field of view",
                    uv.x, uv.y
                )
            })
        }
        OutputProjection::Cylindrical => {
            let (w, h) = (f64::from(width) - 1.0, f64::from(height) - 1.0);
            [-1.0, 1.0].into_iter().find_map(|y| {
                let uv = camera.project(&Vector3::new(0.0, y, 0.0))?;
                (uv.x >= 0.0 && uv.y >= 0.0 && uv.x <= w && uv.y <= h).then(|| {
                    format!(
                        "the lens sees straight {} (at pixel ({:.1}, {:.1})); a cylindrical image \
                         cannot hold the directions near its axis, so they are left out: use \
                         --projection equirectangular to keep the whole field of view",
                        if y < 0.0 { "up" } else { "down" },
                        uv.x,
                        uv.y
                    )
                })
            })
        }
        OutputProjection::Equirectangular => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::rng;
    use rand::Rng;

    #[test]
    fn coordinates_and_rays_are_inverse() {
        let mut rng = rng(7);
        for projection in OutputProjection::ALL {
            assert_eq!(
                OutputProjection::from_name(projection.name()).unwrap(),
                projection
            );
            for _ in 0..500 {
                let d = Vector3::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                );
                let Some(ab) = projection.coordinates(&d) else {
                    assert!(projection == OutputProjection::Pinhole && d.z <= 0.0);
                    continue;
                };
                let r = projection.ray(&ab).unwrap();
                assert!(
                    (r.normalize() - d.normalize()).norm() < 1e-12,
                    "{projection:?} {d:?}"
                );
            }
        }
        assert!(OutputProjection::from_name("fisheye").is_err());
        // Behind the camera only the cylinder and the sphere hold a ray.
        let back = Vector3::new(0.1, 0.2, -1.0);
        assert!(OutputProjection::Pinhole.coordinates(&back).is_none());
        let ab = OutputProjection::Equirectangular
            .coordinates(&back)
            .unwrap();
        assert!(ab.x.abs() > std::f64::consts::FRAC_PI_2);
    }

    /// A 190° kb4 lens: the pinhole output warns, the sphere holds the rays beyond 90°.
    #[test]
    fn a_lens_beyond_180_degrees_needs_a_sphere_or_a_cylinder() {
        let cam = Camera::from_name_and_params(
            "kb4",
            &[190.0, 190.0, 319.5, 319.5, 0.0, 0.0, 0.0, 0.0],
            640,
            640,
            None,
        )
        .unwrap();
        let warning = crop_warning(&cam, 640, 640, OutputProjection::Pinhole).unwrap();
        assert!(warning.contains("equirectangular"), "{warning}");
        assert!(crop_warning(&cam, 640, 640, OutputProjection::Equirectangular).is_none());
        let up = crop_warning(&cam, 640, 640, OutputProjection::Cylindrical).unwrap();
        assert!(up.contains("straight up"), "{up}");
        // 0.5 px left of the image's right edge: θ = 319 / 190 rad ≈ 96°.
        let uv = Vector2::new(638.5, 319.5);
        assert_eq!(
            output_coordinates(&cam, OutputProjection::Pinhole, &uv),
            Err(PointFailure::NotInvertible)
        );
        let ab = output_coordinates(&cam, OutputProjection::Equirectangular, &uv).unwrap();
        assert!(
            (ab.x - 319.0 / 190.0).abs() < 1e-9 && ab.y.abs() < 1e-12,
            "{ab:?}"
        );
        let narrow = Camera::from_name_and_params(
            "kb4",
            &[400.0, 400.0, 319.5, 319.5, 0.0, 0.0, 0.0, 0.0],
            640,
            640,
            None,
        )
        .unwrap();
        assert!(crop_warning(&narrow, 640, 640, OutputProjection::Pinhole).is_none());
        assert!(crop_warning(&narrow, 640, 640, OutputProjection::Cylindrical).is_none());
    }
}
