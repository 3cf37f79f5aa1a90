//! The new camera of a wide-angle undistortion: OpenCV's
//! `fisheye::estimateNewCameraMatrixForUndistortRectify` (balance, field-of-view scale), for
//! every model of the registry and every [`OutputProjection`].
//!
//! ```text
//! the edge midpoints of the W × H source image   m = (W/2, 0), (W, H/2), (W/2, H), (0, H/2)
//!   ──ray (the model's inverse)──▶ coordinates (a_k, b_k) of the output projection
//! r = fx/fy of the source's pinhole part;   b_k ← r b_k;   c = mean of (a_k, b_k)  (then c_b ← r c_b)
//! f1 = (W/2)/(c_a − min a),  f2 = (W/2)/(max a − c_a),  f3 = (H/2) r/(c_b − min b),  f4 = (H/2) r/(max b − c_b)
//! f  = (balance · min f_i + (1 − balance) · max f_i) / fov_scale
//! fx' = f,  fy' = f/r,  cx' = W/2 − c_a f,  cy' = (H r/2 − c_b f)/r
//! new size W' × H' (default W × H):  fx', cx' scaled by W'/W,  fy', cy' by H'/H
//! ```
//! With the pinhole projection and a `kb4` camera this is OpenCV 5's function to rounding
//! (the midpoints are OpenCV's, `W/2` rather than the pixel centre `(W − 1)/2`; OpenCV 4
//! scaled `c_a` instead of `c_b` by `r`, which differs when `fx ≠ fy`). `balance = 0` makes the
//! midpoint nearest the centre touch its edge (every output pixel along the axes is valid),
//! `balance = 1` keeps all four midpoints in view (the whole field of view along the axes);
//! `fov_scale > 1` zooms out. A midpoint without a ray, or whose ray the projection does not
//! hold (a pinhole and a ray 90° or more off the axis, where OpenCV returns a point on the
//! wrong side), is an error naming it: such a lens needs the cylindrical or equirectangular
//! output. A top or bottom midpoint beyond the pole (more than 90° up or down) counts as the
//! pole, latitude ±π/2, of the equirectangular image and is an error for the cylinder.

use nalgebra::Vector2;

use super::new_camera::{NewCamera, pinhole_part, undistorted_rectangles, valid_roi_of};
use super::projection::{OutputProjection, direction, output_coordinates};
use crate::camera::{Camera, CameraModel, Pinhole};
use crate::{Error, Result};

/// How the new camera of [`balanced_new_camera`] is chosen.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Balance {
    /// 0: the valid pixels along the axes only, 1: the whole field of view along the axes.
    pub balance: f64,
    /// Divides the focal length (`> 1`: a wider view), OpenCV's `fov_scale`.
    pub fov_scale: f64,
}

impl Default for Balance {
    fn default() -> Self {
        Balance {
            balance: 0.0,
            fov_scale: 1.0,
        }
    }
}

/// The new camera of a `width × height` image of `camera` in `projection`, chosen as the
/// [module documentation](self) says, for an output of `new_size` pixels (default: the source
/// size). The valid region of interest is computed for the pinhole (when the source border
/// can be undistorted), else `None`.
pub fn balanced_new_camera(
    camera: &Camera,
    width: u32,
    height: u32,
    projection: OutputProjection,
    balance: Balance,
    new_size: Option<(u32, u32)>,
) -> Result<NewCamera> {
    let Balance { balance, fov_scale } = balance;
    if !(balance.is_finite() && (0.0..=1.0).contains(&balance)) {
        return Err(Error::invalid_argument(
            "--balance",
            format!("{balance} must lie in [0, 1]"),
        ));
    }
    if !(fov_scale.is_finite() && fov_scale > 0.0) {
        return Err(Error::invalid_argument(
            "--fov-scale",
            format!("{fov_scale} must be a positive number"),
        ));
    }
    let (new_w, new_h) = new_size.unwrap_or((width, height));
    if width < 2 || height < 2 || new_w < 2 || new_h < 2 {
        return Err(Error::Invalid(format!(
            "cannot undistort a {width}×{height} image into {new_w}×{new_h} (at least 2×2)"
        )));
    }
    let k = pinhole_part(camera).ok_or_else(|| {
        Error::Invalid(format!(
            "the `{}` model has no pinhole part to undistort",
            camera.model_name()
        ))
    })?;
    let kp = k.params();
    let ratio = kp[0] / kp[1];
    let (w, h) = (f64::from(width), f64::from(height));
    let mut mids = Vec::with_capacity(4);
    for (i, m) in [
        Vector2::new(w / 2.0, 0.0),
        Vector2::new(w, h / 2.0),
        Vector2::new(w / 2.0, h),
        Vector2::new(0.0, h / 2.0),
    ]
    .into_iter()
    .enumerate()
    {
        mids.push(
            midpoint_coordinates(camera, projection, &m, i % 2 == 0).map_err(|e| {
                Error::Invalid(format!(
                    "the edge midpoint ({}, {}) of the {width}×{height} image {e}",
                    m.x, m.y
                ))
            })?,
        );
    }
    let mut centre = mids.iter().sum::<Vector2<f64>>() / 4.0;
    centre.y *= ratio;
    for m in &mut mids {
        m.y *= ratio;
    }
    let fold =
        |f: fn(f64, f64) -> f64, i: usize, start: f64| mids.iter().map(|m| m[i]).fold(start, f);
    let (min_a, max_a) = (
        fold(f64::min, 0, f64::INFINITY),
        fold(f64::max, 0, f64::NEG_INFINITY),
    );
    let (min_b, max_b) = (
        fold(f64::min, 1, f64::INFINITY),
        fold(f64::max, 1, f64::NEG_INFINITY),
    );
    let fs = [
        w * 0.5 / (centre.x - min_a),
        w * 0.5 / (max_a - centre.x),
        h * 0.5 * ratio / (centre.y - min_b),
        h * 0.5 * ratio / (max_b - centre.y),
    ];
    let f_min = fs.iter().copied().fold(f64::INFINITY, f64::min);
    let f_max = fs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let f = (balance * f_min + (1.0 - balance) * f_max) / fov_scale;
    if !(f.is_finite() && f > 0.0) {
        return Err(Error::Invalid(format!(
            "the edge midpoints of the {width}×{height} image give no focal length (f = {f}): \
             the image does not surround the optical axis"
        )));
    }
    let (rx, ry) = (f64::from(new_w) / w, f64::from(new_h) / h);
    let params = [
        f * rx,
        f / ratio * ry,
        (w * 0.5 - centre.x * f) * rx,
        (h * ratio * 0.5 - centre.y * f) / ratio * ry,
    ];
    let pinhole = Pinhole::from_params(&params)?;
    let valid_roi = match projection {
        OutputProjection::Pinhole => undistorted_rectangles(camera, width, height)
            .ok()
            .and_then(|(inner, _)| valid_roi_of(&params, &inner, new_w, new_h)),
        _ => None,
    };
    Ok(NewCamera {
        camera: pinhole,
        width: new_w,
        height: new_h,
        alpha: None,
        valid_roi,
        projection,
        balance: Some(Balance { balance, fov_scale }),
    })
}

/// The coordinates of `projection` of the edge midpoint `m` (`vertical`: the top or bottom
/// one), or why it has none. A vertical midpoint beyond the pole (a lens that sees more than
/// 90° up or down, so that the ray passes over the pole and `Z ≤ 0`) counts as the pole
/// `(0, ±π/2)` of the equirectangular image; a cylindrical image cannot hold it.
fn midpoint_coordinates(
    camera: &Camera,
    projection: OutputProjection,
    m: &Vector2<f64>,
    vertical: bool,
) -> std::result::Result<Vector2<f64>, String> {
    if projection == OutputProjection::Pinhole {
        return output_coordinates(camera, projection, m).map_err(|e| {
            format!(
                "has no pinhole direction ({e}): a lens that sees 90° or more off the axis there \
                 needs --projection equirectangular or cylindrical"
            )
        });
    }
    let d = direction(camera, m).map_err(|e| format!("has no ray ({e})"))?;
    if vertical && d.z <= 0.0 {
        let angle = d.x.hypot(d.y).atan2(d.z).to_degrees();
        return match projection {
            OutputProjection::Equirectangular => {
                Ok(Vector2::new(0.0, std::f64::consts::FRAC_PI_2.copysign(d.y)))
            }
            _ => Err(format!(
                "looks {angle:.1}° off the axis, over the pole: a cylindrical image cannot hold \
                 it (use --projection equirectangular)"
            )),
        };
    }
    projection
        .coordinates(&d)
        .ok_or_else(|| format!("has no {} coordinates", projection.name()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn kb4(f: [f64; 2], k: [f64; 4], w: u32, h: u32) -> Camera {
        let p = [
            f[0],
            f[1],
            0.5 * f64::from(w) - 1.7,
            0.5 * f64::from(h) + 2.3,
            k[0],
            k[1],
            k[2],
            k[3],
        ];
        Camera::from_name_and_params("kb4", &p, w, h, None).unwrap()
    }

    /// Balance 0 puts the nearest edge midpoint on its edge, balance 1 keeps every midpoint in
    /// (square pixels: with `fx ≠ fy` OpenCV's scaling by `r` moves the vertical midpoints by
    /// about `1 − r` of their distance from the centre, which this module keeps).
    #[test]
    fn balance_zero_and_one_bound_the_edge_midpoints() {
        let cam = kb4([300.0, 300.0], [-0.02, 0.01, -0.003, 0.0005], 640, 480);
        for projection in OutputProjection::ALL {
            for (b, inside) in [(0.0, false), (1.0, true)] {
                let new = balanced_new_camera(
                    &cam,
                    640,
                    480,
                    projection,
                    Balance {
                        balance: b,
                        fov_scale: 1.0,
                    },
                    None,
                )
                .unwrap();
                let k = new.camera.params();
                let pixels: Vec<Vector2<f64>> =
                    [(320.0, 0.0), (640.0, 240.0), (320.0, 480.0), (0.0, 240.0)]
                        .iter()
                        .map(|&(u, v)| {
                            let ab =
                                output_coordinates(&cam, projection, &Vector2::new(u, v)).unwrap();
                            Vector2::new(k[0] * ab.x + k[2], k[1] * ab.y + k[3])
                        })
                        .collect();
                // The distance of each mapped midpoint outside (> 0) or inside its edge.
                let beyond = [
                    -pixels[0].y,
                    pixels[1].x - 640.0,
                    pixels[2].y - 480.0,
                    -pixels[3].x,
                ];
                let worst = beyond.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                let least = beyond.iter().copied().fold(f64::INFINITY, f64::min);
                if inside {
                    assert!(worst.abs() < 1e-9, "{projection:?} balance 1: {beyond:?}");
                } else {
                    assert!(least.abs() < 1e-9, "{projection:?} balance 0: {beyond:?}");
                }
            }
        }
    }

    #[test]
    fn a_pinhole_of_a_lens_beyond_90_degrees_is_an_error_naming_the_midpoint() {
        let cam = kb4([190.0, 190.0], [0.0; 4], 640, 640);
        let err = balanced_new_camera(
            &cam,
            640,
            640,
            OutputProjection::Pinhole,
            Balance::default(),
            None,
        )
        .unwrap_err()
        .to_string();
        assert!(
            err.contains("edge midpoint (320, 0)") && err.contains("equirectangular"),
            "{err}"
        );
        let whole = Balance {
            balance: 1.0,
            fov_scale: 1.0,
        };
        let sphere = balanced_new_camera(
            &cam,
            640,
            640,
            OutputProjection::Equirectangular,
            whole,
            None,
        )
        .unwrap();
        // An equidistant lens: along the horizontal axis the sphere's angles are the lens's,
        // so with the whole view its focal length is about the lens's (the principal point is
        // 1.7 px off centre; the top and bottom midpoints lie beyond the poles, which count).
        let k = sphere.camera.params();
        assert!((k[0] - 190.0).abs() < 0.02 * 190.0, "{k:?}");
        assert!(
            balanced_new_camera(&cam, 640, 640, OutputProjection::Cylindrical, whole, None)
                .unwrap_err()
                .to_string()
                .contains("over the pole")
        );
        let bad = Balance {
            balance: 1.5,
            fov_scale: 1.0,
        };
        assert!(
            balanced_new_camera(&cam, 640, 640, OutputProjection::Equirectangular, bad, None)
                .is_err()
        );
        let bad = Balance {
            balance: 0.5,
            fov_scale: 0.0,
        };
        assert!(
            balanced_new_camera(&cam, 640, 640, OutputProjection::Equirectangular, bad, None)
                .is_err()
        );
    }
}
