//! The calibration data: the views of known targets, resolved to target coordinates.
//!
//! Built from `bacal.observations/1` ([`CalibrationData::from_observations`]). Every view
//! must name a known target (a `chessboard` or a `points` target): a view without a target or
//! of a `scene` target, two different targets in one frame (a frame has one target pose),
//! an id the target does not have and non-finite coordinates are errors naming the frame id,
//! the view index and the point. Views with no points are kept here and excluded, with a
//! warning, by the initialisation.

use nalgebra::{Vector2, Vector3};

use crate::io::observations::{Observations, TargetKind, View};
use crate::{Error, Result};

/// A camera to calibrate.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraInfo {
    /// Its name.
    pub name: String,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// The model the observations request for it, if any.
    pub model: Option<String>,
}

/// One camera's view of the frame's target.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationView {
    /// Index into [`CalibrationData::cameras`].
    pub camera: usize,
    /// Index of the view in its frame, as in the observations (`frames[f].views[v]`).
    pub index: usize,
    /// Point ids, in the order of `points` and `pixels`.
    pub ids: Vec<u32>,
    /// Target-frame coordinates.
    pub points: Vec<Vector3<f64>>,
    /// Measured pixels.
    pub pixels: Vec<Vector2<f64>>,
    /// Measurement standard deviation in pixels.
    pub sigma_px: f64,
}

/// One instant: the target has one pose, seen by one or more cameras.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationFrame {
    /// The frame id.
    pub id: String,
    /// The target's name.
    pub target: String,
    /// The views.
    pub views: Vec<CalibrationView>,
}

/// Everything a calibration needs.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationData {
    /// Length units of the target, carried to the outputs.
    pub units: Option<String>,
    /// Cameras, in file order.
    pub cameras: Vec<CameraInfo>,
    /// The reference camera (its frame is the rig frame).
    pub reference: usize,
    /// Frames, in file order.
    pub frames: Vec<CalibrationFrame>,
}

impl CalibrationData {
    /// Resolves the views of `obs` to target coordinates (see the module doc).
    pub fn from_observations(obs: &Observations) -> Result<Self> {
        let cameras: Vec<CameraInfo> = obs
            .cameras
            .iter()
            .map(|c| CameraInfo {
                name: c.name.clone(),
                width: c.width,
                height: c.height,
                model: c.model.clone(),
            })
            .collect();
        let reference = obs.reference_camera().index();
        if reference >= cameras.len() {
            return Err(Error::Invalid(format!(
                "the reference camera index {reference} is not a camera"
            )));
        }
        let mut frames = Vec::with_capacity(obs.frames.len());
        for (fi, frame) in obs.frames.iter().enumerate() {
            if frame.views.is_empty() {
                return Err(Error::Invalid(format!(
                    "frame \"{}\" (frames[{fi}]) has no views",
                    frame.id
                )));
            }
            let mut target_of_frame: Option<usize> = None;
            let mut views = Vec::with_capacity(frame.views.len());
            for (vi, view) in frame.views.iter().enumerate() {
                views.push(resolve_view(obs, fi, vi, view, &mut target_of_frame)?);
            }
            let target = target_of_frame
                .map(|t| obs.targets[t].name.clone())
                .unwrap_or_default();
            frames.push(CalibrationFrame {
                id: frame.id.clone(),
                target,
                views,
            });
        }
        Ok(CalibrationData {
            units: obs.units.clone(),
            cameras,
            reference,
            frames,
        })
    }

    /// Total number of image points.
    pub fn num_points(&self) -> usize {
        self.frames
            .iter()
            .flat_map(|f| &f.views)
            .map(|v| v.points.len())
            .sum()
    }

    /// `frame "01", view 0 (camera "left")`, for messages.
    pub fn describe_view(&self, frame: usize, view: usize) -> String {
        let f = &self.frames[frame];
        let v = &f.views[view];
        format!(
            "frame \"{}\", view {} (camera \"{}\")",
            f.id, v.index, self.cameras[v.camera].name
        )
    }
}

/// `frame "…" (frames[fi]), view vi (frames[fi].views[vi])`.
fn view_location(obs: &Observations, fi: usize, vi: usize) -> String {
    format!(
        "frame \"{}\" (frames[{fi}]), view {vi} (frames[{fi}].views[{vi}])",
        obs.frames[fi].id
    )
}

/// View `vi` of frame `fi` resolved to target coordinates; `target_of_frame` is the frame's
/// target (set by its first view, which every later view must match).
fn resolve_view(
    obs: &Observations,
    fi: usize,
    vi: usize,
    view: &View,
    target_of_frame: &mut Option<usize>,
) -> Result<CalibrationView> {
    let at = |v: usize| view_location(obs, fi, v);
    let camera = view.camera.index();
    let camera_name = obs
        .cameras
        .get(camera)
        .map(|c| c.name.as_str())
        .ok_or_else(|| Error::Invalid(format!("{}: unknown camera index {camera}", at(vi))))?;
    let Some(t) = view.target else {
        return Err(Error::Invalid(format!(
            "{} (camera \"{camera_name}\") names no target: calibration needs views \
             of a known target (a chessboard or control points)",
            at(vi)
        )));
    };
    let target = obs
        .targets
        .get(t.index())
        .ok_or_else(|| Error::Invalid(format!("{}: unknown target index {}", at(vi), t.index())))?;
    if let TargetKind::Scene(_) = target.kind {
        return Err(Error::Invalid(format!(
            "{} (camera \"{camera_name}\") shows target \"{}\" of type \"scene\" \
             (unknown points): calibration needs a chessboard or control points",
            at(vi),
            target.name
        )));
    }
    match *target_of_frame {
        None => *target_of_frame = Some(t.index()),
        Some(first) if first != t.index() => {
            return Err(Error::Invalid(format!(
                "{} shows target \"{}\" but the frame's first view shows \"{}\": a \
                 frame has one target pose, so all its views must show the same \
                 target (put other targets in frames of their own)",
                at(vi),
                target.name,
                obs.targets[first].name
            )));
        }
        Some(_) => {}
    }
    let sigma_px = view.sigma_px_or_default();
    if !(sigma_px.is_finite() && sigma_px > 0.0) {
        return Err(Error::Invalid(format!(
            "{}: sigma_px must be a positive number, got {sigma_px}",
            at(vi)
        )));
    }
    let n = view.points.len();
    let (mut ids, mut points, mut pixels) = (
        Vec::with_capacity(n),
        Vec::with_capacity(n),
        Vec::with_capacity(n),
    );
    for (pi, p) in view.points.iter().enumerate() {
        let xyz = target.point(p.id).ok_or_else(|| {
            Error::Invalid(format!(
                "{}, point {pi} (frames[{fi}].views[{vi}].points[{pi}]): id {} is \
                 not a point of target \"{}\"{}",
                at(vi),
                p.id.0,
                target.name,
                match target.kind {
                    TargetKind::Chessboard { rows, cols, .. } => format!(
                        " (a {rows} × {cols} chessboard has ids 0..{})",
                        u64::from(rows) * u64::from(cols) - 1
                    ),
                    _ => String::new(),
                }
            ))
        })?;
        if !(p.uv_px.iter().all(|c| c.is_finite()) && xyz.iter().all(|c| c.is_finite())) {
            return Err(Error::Invalid(format!(
                "{}, point {pi} (id {}): coordinates are not finite",
                at(vi),
                p.id.0
            )));
        }
        ids.push(p.id.0);
        points.push(xyz);
        pixels.push(p.uv_px);
    }
    Ok(CalibrationView {
        camera,
        index: vi,
        ids,
        points,
        pixels,
        sigma_px,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::observations::read_str;
    use std::path::Path;

    fn obs(text: &str) -> Result<CalibrationData> {
        CalibrationData::from_observations(&read_str(text, Path::new("t.json"))?)
    }

    const HEAD: &str = r#""format": "bacal.observations/1", "units": "mm",
        "targets": {"b": {"type": "chessboard", "rows": 2, "cols": 3, "spacing": 10},
                    "c": {"type": "points", "points": {"7": [0, 0, 1]}},
                    "s": {"type": "scene"}},
        "cameras": {"left": {"width": 640, "height": 480}, "right": {"width": 640, "height": 480}}"#;

    #[test]
    fn resolves_chessboard_and_points() {
        let d = obs(&format!(
            r#"{{{HEAD}, "frames": [{{"id": "01", "views": [{{"camera": "left", "target": "b",
               "points": [[5, 1, 2], [0, 3, 4]]}}]}},
               {{"id": "02", "views": [{{"camera": "left", "target": "c", "sigma_px": 0.5,
               "points": [[7, 1, 2]]}}]}}]}}"#
        ))
        .unwrap();
        assert_eq!(
            d.frames[0].views[0].points[0],
            Vector3::new(20.0, 10.0, 0.0)
        );
        assert_eq!(d.frames[0].views[0].ids, vec![5, 0]);
        assert_eq!(d.frames[1].views[0].points[0], Vector3::new(0.0, 0.0, 1.0));
        assert_eq!(d.frames[1].views[0].sigma_px, 0.5);
        assert_eq!(d.frames[1].target, "c");
        assert_eq!(d.num_points(), 3);
        assert_eq!(
            d.describe_view(1, 0),
            "frame \"02\", view 0 (camera \"left\")"
        );
    }

    #[test]
    fn rejects_tracks_scenes_and_mixed_targets() {
        let no_target = obs(&format!(
            r#"{{{HEAD}, "frames": [{{"id": "01", "views": [{{"camera": "left",
               "points": [[5, 1, 2]]}}]}}]}}"#
        ))
        .unwrap_err()
        .to_string();
        assert!(no_target.contains("frame \"01\"") && no_target.contains("view 0"));
        assert!(no_target.contains("names no target"), "{no_target}");
        let scene = obs(&format!(
            r#"{{{HEAD}, "frames": [{{"id": "01", "views": [{{"camera": "left", "target": "s",
               "points": [[5, 1, 2]]}}]}}]}}"#
        ))
        .unwrap_err()
        .to_string();
        assert!(scene.contains("\"scene\""), "{scene}");
        let text = format!(
            r#"{{{HEAD}, "frames": [{{"id": "01", "views": [
               {{"camera": "left", "target": "b", "points": [[5, 1, 2]]}},
               {{"camera": "right", "target": "c", "points": [[7, 1, 2]]}}]}}]}}"#
        );
        let mixed = obs(&text).unwrap_err().to_string();
        assert!(
            mixed.contains("view 1") && mixed.contains("same"),
            "{mixed}"
        );
    }
}
