//! `chessboard`: views of a planar chessboard by one camera or a stereo rig.
//!
//! Each frame places the board in front of the reference camera: its centre at a depth drawn
//! uniformly in `[0.55, 1.25]·d₀` (with `d₀` the depth at which the board spans about half the
//! image width), shifted laterally within the field of view, tilted by up to `max_tilt_deg` (45°) about a random
//! axis in the board plane and rolled by up to ±180°. A pose is redrawn until every corner lies
//! inside every camera's image with a 10 px margin, so each view sees the whole board (as
//! OpenCV's `stereoCalibrate` requires). Corner `r·cols + c` sits at `(c·s, r·s, 0)` on the
//! board.
//!
//! Default truth (1280 × 960 images): `left` fx 1000, fy 1002, cx 641.3, cy 478.2,
//! k1 −0.25, k2 0.08, k3 0, p1 0.0008, p2 −0.0005; with `--rig stereo` a `right` camera
//! 120 units to the right (rig_from_camera translation (120, 0, 0)), turned 2° towards the left
//! camera's axis and rolled 0.5°, with its own intrinsics.
//!
//! Any model of the camera-model registry that can be calibrated can be simulated
//! ([`chessboard_models`]): the camera is built through its registry entry from the pinhole
//! part above and the lens of [`lens`] (e.g. `kb4`: k1 0.02, k2 −0.01, k3 0.003, k4 −0.0005).
//!
//! With a field of view ([`ChessboardOptions::fov_deg`], `--fov`) the focal lengths are scaled
//! so that the image width spans that angle (a 190° fisheye: `--model kb4 --fov 190`, fx ≈ 390),
//! and the boards are spread over the whole field instead of the central one:
//! ```text
//! f₀ = the scaled fx,  d₀ = f₀ · board width / (W/2)   (the board spans half the image on axis)
//! direction  α ∈ [0, fov/2) off the axis (uniform), azimuth β ∈ [0, 2π)
//! centre     depth · (sin α cos β, sin α sin β, cos α),  depth ∈ [0.55, 1.25]·d₀
//! rotation   R(ẑ → direction) · roll(±180°) · tilt(≤ 45°)     (the board faces the camera)
//! ```
//! so that boards reach beyond 90° off the axis where the lens sees there.

use nalgebra::{UnitQuaternion, Vector3};
use rand_chacha::ChaCha8Rng;

use super::{
    Scene, SimCamera, SimFrame, SimOptions, SimTarget, SimView, add_noise, project_in_image,
    uniform,
};
use crate::camera::Camera;
use crate::camera::registry::{self, ModelConstants, ModelEntry};
use crate::error::show_number;
use crate::geometry::pose::Pose;
use crate::{Error, Result};

/// One camera or a stereo pair.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RigKind {
    /// One camera, `left`.
    Mono,
    /// Two cameras, `left` (reference) and `right`.
    Stereo,
}

/// Options of the `chessboard` preset.
#[derive(Debug, Clone)]
pub struct ChessboardOptions {
    /// Number of frames (board poses).
    pub views: usize,
    /// Inner-corner rows.
    pub rows: u32,
    /// Inner-corner columns.
    pub cols: u32,
    /// Corner spacing (mm).
    pub spacing: f64,
    /// Camera model: a registry name of [`chessboard_models`] (`pinhole`, `brown`,
    /// `photogrammetric`, `kb4`, `double-sphere`, `eucm`, `rational`, …).
    pub model: String,
    /// One camera or a stereo rig.
    pub rig: RigKind,
    /// Horizontal field of view in degrees, in (0, 360): the focal lengths are scaled to it
    /// and the boards spread over the field (see the module documentation of `sim::chessboard`). `None`:
    /// the default lens (fx 1000) and placement.
    pub fov_deg: Option<f64>,
    /// Largest tilt of the board out of the fronto-parallel pose, degrees (default 45; small
    /// values give the weak geometry of near fronto-parallel views).
    pub max_tilt_deg: f64,
}

impl Default for ChessboardOptions {
    fn default() -> Self {
        ChessboardOptions {
            views: 20,
            rows: 6,
            cols: 9,
            spacing: 30.0,
            model: "brown".into(),
            rig: RigKind::Mono,
            fov_deg: None,
            max_tilt_deg: 45.0,
        }
    }
}

const WIDTH: u32 = 1280;
const HEIGHT: u32 = 960;
const MARGIN_PX: f64 = 10.0;
const MAX_DRAWS_PER_VIEW: usize = 10_000;

/// `[fx, fy, cx, cy]` (pixels) of the left and right cameras.
const PINHOLE_TRUTH: [[f64; 4]; 2] = [[1000.0, 1002.0, 641.3, 478.2], [990.0, 991.5, 636.4, 483.9]];

/// One distortion term of a lens: `(parameter name, value, degree)`. The value is for a unit
/// focal length and is divided by `f^degree`, `f` the principal distance in the model's own
/// units (`degree` 0 for models with normalised distortion; photogrammetric's terms act on
/// plane coordinates: `K1` has degree 2, `P1` and `P2` degree 1).
type Term = (&'static str, f64, i32);

/// The lens each model gets, for the left and the right camera, by registry model name and
/// parameter name. A model of the registry that is not listed here is simulated with its
/// distortion terms at 0 (its start from a pinhole `K`, [`registry::CalibrationEntry::from_pinhole`]).
const LENSES: &[(&str, [&[Term]; 2])] = &[
    (
        "brown",
        [
            &[
                ("k1", -0.25, 0),
                ("k2", 0.08, 0),
                ("p1", 0.0008, 0),
                ("p2", -0.0005, 0),
            ],
            &[
                ("k1", -0.22, 0),
                ("k2", 0.06, 0),
                ("p1", -0.0004, 0),
                ("p2", 0.0006, 0),
            ],
        ],
    ),
    ("kb4", [KB4; 2]),
    ("photogrammetric", [PHOTOGRAMMETRIC; 2]),
    ("double-sphere", [&[("xi", -0.2, 0), ("alpha", 0.6, 0)]; 2]),
    ("eucm", [&[("alpha", 0.6, 0), ("beta", 1.1, 0)]; 2]),
    ("rational", [RATIONAL; 2]),
    ("rational-prism", [RATIONAL_PRISM; 2]),
];
const KB4: &[Term] = &[
    ("k1", 0.02, 0),
    ("k2", -0.01, 0),
    ("k3", 0.003, 0),
    ("k4", -0.0005, 0),
];
const PHOTOGRAMMETRIC: &[Term] = &[("K1", 0.2, 2), ("P1", 0.0005, 1), ("P2", -0.0003, 1)];
const RATIONAL: &[Term] = &[
    ("k1", -0.25, 0),
    ("k2", 0.08, 0),
    ("k4", 0.05, 0),
    ("p1", 0.0008, 0),
    ("p2", -0.0005, 0),
];
const RATIONAL_PRISM: &[Term] = &[
    ("k1", -0.25, 0),
    ("k2", 0.08, 0),
    ("k4", 0.05, 0),
    ("p1", 0.0008, 0),
    ("p2", -0.0005, 0),
    ("s1", 0.001, 0),
    ("s3", -0.0005, 0),
];

/// The camera of model `model` (a registry name) on side `side` (0 left, 1 right), built
/// through the camera-model registry: the start from the pinhole `K` of `PINHOLE_TRUTH`
/// (one focal length, `fx`, for models with one), then the terms of `LENSES`. With
/// `fov_deg` the focal lengths are scaled so that a ray `fov_deg / 2` off the axis, in the
/// horizontal plane, lands `(W − 1)/2` pixels from the principal point: the horizontal field
/// of view is `fov_deg` (see [`ChessboardOptions::fov_deg`]).
pub fn lens(model: &str, side: usize, fov_deg: Option<f64>) -> Result<Camera> {
    let entry = registry::lookup(model)?;
    let truth = PINHOLE_TRUTH.get(side).ok_or_else(|| {
        Error::invalid_argument(
            "side",
            format!("the preset has cameras 0 and 1, not {side}"),
        )
    })?;
    let camera = lens_at(entry, truth, side)?;
    let Some(fov) = fov_deg else {
        return Ok(camera);
    };
    if !(fov.is_finite() && fov > 0.0 && fov < 360.0) {
        return Err(Error::invalid_argument(
            "fov_deg",
            format!(
                "the field of view must lie in (0°, 360°), got {}°",
                show_number(fov)
            ),
        ));
    }
    // Every model's image radius is proportional to its focal lengths at a fixed ray (the
    // distortion acts on normalised coordinates, photogrammetric's scaled with `f` above).
    let half = (fov / 2.0).to_radians();
    let ray = Vector3::new(half.sin(), 0.0, half.cos());
    let offset = |c: &Camera| {
        let pinhole = pinhole_part(c)?;
        c.project(&ray)
            .map(|uv| uv.x - pinhole[2])
            .filter(|du| du.is_finite() && *du > 0.0)
    };
    let du = offset(&camera).ok_or_else(|| {
        Error::invalid_argument(
            "fov_deg",
            format!(
                "the `{model}` model cannot image a ray {}° off the axis: choose a smaller \
                 field of view or a wide-angle model ({})",
                show_number(fov / 2.0),
                wide_angle_models()
            ),
        )
    })?;
    let scale = 0.5 * (f64::from(WIDTH) - 1.0) / du;
    let scaled = [truth[0] * scale, truth[1] * scale, truth[2], truth[3]];
    lens_at(entry, &scaled, side)
}

/// The camera of `entry` with the pinhole part `[fx, fy, cx, cy]` and the terms of [`LENSES`].
fn lens_at(entry: &ModelEntry, pinhole: &[f64; 4], side: usize) -> Result<Camera> {
    let calibration = entry.calibration.as_ref().ok_or_else(|| {
        Error::invalid_argument(
            "model",
            format!(
                "the chessboard preset cannot simulate the `{}` model (expected one of {})",
                entry.name,
                chessboard_models().join(", ")
            ),
        )
    })?;
    let fy = if calibration.focal_pair.is_some() {
        pinhole[1]
    } else {
        pinhole[0]
    };
    let k = registry::k_from_params(&[pinhole[0], fy, pinhole[2], pinhole[3]]);
    let mut params = (calibration.from_pinhole)(&k, WIDTH, HEIGHT, PIXEL_SIZE);
    let constants = ModelConstants {
        width: WIDTH,
        height: HEIGHT,
        pixel_size: Some(PIXEL_SIZE),
    };
    let f = pinhole_part(&(entry.build)(&params, &constants)?).map_or(1.0, |p| p[0] * PIXEL_SIZE);
    let terms = LENSES
        .iter()
        .find(|(name, _)| *name == entry.name)
        .map_or(&[][..], |(_, sides)| sides[side]);
    for &(name, value, degree) in terms {
        let index = entry.param_index(name).ok_or_else(|| {
            Error::Invalid(format!(
                "the `{}` model has no parameter `{name}`",
                entry.name
            ))
        })?;
        params[index] = value / f.powi(degree);
    }
    (entry.build)(&params, &constants)
}

/// Plane units per pixel of the simulated cameras (photogrammetric's plane unit is the pixel).
const PIXEL_SIZE: f64 = 1.0;

/// `[fx, fy, cx, cy]` (pixels) of a camera, from its registry entry.
fn pinhole_part(camera: &Camera) -> Option<[f64; 4]> {
    let part = camera.entry().pinhole_part?;
    Some(part(&camera.params(), &camera.constants()))
}

/// The models the chessboard preset simulates: every registry model that can be calibrated.
pub fn chessboard_models() -> Vec<&'static str> {
    registry::MODELS
        .iter()
        .filter(|e| e.calibration.is_some())
        .map(|e| e.name)
        .collect()
}

fn wide_angle_models() -> String {
    registry::MODELS
        .iter()
        .filter(|e| e.wide_angle)
        .map(|e| e.name)
        .collect::<Vec<_>>()
        .join(", ")
}

pub(super) fn generate(
    o: &ChessboardOptions,
    options: &SimOptions,
    rng: &mut ChaCha8Rng,
) -> Result<Scene> {
    if o.views == 0 || o.rows < 2 || o.cols < 2 || !(o.spacing.is_finite() && o.spacing > 0.0) {
        return Err(Error::Invalid(format!(
            "chessboard preset needs ≥ 1 view, ≥ 2 rows and columns and a positive spacing (got {} views, {}×{}, spacing {})",
            o.views, o.rows, o.cols, o.spacing
        )));
    }
    if !(o.max_tilt_deg > 0.0 && o.max_tilt_deg <= 80.0) {
        return Err(Error::Invalid(format!(
            "chessboard preset: the largest tilt must lie in (0°, 80°], got {}",
            o.max_tilt_deg
        )));
    }
    let mut cameras = vec![SimCamera {
        name: "left".into(),
        width: WIDTH,
        height: HEIGHT,
        camera: lens(&o.model, 0, o.fov_deg)?,
        rig_from_camera: Pose::identity(),
        exterior: None,
    }];
    if o.rig == RigKind::Stereo {
        let rotation =
            UnitQuaternion::from_euler_angles(0.5_f64.to_radians(), (-2.0_f64).to_radians(), 0.0);
        cameras.push(SimCamera {
            name: "right".into(),
            width: WIDTH,
            height: HEIGHT,
            camera: lens(&o.model, 1, o.fov_deg)?,
            rig_from_camera: Pose::new(rotation, Vector3::new(120.0, 0.0, 0.0)),
            exterior: None,
        });
    }
    let corners: Vec<(u32, Vector3<f64>)> = (0..o.rows)
        .flat_map(|r| (0..o.cols).map(move |c| (r, c)))
        .map(|(r, c)| {
            (
                r * o.cols + c,
                Vector3::new(f64::from(c) * o.spacing, f64::from(r) * o.spacing, 0.0),
            )
        })
        .collect();
    let centre = Vector3::new(
        f64::from(o.cols - 1) * o.spacing / 2.0,
        f64::from(o.rows - 1) * o.spacing / 2.0,
        0.0,
    );
    let board_width = f64::from(o.cols - 1) * o.spacing;
    let f0 = match o.fov_deg {
        None => 1000.0,
        Some(_) => pinhole_part(&cameras[0].camera).map_or(1000.0, |p| p[0]),
    };
    let d0 = f0 * board_width / (0.5 * f64::from(WIDTH));
    let half_fov = o.fov_deg.map(|fov| (fov / 2.0).to_radians());

    let mut frames = Vec::with_capacity(o.views);
    for index in 0..o.views {
        let mut accepted = None;
        for _ in 0..MAX_DRAWS_PER_VIEW {
            let rig_from_target = board_pose(rng, d0, &centre, half_fov, o.max_tilt_deg);
            if let Some(views) =
                observe_all(&cameras, &rig_from_target, &corners, options.noise_px, rng)
            {
                accepted = Some((rig_from_target, views));
                break;
            }
        }
        let (rig_from_world, views) = accepted.ok_or_else(|| {
            Error::Invalid(format!("chessboard preset: could not place view {index} with the whole board in every image"))
        })?;
        frames.push(SimFrame {
            id: format!("{:03}", index + 1),
            time: None,
            rig_from_world,
            views,
        });
    }
    Ok(Scene {
        preset: "chessboard",
        seed: options.seed,
        noise_px: options.noise_px,
        units: "mm".into(),
        targets: vec![SimTarget::Chessboard {
            name: "board".into(),
            rows: o.rows,
            cols: o.cols,
            spacing: o.spacing,
        }],
        cameras,
        frames,
        points: Vec::new(),
        initial: None,
    })
}

/// A random `rig_from_target` of the board (centre `centre` in the target frame) at depth
/// `[0.55, 1.25]·d0`: in the central field, or anywhere within `half_fov` of the axis facing
/// the camera (see the [module documentation](self)).
fn board_pose(
    rng: &mut ChaCha8Rng,
    d0: f64,
    centre: &Vector3<f64>,
    half_fov: Option<f64>,
    max_tilt_deg: f64,
) -> Pose {
    let depth = uniform(rng, 0.55, 1.25) * d0;
    let (lateral, facing) = match half_fov {
        None => (
            Vector3::new(
                uniform(rng, -0.25, 0.25) * depth,
                uniform(rng, -0.2, 0.2) * depth,
                depth,
            ),
            None,
        ),
        Some(half) => {
            let alpha = uniform(rng, 0.0, half);
            let beta = uniform(rng, 0.0, std::f64::consts::TAU);
            let direction = Vector3::new(
                alpha.sin() * beta.cos(),
                alpha.sin() * beta.sin(),
                alpha.cos(),
            );
            let facing = UnitQuaternion::rotation_between(&Vector3::z(), &direction);
            (
                direction * depth,
                Some(facing.unwrap_or_else(UnitQuaternion::identity)),
            )
        }
    };
    let axis_angle = uniform(rng, 0.0, std::f64::consts::TAU);
    let tilt = uniform(rng, 0.0, max_tilt_deg.to_radians());
    let roll = uniform(rng, -std::f64::consts::PI, std::f64::consts::PI);
    let tilt_axis = Vector3::new(axis_angle.cos(), axis_angle.sin(), 0.0);
    let board = UnitQuaternion::from_scaled_axis(Vector3::z() * roll)
        * UnitQuaternion::from_scaled_axis(tilt_axis * tilt);
    // (The default placement multiplies nothing more, so its poses stay bit for bit.)
    let rotation = facing.map_or(board, |f| f * board);
    // The board centre maps to `lateral`: t = lateral − R·centre.
    Pose::new(rotation, lateral - rotation * centre)
}

/// Observes every corner in every camera, or `None` if any corner is out of any image.
fn observe_all(
    cameras: &[SimCamera],
    rig_from_target: &Pose,
    corners: &[(u32, Vector3<f64>)],
    noise_px: f64,
    rng: &mut ChaCha8Rng,
) -> Option<Vec<SimView>> {
    let mut clean = Vec::with_capacity(cameras.len());
    for cam in cameras {
        let cam_from_target = cam.rig_from_camera.inverse() * *rig_from_target;
        let uvs: Option<Vec<_>> = corners
            .iter()
            .map(|(id, p)| {
                project_in_image(cam, &cam_from_target, p, MARGIN_PX).map(|uv| (*id, uv))
            })
            .collect();
        clean.push(uvs?);
    }
    // Noise is drawn only for accepted poses, so the stream of draws stays simple.
    Some(
        clean
            .into_iter()
            .enumerate()
            .map(|(camera, uvs)| SimView {
                camera,
                target: 0,
                points: uvs
                    .into_iter()
                    .map(|(id, uv)| (id, add_noise(uv, noise_px, rng)))
                    .collect(),
            })
            .collect(),
    )
}
