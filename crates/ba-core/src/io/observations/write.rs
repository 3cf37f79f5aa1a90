//! The writer of `bacal.observations/1`.

use serde_json::{Map, Value};

use super::{FORMAT, Observations, TargetKind};
use crate::io::json::{number, numbers};
use crate::{Error, Result};

/// The JSON document of `obs`. Non-finite numbers are an [`Error::Invalid`].
pub fn to_value(obs: &Observations) -> Result<Value> {
    let mut root = Map::new();
    root.insert("format".into(), FORMAT.into());
    if let Some(units) = &obs.units {
        root.insert("units".into(), units.as_str().into());
    }
    if let Some(r) = obs.reference_camera {
        root.insert(
            "reference_camera".into(),
            obs.camera(r).name.as_str().into(),
        );
    }
    let mut targets = Map::new();
    for t in &obs.targets {
        let mut m = Map::new();
        let what = || format!("target \"{}\"", t.name);
        match &t.kind {
            TargetKind::Chessboard {
                rows,
                cols,
                spacing,
            } => {
                m.insert("type".into(), "chessboard".into());
                m.insert("rows".into(), (*rows).into());
                m.insert("cols".into(), (*cols).into());
                m.insert("spacing".into(), number(*spacing, &what)?);
            }
            TargetKind::Scene(points) => {
                m.insert("type".into(), "scene".into());
                if !points.is_empty() {
                    let mut pm = Map::new();
                    for (id, xyz) in points {
                        pm.insert(id.0.to_string(), numbers(xyz.as_slice(), &what)?);
                    }
                    m.insert("points".into(), Value::Object(pm));
                }
            }
            TargetKind::Points(points) => {
                m.insert("type".into(), "points".into());
                let mut pm = Map::new();
                for (id, xyz) in points {
                    pm.insert(id.0.to_string(), numbers(xyz.as_slice(), &what)?);
                }
                m.insert("points".into(), Value::Object(pm));
            }
        }
        targets.insert(t.name.clone(), Value::Object(m));
    }
    root.insert("targets".into(), Value::Object(targets));
    let mut cameras = Map::new();
    for c in &obs.cameras {
        let mut m = Map::new();
        m.insert("width".into(), c.width.into());
        m.insert("height".into(), c.height.into());
        if let Some(model) = &c.model {
            m.insert("model".into(), model.as_str().into());
        }
        cameras.insert(c.name.clone(), Value::Object(m));
    }
    root.insert("cameras".into(), Value::Object(cameras));
    let mut frames = Vec::with_capacity(obs.frames.len());
    for f in &obs.frames {
        let mut m = Map::new();
        m.insert("id".into(), f.id.as_str().into());
        if let Some(t) = f.time_s {
            m.insert(
                "time".into(),
                number(t, &|| format!("frame \"{}\" time", f.id))?,
            );
        }
        let mut views = Vec::with_capacity(f.views.len());
        for (j, v) in f.views.iter().enumerate() {
            let what = || format!("frame \"{}\", view {j}", f.id);
            let mut vm = Map::new();
            let camera = obs.cameras.get(v.camera.index()).ok_or_else(|| {
                Error::invalid_argument(
                    what(),
                    format!("camera index {} does not exist", v.camera.0),
                )
            })?;
            vm.insert("camera".into(), camera.name.as_str().into());
            if let Some(t) = v.target {
                let target = obs.targets.get(t.index()).ok_or_else(|| {
                    Error::invalid_argument(what(), format!("target index {} does not exist", t.0))
                })?;
                vm.insert("target".into(), target.name.as_str().into());
            }
            if let Some(image) = &v.image {
                vm.insert("image".into(), image.as_str().into());
            }
            if let Some(s) = v.sigma_px {
                vm.insert("sigma_px".into(), number(s, &what)?);
            }
            let mut rows = Vec::with_capacity(v.points.len());
            for p in &v.points {
                rows.push(Value::Array(vec![
                    p.id.0.into(),
                    number(p.uv_px.x, &what)?,
                    number(p.uv_px.y, &what)?,
                ]));
            }
            vm.insert("points".into(), Value::Array(rows));
            views.push(Value::Object(vm));
        }
        m.insert("views".into(), Value::Array(views));
        frames.push(Value::Object(m));
    }
    root.insert("frames".into(), Value::Array(frames));
    Ok(Value::Object(root))
}
