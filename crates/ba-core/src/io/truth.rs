//! Reading `bacal.truth/1` (written by [`crate::sim::write`], e.g. `truth.json` and
//! `initial.json` of `bacal simulate`) and the poses, points and camera of a
//! `bacal.trajectory/1` (written by `bacal adjust --output`): the start or the truth of an
//! adjustment.
//!
//! Poses: each frame's `cam_from_world`, `rig_from_world` or `rig_from_target` (the first
//! present, in this order), by frame id; frames without one are skipped. Points: `"points":
//! {"ID": [x, y, z]}`. Cameras: `bacal.truth/1`'s `"cameras"` object (keyed by name, the shape
//! of `bacal.calibration/1`'s) or `bacal.trajectory/1`'s single `"camera"` (named by its
//! `"name"`). Cameras are looked up **by name** ([`Truth::camera`]), never by their order in the
//! file.

use std::collections::HashMap;
use std::path::Path;

use nalgebra::Vector3;

use crate::camera::Camera;
use crate::geometry::Pose;
use crate::io::json::{self, Node};
use crate::io::pose;
use crate::{Error, Result};

/// A start or a truth: per-frame poses by frame id, points by id, cameras by name.
#[derive(Debug, Clone, Default)]
pub struct Truth {
    /// `cam_from_world` by frame id (the file's `cam_from_world`, `rig_from_world` or
    /// `rig_from_target`).
    pub frames: HashMap<String, Pose>,
    /// Points by id.
    pub points: HashMap<u32, Vector3<f64>>,
    /// The cameras, by name, in file order.
    pub cameras: Vec<(String, Camera)>,
}

impl Truth {
    /// The camera called `name`; a file with a single camera gives it for any name (there is no
    /// other to confuse it with). `None` without cameras, or with several and none called
    /// `name`.
    pub fn camera(&self, name: &str) -> Option<&Camera> {
        match self.cameras.iter().find(|(n, _)| n == name) {
            Some((_, c)) => Some(c),
            None if self.cameras.len() == 1 => Some(&self.cameras[0].1),
            None => None,
        }
    }

    /// The names of the cameras, in file order.
    pub fn camera_names(&self) -> Vec<&str> {
        self.cameras.iter().map(|(n, _)| n.as_str()).collect()
    }
}

/// A camera entry (`model`, `intrinsics` in the model's order, optional `width`, `height`,
/// `constants.pixel_size`).
pub fn read_camera(node: &Node<'_, '_>) -> Result<Camera> {
    let model = node.req_str("model")?;
    let intrinsics = node.req("intrinsics", "an object of intrinsics")?;
    let mut names = Vec::new();
    let mut values = Vec::new();
    for (name, v) in intrinsics.entries()? {
        names.push(name);
        values.push(v.f64()?);
    }
    let width = node.opt_u64("width")?.unwrap_or(0) as u32;
    let height = node.opt_u64("height")?.unwrap_or(0) as u32;
    let pixel_size = match node.get("constants")? {
        Some(c) => c.opt_f64("pixel_size")?,
        None => None,
    };
    let camera = Camera::from_name_and_params(model, &values, width, height, pixel_size)
        .map_err(|e| node.error(e.to_string()))?;
    if camera.param_names() != names.as_slice() {
        return Err(intrinsics.error(format!(
            "the {model} intrinsics must be [{}] in this order, found [{}]",
            camera.param_names().join(", "),
            names.join(", ")
        )));
    }
    Ok(camera)
}

/// Reads a `bacal.truth/1` or `bacal.trajectory/1` document.
pub fn read_file(path: &Path) -> Result<Truth> {
    read_str(&json::read_text(path)?, path)
}

/// Reads a `bacal.truth/1` or `bacal.trajectory/1` document from text; `path` names it in
/// errors.
pub fn read_str(text: &str, path: &Path) -> Result<Truth> {
    let value = json::parse(text, path)?;
    let root = Node::root(&value, path);
    let format = root.req_str("format")?;
    if !(format.starts_with("bacal.truth/1") || format.starts_with("bacal.trajectory/1")) {
        return Err(Error::Invalid(format!(
            "{}: format \"{format}\" is not bacal.truth/1 or bacal.trajectory/1",
            path.display()
        )));
    }
    let mut out = Truth::default();
    if let Some(cameras) = root.get("cameras")? {
        for (name, c) in cameras.entries()? {
            out.cameras.push((name.to_string(), read_camera(&c)?));
        }
    }
    if let Some(c) = root.get("camera")? {
        let name = c.opt_str("name")?.unwrap_or("camera").to_string();
        out.cameras.push((name, read_camera(&c)?));
    }
    if let Some(frames) = root.get("frames")? {
        for f in frames.items()? {
            let id = match f.req("id", "the frame id")?.value() {
                serde_json::Value::String(s) => s.clone(),
                other => other.to_string(),
            };
            let key = ["cam_from_world", "rig_from_world", "rig_from_target"]
                .into_iter()
                .find(|k| f.get(k).ok().flatten().is_some());
            let Some(key) = key else {
                continue;
            };
            out.frames.insert(id, pose::read(&f.req(key, "a pose")?)?);
        }
    }
    if let Some(points) = root.get("points")? {
        for (id, p) in points.entries()? {
            let id: u32 = id
                .parse()
                .map_err(|_| p.error(format!("point id \"{id}\" is not a non-negative integer")))?;
            out.points.insert(id, Vector3::from(p.f64_array::<3>()?));
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(dir: &Path, text: &str) -> std::path::PathBuf {
        let p = dir.join("t.json");
        std::fs::write(&p, text).unwrap();
        p
    }

    const CAM: &str = r#"{"model": "pinhole", "intrinsics": {"fx": F, "fy": F, "cx": 1, "cy": 2}}"#;

    #[test]
    fn cameras_are_found_by_name_not_by_file_order() {
        let dir = tempfile::tempdir().unwrap();
        let text = format!(
            r#"{{"format": "bacal.truth/1", "cameras": {{"a": {}, "b": {}}},
                "frames": [{{"id": "0", "rig_from_world": {{"rotation": [1, 0, 0, 0],
                "translation": [1, 2, 3]}}}}], "points": {{"7": [1, 2, 3]}}}}"#,
            CAM.replace('F', "100"),
            CAM.replace('F', "200")
        );
        let t = read_file(&write(dir.path(), &text)).unwrap();
        assert_eq!(t.camera("b").unwrap().params()[0], 200.0);
        assert_eq!(t.camera("a").unwrap().params()[0], 100.0);
        assert!(t.camera("c").is_none(), "two cameras, none called c");
        assert_eq!(t.camera_names(), vec!["a", "b"]);
        assert_eq!(t.frames["0"].translation, Vector3::new(1.0, 2.0, 3.0));
        assert_eq!(t.points[&7], Vector3::new(1.0, 2.0, 3.0));
    }

    #[test]
    fn a_single_camera_serves_any_name_and_bad_documents_are_named() {
        let dir = tempfile::tempdir().unwrap();
        let text = format!(
            r#"{{"format": "bacal.trajectory/1", "camera": {}}}"#,
            CAM.replace('F', "300")
                .replacen('{', r#"{"name": "cam", "#, 1)
        );
        let t = read_file(&write(dir.path(), &text)).unwrap();
        assert_eq!(t.camera("other").unwrap().params()[0], 300.0);
        assert_eq!(t.camera_names(), vec!["cam"]);
        let e = read_file(&write(dir.path(), r#"{"format": "bacal.points/1"}"#)).unwrap_err();
        assert!(e.to_string().contains("is not bacal.truth/1"), "{e}");
        let e = read_file(&write(
            dir.path(),
            r#"{"format": "bacal.truth/1", "points": {"x": [1, 2, 3]}}"#,
        ))
        .unwrap_err();
        assert!(e.to_string().contains("point id \"x\""), "{e}");
    }
}
