//! The checks of the wide-angle models beyond the shared driver [`super::check`] (tests only).
//!
//! The shared driver asserts that the mirror point `−p` of every checked point does not
//! project, which holds for a lens of less than 180°-minus-the-image; a double sphere or EUCM
//! lens images the mirror of most of its own field. So:
//! - [`mirror_safe`] draws cameras whose whole image the shared driver can check (the mirror of
//!   every pixel's ray lies beyond the lens's limit): the random-input and edge checks of
//!   [`super::check::model`] then run unchanged on them;
//! - [`jacobians_over_the_field`] checks the Jacobians over the *whole* field, `θ` from 0
//!   (exactly, 1e-9, 1e-6, 1e-3 rad) to just inside the validity limit `θ_max` (0.01 and
//!   0.001 rad before it, or where the image radius is 50 focal lengths when the limit is a
//!   pole), with the driver's tolerances and output scaling;
//! - [`round_trip_over_the_field`] inverts projection to [`ROUND_TRIP_PX`] up to the limit.

use nalgebra::{SMatrix, Vector2, Vector3};
use rand::Rng;

use super::CameraModel;
use super::check::{ROUND_TRIP_PX, Region, TestRng};
use crate::testing::{assert_jacobian_close, numeric_jacobian, rng};

/// Draws cameras until every point of a 17 × 17 grid of `region` unprojects and the mirror of
/// its ray does not project.
pub(crate) fn mirror_safe<const N: usize, C: CameraModel<N>>(
    rng: &mut TestRng,
    draw: impl Fn(&mut TestRng) -> C,
    region: Region,
) -> C {
    loop {
        let camera = draw(rng);
        let safe = (0..=16).all(|i| {
            (0..=16).all(|j| {
                let uv = Vector2::new(
                    region.u.0 + f64::from(i) / 16.0 * (region.u.1 - region.u.0),
                    region.v.0 + f64::from(j) / 16.0 * (region.v.1 - region.v.0),
                );
                camera
                    .unproject(&uv)
                    .is_some_and(|ray| camera.project(&-ray).is_none())
            })
        });
        if safe {
            return camera;
        }
    }
}

/// A point `dist` from the centre, `theta` off the axis at azimuth `phi`.
pub(crate) fn direction(theta: f64, phi: f64, dist: f64) -> Vector3<f64> {
    Vector3::new(
        theta.sin() * phi.cos(),
        theta.sin() * phi.sin(),
        theta.cos(),
    ) * dist
}

/// Central differences extrapolated to step 0 (Richardson: `J_h + (J_h − J_2h)/3`, error
/// O(h⁴)). Near `θ = π` and near a pole the lens's radius bends on a scale of 1e-3 rad, where
/// the plain quotient's O(h²) error reaches the 1e-6 relative tolerance (two such entries,
/// recomputed in 40-digit arithmetic, agreed with the analytic ones to 1e-12 and with the
/// plain quotient only to 3e-6).
fn extrapolated_jacobian<const M: usize, const K: usize>(
    f: impl Fn(&nalgebra::SVector<f64, K>) -> nalgebra::SVector<f64, M>,
    x: &nalgebra::SVector<f64, K>,
) -> SMatrix<f64, M, K> {
    let n1 = numeric_jacobian(&f, x);
    let n2 = numeric_jacobian(|d| f(&(x + (d - x) * 2.0)), x) / 2.0;
    n1 + (n1 - n2) / 3.0
}

/// `duv_dp` and `duv_dparams` of `camera` at `p` against extrapolated central differences
/// (the driver's tolerances, both divided by the output scale as in
/// [`super::check::jacobians_at`]).
pub(crate) fn jacobians_at<const N: usize, C: CameraModel<N>>(
    camera: &C,
    p: &Vector3<f64>,
    context: &str,
) {
    let proj = camera
        .project_with_jacobians(p)
        .unwrap_or_else(|| panic!("{context}: no projection of {p:?}"));
    assert_eq!(Some(proj.uv), camera.project(p), "{context}: value");
    let out = proj.uv.amax().max(proj.duv_dp.amax() * p.amax()).max(1.0);
    let num_dp = extrapolated_jacobian(|q| camera.project(q).unwrap(), p);
    assert_jacobian_close(
        &(proj.duv_dp / out),
        &(num_dp / out),
        1e-6,
        1e-9,
        &format!("{context}: duv_dp / {out}"),
    );
    let num_dparams = extrapolated_jacobian(
        |theta| {
            camera
                .with_params(theta.as_slice())
                .unwrap()
                .project(p)
                .unwrap()
        },
        &camera.params(),
    );
    let analytic: SMatrix<f64, 2, N> = proj.duv_dparams;
    assert_jacobian_close(
        &(analytic / out),
        &(num_dparams / out),
        1e-6,
        1e-9,
        &format!("{context}: duv_dparams / {out}"),
    );
}

/// The largest image radius checked, in focal lengths: where the lens's limit is a pole
/// (`D → 0`, the radius grows without bound) the checks stop where the image is this large.
const MAX_RADIUS_FOCALS: f64 = 50.0;

/// The image radius of the direction `theta`, in focal lengths (`None` if not imaged).
fn radius_in_focals<const N: usize, C: CameraModel<N>>(camera: &C, theta: f64) -> Option<f64> {
    let axis = camera.project_with_jacobians(&Vector3::new(0.0, 0.0, 1.0))?;
    let uv = camera.project(&direction(theta, 0.0, 1.0))?;
    Some((uv - axis.uv).norm() / axis.duv_dp[(0, 0)])
}

/// Angles just inside the limit: 0.01 and 0.001 rad before it, each moved back (doubling the
/// gap) until its image radius is at most [`MAX_RADIUS_FOCALS`].
pub(crate) fn near_limit<const N: usize, C: CameraModel<N>>(camera: &C, limit: f64) -> Vec<f64> {
    [1e-2, 1e-3]
        .into_iter()
        .filter_map(|mut gap| {
            while gap < limit {
                let theta = limit - gap;
                if radius_in_focals(camera, theta).is_some_and(|r| r <= MAX_RADIUS_FOCALS) {
                    return Some(theta);
                }
                gap *= 2.0;
            }
            None
        })
        .collect()
}

/// The Jacobians of 300 random cameras from `draw` on the axis, near it, at random angles and
/// just inside the limit `max_angle(camera)`.
pub(crate) fn jacobians_over_the_field<const N: usize, C: CameraModel<N>>(
    name: &str,
    draw: impl Fn(&mut TestRng) -> C,
    max_angle: impl Fn(&C) -> f64,
) {
    let mut rng = rng(0x0077_1de0);
    for i in 0..300 {
        let camera = draw(&mut rng);
        let limit = max_angle(&camera);
        // Parameters at the edge of their range are stepped out of it by the central
        // differences; such draws are checked by the other cameras.
        if camera
            .with_params(camera.params().add_scalar(1e-5).as_slice())
            .is_err()
            || camera
                .with_params(camera.params().add_scalar(-1e-5).as_slice())
                .is_err()
        {
            continue;
        }
        let random = rng.random_range(0.0..limit);
        let mut thetas = vec![0.0, 1e-9, 1e-6, 1e-3, random];
        thetas.extend(near_limit(&camera, limit));
        for theta in thetas {
            // Where the image is wider than MAX_RADIUS_FOCALS the central differences, not
            // the Jacobians, lose their accuracy (the radius varies on a scale of 1e-4 rad).
            let imaged = radius_in_focals(&camera, theta).is_some_and(|r| r <= MAX_RADIUS_FOCALS);
            if !(0.0..limit).contains(&theta) || !imaged {
                continue;
            }
            let p = direction(
                theta,
                rng.random_range(0.0..std::f64::consts::TAU),
                rng.random_range(0.3..20.0),
            );
            let context = format!("{name} #{i} {camera:?}: θ = {theta} (limit {limit}), p = {p:?}");
            jacobians_at(&camera, &p, &context);
        }
    }
}

/// `unproject(project(p)) ∥ p` and `project(unproject(uv)) = uv` on 50 random cameras from
/// `draw`, on a grid of angles from the axis to 1e-4 rad inside the limit (up to an image
/// radius of [`MAX_RADIUS_FOCALS`]), to [`ROUND_TRIP_PX`] per focal length of radius; and a
/// point past the limit does not project.
pub(crate) fn round_trip_over_the_field<const N: usize, C: CameraModel<N>>(
    name: &str,
    draw: impl Fn(&mut TestRng) -> C,
    max_angle: impl Fn(&C) -> f64,
) {
    let mut rng = rng(0x0000_7a1f);
    for i in 0..50 {
        let camera = draw(&mut rng);
        let limit = max_angle(&camera);
        for k in 0..=200 {
            let theta = (limit - 1e-4).max(0.0) * f64::from(k) / 200.0;
            let Some(radius) = radius_in_focals(&camera, theta) else {
                panic!("{name} #{i}: θ = {theta} does not project");
            };
            if radius > MAX_RADIUS_FOCALS {
                continue;
            }
            // Rounding in the closed forms grows with the radius: 1e-9 px per focal length.
            let tolerance = ROUND_TRIP_PX * radius.max(1.0);
            let p = direction(theta, rng.random_range(0.0..std::f64::consts::TAU), 2.0);
            let proj = camera
                .project_with_jacobians(&p)
                .unwrap_or_else(|| panic!("{name} #{i}: θ = {theta} does not project"));
            let ray = camera.unproject(&proj.uv).unwrap_or_else(|| {
                panic!(
                    "{name} #{i} {camera:?}: θ = {theta} ↦ {} does not unproject",
                    proj.uv
                )
            });
            let back = camera.project(&ray).unwrap();
            // The ray error in pixels, through duv_dp (first order).
            let ray_px = (proj.duv_dp * (ray.normalize() * p.norm() - p)).norm();
            assert!(
                (back - proj.uv).norm() <= tolerance && ray_px <= tolerance,
                "{name} #{i} {camera:?}: θ = {theta}: {} px, ray {ray_px} px",
                (back - proj.uv).norm()
            );
        }
        if limit < std::f64::consts::PI - 1e-3 {
            let past = direction(limit + 1e-6, 0.3, 2.0);
            assert!(
                camera.project(&past).is_none(),
                "{name} #{i}: past the limit"
            );
            assert!(camera.project_with_jacobians(&past).is_none());
        }
    }
}

/// A noise-free `bacal.observations/1` document of one `width × height` camera seeing a 9 × 6
/// chessboard (30 mm) in `views` poses whose centres are spread in solid angle up to
/// `max_angle_deg` off the axis (the first on the axis), at 250–600 mm, facing the camera
/// within about 20°; every corner projects inside the image (2 px margin). Fixed `seed`.
pub(crate) fn chessboard_observations<const N: usize, C: CameraModel<N>>(
    camera: &C,
    (width, height): (u32, u32),
    max_angle_deg: f64,
    views: usize,
    seed: u64,
) -> crate::io::observations::Observations {
    use nalgebra::{Rotation3, Unit};
    let (rows, cols, spacing) = (6_u32, 9_u32, 30.0);
    let board: Vec<Vector3<f64>> = (0..rows * cols)
        .map(|i| {
            Vector3::new(
                f64::from(i % cols) * spacing,
                f64::from(i / cols) * spacing,
                0.0,
            )
        })
        .collect();
    let centre = board.iter().sum::<Vector3<f64>>() / board.len() as f64;
    let mut rng = rng(seed);
    let mut frames = Vec::new();
    let cos_max = max_angle_deg.to_radians().cos();
    while frames.len() < views {
        let cos_t = if frames.is_empty() {
            1.0
        } else {
            rng.random_range(cos_max..1.0)
        };
        let dir = direction(
            cos_t.acos(),
            rng.random_range(0.0..std::f64::consts::TAU),
            1.0,
        );
        let dist = rng.random_range(250.0..600.0);
        // The board faces the camera (its normal along the viewing direction), turned and
        // tilted about it.
        let facing = Rotation3::rotation_between(&Vector3::z(), &dir).unwrap_or_else(|| {
            Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
        });
        let tilt = Vector3::new(
            rng.random_range(-0.35..0.35),
            rng.random_range(-0.35..0.35),
            0.0,
        );
        let turn = Rotation3::from_axis_angle(
            &Unit::new_normalize(Vector3::z()),
            rng.random_range(-3.0..3.0),
        );
        let r = facing * Rotation3::new(tilt) * turn;
        let t = dir * dist - r * centre;
        let points: Option<Vec<String>> = board
            .iter()
            .enumerate()
            .map(|(k, q)| {
                let uv = camera.project(&(r * q + t))?;
                let inside = uv.x > 2.0
                    && uv.y > 2.0
                    && uv.x < f64::from(width) - 3.0
                    && uv.y < f64::from(height) - 3.0;
                inside.then(|| format!("[{k}, {:?}, {:?}]", uv.x, uv.y))
            })
            .collect();
        if let Some(points) = points {
            frames.push(format!(
                r#"{{"id": "{:03}", "views": [{{"camera": "cam", "target": "board", "points": [{}]}}]}}"#,
                frames.len(),
                points.join(", ")
            ));
        }
    }
    let text = format!(
        r#"{{"format": "bacal.observations/1", "units": "mm",
            "targets": {{"board": {{"type": "chessboard", "rows": {rows}, "cols": {cols}, "spacing": {spacing:?}}}}},
            "cameras": {{"cam": {{"width": {width}, "height": {height}}}}},
            "frames": [{}]}}"#,
        frames.join(",\n")
    );
    crate::io::observations::read_str(&text, std::path::Path::new("simulated"))
        .unwrap_or_else(|e| panic!("simulated observations: {e}"))
}

/// Calibrates the noise-free chessboard scene of [`chessboard_observations`] (12 views) seen
/// by `truth` with `--model name`, and asserts that every parameter is recovered to 1e-6
/// relative (absolute 1e-9 for a parameter whose truth is 0) and the RMS is below 1e-6 px.
pub(crate) fn noise_free_recovery<const N: usize, C: CameraModel<N>>(
    truth: &C,
    name: &str,
    size: (u32, u32),
    max_angle_deg: f64,
) {
    use crate::calib::{CalibrateOptions, ModelRequest, calibrate};
    let obs = chessboard_observations(truth, size, max_angle_deg, 12, 5);
    let options = CalibrateOptions {
        model: ModelRequest::parse(name).unwrap(),
        threads: 1,
        ..CalibrateOptions::default()
    };
    let cal = calibrate(&obs, &options).unwrap_or_else(|e| panic!("{name}: {e}"));
    let got = cal.cameras[0].camera.params();
    assert_eq!(cal.cameras[0].camera.entry().name, name);
    let mut worst = 0.0_f64;
    for (k, (g, t)) in got.iter().zip(truth.params().iter()).enumerate() {
        let err = if *t == 0.0 {
            g.abs() / 1e-3
        } else {
            (g - t).abs() / t.abs()
        };
        assert!(
            err <= 1e-6,
            "{name}: {} = {g}, truth {t} (relative error {err:.2e})",
            C::PARAM_NAMES[k]
        );
        worst = worst.max(err);
    }
    assert!(cal.rms_px < 1e-6, "{name}: RMS {} px", cal.rms_px);
    eprintln!(
        "{name}: noise-free worst relative error {worst:.2e}, RMS {:.2e} px",
        cal.rms_px
    );
}
