//! Reading a moving-camera problem into a [`MovingCamera`]: `bacal.observations/1` with a
//! `"scene"` target ([`MovingCamera::from_observations`]) or a libmv camera track
//! ([`MovingCamera::from_libmv`]), with its start and intrinsics (a `bacal.truth/1` or
//! `bacal.trajectory/1` start, [`ba_core::io::truth`]; a `bacal.calibration/1`) and its truth
//! ([`truth_poses`]).
//!
//! Cameras are looked up by name in every file ([`ba_core::io::truth::Truth::camera`],
//! [`calibration_camera`]): a file with one camera serves any name; with several, the one of
//! the problem's camera name, else an error naming the cameras.

use std::collections::HashMap;
use std::path::Path;

use ba_core::camera::Camera;
use ba_core::geometry::Pose;
use ba_core::io::libmv::{self, LibmvProblem, MarkerSpace};
use ba_core::io::observations::{self, Observations, TargetKind};
use ba_core::io::truth::{self, Truth};
use ba_core::triangulation::{Ray, midpoint};
use ba_core::{Error, Result};
use nalgebra::{Vector2, Vector3};

use super::data::{FrameData, MovingCamera, Observation, PointData};

/// What kind of file a problem is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InputKind {
    /// `bacal.observations/1` JSON.
    Observations,
    /// A libmv camera-track problem (binary).
    Libmv,
    /// Anything else (e.g. a BAL problem, which has no frame times).
    Other,
}

/// Sniffs a problem file: `.json` or a leading `{` is observations, `.bin` or the libmv header
/// (`v`/`V` then `P`/`N`) is libmv. Reads at most 64 bytes.
pub fn kind(path: &Path) -> InputKind {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("json") => return InputKind::Observations,
        Some("bin") => return InputKind::Libmv,
        _ => {}
    }
    // Only the first bytes: a BAL problem can be hundreds of megabytes.
    let mut bytes = Vec::with_capacity(64);
    let read = std::fs::File::open(path)
        .and_then(|f| std::io::Read::read_to_end(&mut std::io::Read::take(f, 64), &mut bytes));
    if read.is_err() {
        return InputKind::Other;
    }
    let first = bytes.iter().find(|b| !b.is_ascii_whitespace());
    if first == Some(&b'{') {
        return InputKind::Observations;
    }
    if matches!(bytes.first(), Some(b'v' | b'V')) && matches!(bytes.get(1), Some(b'P' | b'N')) {
        return InputKind::Libmv;
    }
    InputKind::Other
}

/// A problem with what its outputs need to name things.
#[derive(Debug, Clone)]
pub struct Loaded {
    /// The problem.
    pub data: MovingCamera,
    /// Length units (observations' `"units"`), if known.
    pub units: Option<String>,
    /// The camera's name.
    pub camera_name: String,
    /// Image size, when known.
    pub size: Option<(u32, u32)>,
    /// The scene target's name.
    pub target_name: String,
}

/// Options of [`load`].
#[derive(Debug, Clone, Copy, Default)]
pub struct LoadOptions<'a> {
    /// The start: a `bacal.truth/1` (e.g. `initial.json`) or `bacal.trajectory/1`.
    pub initial: Option<&'a Path>,
    /// Intrinsics from a `bacal.calibration/1` (they override the start's).
    pub calibration: Option<&'a Path>,
    /// Frame rate of a libmv track (default [`LIBMV_DEFAULT_FPS`]).
    pub fps: Option<f64>,
}

/// Default frame rate of libmv problems (frame `i` at `i / 24` s).
pub const LIBMV_DEFAULT_FPS: f64 = 24.0;

/// Reads the problem at `path` (of `kind`, [`kind`]).
pub fn load(path: &Path, kind: InputKind, options: &LoadOptions<'_>) -> Result<Loaded> {
    match kind {
        InputKind::Libmv => {
            let fps = options.fps.unwrap_or(LIBMV_DEFAULT_FPS);
            if !(fps.is_finite() && fps > 0.0) {
                return Err(Error::Invalid(format!(
                    "--fps must be a finite number > 0, got {fps}"
                )));
            }
            let problem = libmv::read_file(path)?;
            let mut loaded = MovingCamera::from_libmv(&problem, path, fps)?;
            if let Some(initial) = options.initial {
                let start = truth::read_file(initial)?;
                loaded
                    .data
                    .apply_start(&start, &loaded.camera_name, initial)?;
            }
            if let Some(cal) = options.calibration {
                loaded.data.camera = calibration_camera(cal, &loaded.camera_name)?;
            }
            Ok(loaded)
        }
        _ => {
            let obs = observations::read_file(path)?;
            if obs.cameras.len() != 1 {
                return Err(Error::Invalid(format!(
                    "{}: a moving-camera adjustment takes one camera, the observations have {} \
                     ({}); rigs are not supported",
                    path.display(),
                    obs.cameras.len(),
                    obs.cameras
                        .iter()
                        .map(|c| c.name.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                )));
            }
            let name = &obs.cameras[0].name;
            let start = match options.initial {
                Some(p) => truth::read_file(p)?,
                None => Truth::default(),
            };
            let camera = match (options.calibration, start.camera(name)) {
                (Some(cal), _) => calibration_camera(cal, name)?,
                (None, Some(c)) => *c,
                (None, None) => return Err(no_intrinsics(name, &start)),
            };
            MovingCamera::from_observations(&obs, path, &start, camera)
        }
    }
}

fn no_intrinsics(name: &str, start: &Truth) -> Error {
    let names = start.camera_names();
    if names.len() > 1 {
        return Error::Invalid(format!(
            "no intrinsics for camera \"{name}\": the start has cameras {} but none called \
             \"{name}\"; give --calibration CAL.json (bacal.calibration/1)",
            names.join(", ")
        ));
    }
    Error::Invalid(format!(
        "no intrinsics for camera \"{name}\": give --calibration CAL.json (bacal.calibration/1) \
         or --initial FILE with a camera (bacal.truth/1, e.g. the initial.json of bacal \
         simulate)"
    ))
}

/// The camera called `name` of a `bacal.calibration/1` file (its only camera whatever its name;
/// with several, the one called `name`).
pub fn calibration_camera(path: &Path, name: &str) -> Result<Camera> {
    let calibration = ba_core::io::calibration::read_file(path)?;
    let c = match calibration.camera(name) {
        Some(c) => c,
        None if calibration.cameras.len() == 1 => &calibration.cameras[0],
        None if calibration.cameras.is_empty() => {
            return Err(Error::Invalid(format!("{}: no camera", path.display())));
        }
        None => {
            return Err(Error::Invalid(format!(
                "{}: no camera \"{name}\" (the calibration has {})",
                path.display(),
                calibration
                    .cameras
                    .iter()
                    .map(|c| c.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            )));
        }
    };
    let values: Vec<f64> = c.intrinsics.values().copied().collect();
    Camera::from_name_and_params(
        &c.model,
        &values,
        c.width,
        c.height,
        c.constants.get("pixel_size").copied(),
    )
    .map_err(|e| e.during(format!("the camera of {}", path.display())))
}

impl MovingCamera {
    /// The problem of a `bacal.observations/1` document (read from `path`, named in messages)
    /// with one camera whose views all see one `"scene"` target: frames in file order with
    /// their times, starting poses from `start` (every frame needs one), points started at
    /// `start`'s, else the target's coordinates, else intersected from their rays
    /// ([`MovingCamera::triangulate_missing`]).
    pub fn from_observations(
        obs: &Observations,
        path: &Path,
        start: &Truth,
        camera: Camera,
    ) -> Result<Loaded> {
        let spec = obs
            .cameras
            .first()
            .ok_or_else(|| Error::Invalid(format!("{}: no camera", path.display())))?;
        let mut scene: Option<usize> = None;
        let mut ids: Vec<u32> = Vec::new();
        let mut index: HashMap<u32, usize> = HashMap::new();
        let mut observations = Vec::new();
        for (f, frame) in obs.frames.iter().enumerate() {
            for (v, view) in frame.views.iter().enumerate() {
                let target = view.target.map(|t| t.index());
                let is_scene =
                    target.is_some_and(|t| matches!(obs.targets[t].kind, TargetKind::Scene(_)));
                if !is_scene {
                    return Err(Error::Invalid(format!(
                        "{}: frames[{f}].views[{v}] (frame \"{}\") does not view a \"scene\" \
                         target; a moving-camera adjustment needs static unknown points shared \
                         across frames (target type \"scene\")",
                        path.display(),
                        frame.id
                    )));
                }
                if let (Some(s), Some(t)) = (scene, target)
                    && s != t
                {
                    return Err(Error::Invalid(format!(
                        "{}: frames view two scene targets (\"{}\" and \"{}\"); use one",
                        path.display(),
                        obs.targets[s].name,
                        obs.targets[t].name
                    )));
                }
                scene = target;
                for p in &view.points {
                    let point = *index.entry(p.id.0).or_insert_with(|| {
                        ids.push(p.id.0);
                        ids.len() - 1
                    });
                    observations.push(Observation {
                        frame: f,
                        point,
                        uv_px: p.uv_px,
                        sigma_px: view.sigma_px_or_default(),
                    });
                }
            }
        }
        let target_name = scene.map_or("scene".to_string(), |s| obs.targets[s].name.clone());
        let scene_points: HashMap<u32, Vector3<f64>> = match scene.map(|s| &obs.targets[s].kind) {
            Some(TargetKind::Scene(points)) => points.iter().map(|(id, x)| (id.0, *x)).collect(),
            _ => HashMap::new(),
        };
        let mut missing = Vec::new();
        let frames: Vec<FrameData> = obs
            .frames
            .iter()
            .map(|f| {
                let pose = start.frames.get(&f.id).copied();
                if pose.is_none() {
                    missing.push(f.id.clone());
                }
                FrameData {
                    name: f.id.clone(),
                    time_s: f.time_s,
                    cam_from_world: pose.unwrap_or_else(Pose::identity),
                }
            })
            .collect();
        if !missing.is_empty() {
            let shown: Vec<&str> = missing.iter().take(6).map(String::as_str).collect();
            return Err(Error::Invalid(format!(
                "no starting pose for {} of {} frames ({}{}): give --initial FILE with a \
                 \"rig_from_world\" (or \"cam_from_world\") pose for every frame id",
                missing.len(),
                frames.len(),
                shown.join(", "),
                if missing.len() > 6 { ", …" } else { "" }
            )));
        }
        let mut data = MovingCamera {
            camera,
            frames,
            points: ids
                .iter()
                .map(|&id| PointData {
                    id,
                    xyz: start
                        .points
                        .get(&id)
                        .or(scene_points.get(&id))
                        .copied()
                        .unwrap_or_else(|| Vector3::new(f64::NAN, f64::NAN, f64::NAN)),
                })
                .collect(),
            observations,
        };
        data.triangulate_missing();
        Ok(Loaded {
            data,
            units: obs.units.clone(),
            camera_name: spec.name.clone(),
            size: Some((spec.width, spec.height)),
            target_name,
        })
    }

    /// The problem of a libmv camera track (read from `path`, named in messages) in pixel
    /// markers: its brown intrinsics, frames in increasing image id at `image / fps` seconds,
    /// the stored poses and points as the start. The camera is named `camera`, the target
    /// `tracks`; the image size is `2 c + 1`.
    pub fn from_libmv(problem: &LibmvProblem, path: &Path, fps: f64) -> Result<Loaded> {
        if problem.marker_space == MarkerSpace::Normalized {
            return Err(Error::Invalid(format!(
                "{}: markers in normalized coordinates ('N') are not supported; bacal adjusts \
                 pixel markers ('P')",
                path.display()
            )));
        }
        let k = problem.intrinsics;
        let camera = Camera::from_name_and_params(
            "brown",
            &[
                k.focal_px, k.focal_px, k.cx, k.cy, k.k1, k.k2, k.k3, k.p1, k.p2,
            ],
            0,
            0,
            None,
        )
        .map_err(|e| e.during(format!("the intrinsics of {}", path.display())))?;
        // Frames in increasing image id, at image / fps seconds.
        let mut order: Vec<usize> = (0..problem.cameras.len()).collect();
        order.sort_by_key(|&i| problem.cameras[i].image);
        let mut frame_of = vec![0; problem.cameras.len()];
        for (f, &i) in order.iter().enumerate() {
            frame_of[i] = f;
        }
        let frames = order
            .iter()
            .map(|&i| {
                let c = &problem.cameras[i];
                FrameData {
                    name: c.image.to_string(),
                    time_s: Some(f64::from(c.image) / fps),
                    cam_from_world: c.cam_from_world,
                }
            })
            .collect();
        let (markers, _skipped) = problem.resolve_markers();
        let observations = markers
            .iter()
            .map(|m| Observation {
                frame: frame_of[m.camera],
                point: m.point,
                uv_px: m.xy,
                sigma_px: 1.0,
            })
            .collect();
        let points = problem
            .points
            .iter()
            .map(|p| PointData {
                id: p.track,
                xyz: p.xyz,
            })
            .collect();
        Ok(Loaded {
            data: MovingCamera {
                camera,
                frames,
                points,
                observations,
            },
            units: None,
            camera_name: "camera".into(),
            size: Some((
                (2.0 * k.cx + 1.0).round() as u32,
                (2.0 * k.cy + 1.0).round() as u32,
            )),
            target_name: "tracks".into(),
        })
    }

    /// Replaces the start by `start`'s poses and points (where it has them) and its camera
    /// called `camera_name`, if any. `path` names `start` in the error when it has neither
    /// frames nor points.
    pub fn apply_start(&mut self, start: &Truth, camera_name: &str, path: &Path) -> Result<()> {
        for f in &mut self.frames {
            if let Some(p) = start.frames.get(&f.name) {
                f.cam_from_world = *p;
            }
        }
        for p in &mut self.points {
            if let Some(x) = start.points.get(&p.id) {
                p.xyz = *x;
            }
        }
        if let Some(c) = start.camera(camera_name) {
            self.camera = *c;
        }
        if start.frames.is_empty() && start.points.is_empty() {
            return Err(Error::Invalid(format!(
                "{}: no frames or points to start from",
                path.display()
            )));
        }
        Ok(())
    }

    /// Points without a (finite) start are intersected from their observing rays under the
    /// start poses (least-squares ray intersection). A point seen in a single frame is left at
    /// the origin (the adjustment excludes it); one whose rays cannot be intersected keeps NaN
    /// and is refused by [`MovingCamera::validate`] with its id.
    pub fn triangulate_missing(&mut self) {
        let mut rays: HashMap<usize, Vec<Ray>> = HashMap::new();
        for o in &self.observations {
            if self.points[o.point].xyz.iter().all(|v| v.is_finite()) {
                continue;
            }
            let pose = &self.frames[o.frame].cam_from_world;
            let Some(ray) = self.camera.unproject(&Vector2::new(o.uv_px.x, o.uv_px.y)) else {
                continue;
            };
            let world_from_cam = pose.inverse();
            rays.entry(o.point).or_default().push(Ray {
                origin: world_from_cam.translation,
                direction: (world_from_cam.rotation * ray).normalize(),
            });
        }
        for (p, r) in rays {
            if r.len() < 2 {
                self.points[p].xyz = Vector3::zeros();
            } else if let Ok(x) = midpoint::intersect_rays(&r) {
                self.points[p].xyz = x.point;
            }
        }
    }
}

/// The true `cam_from_world` of every frame of `data`, by frame name, from the truth file at
/// `path` (`bacal.truth/1`).
pub fn truth_poses(data: &MovingCamera, path: &Path) -> Result<Vec<Pose>> {
    let truth = truth::read_file(path)?;
    data.frames
        .iter()
        .map(|f| {
            truth.frames.get(&f.name).copied().ok_or_else(|| {
                Error::Invalid(format!(
                    "{}: no pose for frame \"{}\"",
                    path.display(),
                    f.name
                ))
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    const OBS: &str = r#"{"format": "bacal.observations/1", "units": "m",
        "targets": {"scene": {"type": "scene"}},
        "cameras": {"cam": {"width": 640, "height": 480}},
        "frames": [
          {"id": "0", "time": 0.0, "views": [{"camera": "cam", "target": "scene",
            "points": [[1, 300.0, 200.0], [2, 340.0, 260.0]]}]},
          {"id": "1", "time": 0.1, "views": [{"camera": "cam", "target": "scene",
            "points": [[1, 290.0, 200.0], [2, 330.0, 260.0]]}]}]}"#;

    fn pinhole(f: f64) -> String {
        format!(
            r#"{{"width": 640, "height": 480, "model": "pinhole",
                "intrinsics": {{"fx": {f}, "fy": {f}, "cx": 319.5, "cy": 239.5}}}}"#
        )
    }

    fn pose(x: f64) -> String {
        format!(r#"{{"rotation": [1, 0, 0, 0], "translation": [{x}, 0, 0]}}"#)
    }

    /// Writes the observations and a start whose cameras are `cameras` (name, fx) in this order.
    fn files(dir: &Path, cameras: &[(&str, f64)]) -> (std::path::PathBuf, std::path::PathBuf) {
        let obs = dir.join("obs.json");
        std::fs::write(&obs, OBS).unwrap();
        let cams: Vec<String> = cameras
            .iter()
            .map(|(n, f)| format!("\"{n}\": {}", pinhole(*f)))
            .collect();
        let start = format!(
            r#"{{"format": "bacal.truth/1", "cameras": {{{}}},
                "frames": [{{"id": "0", "rig_from_world": {}}}, {{"id": "1", "rig_from_world": {}}}],
                "points": {{"1": [0, 0, 10]}}}}"#,
            cams.join(", "),
            pose(0.0),
            pose(-0.1)
        );
        let initial = dir.join("initial.json");
        std::fs::write(&initial, start).unwrap();
        (obs, initial)
    }

    fn fx_of(obs: &Path, initial: &Path) -> Result<f64> {
        let options = LoadOptions {
            initial: Some(initial),
            ..LoadOptions::default()
        };
        Ok(load(obs, kind(obs), &options)?.data.camera.params()[0])
    }

    #[test]
    fn the_start_camera_is_the_one_of_the_observations_name_whatever_the_file_order() {
        let dir = tempfile::tempdir().unwrap();
        let (obs, initial) = files(dir.path(), &[("other", 100.0), ("cam", 200.0)]);
        assert_eq!(fx_of(&obs, &initial).unwrap(), 200.0);
        let (obs, initial) = files(dir.path(), &[("cam", 300.0), ("other", 100.0)]);
        assert_eq!(fx_of(&obs, &initial).unwrap(), 300.0);
        // One camera of another name serves; two without the name are refused, named.
        let (obs, initial) = files(dir.path(), &[("left", 400.0)]);
        assert_eq!(fx_of(&obs, &initial).unwrap(), 400.0);
        let (obs, initial) = files(dir.path(), &[("a", 1.0), ("b", 2.0)]);
        let e = fx_of(&obs, &initial).unwrap_err().to_string();
        assert!(e.contains("cameras a, b but none called \"cam\""), "{e}");
    }

    #[test]
    fn a_calibration_camera_is_found_by_name() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("cal.json");
        let cal = format!(
            r#"{{"format": "bacal.calibration/1", "cameras": {{"left": {}, "cam": {}}}}}"#,
            pinhole(500.0),
            pinhole(600.0).replacen('{', &format!(r#"{{"rig_from_camera": {},"#, pose(0.1)), 1)
        );
        std::fs::write(&path, cal).unwrap();
        assert_eq!(calibration_camera(&path, "cam").unwrap().params()[0], 600.0);
        assert_eq!(
            calibration_camera(&path, "left").unwrap().params()[0],
            500.0
        );
        let e = calibration_camera(&path, "right").unwrap_err().to_string();
        assert!(
            e.contains("no camera \"right\" (the calibration has left, cam)"),
            "{e}"
        );
    }

    #[test]
    fn missing_points_are_intersected_from_their_rays() {
        let dir = tempfile::tempdir().unwrap();
        let (obs, initial) = files(dir.path(), &[("cam", 500.0)]);
        let loaded = load(
            &obs,
            InputKind::Observations,
            &LoadOptions {
                initial: Some(&initial),
                ..LoadOptions::default()
            },
        )
        .unwrap();
        // Point 1 starts where the start says; point 2 (not in the start) is intersected.
        assert_eq!(loaded.data.points[0].xyz, Vector3::new(0.0, 0.0, 10.0));
        assert!(loaded.data.points[1].xyz.iter().all(|v| v.is_finite()));
        // 10 px of disparity at f = 500 px over a 0.1 baseline: depth 5.
        assert!(
            (loaded.data.points[1].xyz.z - 5.0).abs() < 1e-9,
            "{}",
            loaded.data.points[1].xyz
        );
        assert_eq!(loaded.camera_name, "cam");
        assert_eq!(loaded.target_name, "scene");
    }
}
