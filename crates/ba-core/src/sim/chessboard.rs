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

use nalgebra::{UnitQuaternion, Vector3};
use rand_chacha::ChaCha8Rng;

use super::{
    Scene, SimCamera, SimFrame, SimOptions, SimTarget, SimView, add_noise, project_in_image,
    uniform,
};
use crate::camera::Camera;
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
    /// Camera model: `pinhole`, `brown` or `photogrammetric`.
    pub model: String,
    /// One camera or a stereo rig.
    pub rig: RigKind,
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
            max_tilt_deg: 45.0,
        }
    }
}

const WIDTH: u32 = 1280;
const HEIGHT: u32 = 960;
const MARGIN_PX: f64 = 10.0;
const MAX_DRAWS_PER_VIEW: usize = 10_000;

/// `[fx, fy, cx, cy, k1, k2, k3, p1, p2]` of the left and right cameras.
const BROWN_TRUTH: [[f64; 9]; 2] = [
    [
        1000.0, 1002.0, 641.3, 478.2, -0.25, 0.08, 0.0, 0.0008, -0.0005,
    ],
    [
        990.0, 991.5, 636.4, 483.9, -0.22, 0.06, 0.0, -0.0004, 0.0006,
    ],
];

fn camera_for(model: &str, brown: &[f64; 9]) -> Result<Camera> {
    match model {
        "brown" => Camera::from_name_and_params("brown", brown, WIDTH, HEIGHT, None),
        "pinhole" => Camera::from_name_and_params("pinhole", &brown[..4], WIDTH, HEIGHT, None),
        "kb4" => {
            // A Kannala–Brandt lens with the preset's focal lengths and principal point.
            let mut p = brown[..4].to_vec();
            p.extend([0.02, -0.01, 0.003, -0.0005]);
            Camera::from_name_and_params("kb4", &p, WIDTH, HEIGHT, None)
        }
        "photogrammetric" => {
            // Image-plane units are pixels (pixel size 1), y up, origin at the image centre.
            let (ox, oy) = (
                (f64::from(WIDTH) - 1.0) / 2.0,
                (f64::from(HEIGHT) - 1.0) / 2.0,
            );
            let f = brown[0];
            let params = [
                brown[2] - ox,
                oy - brown[3],
                f,
                0.2 / (f * f),
                0.0,
                0.0,
                0.0005 / f,
                -0.0003 / f,
            ];
            Camera::from_name_and_params("photogrammetric", &params, WIDTH, HEIGHT, Some(1.0))
        }
        other => Err(Error::Invalid(format!(
            "unknown camera model `{other}` for the chessboard preset; expected pinhole, brown, photogrammetric or kb4"
        ))),
    }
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
        camera: camera_for(&o.model, &BROWN_TRUTH[0])?,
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
            camera: camera_for(&o.model, &BROWN_TRUTH[1])?,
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
    let d0 = 1000.0 * board_width / (0.5 * f64::from(WIDTH));

    let mut frames = Vec::with_capacity(o.views);
    for index in 0..o.views {
        let mut accepted = None;
        for _ in 0..MAX_DRAWS_PER_VIEW {
            let depth = uniform(rng, 0.55, 1.25) * d0;
            let lateral = Vector3::new(
                uniform(rng, -0.25, 0.25) * depth,
                uniform(rng, -0.2, 0.2) * depth,
                depth,
            );
            let axis_angle = uniform(rng, 0.0, std::f64::consts::TAU);
            let tilt = uniform(rng, 0.0, o.max_tilt_deg.to_radians());
            let roll = uniform(rng, -std::f64::consts::PI, std::f64::consts::PI);
            let tilt_axis = Vector3::new(axis_angle.cos(), axis_angle.sin(), 0.0);
            let rotation = UnitQuaternion::from_scaled_axis(Vector3::z() * roll)
                * UnitQuaternion::from_scaled_axis(tilt_axis * tilt);
            // The board centre maps to `lateral`: t = lateral − R·centre.
            let rig_from_target = Pose::new(rotation, lateral - rotation * centre);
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
