//! `bacal.calibration/1`: what `calibrate` writes and `reconstruct` reads (see
//! `shared/FORMATS.md`).
//!
//! This module knows nothing of camera models: a camera is a model name, an ordered list of
//! named intrinsics (written in the order given, which the caller takes from the model's
//! `PARAM_NAMES`) and optional named model constants such as `pixel_size` (written as
//! `"constants"`, a field this writer adds). Checking that the names fit the model is the
//! camera module's job; the reader only uses the built-in models' names to report an intrinsic
//! that `std` or `fixed` names but `intrinsics` lacks at `intrinsics.NAME`.
//!
//! The reader is lenient where a hand-written file would reasonably omit something: the
//! statistics (`rms_px`, `sigma0`, `observations`, `parameters`), `std`, `fixed`, `frames`,
//! `correlations`, `warnings` and `covariance` may be absent, and the first camera's
//! `rig_from_camera` defaults to the identity (it is the rig frame). Every other camera needs
//! its `rig_from_camera`. The writer writes every field it has.

use std::collections::HashSet;
use std::path::Path;

use indexmap::IndexMap;
use nalgebra::DMatrix;
use serde_json::{Map, Value};

use super::atomic::write_atomic;
use super::json::{self, Node, number};
use super::pose;
use crate::geometry::pose::Pose;
use crate::{Error, Result};

/// The `"format"` string this module reads and writes.
pub const FORMAT: &str = "bacal.calibration/1";

/// A whole calibration document.
#[derive(Clone, Debug, PartialEq)]
pub struct Calibration {
    /// Length units of translations, carried from the observations.
    pub units: Option<String>,
    /// RMS reprojection error over all observations, in pixels.
    pub rms_px: Option<f64>,
    /// The a-posteriori standard deviation of unit weight.
    pub sigma0: Option<f64>,
    /// Number of scalar observations used.
    pub observations: Option<u64>,
    /// Number of estimated parameters.
    pub parameters: Option<u64>,
    /// The cameras, in file order; the first is the reference (rig) camera unless the
    /// observations named another.
    pub cameras: Vec<CalibratedCamera>,
    /// Per-frame target poses.
    pub frames: Vec<CalibratedFrame>,
    /// Strongly correlated parameter pairs.
    pub correlations: Vec<Correlation>,
    /// Human-readable warnings.
    pub warnings: Vec<String>,
    /// Full covariance of some parameters, if requested.
    pub covariance: Option<Covariance>,
}

/// One calibrated camera.
#[derive(Clone, Debug, PartialEq)]
pub struct CalibratedCamera {
    /// The camera's key in `cameras`.
    pub name: String,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// The model name (`pinhole`, `brown`, `photogrammetric`, …).
    pub model: String,
    /// Intrinsics by name, in the model's parameter order.
    pub intrinsics: IndexMap<String, f64>,
    /// Model constants that are not parameters (e.g. `pixel_size`); written only when non-empty.
    pub constants: IndexMap<String, f64>,
    /// 1-σ standard deviations (σ0-scaled) of the estimated intrinsics.
    pub std: IndexMap<String, f64>,
    /// Intrinsics held constant.
    pub fixed: Vec<String>,
    /// The camera's pose in the rig frame.
    pub rig_from_camera: Pose,
    /// RMS reprojection error of this camera's observations, in pixels.
    pub rms_px: Option<f64>,
}

/// The target pose of one frame.
#[derive(Clone, Debug, PartialEq)]
pub struct CalibratedFrame {
    /// The frame id of the observations.
    pub id: String,
    /// The target's pose in the rig frame.
    pub rig_from_target: Pose,
    /// RMS reprojection error of this frame's observations, in pixels.
    pub rms_px: Option<f64>,
}

/// A pair of parameters whose correlation coefficient exceeds the threshold in force.
#[derive(Clone, Debug, PartialEq)]
pub struct Correlation {
    /// First parameter, `camera.name`.
    pub a: String,
    /// Second parameter.
    pub b: String,
    /// The correlation coefficient, in `[−1, 1]`.
    pub rho: f64,
}

/// The covariance of the listed parameters, in the order listed.
#[derive(Clone, Debug, PartialEq)]
pub struct Covariance {
    /// Parameter names, `camera.name`.
    pub parameters: Vec<String>,
    /// The symmetric `n × n` covariance.
    pub matrix: DMatrix<f64>,
}

impl Calibration {
    /// The camera called `name`.
    pub fn camera(&self, name: &str) -> Option<&CalibratedCamera> {
        self.cameras.iter().find(|c| c.name == name)
    }
}

/// Reads a calibration file.
pub fn read_file(path: &Path) -> Result<Calibration> {
    read_str(&json::read_text(path)?, path)
}

/// Parses a calibration document; `file` names it in errors.
pub fn read_str(text: &str, file: &Path) -> Result<Calibration> {
    from_value(&json::parse(text, file)?, file)
}

fn non_negative(node: &Node<'_, '_>) -> Result<f64> {
    let x = node.f64()?;
    if x < 0.0 {
        return Err(node.error(format!("expected a non-negative number, found {x}")));
    }
    Ok(x)
}

fn opt_non_negative(node: &Node<'_, '_>, key: &str) -> Result<Option<f64>> {
    node.get(key)?.map(|n| non_negative(&n)).transpose()
}

/// Reads an object of name → finite number, keeping order.
fn read_named(
    node: &Node<'_, '_>,
    check: &dyn Fn(&Node<'_, '_>) -> Result<f64>,
) -> Result<IndexMap<String, f64>> {
    let mut out = IndexMap::new();
    for (k, v) in node.entries()? {
        out.insert(k.to_owned(), check(&v)?);
    }
    Ok(out)
}

fn read_id(node: &Node<'_, '_>) -> Result<String> {
    let id = node.req("id", "a frame id (string)")?;
    match id.value() {
        Value::String(s) => Ok(s.clone()),
        Value::Number(_) => Ok(id.u64()?.to_string()),
        _ => Err(id.expected("a frame id (string)")),
    }
}

/// Reads a calibration document from parsed JSON.
pub fn from_value(value: &Value, file: &Path) -> Result<Calibration> {
    let root = Node::root(value, file);
    root.object()?;
    json::check_format(&root, "bacal.calibration", 1)?;

    let cameras_node = root.req("cameras", "an object of cameras")?;
    let mut cameras = Vec::new();
    for (i, (name, c)) in cameras_node.entries()?.enumerate() {
        cameras.push(read_camera(i, name, &c)?);
    }
    if cameras.is_empty() {
        return Err(cameras_node.error("expected at least one camera"));
    }

    let mut frames = Vec::new();
    if let Some(node) = root.get("frames")? {
        let mut ids = HashSet::new();
        for f in node.items()? {
            let id = read_id(&f)?;
            if !ids.insert(id.clone()) {
                return Err(f.child_error("id", format!("frame id \"{id}\" appears twice")));
            }
            frames.push(CalibratedFrame {
                rig_from_target: pose::read(&f.req("rig_from_target", "a pose")?)?,
                rms_px: opt_non_negative(&f, "rms_px")?,
                id,
            });
        }
    }

    let mut correlations = Vec::new();
    if let Some(node) = root.get("correlations")? {
        for c in node.items()? {
            let rho_node = c.req("rho", "a correlation coefficient in [-1, 1]")?;
            let rho = rho_node.f64()?;
            if rho.abs() > 1.0 + 1e-9 {
                return Err(rho_node.error(format!(
                    "a correlation coefficient lies in [-1, 1], found {rho}"
                )));
            }
            correlations.push(Correlation {
                a: c.req_str("a")?.to_owned(),
                b: c.req_str("b")?.to_owned(),
                rho,
            });
        }
    }

    let mut warnings = Vec::new();
    if let Some(node) = root.get("warnings")? {
        for w in node.items()? {
            warnings.push(w.str()?.to_owned());
        }
    }

    let covariance = root
        .get("covariance")?
        .map(|c| read_covariance(&c))
        .transpose()?;

    Ok(Calibration {
        units: root.opt_str("units")?.map(str::to_owned),
        rms_px: opt_non_negative(&root, "rms_px")?,
        sigma0: opt_non_negative(&root, "sigma0")?,
        observations: root.opt_u64("observations")?,
        parameters: root.opt_u64("parameters")?,
        cameras,
        frames,
        correlations,
        warnings,
        covariance,
    })
}

fn read_camera(index: usize, name: &str, c: &Node<'_, '_>) -> Result<CalibratedCamera> {
    let positive = |key: &str| -> Result<u32> {
        let n = c.req(key, "a positive integer")?;
        match n.u32()? {
            0 => Err(n.error("expected a positive integer, found 0")),
            x => Ok(x),
        }
    };
    let intrinsics_node = c.req("intrinsics", "an object of intrinsics by name")?;
    let intrinsics = read_named(&intrinsics_node, &|n| n.f64())?;
    if intrinsics.is_empty() {
        return Err(intrinsics_node.error("expected at least one intrinsic"));
    }
    let model = c
        .get("model")?
        .and_then(|m| m.str().ok().map(str::to_owned));
    let model_params = model
        .as_deref()
        .and_then(crate::reconstruct::rig::model_param_names);
    // A name in `std` or `fixed` that the model has but `intrinsics` lacks: the intrinsic is
    // what is missing, and the error names it there.
    let not_an_intrinsic = |n: &Node<'_, '_>, p: &str| {
        if let (Some(model), Some(params)) = (&model, model_params) {
            if params.contains(&p) {
                return intrinsics_node.child_error(
                    p,
                    format!(
                        "missing required field; expected the number \"{p}\" of the `{model}` \
                         model (`{}` names it)",
                        n.path()
                    ),
                );
            }
        }
        let names: Vec<&str> = intrinsics.keys().map(String::as_str).collect();
        n.error(format!(
            "\"{p}\" is not an intrinsic of camera \"{name}\" (intrinsics: {})",
            names.join(", ")
        ))
    };
    let mut std = IndexMap::new();
    if let Some(node) = c.get("std")? {
        for (k, v) in node.entries()? {
            if !intrinsics.contains_key(k) {
                return Err(not_an_intrinsic(&v, k));
            }
            std.insert(k.to_owned(), non_negative(&v)?);
        }
    }
    let mut fixed = Vec::new();
    if let Some(node) = c.get("fixed")? {
        for f in node.items()? {
            let p = f.str()?;
            if !intrinsics.contains_key(p) {
                return Err(not_an_intrinsic(&f, p));
            }
            if std.contains_key(p) {
                return Err(f.error(format!(
                    "\"{p}\" is listed as fixed but has a standard deviation in `std`"
                )));
            }
            if fixed.iter().any(|q| q == p) {
                return Err(f.error(format!("\"{p}\" is listed twice")));
            }
            fixed.push(p.to_owned());
        }
    }
    let constants = match c.get("constants")? {
        Some(node) => read_named(&node, &|n| n.f64())?,
        None => IndexMap::new(),
    };
    let rig_from_camera = match c.get("rig_from_camera")? {
        Some(p) => pose::read(&p)?,
        None if index == 0 => Pose::identity(),
        None => {
            return Err(c.child_error(
                "rig_from_camera",
                format!(
                    "missing required field; expected the pose of camera \"{name}\" in the rig frame \
                     (only the first camera may omit it)"
                ),
            ));
        }
    };
    Ok(CalibratedCamera {
        name: name.to_owned(),
        width: positive("width")?,
        height: positive("height")?,
        model: c.req_str("model")?.to_owned(),
        intrinsics,
        constants,
        std,
        fixed,
        rig_from_camera,
        rms_px: opt_non_negative(c, "rms_px")?,
    })
}

fn read_covariance(c: &Node<'_, '_>) -> Result<Covariance> {
    let mut parameters = Vec::new();
    for p in c
        .req("parameters", "an array of parameter names")?
        .items()?
    {
        parameters.push(p.str()?.to_owned());
    }
    let n = parameters.len();
    let matrix_node = c.req("matrix", "an array of rows")?;
    let rows = matrix_node.len()?;
    if rows != n {
        return Err(matrix_node.error(format!(
            "expected {n} rows (one per listed parameter), found {rows}"
        )));
    }
    let mut matrix = DMatrix::zeros(n, n);
    for (i, row) in matrix_node.items()?.enumerate() {
        let values = row.f64_vec()?;
        if values.len() != n {
            return Err(row.error(format!("expected {n} numbers, found {}", values.len())));
        }
        for (j, x) in values.into_iter().enumerate() {
            matrix[(i, j)] = x;
        }
    }
    for i in 0..n {
        if matrix[(i, i)] < 0.0 {
            return Err(matrix_node.error(format!(
                "variance of \"{}\" (diagonal entry {i}) is negative: {}",
                parameters[i],
                matrix[(i, i)]
            )));
        }
        for j in 0..i {
            let (a, b) = (matrix[(i, j)], matrix[(j, i)]);
            let scale = (matrix[(i, i)] * matrix[(j, j)]).sqrt();
            if (a - b).abs() > 1e-9 * scale.max(f64::MIN_POSITIVE) {
                return Err(matrix_node.error(format!(
                    "the covariance is not symmetric: entry ({i}, {j}) = {a} but ({j}, {i}) = {b}"
                )));
            }
        }
    }
    Ok(Covariance { parameters, matrix })
}

fn named(map: &IndexMap<String, f64>, what: &dyn Fn() -> String) -> Result<Value> {
    let mut m = Map::new();
    for (k, &v) in map {
        m.insert(k.clone(), number(v, &|| format!("{} `{k}`", what()))?);
    }
    Ok(Value::Object(m))
}

/// The JSON document of `cal`. Non-finite numbers are an [`Error::Invalid`].
pub fn to_value(cal: &Calibration) -> Result<Value> {
    let mut root = Map::new();
    root.insert("format".into(), FORMAT.into());
    if let Some(units) = &cal.units {
        root.insert("units".into(), units.as_str().into());
    }
    let top = |key: &'static str| move || format!("top-level {key}");
    if let Some(x) = cal.rms_px {
        root.insert("rms_px".into(), number(x, &top("rms_px"))?);
    }
    if let Some(x) = cal.sigma0 {
        root.insert("sigma0".into(), number(x, &top("sigma0"))?);
    }
    if let Some(x) = cal.observations {
        root.insert("observations".into(), x.into());
    }
    if let Some(x) = cal.parameters {
        root.insert("parameters".into(), x.into());
    }
    let mut cameras = Map::new();
    for c in &cal.cameras {
        let what = || format!("camera \"{}\"", c.name);
        let mut m = Map::new();
        m.insert("width".into(), c.width.into());
        m.insert("height".into(), c.height.into());
        m.insert("model".into(), c.model.as_str().into());
        m.insert("intrinsics".into(), named(&c.intrinsics, &what)?);
        if !c.constants.is_empty() {
            m.insert("constants".into(), named(&c.constants, &what)?);
        }
        m.insert(
            "std".into(),
            named(&c.std, &|| format!("std of {}", what()))?,
        );
        m.insert(
            "fixed".into(),
            Value::Array(c.fixed.iter().map(|f| f.as_str().into()).collect()),
        );
        m.insert(
            "rig_from_camera".into(),
            pose::write(&c.rig_from_camera, &what)?,
        );
        if let Some(x) = c.rms_px {
            m.insert("rms_px".into(), number(x, &what)?);
        }
        cameras.insert(c.name.clone(), Value::Object(m));
    }
    root.insert("cameras".into(), Value::Object(cameras));
    let mut frames = Vec::with_capacity(cal.frames.len());
    for f in &cal.frames {
        let what = || format!("frame \"{}\"", f.id);
        let mut m = Map::new();
        m.insert("id".into(), f.id.as_str().into());
        m.insert(
            "rig_from_target".into(),
            pose::write(&f.rig_from_target, &what)?,
        );
        if let Some(x) = f.rms_px {
            m.insert("rms_px".into(), number(x, &what)?);
        }
        frames.push(Value::Object(m));
    }
    root.insert("frames".into(), Value::Array(frames));
    let mut correlations = Vec::with_capacity(cal.correlations.len());
    for c in &cal.correlations {
        let mut m = Map::new();
        m.insert("a".into(), c.a.as_str().into());
        m.insert("b".into(), c.b.as_str().into());
        m.insert(
            "rho".into(),
            number(c.rho, &|| format!("correlation {} / {}", c.a, c.b))?,
        );
        correlations.push(Value::Object(m));
    }
    root.insert("correlations".into(), Value::Array(correlations));
    root.insert(
        "warnings".into(),
        Value::Array(cal.warnings.iter().map(|w| w.as_str().into()).collect()),
    );
    if let Some(cov) = &cal.covariance {
        let n = cov.parameters.len();
        if cov.matrix.shape() != (n, n) {
            return Err(Error::Invalid(format!(
                "covariance of {n} parameters has a {}×{} matrix",
                cov.matrix.nrows(),
                cov.matrix.ncols()
            )));
        }
        let mut m = Map::new();
        m.insert(
            "parameters".into(),
            Value::Array(cov.parameters.iter().map(|p| p.as_str().into()).collect()),
        );
        let rows = (0..n)
            .map(|i| {
                let row: Vec<f64> = cov.matrix.row(i).iter().copied().collect();
                json::numbers(&row, &|| format!("covariance row {i}"))
            })
            .collect::<Result<Vec<_>>>()?;
        m.insert("matrix".into(), Value::Array(rows));
        root.insert("covariance".into(), Value::Object(m));
    }
    Ok(Value::Object(root))
}

/// The document of `cal` as pretty-printed JSON text.
pub fn to_string(cal: &Calibration) -> Result<String> {
    Ok(json::to_pretty_string(&to_value(cal)?))
}

/// Writes `cal` to `path` atomically.
pub fn write_file(path: &Path, cal: &Calibration) -> Result<()> {
    write_atomic(path, to_string(cal)?.as_bytes())
}

#[cfg(test)]
mod tests;
