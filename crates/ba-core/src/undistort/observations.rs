//! Undistorting a whole `bacal.observations/1` document into ideal pinhole cameras: what
//! `bacal undistort --points` does.
//!
//! Each chosen camera gets a new camera ([`plan_camera`]: the source's own `fx fy cx cy`, or
//! OpenCV's optimal new camera for an `alpha`, or the unit pinhole for normalised
//! coordinates). Every point goes through [`to_pinhole`] (the model's Newton inverse, checked
//! by projecting back); a point that fails is left out and listed with its reason, never
//! written wrong. A view's `sigma_px` is scaled by the ratio of the new to the source focal
//! length (√(fx fy)); `"image"` is dropped (the coordinates no longer refer to the distorted
//! image); the cameras become `pinhole`. [`new_cameras_value`] writes the new cameras as a
//! `bacal.calibration/1` with an added `"undistortion"` object per camera, and
//! [`observations_value`] the observations with an added `"undistortion"` object (see
//! `docs/FORMATS.md`).

use std::path::Path;

use indexmap::IndexMap;
use nalgebra::Vector2;
use serde_json::{Value, json};

use super::balance::{Balance, balanced_new_camera};
use super::projection::{OutputProjection, crop_warning};
use super::{NewCamera, PixelRect, optimal_new_camera, pinhole_part, to_pinhole};
use crate::camera::{CameraModel, Pinhole};
use crate::io::calibration::{self, CalibratedCamera, Calibration};
use crate::io::observations::{self, CameraIdx, CameraSpec, Frame, ImagePoint, Observations, View};
use crate::reconstruct::{Rig, RigCamera};
use crate::{Error, Result};

/// How the new cameras are chosen.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct UndistortOptions {
    /// OpenCV's `alpha` (0: only valid pixels, 1: the whole field of view); `None`: the
    /// source's own `fx fy cx cy` at the source size.
    pub alpha: Option<f64>,
    /// Size of the new image (default: the source size).
    pub size: Option<(u32, u32)>,
    /// Normalised coordinates `(X/Z, Y/Z)`: the unit pinhole `fx = fy = 1, cx = cy = 0`.
    pub normalized: bool,
    /// OpenCV's fisheye `balance` (0 … 1; [`balanced_new_camera`]); with `fov_scale` or a
    /// projection other than the pinhole it defaults to 0.
    pub balance: Option<f64>,
    /// OpenCV's fisheye `fov_scale` (> 0; default 1), see [`balanced_new_camera`].
    pub fov_scale: Option<f64>,
    /// The projection of the new image (images only; points are pinhole pixels).
    pub projection: OutputProjection,
}

impl UndistortOptions {
    /// The balance of [`balanced_new_camera`], when the options ask for it (a balance, a
    /// field-of-view scale or a projection other than the pinhole).
    pub fn balance(&self) -> Option<Balance> {
        let wanted = self.balance.is_some()
            || self.fov_scale.is_some()
            || self.projection != OutputProjection::Pinhole;
        wanted.then(|| Balance {
            balance: self.balance.unwrap_or(0.0),
            fov_scale: self.fov_scale.unwrap_or(1.0),
        })
    }
}

/// One camera's undistortion: its source in the rig and its new camera.
#[derive(Debug, Clone)]
pub struct CameraPlan {
    /// Index of the source camera in the [`Rig`] (and in its calibration).
    pub rig_index: usize,
    /// The new camera.
    pub new: NewCamera,
    /// What the new camera cannot show (a pinhole of a lens that sees beyond 90°).
    pub warnings: Vec<String>,
}

impl CameraPlan {
    /// The source camera.
    pub fn source<'r>(&self, rig: &'r Rig) -> &'r RigCamera {
        &rig.cameras[self.rig_index]
    }
}

/// The plan of the camera called `name` of `rig` (read from `rig_path`, named in messages)
/// for an input of `size` pixels, which must be the calibration's image size.
pub fn plan_camera(
    rig: &Rig,
    rig_path: &Path,
    name: &str,
    size: (u32, u32),
    options: &UndistortOptions,
) -> Result<CameraPlan> {
    let k = rig.index(name).ok_or_else(|| {
        Error::Invalid(format!(
            "{}: the calibration has no camera `{name}` (it has {})",
            rig_path.display(),
            rig.names().join(", ")
        ))
    })?;
    let source = &rig.cameras[k];
    if (source.width, source.height) != size {
        return Err(Error::Invalid(format!(
            "camera `{name}`: the input is {}×{} pixels but the calibration's images are {}×{}",
            size.0, size.1, source.width, source.height
        )));
    }
    if options.alpha.is_some() && options.balance().is_some() {
        return Err(Error::invalid_argument(
            "--alpha",
            "choose --alpha (OpenCV's getOptimalNewCameraMatrix) or --balance/--fov-scale/\
             --projection (its fisheye new camera), not both",
        ));
    }
    let new = if options.normalized {
        NewCamera {
            camera: Pinhole::from_params(&[1.0, 1.0, 0.0, 0.0])?,
            width: source.width,
            height: source.height,
            alpha: None,
            valid_roi: None,
            projection: OutputProjection::Pinhole,
            balance: None,
        }
    } else if let Some(balance) = options.balance() {
        balanced_new_camera(
            &source.camera,
            source.width,
            source.height,
            options.projection,
            balance,
            options.size,
        )
        .map_err(|e| e.during(format!("camera `{name}`")))?
    } else {
        optimal_new_camera(
            &source.camera,
            source.width,
            source.height,
            options.alpha,
            options.size,
        )
        .map_err(|e| e.during(format!("camera `{name}`")))?
    };
    let warnings = crop_warning(&source.camera, source.width, source.height, new.projection)
        .map(|w| format!("camera `{name}`: {w}"))
        .into_iter()
        .collect();
    Ok(CameraPlan {
        rig_index: k,
        new,
        warnings,
    })
}

/// A point that could not be undistorted.
#[derive(Debug, Clone, PartialEq)]
pub struct ObservationFailure {
    /// The frame's id.
    pub frame: String,
    /// The camera's name.
    pub camera: String,
    /// The point's id.
    pub id: u32,
    /// Its (distorted) pixel.
    pub uv: Vector2<f64>,
    /// Why it failed.
    pub reason: String,
}

/// Undistorted observations, with the plans and the failures.
#[derive(Debug, Clone)]
pub struct UndistortedObservations {
    /// The observations in the new cameras (only the chosen cameras' views).
    pub observations: Observations,
    /// One plan per camera of [`UndistortedObservations::observations`], in its order.
    pub plans: Vec<CameraPlan>,
    /// Number of points of the chosen cameras' views.
    pub points: usize,
    /// The points that failed (left out).
    pub failures: Vec<ObservationFailure>,
}

/// Undistorts the views of `camera` (every camera when `None`) of `obs` (read from `path`)
/// with the calibration `rig` (read from `rig_path`). Errors when a camera is missing from
/// either, an image size disagrees, no view is left, or every point fails
/// ([`Error::NoResult`]).
pub fn undistort_observations(
    obs: &Observations,
    path: &Path,
    rig: &Rig,
    rig_path: &Path,
    camera: Option<&str>,
    options: &UndistortOptions,
) -> Result<UndistortedObservations> {
    if options.projection != OutputProjection::Pinhole {
        return Err(Error::invalid_argument(
            "--projection",
            format!(
                "undistorted points are written as pinhole observations; the {} projection is \
                 for images (crate::undistort::projection::to_output maps single points)",
                options.projection.name()
            ),
        ));
    }
    let selected: Vec<CameraIdx> = match camera {
        Some(name) => vec![obs.camera_index(name).ok_or_else(|| {
            Error::Invalid(format!(
                "{}: the observations have no camera `{name}`",
                path.display()
            ))
        })?],
        None => (0..obs.cameras.len() as u32).map(CameraIdx).collect(),
    };
    let mut plans = Vec::with_capacity(selected.len());
    for idx in &selected {
        let spec = obs.camera(*idx);
        plans.push(
            plan_camera(
                rig,
                rig_path,
                &spec.name,
                (spec.width, spec.height),
                options,
            )
            .map_err(|e| e.during(format!("undistorting {}", path.display())))?,
        );
    }
    // Old camera index → position in `selected`.
    let new_index = |c: CameraIdx| selected.iter().position(|s| *s == c);
    let (mut total, mut failures) = (0usize, Vec::new());
    let mut frames = Vec::with_capacity(obs.frames.len());
    for frame in &obs.frames {
        let mut views = Vec::new();
        for view in &frame.views {
            let Some(k) = new_index(view.camera) else {
                continue;
            };
            total += view.points.len();
            views.push(undistort_view(
                &plans[k],
                rig,
                &frame.id,
                view,
                CameraIdx(k as u32),
                &mut failures,
            ));
        }
        if !views.is_empty() {
            frames.push(Frame {
                id: frame.id.clone(),
                time_s: frame.time_s,
                views,
            });
        }
    }
    if frames.is_empty() {
        return Err(Error::Invalid(format!(
            "{}: no view of the chosen camera(s)",
            path.display()
        )));
    }
    if total > 0 && failures.len() == total {
        return Err(Error::NoResult(format!(
            "{}: every one of the {total} points failed to undistort (first: frame \"{}\" \
             camera {} point {}: {}); nothing written",
            path.display(),
            failures[0].frame,
            failures[0].camera,
            failures[0].id,
            failures[0].reason
        )));
    }
    let observations = Observations {
        units: obs.units.clone(),
        targets: obs.targets.clone(),
        cameras: plans
            .iter()
            .map(|p| CameraSpec {
                name: p.source(rig).name.clone(),
                width: p.new.width,
                height: p.new.height,
                model: Some("pinhole".into()),
            })
            .collect(),
        frames,
        reference_camera: obs
            .reference_camera
            .and_then(new_index)
            .map(|k| CameraIdx(k as u32)),
    };
    Ok(UndistortedObservations {
        observations,
        plans,
        points: total,
        failures,
    })
}

/// `view` in the new camera of `plan` (`camera` in the new observations); points that fail
/// are appended to `failures`. σ scales with the focal length (the geometric mean of fx and
/// fy) from the source's pinhole part to the new camera's.
fn undistort_view(
    plan: &CameraPlan,
    rig: &Rig,
    frame: &str,
    view: &View,
    camera: CameraIdx,
    failures: &mut Vec<ObservationFailure>,
) -> View {
    let source = plan.source(rig);
    let new_k = plan.new.camera.params();
    let src_k = pinhole_part(&source.camera)
        .map(|c| c.params())
        .unwrap_or_else(|| new_k);
    let scale = (new_k[0] * new_k[1]).sqrt() / (src_k[0] * src_k[1]).sqrt();
    let mut points = Vec::with_capacity(view.points.len());
    for pt in &view.points {
        match to_pinhole(&source.camera, &plan.new.camera, &pt.uv_px) {
            Ok(uv) => points.push(ImagePoint {
                id: pt.id,
                uv_px: uv,
            }),
            Err(e) => failures.push(ObservationFailure {
                frame: frame.to_string(),
                camera: source.name.clone(),
                id: pt.id.0,
                uv: pt.uv_px,
                reason: e.to_string(),
            }),
        }
    }
    let sigma_px = if (scale - 1.0).abs() < 1e-12 {
        view.sigma_px
    } else {
        Some(view.sigma_px_or_default() * scale)
    };
    View {
        camera,
        target: view.target,
        image: None,
        sigma_px,
        points,
    }
}

/// `[x0, y0, x1, y1]`, or null.
pub fn roi_value(roi: &Option<PixelRect>) -> Value {
    roi.map_or(Value::Null, |r| json!([r.x0, r.y0, r.x1, r.y1]))
}

/// The failures as `[{"frame", "camera", "id", "uv", "reason"}]`.
pub fn failures_value(failures: &[ObservationFailure]) -> Value {
    Value::Array(
        failures
            .iter()
            .map(|f| {
                json!({"frame": f.frame, "camera": f.camera, "id": f.id,
                       "uv": [f.uv.x, f.uv.y], "reason": f.reason})
            })
            .collect(),
    )
}

/// The undistorted observations as `bacal.observations/1` with the added `"undistortion"`
/// object `{"calibration", "coordinates", "alpha", "failures"}` (`calibration`: how the
/// calibration is named, e.g. its path).
pub fn observations_value(
    u: &UndistortedObservations,
    calibration: &str,
    options: &UndistortOptions,
) -> Result<Value> {
    let mut value = observations::to_value(&u.observations)?;
    if let Value::Object(m) = &mut value {
        let mut und = json!({"calibration": calibration,
                   "coordinates": coordinates(options),
                   "alpha": options.alpha,
                   "failures": failures_value(&u.failures)});
        if let (Some(b), Value::Object(o)) = (options.balance(), &mut und) {
            o.insert("balance".into(), json!(b.balance));
            o.insert("fov_scale".into(), json!(b.fov_scale));
        }
        m.insert("undistortion".into(), und);
    }
    Ok(value)
}

/// `"normalized"` or `"pixels"`.
pub fn coordinates(options: &UndistortOptions) -> &'static str {
    if options.normalized {
        "normalized"
    } else {
        "pixels"
    }
}

/// The new cameras of `plans` as a `bacal.calibration/1` document of `pinhole` cameras with
/// the source cameras' `rig_from_camera` (of `cal`), each with an added `"undistortion"` object
/// `{"source_model", "alpha", "valid_roi"}`.
pub fn new_cameras_value(cal: &Calibration, rig: &Rig, plans: &[CameraPlan]) -> Result<Value> {
    if let Some(p) = plans
        .iter()
        .find(|p| p.new.projection != OutputProjection::Pinhole)
    {
        return Err(Error::invalid_argument(
            "--new-camera",
            format!(
                "the new camera is {} (not a pinhole camera of bacal.calibration/1); its fx fy cx \
                 cy are in the --json report",
                p.new.projection.name()
            ),
        ));
    }
    let cameras = plans
        .iter()
        .map(|p| {
            let k = p.new.camera.params();
            CalibratedCamera {
                name: p.source(rig).name.clone(),
                width: p.new.width,
                height: p.new.height,
                model: "pinhole".into(),
                intrinsics: ["fx", "fy", "cx", "cy"]
                    .iter()
                    .zip(k.iter())
                    .map(|(n, v)| ((*n).to_string(), *v))
                    .collect(),
                constants: IndexMap::new(),
                std: IndexMap::new(),
                fixed: Vec::new(),
                rig_from_camera: cal.cameras[p.rig_index].rig_from_camera,
                rms_px: None,
            }
        })
        .collect();
    let doc = Calibration {
        units: cal.units.clone(),
        rms_px: None,
        sigma0: None,
        observations: None,
        parameters: None,
        cameras,
        frames: Vec::new(),
        correlations: Vec::new(),
        warnings: Vec::new(),
        covariance: None,
    };
    let mut value = calibration::to_value(&doc)?;
    if let Some(Value::Object(cams)) = value.get_mut("cameras") {
        for p in plans {
            let source = p.source(rig);
            if let Some(Value::Object(c)) = cams.get_mut(&source.name) {
                let mut und = json!({"source_model": source.camera.model_name(),
                           "alpha": p.new.alpha,
                           "valid_roi": roi_value(&p.new.valid_roi)});
                add_balance(&mut und, &p.new);
                c.insert("undistortion".into(), und);
            }
        }
    }
    Ok(value)
}

/// The `"cameras"` object of `bacal.undistort-report/1`: per camera `{"fx", "fy", "cx", "cy",
/// "width", "height", "alpha", "valid_roi"}` of its new camera.
pub fn cameras_report(rig: &Rig, plans: &[CameraPlan]) -> Value {
    let mut m = serde_json::Map::new();
    for p in plans {
        let k = p.new.camera.params();
        let mut c = json!({"fx": k[0], "fy": k[1], "cx": k[2], "cy": k[3],
                   "width": p.new.width, "height": p.new.height,
                   "alpha": p.new.alpha, "valid_roi": roi_value(&p.new.valid_roi)});
        add_balance(&mut c, &p.new);
        if let (false, Value::Object(o)) = (p.warnings.is_empty(), &mut c) {
            o.insert("warnings".into(), json!(p.warnings));
        }
        m.insert(p.source(rig).name.clone(), c);
    }
    Value::Object(m)
}

/// Adds `"projection"`, `"balance"` and `"fov_scale"` to `object` when `new` was made by
/// [`balanced_new_camera`] (absent otherwise, so the earlier documents are unchanged).
fn add_balance(object: &mut Value, new: &NewCamera) {
    if let (Some(b), Value::Object(o)) = (new.balance, object) {
        o.insert("projection".into(), json!(new.projection.name()));
        o.insert("balance".into(), json!(b.balance));
        o.insert("fov_scale".into(), json!(b.fov_scale));
    }
}
