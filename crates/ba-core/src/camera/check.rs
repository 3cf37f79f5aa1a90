//! The one test driver of the camera models (tests only): every model runs the same checks.
//!
//! - [`jacobians_at`]: the mirror point `−p` (behind the camera) does not project, or (a
//!   wide-angle model) projects to a pixel whose ray is `−p`'s; the camera centre does not
//!   project; `duv_dp`, `duv_dparams`, and through a random `cam_from_world` the
//!   pose Jacobian `duv_dpose` (differentiating `δ ↦ project(pose ⊞ δ · p_world)` at `δ = 0`,
//!   the solver's own update) and `duv_dpw`, against [`crate::testing`]'s central
//!   differences (rel 1e-6, abs 1e-9), the value of `project_with_jacobians` against `project`
//!   (bit for bit) and the row-major writer against the matrix.
//! - [`model`]: [`jacobians_at`] on ≥ 1000 random valid inputs (a random camera from the
//!   model's sampler, a random pixel of the image unprojected to a random depth in
//!   [0.3, 20]), plus the named edge cases every model shares: the optical axis, the image
//!   corners and edge midpoints, and the nearest and farthest depths.
//! - [`round_trip`]: `project(unproject(uv)) = uv` and `unproject(project(p)) ∥ p`, both to
//!   [`ROUND_TRIP_PX`] over a dense grid of the whole image.

use nalgebra::{SMatrix, SVector, Vector2, Vector3, Vector6};
use rand::Rng;

use super::CameraModel;
use crate::geometry::Pose;
use crate::testing::{assert_dyn_jacobian_close, assert_jacobian_close, numeric_jacobian, rng};

/// The random generator of the camera tests.
pub(crate) type TestRng = rand_chacha::ChaCha8Rng;

/// Relative and absolute tolerances of every Jacobian comparison.
const REL: f64 = 1e-6;
const ABS: f64 = 1e-9;
/// How many random inputs [`model`] checks.
const RANDOM_INPUTS: usize = 1000;
/// Depth range of the random points.
const DEPTHS: (f64, f64) = (0.3, 20.0);
/// Pixel accuracy required of `unproject` ∘ `project` and its converse.
pub(crate) const ROUND_TRIP_PX: f64 = 1e-9;

/// The pixels of an image: `[u_min, u_max] × [v_min, v_max]`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Region {
    pub u: (f64, f64),
    pub v: (f64, f64),
}

impl Region {
    /// The pixel centres of a `width × height` image, `[0, W−1] × [0, H−1]`.
    pub(crate) fn image(width: u32, height: u32) -> Region {
        Region {
            u: (0.0, f64::from(width) - 1.0),
            v: (0.0, f64::from(height) - 1.0),
        }
    }

    /// The pixel at fractions `(fu, fv) ∈ [0, 1]²` of the region.
    fn at(&self, fu: f64, fv: f64) -> Vector2<f64> {
        Vector2::new(
            self.u.0 + fu * (self.u.1 - self.u.0),
            self.v.0 + fv * (self.v.1 - self.v.0),
        )
    }
}

/// Random valid cameras of one model, and the pixels their images cover.
pub(crate) struct Sampler<C, const N: usize> {
    /// Draws one camera with realistic parameters.
    pub camera: fn(&mut TestRng) -> C,
    /// The image.
    pub region: Region,
    /// The natural scale of each parameter (see [`jacobians_at`]).
    pub param_scales: fn(&C) -> SVector<f64, N>,
}

/// Parameter scales of 1, for models whose parameters are of order 1 or in pixels.
pub(crate) fn unit_scales<C, const N: usize>(_camera: &C) -> SVector<f64, N> {
    SVector::repeat(1.0)
}

/// Draws cameras until one is invertible over the whole region (every point of a 17 × 17
/// grid unprojects): a realistic lens does not fold inside its own image.
pub(crate) fn realistic<const N: usize, C: CameraModel<N>>(
    rng: &mut TestRng,
    draw: impl Fn(&mut TestRng) -> C,
    region: Region,
) -> C {
    loop {
        let camera = draw(rng);
        let invertible = (0..=16).all(|i| {
            (0..=16).all(|j| {
                let uv = region.at(f64::from(i) / 16.0, f64::from(j) / 16.0);
                camera.unproject(&uv).is_some()
            })
        });
        if invertible {
            return camera;
        }
    }
}

/// A camera-frame point at `depth` in front of `camera` that projects to `uv`.
pub(crate) fn point_at<const N: usize, C: CameraModel<N>>(
    camera: &C,
    uv: &Vector2<f64>,
    depth: f64,
) -> Option<Vector3<f64>> {
    camera.unproject(uv).map(|ray| ray * depth)
}

/// Checks every Jacobian of `camera` at the camera-frame point `p`.
///
/// The parameter Jacobian is differentiated in scaled parameters `θ = diag(scales) θ̃`, and
/// compared as `duv_dparams · diag(scales)`: the finite-difference step
/// `1e-6 · max(1, |θ̃_j|)` is then relative to each parameter's natural size (a photogrammetric
/// `K1` of 1e-7 px⁻² would otherwise be stepped by ten times its value). Scaling a column
/// scales analytic and numeric entries alike, so the test is as strict as the unscaled one.
///
/// Both Jacobians are divided by the output's rounding scale
/// `out = max(1, ‖uv‖∞, max|duv_dp| · ‖p‖∞)` before the comparison. Evaluating `uv` rounds it
/// by about `ε ‖uv‖`, and rounding the camera-frame point (`ε ‖p‖`, e.g. in `R p_world + t`)
/// moves it by `ε ‖duv_dp‖ ‖p‖`, about `ε f`; the central difference divides that by `2h`, a
/// floor of about 1e-7 px per unit for 1000 px and `h = 1e-6`. A raw pixel Jacobian cannot be
/// checked to `abs = 1e-9` by any finite difference, whatever its correctness. Dividing by
/// `out` makes the absolute tolerance relative to the output's scale (the "well-scaled" case
/// `testing` is tuned for, i.e. 1e-9 · out px per unit) and leaves the relative tolerance
/// unchanged.
pub(crate) fn jacobians_at<const N: usize, C: CameraModel<N>>(
    camera: &C,
    p: &Vector3<f64>,
    scales: &SVector<f64, N>,
    context: &str,
) {
    let proj = camera
        .project_with_jacobians(p)
        .unwrap_or_else(|| panic!("{context}: no projection of {p:?}"));
    assert_eq!(
        Some(proj.uv),
        camera.project(p),
        "{context}: value differs from project"
    );
    // The mirror point −p: behind a perspective camera it does not project; a wide-angle
    // model may see it, and then it must be imaged where it is (its ray is −p's).
    let behind = -p;
    match camera.project(&behind) {
        None => assert!(
            camera.project_with_jacobians(&behind).is_none(),
            "{context}: behind"
        ),
        Some(uv) => {
            let ray = camera
                .unproject(&uv)
                .unwrap_or_else(|| panic!("{context}: the mirror point's pixel {uv:?}"));
            let cos = ray.dot(&behind) / (ray.norm() * behind.norm());
            assert!(
                cos > 1.0 - 1e-9,
                "{context}: the point behind projects to {uv:?}, whose ray is not −p"
            );
        }
    }
    assert!(
        camera.project(&Vector3::zeros()).is_none(),
        "{context}: the camera centre projects"
    );

    let out = proj.uv.amax().max(proj.duv_dp.amax() * p.amax()).max(1.0);
    let num_dp = numeric_jacobian(|q| camera.project(q).unwrap(), p);
    let context_dp = format!("{context}: duv_dp / {out}");
    assert_jacobian_close(&(proj.duv_dp / out), &(num_dp / out), REL, ABS, &context_dp);

    let scaled = camera.params().component_div(scales);
    let num_dparams = numeric_jacobian(
        |theta| {
            camera
                .with_params(theta.component_mul(scales).as_slice())
                .unwrap()
                .project(p)
                .unwrap()
        },
        &scaled,
    );
    let dparams_scaled = proj.duv_dparams * SMatrix::<f64, N, N>::from_diagonal(scales);
    assert_jacobian_close(
        &(dparams_scaled / out),
        &(num_dparams / out),
        REL,
        ABS,
        &format!("{context}: duv_dparams / {out}"),
    );

    // The pose and world-point Jacobians, through a random cam_from_world that sees the
    // world point at `p`. The world point is no farther from the world origin than from the
    // camera (a scene around its origin), so `R p_world + t` does not cancel to many times
    // its own size, which would drown the central differences in rounding.
    let mut rng = rng(p.x.to_bits() ^ p.z.to_bits());
    let rotation = crate::geometry::test_support::rotation(&mut rng);
    let p_world = crate::geometry::test_support::unit_vector(&mut rng)
        * (p.norm() * rng.random_range(0.0..1.0));
    let cam_from_world = Pose::new(rotation, p - rotation * p_world);
    let posed = camera
        .project_world_with_jacobians(&cam_from_world, &p_world)
        .unwrap_or_else(|| panic!("{context}: no projection through the pose"));
    let num_dpose = numeric_jacobian(
        |delta| {
            let p_cam = cam_from_world.boxplus(delta).transform_point(&p_world);
            camera.project(&p_cam).unwrap()
        },
        &Vector6::zeros(),
    );
    let context_dpose = format!("{context}: duv_dpose / {out}");
    assert_jacobian_close(
        &(posed.duv_dpose / out),
        &(num_dpose / out),
        REL,
        ABS,
        &context_dpose,
    );
    let num_dpw = numeric_jacobian(
        |q| camera.project(&cam_from_world.transform_point(q)).unwrap(),
        &p_world,
    );
    let context_dpw = format!("{context}: duv_dpw / {out}");
    assert_jacobian_close(
        &(posed.duv_dpw / out),
        &(num_dpw / out),
        REL,
        ABS,
        &context_dpw,
    );

    let mut row_major = vec![0.0; 2 * N];
    proj.write_duv_dparams_row_major(&mut row_major);
    let from_rows = nalgebra::DMatrix::from_row_slice(2, N, &row_major);
    let expected = nalgebra::DMatrix::from_column_slice(2, N, proj.duv_dparams.as_slice());
    assert_dyn_jacobian_close(&from_rows, &expected, 0.0, 0.0, &format!("{context}: rows"));
}

/// The Jacobian checks on random valid inputs and on the shared edge cases.
pub(crate) fn model<const N: usize, C: CameraModel<N>>(name: &str, sampler: Sampler<C, N>) {
    let mut rng = rng(0x00ca_3e7a);
    let region = sampler.region;
    let mut checked = 0;
    let mut drawn = 0;
    while checked < RANDOM_INPUTS {
        drawn += 1;
        let camera = (sampler.camera)(&mut rng);
        let uv = region.at(rng.random_range(0.0..1.0), rng.random_range(0.0..1.0));
        let depth = rng.random_range(DEPTHS.0..DEPTHS.1);
        let Some(p) = point_at(&camera, &uv, depth) else {
            continue;
        };
        let scales = (sampler.param_scales)(&camera);
        let context = format!("{name} random #{checked} {camera:?} p = {p:?}");
        jacobians_at(&camera, &p, &scales, &context);
        let back = camera.project(&p).unwrap();
        assert!(
            (back - uv).norm() <= ROUND_TRIP_PX,
            "{name}: {uv:?} ↦ {back:?}"
        );
        checked += 1;
    }
    // Realistic samplers stay invertible over the whole image: allow only rare rejections.
    assert!(
        drawn <= RANDOM_INPUTS + RANDOM_INPUTS / 20,
        "{name}: {drawn} draws"
    );

    for i in 0..10 {
        let camera = (sampler.camera)(&mut rng);
        let scales = (sampler.param_scales)(&camera);
        for depth in [DEPTHS.0, 1.0, DEPTHS.1] {
            // The optical axis is +z, or −z for a camera looking down −z (bal).
            let mut on_axis = Vector3::new(0.0, 0.0, depth);
            if camera.project(&on_axis).is_none() {
                on_axis.z = -depth;
            }
            let context = format!("{name} #{i}: optical axis, z = {depth}");
            jacobians_at(&camera, &on_axis, &scales, &context);
            for (fu, fv) in [
                (0.0, 0.0),
                (1.0, 0.0),
                (0.0, 1.0),
                (1.0, 1.0),
                (0.5, 0.0),
                (0.0, 0.5),
                (1.0, 0.5),
                (0.5, 1.0),
            ] {
                let uv = region.at(fu, fv);
                let p = point_at(&camera, &uv, depth)
                    .unwrap_or_else(|| panic!("{name} #{i}: cannot unproject border {uv:?}"));
                let context = format!("{name} #{i}: border {uv:?}, z = {depth}");
                jacobians_at(&camera, &p, &scales, &context);
            }
        }
    }
}

/// `project ∘ unproject = id` and `unproject ∘ project = id` (as rays) over a dense grid of
/// the whole image, to [`ROUND_TRIP_PX`].
pub(crate) fn round_trip<const N: usize, C: CameraModel<N>>(
    camera: &C,
    region: Region,
    context: &str,
) {
    const STEPS: u32 = 160;
    let mut worst = (0.0_f64, 0.0_f64);
    for i in 0..=STEPS {
        for j in 0..=STEPS {
            let uv = region.at(
                f64::from(i) / f64::from(STEPS),
                f64::from(j) / f64::from(STEPS),
            );
            let ray = camera
                .unproject(&uv)
                .unwrap_or_else(|| panic!("{context}: cannot unproject {uv:?}"));
            let back = camera.project(&ray).unwrap();
            worst.0 = worst.0.max((back - uv).norm());

            // Converse: a point near this pixel, projected then unprojected at its depth; the
            // ray error is measured in pixels through duv_dp (first order, exact at 1e-9 px).
            let p = ray * 3.0 + Vector3::new(1e-3, -2e-3, 0.0);
            let proj = camera.project_with_jacobians(&p).unwrap();
            let back_ray = camera.unproject(&proj.uv).unwrap();
            let p_back = back_ray * (p.norm() / back_ray.norm());
            worst.1 = worst.1.max((proj.duv_dp * (p_back - p)).norm());
        }
    }
    assert!(
        worst.0 <= ROUND_TRIP_PX && worst.1 <= ROUND_TRIP_PX,
        "{context}: worst round trip {worst:?} px"
    );
}
