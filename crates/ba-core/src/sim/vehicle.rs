//! `vehicle`: a camera on a vehicle (seed 000, figure 3): a gently curved road, the camera
//! panning around a target, a static point field, `F` frames at a frame rate with timestamps.
//!
//! ```text
//! world     x east, y north, z up (metres)
//! road      an arc of radius 250 m starting at the origin heading east, driven at 10 m/s
//!           (or, with `speed_variation` A, at 10 + A·cos(2π t / 7 s) m/s: accelerations up to
//!           0.9·A m/s²); camera 1.5 m above the road
//! camera    heading along the road plus a pan ψ(t) = 12°·sin(2π t / 6 s) (the rotation
//!           around a target of the figure), pitch 1°·sin(2π t / 1.7 s) (suspension), roll
//!           0.5°·sin(2π t / 2.3 s); 1280 × 720 brown camera, fx = fy = 900, mild distortion
//! points    `points` static points along both sides of the road: lateral offset 5–25 m,
//!           height 0–8 m, spread over the driven length plus 40 m
//! frames    frame i at t = i / fps (+ uniform jitter of ±`time_jitter`·/fps when asked)
//! dense     every point within 60 m that projects inside the image is observed
//! sparse    a feature tracker: a point stays tracked while visible; new points are added to
//!           keep `sparse_points_per_frame` (default 6) tracked, except that every 7th frame
//!           (frames 3, 10, 17, …) keeps only 2 tracks and every 11th only 1, so some frames
//!           have fewer than 3 points
//! start     per-frame poses perturbed by 0.5° and 0.2 m (σ), points by 0.3 m (σ)
//! ```

use nalgebra::{UnitQuaternion, Vector2, Vector3};
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

use super::{
    InitialGuess, Scene, SimCamera, SimFrame, SimOptions, SimTarget, SimView, add_noise, gauss,
    look_at, project_in_image, uniform,
};
use crate::camera::Camera;
use crate::geometry::pose::Pose;
use crate::{Error, Result};

/// Options of the `vehicle` preset.
#[derive(Debug, Clone)]
pub struct VehicleOptions {
    /// Number of frames.
    pub frames: usize,
    /// Frame rate (frames per second).
    pub fps: f64,
    /// Number of static points.
    pub points: usize,
    /// Sparse variant: few points per frame, some frames with fewer than 3.
    pub sparse: bool,
    /// Points tracked per frame in the sparse variant.
    pub sparse_points_per_frame: usize,
    /// Uniform timestamp jitter, as a fraction of the frame interval (0 = evenly spaced).
    pub time_jitter: f64,
    /// Amplitude of the speed oscillation around 10 m/s (m/s, 0 = constant speed).
    pub speed_variation_m_s: f64,
}

impl Default for VehicleOptions {
    fn default() -> Self {
        VehicleOptions {
            frames: 120,
            fps: 10.0,
            points: 600,
            sparse: false,
            sparse_points_per_frame: 6,
            time_jitter: 0.0,
            speed_variation_m_s: 0.0,
        }
    }
}

const SPEED_M_S: f64 = 10.0;
const SPEED_PERIOD_S: f64 = 7.0;
const ROAD_RADIUS_M: f64 = 250.0;
const CAMERA_HEIGHT_M: f64 = 1.5;
const MAX_RANGE_M: f64 = 60.0;
const WIDTH: u32 = 1280;
const HEIGHT: u32 = 720;

/// Position on the road and heading after driving `s` metres.
fn road(s: f64) -> (Vector3<f64>, f64) {
    let angle = s / ROAD_RADIUS_M;
    // Turning left (north) along a circle centred at (0, R).
    let p = Vector3::new(
        ROAD_RADIUS_M * angle.sin(),
        ROAD_RADIUS_M * (1.0 - angle.cos()),
        CAMERA_HEIGHT_M,
    );
    (p, angle)
}

/// Distance driven after `t` seconds: `∫ 10 + A cos(2π t / T) dt`.
fn distance(t: f64, speed_variation: f64) -> f64 {
    let w = std::f64::consts::TAU / SPEED_PERIOD_S;
    SPEED_M_S * t + speed_variation / w * (w * t).sin()
}

/// True `cam_from_world` at time `t`.
fn pose_at(t: f64, speed_variation: f64) -> Result<Pose> {
    let (center, heading) = road(distance(t, speed_variation));
    let pan = 12.0_f64.to_radians() * (std::f64::consts::TAU * t / 6.0).sin();
    let pitch = 1.0_f64.to_radians() * (std::f64::consts::TAU * t / 1.7).sin();
    let roll = 0.5_f64.to_radians() * (std::f64::consts::TAU * t / 2.3).sin();
    let yaw = heading + pan;
    let forward = Vector3::new(
        yaw.cos() * pitch.cos(),
        yaw.sin() * pitch.cos(),
        pitch.sin(),
    );
    let level = look_at(&center, &(center + forward), &-Vector3::z())?;
    // Roll about the optical axis, applied in the camera frame.
    let r = UnitQuaternion::from_scaled_axis(Vector3::z() * roll);
    Ok(Pose::new(r, Vector3::zeros()) * level)
}

pub(super) fn generate(
    o: &VehicleOptions,
    options: &SimOptions,
    rng: &mut ChaCha8Rng,
) -> Result<Scene> {
    check(o)?;
    let camera = SimCamera {
        name: "cam".into(),
        width: WIDTH,
        height: HEIGHT,
        camera: Camera::from_name_and_params(
            "brown",
            &[900.0, 900.0, 639.5, 359.5, -0.05, 0.01, 0.0, 0.0, 0.0],
            WIDTH,
            HEIGHT,
            None,
        )?,
        rig_from_camera: Pose::identity(),
        exterior: None,
    };
    let length = distance(o.frames as f64 / o.fps, o.speed_variation_m_s) + 40.0;
    let points = roadside_points(o.points, length, rng);
    let frames = drive(o, options, &camera, &points, rng)?;
    let initial = InitialGuess {
        rig_from_world: frames
            .iter()
            .map(|f| perturbed_pose(&f.rig_from_world, rng))
            .collect(),
        cameras: vec![camera.camera],
        points: points
            .iter()
            .map(|(_, p)| p + Vector3::new(gauss(rng), gauss(rng), gauss(rng)) * 0.3)
            .collect(),
    };
    Ok(Scene {
        preset: "vehicle",
        seed: options.seed,
        noise_px: options.noise_px,
        units: "m".into(),
        targets: vec![SimTarget::Static {
            name: "scene".into(),
        }],
        cameras: vec![camera],
        frames,
        points,
        initial: Some(initial),
    })
}

/// The options' ranges.
fn check(o: &VehicleOptions) -> Result<()> {
    if o.frames < 2
        || !(o.fps.is_finite() && o.fps > 0.0)
        || o.points == 0
        || !(0.0..0.5).contains(&o.time_jitter)
        || !(0.0..SPEED_M_S).contains(&o.speed_variation_m_s)
    {
        return Err(Error::Invalid(format!(
            "vehicle preset needs ≥ 2 frames, fps > 0, ≥ 1 point, 0 ≤ time-jitter < 0.5 and 0 ≤ speed-variation < {SPEED_M_S} m/s (got {} frames, fps {}, {} points, jitter {}, speed variation {})",
            o.frames, o.fps, o.points, o.time_jitter, o.speed_variation_m_s
        )));
    }
    Ok(())
}

/// `n` points beside the road over its first `length` metres, 5–25 m to either side and up
/// to 8 m high.
fn roadside_points(n: usize, length: f64, rng: &mut ChaCha8Rng) -> Vec<(u32, Vector3<f64>)> {
    let mut points = Vec::with_capacity(n);
    for id in 0..n {
        let (on_road, heading) = road(uniform(rng, -5.0, length));
        let side = if uniform(rng, 0.0, 1.0) < 0.5 {
            -1.0
        } else {
            1.0
        };
        let lateral = side * uniform(rng, 5.0, 25.0);
        let normal = Vector3::new(-heading.sin(), heading.cos(), 0.0);
        let mut p = on_road + normal * lateral;
        p.z = uniform(rng, 0.0, 8.0);
        points.push((id as u32, p));
    }
    points
}

/// The frames of the drive: each frame's (jittered) time and pose, and the noisy
/// observations of the points in range (all of them, or the tracked subset with
/// `o.sparse`).
fn drive(
    o: &VehicleOptions,
    options: &SimOptions,
    camera: &SimCamera,
    points: &[(u32, Vector3<f64>)],
    rng: &mut ChaCha8Rng,
) -> Result<Vec<SimFrame>> {
    let mut frames = Vec::with_capacity(o.frames);
    let mut tracked: Vec<u32> = Vec::new();
    for i in 0..o.frames {
        let jitter = if o.time_jitter > 0.0 {
            uniform(rng, -o.time_jitter, o.time_jitter)
        } else {
            0.0
        };
        let t = (i as f64 + if i == 0 { 0.0 } else { jitter }) / o.fps;
        let pose = pose_at(t, o.speed_variation_m_s)?;
        let visible: Vec<(u32, Vector2<f64>)> = points
            .iter()
            .filter(|(_, p)| (pose.transform_point(p)).z < MAX_RANGE_M)
            .filter_map(|(id, p)| project_in_image(camera, &pose, p, 2.0).map(|uv| (*id, uv)))
            .collect();
        let chosen = if o.sparse {
            sparse_tracks(o, i, visible, &mut tracked, rng)
        } else {
            visible
        };
        let observed = chosen
            .into_iter()
            .map(|(id, uv)| (id, add_noise(uv, options.noise_px, rng)))
            .collect();
        frames.push(SimFrame {
            id: format!("{i:04}"),
            time: Some(t),
            rig_from_world: pose,
            views: vec![SimView {
                camera: 0,
                target: 0,
                points: observed,
            }],
        });
    }
    Ok(frames)
}

/// The observations of frame `i` under `--sparse`: `tracked` keeps up to
/// `o.sparse_points_per_frame` tracks alive (lost ones replaced by fresh visible points in
/// random order); every 11th frame (from the 5th) observes one track and every 7th (from the
/// 3rd) two, the others surviving it.
fn sparse_tracks(
    o: &VehicleOptions,
    i: usize,
    visible: Vec<(u32, Vector2<f64>)>,
    tracked: &mut Vec<u32>,
    rng: &mut ChaCha8Rng,
) -> Vec<(u32, Vector2<f64>)> {
    let quota = if i % 11 == 5 {
        1
    } else if i % 7 == 3 {
        2
    } else {
        o.sparse_points_per_frame
    };
    tracked.retain(|id| visible.iter().any(|(v, _)| v == id));
    let mut fresh: Vec<u32> = visible
        .iter()
        .map(|(id, _)| *id)
        .filter(|id| !tracked.contains(id))
        .collect();
    fresh.shuffle(rng);
    while tracked.len() < o.sparse_points_per_frame {
        match fresh.pop() {
            Some(id) => tracked.push(id),
            None => break,
        }
    }
    visible
        .into_iter()
        .filter(|(id, _)| tracked[..quota.min(tracked.len())].contains(id))
        .collect()
}

/// `pose` with its rotation perturbed by 0.5° and its centre by 0.2 m (per axis, Gaussian):
/// the initial guess of a frame.
fn perturbed_pose(pose: &Pose, rng: &mut ChaCha8Rng) -> Pose {
    let dr = UnitQuaternion::from_scaled_axis(
        Vector3::new(gauss(rng), gauss(rng), gauss(rng)) * 0.5_f64.to_radians(),
    );
    let rotation = dr * pose.rotation;
    let center =
        pose.inverse().translation + Vector3::new(gauss(rng), gauss(rng), gauss(rng)) * 0.2;
    Pose::new(rotation, -(rotation * center))
}
