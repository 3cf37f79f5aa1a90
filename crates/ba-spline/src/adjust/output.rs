//! The outputs of an adjusted trajectory: the `bacal.trajectory/1` document, TUM text and the
//! adjusted points as `bacal.points/1` (the bytes; the caller writes them, e.g. through
//! [`ba_core::io::commit`]).
//!
//! TUM (the TUM RGB-D benchmark's trajectory format): one line per pose,
//! `time tx ty tz qx qy qz qw`, seconds, the data's length unit and a unit quaternion with the
//! scalar *last*, describing **`world_from_camera`** — the camera's position `t` and
//! orientation in the world, the inverse of bacal's `cam_from_world`. Lines starting with `#`
//! are comments.

use std::fmt::Write as _;

use ba_core::geometry::Pose;
use ba_core::io::json::{number, numbers};
use ba_core::io::points::{PointCloud, ReconstructedPoint};
use ba_core::io::pose;
use ba_core::{Error, Result};
use nalgebra::{UnitQuaternion, Vector3};
use serde_json::{Map, Value, json};

use super::{Adjusted, Loaded, MovingCamera, Trajectory};
use crate::knots::UniformKnots;

/// The `"format"` of trajectory documents.
pub const FORMAT: &str = "bacal.trajectory/1";

/// A pose at a time.
pub struct TimedPose {
    /// Seconds.
    pub time_s: f64,
    /// `cam_from_world`.
    pub cam_from_world: Pose,
}

/// Checks the number of samples of `duration_s` seconds at `rate` Hz against the memory budget
/// ([`ba_core::limits`]): a pose (64 bytes), its TUM line and its JSON value, ~500 bytes a
/// sample (measured).
fn check_samples(duration_s: f64, rate: f64) -> Result<(), ba_core::Error> {
    let span = duration_s * rate + 1e-9;
    ba_core::limits::check(
        format!(
            "samples of {} s at {} Hz",
            ba_core::error::show_number(duration_s),
            ba_core::error::show_number(rate)
        ),
        if span < 1.8e19 {
            span as u64 + 1
        } else {
            u64::MAX
        },
        512,
    )
    .map_err(|e| ba_core::Error::invalid_argument("--rate", e.to_string()))
}

/// Checks `--rate` against the time range of all frames before any solve.
pub fn check_rate(data: &MovingCamera, rate: f64) -> Result<(), ba_core::Error> {
    let times = data.frames.iter().filter_map(|f| f.time_s);
    let (lo, hi) = times.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), t| {
        (lo.min(t), hi.max(t))
    });
    if hi >= lo {
        check_samples(hi - lo, rate)?;
    }
    Ok(())
}

/// The poses at `rate_hz` over the time range of the estimated frames (from the first, every
/// `1/rate` s, up to the last), or at the frame times (estimated frames only) without a rate.
/// Errors when a frame has no time.
pub fn sampled_poses(
    data: &MovingCamera,
    trajectory: &Trajectory,
    rate_hz: Option<f64>,
) -> Result<Vec<TimedPose>> {
    let mut times = Vec::with_capacity(data.frames.len());
    for f in &data.frames {
        match f.time_s {
            Some(t) => times.push(t),
            None => {
                return Err(Error::invalid_argument(
                    "--tum and --rate",
                    format!("need a time for every frame; frame \"{}\" has none", f.name),
                ));
            }
        }
    }
    let mut at_frames = Vec::new();
    for (k, &t) in times.iter().enumerate() {
        if let Some(p) = trajectory.frame_pose(k, Some(t))? {
            at_frames.push(TimedPose {
                time_s: t,
                cam_from_world: p,
            });
        }
    }
    let Some(rate) = rate_hz else {
        return Ok(at_frames);
    };
    let (Some(first), Some(last)) = (at_frames.first(), at_frames.last()) else {
        return Err(Error::NoResult("no frame was estimated".into()));
    };
    let (first, last) = (first.time_s, last.time_s);
    let span = (last - first) * rate + 1e-9;
    check_samples(last - first, rate)?;
    let n = span.floor() as usize + 1;
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let t = first + i as f64 / rate;
        out.push(TimedPose {
            time_s: t,
            cam_from_world: trajectory
                .pose_at(t, &times)
                .map_err(|e| e.during(format!("the pose at {t} s")))?,
        });
    }
    Ok(out)
}

/// The TUM text of `poses` (see the module doc).
pub fn tum_text(poses: &[TimedPose], model: &str) -> String {
    let mut s =
        format!("# bacal {model} trajectory: world_from_camera\n# time tx ty tz qx qy qz qw\n");
    for p in poses {
        let w = p.cam_from_world.inverse();
        let q = w.rotation;
        let t = w.translation;
        let _ = writeln!(
            s,
            "{:.9} {:.9} {:.9} {:.9} {:.12} {:.12} {:.12} {:.12}",
            p.time_s, t.x, t.y, t.z, q.i, q.j, q.k, q.w
        );
    }
    s
}

/// `[{"time": t_k, key: value(item_k)}]` for controls on `knots`, `t_k` the time of control
/// `k`'s largest weight; `name k` in error messages.
fn timed_controls<T>(
    knots: &UniformKnots,
    items: &[T],
    name: &str,
    key: &str,
    value: impl Fn(&T, &dyn Fn() -> String) -> Result<Value>,
) -> Result<Value> {
    let list = items
        .iter()
        .enumerate()
        .map(|(k, item)| {
            let what = || format!("{name} {k}");
            let mut entry = Map::new();
            entry.insert("time".into(), number(knots.control_time(k), &what)?);
            entry.insert(key.into(), value(item, &what)?);
            Ok(Value::Object(entry))
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(Value::Array(list))
}

fn pose_value(p: &Pose, what: &dyn Fn() -> String) -> Result<Value> {
    pose::write(p, what)
}

/// The `bacal.trajectory/1` document of an adjustment (its format is specified in
/// `docs/FORMATS.md`): the camera, the trajectory's own parameters, the frames, the samples at
/// a rate (if given), the points, the warnings and `summary` (a `bacal.solve-summary/1`).
pub fn trajectory_value(
    loaded: &Loaded,
    adjusted: &Adjusted,
    samples: Option<(f64, &[TimedPose])>,
    summary: Value,
) -> Result<Value> {
    let data = &loaded.data;
    let solution = &adjusted.solution;
    let mut root = Map::new();
    root.insert("format".into(), FORMAT.into());
    root.insert("model".into(), adjusted.problem.model.name().into());
    if let Some(u) = &loaded.units {
        root.insert("units".into(), u.clone().into());
    }
    root.insert("camera".into(), camera_value(loaded, adjusted)?);
    insert_trajectory(&mut root, &solution.trajectory)?;
    root.insert("frames".into(), frames_value(data, adjusted)?);
    if let Some((rate, poses)) = samples {
        let list = poses
            .iter()
            .map(|p| {
                let what = || format!("sample at {} s", p.time_s);
                Ok(json!({"time": number(p.time_s, &what)?, "cam_from_world": pose_value(&p.cam_from_world, &what)?}))
            })
            .collect::<Result<Vec<_>>>()?;
        root.insert(
            "samples".into(),
            json!({"rate_hz": number(rate, &|| "rate".into())?, "poses": list}),
        );
    }
    let mut points = Map::new();
    for (p, x) in data.points.iter().zip(&solution.points) {
        if let Some(x) = x {
            points.insert(
                p.id.to_string(),
                numbers(x.as_slice(), &|| format!("point {}", p.id))?,
            );
        }
    }
    root.insert("points".into(), Value::Object(points));
    root.insert("warnings".into(), json!(adjusted.warnings));
    root.insert("summary".into(), summary);
    Ok(Value::Object(root))
}

/// `"camera"`: name, size, model and intrinsics.
fn camera_value(loaded: &Loaded, adjusted: &Adjusted) -> Result<Value> {
    let camera = adjusted.solution.camera;
    let mut intrinsics = Map::new();
    for (n, v) in camera.param_names().iter().zip(camera.params()) {
        intrinsics.insert((*n).to_string(), number(v, &|| "intrinsics".into())?);
    }
    let mut cam = Map::new();
    cam.insert("name".into(), loaded.camera_name.clone().into());
    if let Some((w, h)) = loaded.size {
        cam.insert("width".into(), w.into());
        cam.insert("height".into(), h.into());
    }
    cam.insert("model".into(), camera.model_name().into());
    cam.insert("intrinsics".into(), Value::Object(intrinsics));
    Ok(Value::Object(cam))
}

/// The model's own fields: knots and controls of a B-spline, coefficients of the natural
/// spline, nothing for per-frame poses.
fn insert_trajectory(root: &mut Map<String, Value>, trajectory: &Trajectory) -> Result<()> {
    match trajectory {
        Trajectory::BSpline(s) => {
            let (rk, pk) = (s.rotation_knots(), s.position_knots());
            root.insert(
                "knot_spacing_s".into(),
                number(rk.dt(), &|| "spacing".into())?,
            );
            root.insert("t0".into(), number(rk.t0(), &|| "t0".into())?);
            root.insert(
                "position_knot_spacing_s".into(),
                number(pk.dt(), &|| "position spacing".into())?,
            );
            root.insert(
                "position_t0".into(),
                number(pk.t0(), &|| "position t0".into())?,
            );
            if let Some(controls) = s.controls() {
                let list = timed_controls(rk, &controls, "control", "cam_from_world", pose_value)?;
                root.insert("controls".into(), list);
            }
            let rotation = |q: &UnitQuaternion<f64>, what: &dyn Fn() -> String| {
                numbers(&[q.w, q.i, q.j, q.k], what)
            };
            let list = timed_controls(rk, s.rotations(), "control rotation", "rotation", rotation)?;
            root.insert("rotation_controls".into(), list);
            let centre = |c: &Vector3<f64>, what: &dyn Fn() -> String| numbers(c.as_slice(), what);
            let list = timed_controls(pk, s.centres(), "control centre", "centre", centre)?;
            root.insert("position_controls".into(), list);
        }
        Trajectory::NaturalSpline { spline, t0_s, dt_s } => {
            root.insert("t0".into(), number(*t0_s, &|| "t0".into())?);
            root.insert(
                "frame_spacing_s".into(),
                number(*dt_s, &|| "spacing".into())?,
            );
            root.insert(
                "coefficients".into(),
                numbers(spline.coefficients(), &|| "coefficients".into())?,
            );
        }
        Trajectory::PerFrame(_) => {}
    }
    Ok(())
}

/// `"frames"`: id, time, pose (or `"excluded"`), points and RMS of every frame.
fn frames_value(data: &MovingCamera, adjusted: &Adjusted) -> Result<Value> {
    let solution = &adjusted.solution;
    let per_frame = solution.per_frame_reprojection(data)?;
    let counts = data.points_per_frame();
    let mut frames = Vec::with_capacity(data.frames.len());
    for (k, f) in data.frames.iter().enumerate() {
        let what = || format!("frame {}", f.name);
        let mut m = Map::new();
        m.insert("id".into(), f.name.clone().into());
        if let Some(t) = f.time_s {
            m.insert("time".into(), number(t, &what)?);
        }
        match solution.trajectory.frame_pose(k, f.time_s)? {
            Some(p) => {
                m.insert("cam_from_world".into(), pose_value(&p, &what)?);
            }
            None => {
                m.insert("excluded".into(), true.into());
            }
        }
        m.insert("points".into(), counts[k].into());
        if per_frame[k].count > 0 {
            m.insert("rms_px".into(), number(per_frame[k].rms_px, &what)?);
        }
        frames.push(Value::Object(m));
    }
    Ok(Value::Array(frames))
}

/// The adjusted points as `bacal.points/1` in the world frame, with each point's RMS and
/// number of views.
pub fn points_cloud(loaded: &Loaded, adjusted: &Adjusted) -> Result<PointCloud> {
    let data = &loaded.data;
    let per_point = adjusted.solution.per_point_reprojection(data)?;
    let points = data
        .points
        .iter()
        .zip(&adjusted.solution.points)
        .zip(&per_point)
        .filter_map(|((p, x), r)| {
            x.map(|xyz| ReconstructedPoint {
                frame: loaded.target_name.clone(),
                id: p.id,
                xyz,
                cov: None,
                rms_px: (r.count > 0).then_some(r.rms_px),
                views: r.count as u32,
                ray_angle_deg: None,
            })
        })
        .collect();
    Ok(PointCloud {
        units: loaded.units.clone(),
        frame: "world".into(),
        points,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::adjust::Intrinsics;
    use ba_core::camera::Camera;

    #[test]
    fn tum_lines_are_world_from_camera_with_the_scalar_last() {
        // The camera 2 units along +x of the world, rotated 90° about z.
        let q = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2);
        let cam_from_world = Pose::new(q, Vector3::new(2.0, 0.0, 0.0)).inverse();
        let text = tum_text(
            &[TimedPose {
                time_s: 0.5,
                cam_from_world,
            }],
            "per-frame",
        );
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], "# bacal per-frame trajectory: world_from_camera");
        let v: Vec<f64> = lines[2].split(' ').map(|x| x.parse().unwrap()).collect();
        assert_eq!(v.len(), 8);
        assert!((v[0] - 0.5).abs() < 1e-12);
        // The camera centre in the world, then the inverse rotation (qx qy qz qw).
        assert!((v[1] - 2.0).abs() < 1e-9 && v[2].abs() < 1e-9 && v[3].abs() < 1e-9);
        let h = std::f64::consts::FRAC_1_SQRT_2;
        assert!(v[4].abs() < 1e-12 && v[5].abs() < 1e-12);
        assert!(
            (v[6] - h).abs() < 1e-12 && (v[7] - h).abs() < 1e-12,
            "{v:?}"
        );
    }

    #[test]
    fn held_intrinsics_are_named_by_the_model() {
        let cam =
            Camera::from_name_and_params("pinhole", &[500.0, 500.0, 320.0, 240.0], 640, 480, None)
                .unwrap();
        let held = ["cy".to_string(), "fx".to_string()];
        assert_eq!(
            Intrinsics::refine_holding(&held, &cam, "--fix-intrinsics").unwrap(),
            Intrinsics::Refine { fixed: vec![3, 0] }
        );
        let err = Intrinsics::refine_holding(&["k9".into()], &cam, "--fix-intrinsics").unwrap_err();
        assert_eq!(
            err.to_string(),
            "--fix-intrinsics: `k9` is not a parameter of the pinhole model (fx, fy, cx, cy)"
        );
    }
}
