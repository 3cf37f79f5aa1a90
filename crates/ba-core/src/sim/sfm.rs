//! `sfm`: a BAL-like structure-from-motion scene with perturbed initial values.
//!
//! ```text
//! cameras   C cameras on a ring of radius 10 around the origin, at evenly spaced bearings
//!           8° apart (an arc of the ring for C < 45, the whole ring beyond)
//!           (plus 0.2 jitter in radius, ±0.5 in height), each facing outwards (yaw jitter ±5°,
//!           pitch ±3°), with its own BAL intrinsics f ∈ [700, 900], k1 ∈ [−0.1, 0.05],
//!           k2 ∈ [−0.02, 0.02]; the BAL camera looks down −z (see the `bal` model)
//! points    P points on a "wall" at radius [15, 25] around the ring, height [−3, 3]
//! tracks    each point is seen by k cameras, k uniform in [2, max_views], chosen at random
//!           among the 3k cameras nearest in bearing that see it inside a notional
//!           1024 × 768 image (|u| ≤ 512, |v| ≤ 384 in BAL's centred pixels); a point no two
//!           cameras see is redrawn
//! start     rotations perturbed by 0.2° (σ per axis), camera centres by 0.03, points by 0.05,
//!           f by 0.5 %, k1 by 0.01, k2 by 0.001 (σ)
//! ```
//! The mean number of observations per point is `(2 + max_views) / 2`; the benchmark sizes
//! S, M, L use `max_views` 7, 8 and 12 (see `benches/README.md`).

use nalgebra::{UnitQuaternion, Vector2, Vector3};
use rand::seq::index::sample;
use rand_chacha::ChaCha8Rng;

use super::{
    InitialGuess, Scene, SimCamera, SimFrame, SimOptions, SimTarget, SimView, add_noise, gauss,
    look_at, uniform,
};
use crate::camera::Camera;
use crate::geometry::pose::Pose;
use crate::{Error, Result};

/// Options of the `sfm` preset.
#[derive(Debug, Clone)]
pub struct SfmOptions {
    /// Number of cameras.
    pub cameras: usize,
    /// Number of points.
    pub points: usize,
    /// Largest number of cameras that see one point (≥ 2).
    pub max_views: usize,
}

impl Default for SfmOptions {
    fn default() -> Self {
        SfmOptions {
            cameras: 50,
            points: 8000,
            max_views: 7,
        }
    }
}

const HALF_WIDTH_PX: f64 = 512.0;
const HALF_HEIGHT_PX: f64 = 384.0;
const MAX_DRAWS_PER_POINT: usize = 1000;
/// Largest bearing step between neighbouring cameras.
const CAMERA_SPACING_RAD: f64 = 8.0 * std::f64::consts::PI / 180.0;
/// Cameras further than this in bearing cannot see a wall point (the visible gap is ~17°);
/// skipping them keeps generation linear in the number of points.
const MAX_BEARING_GAP_RAD: f64 = 0.6;

/// Converts a z-forward `cam_from_world` into BAL's camera, which looks down −z (a half turn
/// about the camera's x axis).
fn to_bal_frame(cam_from_world: &Pose) -> Pose {
    let half_turn = UnitQuaternion::from_scaled_axis(Vector3::x() * std::f64::consts::PI);
    Pose::new(half_turn, Vector3::zeros()) * *cam_from_world
}

fn in_bal_image(camera: &Camera, cam_from_world: &Pose, p: &Vector3<f64>) -> Option<Vector2<f64>> {
    let uv = camera.project(&cam_from_world.transform_point(p))?;
    (uv.x.abs() <= HALF_WIDTH_PX && uv.y.abs() <= HALF_HEIGHT_PX).then_some(uv)
}

pub(super) fn generate(
    o: &SfmOptions,
    options: &SimOptions,
    rng: &mut ChaCha8Rng,
) -> Result<Scene> {
    if o.cameras < 2 || o.points == 0 || o.max_views < 2 || o.max_views > o.cameras {
        return Err(Error::Invalid(format!(
            "sfm preset needs ≥ 2 cameras, ≥ 1 point and 2 ≤ max-views ≤ cameras (got {} cameras, {} points, max-views {})",
            o.cameras, o.points, o.max_views
        )));
    }
    // Neighbouring cameras are at most 8° apart in bearing so that their views overlap: few
    // cameras cover an arc of the ring, 45 or more the whole ring.
    let span = (o.cameras as f64 * CAMERA_SPACING_RAD).min(std::f64::consts::TAU);
    let (cameras, poses, bearings) = ring(o.cameras, span, rng)?;
    let (points, views) = place_points(o, options, span, &cameras, &poses, &bearings, rng)?;

    let initial = perturb(&cameras, &poses, &points, rng)?;
    let frames = poses
        .iter()
        .zip(views)
        .enumerate()
        .map(|(c, (pose, points))| SimFrame {
            id: format!("{c:04}"),
            time: None,
            rig_from_world: *pose,
            views: vec![SimView {
                camera: c,
                target: 0,
                points,
            }],
        })
        .collect();
    Ok(Scene {
        preset: "sfm",
        seed: options.seed,
        noise_px: options.noise_px,
        units: "m".into(),
        targets: vec![SimTarget::Static {
            name: "scene".into(),
        }],
        cameras,
        frames,
        points,
        initial: Some(initial),
    })
}

/// `n` BAL cameras on a ring of radius ≈ 10 m over the arc `span`, looking outwards (yaw
/// ±5°, pitch ±3°), with random focal lengths and radial terms; also their poses and
/// bearings.
#[allow(clippy::type_complexity)]
fn ring(
    n: usize,
    span: f64,
    rng: &mut ChaCha8Rng,
) -> Result<(Vec<SimCamera>, Vec<Pose>, Vec<f64>)> {
    let mut cameras = Vec::with_capacity(n);
    let mut poses = Vec::with_capacity(n);
    let mut bearings = Vec::with_capacity(n);
    for i in 0..n {
        let bearing = span * i as f64 / n as f64;
        let radius = 10.0 + uniform(rng, -0.2, 0.2);
        let center = Vector3::new(
            radius * bearing.cos(),
            radius * bearing.sin(),
            uniform(rng, -0.5, 0.5),
        );
        let yaw = bearing + uniform(rng, -5.0, 5.0).to_radians();
        let pitch = uniform(rng, -3.0, 3.0).to_radians();
        let look = center
            + Vector3::new(
                yaw.cos() * pitch.cos(),
                yaw.sin() * pitch.cos(),
                pitch.sin(),
            );
        let pose = to_bal_frame(&look_at(&center, &look, &-Vector3::z())?);
        let camera = bal_camera(&[
            uniform(rng, 700.0, 900.0),
            uniform(rng, -0.1, 0.05),
            uniform(rng, -0.02, 0.02),
        ])?;
        cameras.push(SimCamera {
            name: format!("c{i:04}"),
            width: 2 * HALF_WIDTH_PX as u32,
            height: 2 * HALF_HEIGHT_PX as u32,
            camera,
            rig_from_camera: Pose::identity(),
            exterior: None,
        });
        poses.push(pose);
        bearings.push(bearing);
    }

    Ok((cameras, poses, bearings))
}

/// `o.points` points on a ring of radius 15–25 m, each drawn until at least two cameras see
/// it, and its noisy observations in 2 to `o.max_views` of the cameras nearest in bearing;
/// also each camera's observations.
#[allow(clippy::type_complexity, clippy::too_many_arguments)]
fn place_points(
    o: &SfmOptions,
    options: &SimOptions,
    span: f64,
    cameras: &[SimCamera],
    poses: &[Pose],
    bearings: &[f64],
    rng: &mut ChaCha8Rng,
) -> Result<(Vec<(u32, Vector3<f64>)>, Vec<Vec<(u32, Vector2<f64>)>>)> {
    let mut points = Vec::with_capacity(o.points);
    let mut views: Vec<Vec<(u32, Vector2<f64>)>> = vec![Vec::new(); o.cameras];
    let mut seen: Vec<(usize, Vector2<f64>)> = Vec::new();
    for id in 0..o.points {
        let mut placed = false;
        for _ in 0..MAX_DRAWS_PER_POINT {
            let bearing = uniform(rng, 0.0, span);
            let radius = uniform(rng, 15.0, 25.0);
            let p = Vector3::new(
                radius * bearing.cos(),
                radius * bearing.sin(),
                uniform(rng, -3.0, 3.0),
            );
            // Cameras that see p, nearest in bearing first.
            seen.clear();
            seen.extend(
                (0..o.cameras)
                    .filter(|&c| angle_between(bearings[c], bearing) < MAX_BEARING_GAP_RAD)
                    .filter_map(|c| {
                        in_bal_image(&cameras[c].camera, &poses[c], &p).map(|uv| (c, uv))
                    }),
            );
            if seen.len() < 2 {
                continue;
            }
            seen.sort_by(|a, b| {
                angle_between(bearings[a.0], bearing)
                    .total_cmp(&angle_between(bearings[b.0], bearing))
            });
            let k = rng_range_inclusive(rng, 2, o.max_views.min(seen.len()));
            let pool = (3 * k).min(seen.len());
            for pick in sample(rng, pool, k).into_iter() {
                let (c, uv) = seen[pick];
                views[c].push((id as u32, add_noise(uv, options.noise_px, rng)));
            }
            points.push((id as u32, p));
            placed = true;
            break;
        }
        if !placed {
            return Err(Error::Invalid(format!(
                "sfm preset: could not place point {id} in two cameras"
            )));
        }
    }

    Ok((points, views))
}

fn perturb(
    cameras: &[SimCamera],
    poses: &[Pose],
    points: &[(u32, Vector3<f64>)],
    rng: &mut ChaCha8Rng,
) -> Result<InitialGuess> {
    let rot_sigma = 0.2_f64.to_radians();
    let mut rig_from_world = Vec::with_capacity(poses.len());
    for pose in poses {
        let center =
            pose.inverse().translation + Vector3::new(gauss(rng), gauss(rng), gauss(rng)) * 0.03;
        let dr = UnitQuaternion::from_scaled_axis(
            Vector3::new(gauss(rng), gauss(rng), gauss(rng)) * rot_sigma,
        );
        let rotation = dr * pose.rotation;
        rig_from_world.push(Pose::new(rotation, -(rotation * center)));
    }
    let mut initial_cameras = Vec::with_capacity(cameras.len());
    for cam in cameras {
        let p = cam.camera.params();
        initial_cameras.push(bal_camera(&[
            p[0] * (1.0 + 0.005 * gauss(rng)),
            p[1] + 0.01 * gauss(rng),
            p[2] + 0.001 * gauss(rng),
        ])?);
    }
    let initial_points = points
        .iter()
        .map(|(_, p)| p + Vector3::new(gauss(rng), gauss(rng), gauss(rng)) * 0.05)
        .collect();
    Ok(InitialGuess {
        rig_from_world,
        cameras: initial_cameras,
        points: initial_points,
    })
}

/// Absolute difference of two bearings, in `[0, π]`.
fn angle_between(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(std::f64::consts::TAU);
    d.min(std::f64::consts::TAU - d)
}

fn rng_range_inclusive(rng: &mut ChaCha8Rng, lo: usize, hi: usize) -> usize {
    use rand::Rng;
    rng.random_range(lo..=hi)
}

fn bal_camera(params: &[f64; 3]) -> Result<Camera> {
    Camera::from_name_and_params("bal", params, 0, 0, None)
}
