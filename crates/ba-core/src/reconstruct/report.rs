//! What a reconstruction writes: the `bacal.points/1` document with bacal's added `"target"`
//! and `"flags"` per point ([`points_text`], [`cloud`]), the figures of the summary
//! ([`rms_px`], [`ray_angles`], [`near_parallel_count`]) and the `bacal.reconstruct-report/1`
//! document ([`report_value`], specified in `docs/FORMATS.md`).

use serde_json::{Map, Value, json};

use super::{Point, Reconstruction, TargetAccuracy};
use crate::io::observations::Observations;
use crate::io::points;
use crate::{Error, Result};

/// The points as a `bacal.points/1` cloud.
pub fn cloud(obs: &Observations, rec: &Reconstruction, units: Option<&str>) -> points::PointCloud {
    points::PointCloud {
        units: units.map(str::to_owned),
        frame: "rig".into(),
        points: rec
            .points
            .iter()
            .map(|p| point_entry(p, &obs.frames[p.key.frame.index()].id))
            .collect(),
    }
}

/// One point of the `bacal.points/1` cloud (`frame`: its frame id).
pub fn point_entry(p: &Point, frame: &str) -> points::ReconstructedPoint {
    let t = &p.triangulation;
    points::ReconstructedPoint {
        frame: frame.to_owned(),
        id: p.key.id.0,
        xyz: t.point_rig,
        cov: t.covariance.as_ref().map(points::upper_triangle),
        rms_px: t.diagnostics.rms_reprojection_px,
        views: t.diagnostics.n_views as u32,
        ray_angle_deg: Some(t.diagnostics.max_ray_angle_deg),
    }
}

/// The `bacal.points/1` text with bacal's added `target` and `flags`, one point per line.
pub fn points_text(
    obs: &Observations,
    rec: &Reconstruction,
    units: Option<&str>,
) -> Result<String> {
    let value = points::to_value(&cloud(obs, rec, units))?;
    let Value::Object(mut root) = value else {
        return Err(Error::Invalid("points document is not an object".into()));
    };
    if let Some(Value::Array(list)) = root.get_mut("points") {
        for (v, p) in list.iter_mut().zip(&rec.points) {
            let Value::Object(m) = v else { continue };
            if let Some(t) = p.key.target {
                m.insert("target".into(), obs.target(t).name.clone().into());
            }
            let flags = flags(p);
            if !flags.is_empty() {
                m.insert("flags".into(), json!(flags));
            }
        }
    }
    // One compact line per point, as `ba_core::io::points::to_string` writes.
    let mut out = String::from("{\n");
    let n = root.len();
    for (i, (key, v)) in root.iter().enumerate() {
        out.push_str(&format!("  {}: ", Value::String(key.clone())));
        match v {
            Value::Array(list) if key == "points" && !list.is_empty() => {
                out.push_str("[\n");
                for (k, p) in list.iter().enumerate() {
                    let sep = if k + 1 < list.len() { "," } else { "" };
                    out.push_str(&format!("    {p}{sep}\n"));
                }
                out.push_str("  ]");
            }
            _ => out.push_str(&v.to_string()),
        }
        out.push_str(if i + 1 < n { ",\n" } else { "\n" });
    }
    out.push_str("}\n");
    Ok(out)
}

/// The flags of a point: `near_parallel`, `not_converged`.
pub fn flags(p: &Point) -> Vec<&'static str> {
    let t = &p.triangulation;
    let mut out = Vec::new();
    if t.diagnostics.near_parallel {
        out.push("near_parallel");
    }
    if t.refinement.is_some_and(|r| !r.termination.converged()) {
        out.push("not_converged");
    }
    out
}

/// `(min, median, max)` of the largest ray angles.
pub fn ray_angles(rec: &Reconstruction) -> Option<(f64, f64, f64)> {
    let mut a: Vec<f64> = rec
        .points
        .iter()
        .map(|p| p.triangulation.diagnostics.max_ray_angle_deg)
        .collect();
    if a.is_empty() {
        return None;
    }
    a.sort_by(f64::total_cmp);
    Some((a[0], a[a.len() / 2], a[a.len() - 1]))
}

/// RMS reprojection error over all views of all points, pixels.
pub fn rms_px(rec: &Reconstruction) -> Option<f64> {
    let (mut sq, mut n) = (0.0, 0usize);
    for p in &rec.points {
        let d = &p.triangulation.diagnostics;
        let r = d.rms_reprojection_px?;
        sq += r * r * d.n_views as f64;
        n += d.n_views;
    }
    (n > 0).then(|| (sq / n as f64).sqrt())
}

/// How many points have their rays nearly parallel.
pub fn near_parallel_count(rec: &Reconstruction) -> usize {
    rec.points
        .iter()
        .filter(|p| p.triangulation.diagnostics.near_parallel)
        .count()
}

/// How the report describes its inputs: where σ came from, the use of the calibration's
/// covariance, and the outputs written.
#[derive(Debug, Clone, Copy)]
pub struct ReportSettings<'a> {
    /// `"observations"`, `"flag"` or `"calibration"`, with the value when one applies.
    pub sigma: (&'a str, Option<f64>),
    /// `"not requested"`, `"propagated"` or `"absent"`.
    pub calibration_covariance: &'a str,
    /// Calibration parameters neither listed in its covariance nor fixed.
    pub unlisted: &'a [String],
    /// The points file and PLY file written (as named to the user), if any.
    pub outputs: (Option<&'a str>, Option<&'a str>),
}

/// The `bacal.reconstruct-report/1` document.
pub fn report_value(
    obs: &Observations,
    rec: &Reconstruction,
    acc: &TargetAccuracy,
    units: Option<&str>,
    settings: &ReportSettings<'_>,
) -> Value {
    let (sigma, unlisted) = (settings.sigma, settings.unlisted);
    let mut m = Map::new();
    m.insert("format".into(), "bacal.reconstruct-report/1".into());
    m.insert("units".into(), units.map_or(Value::Null, Value::from));
    m.insert("frame".into(), "rig".into());
    m.insert("points".into(), rec.points.len().into());
    m.insert("single_view_skipped".into(), rec.single_view.into());
    m.insert("failed".into(), rec.failures.len().into());
    m.insert("near_parallel".into(), near_parallel_count(rec).into());
    m.insert("rms_px".into(), json!(rms_px(rec)));
    m.insert(
        "ray_angle_deg".into(),
        ray_angles(rec).map_or(
            Value::Null,
            |(lo, mid, hi)| json!({"min": lo, "median": mid, "max": hi}),
        ),
    );
    m.insert(
        "sigma_px".into(),
        json!({"source": sigma.0, "value": sigma.1}),
    );
    m.insert(
        "calibration_covariance".into(),
        settings.calibration_covariance.into(),
    );
    m.insert("unlisted_parameters".into(), json!(unlisted));
    let target = acc.fit_rms.map_or(Value::Null, |fit| {
        let frames: Vec<Value> = acc
            .fits
            .iter()
            .map(|f| {
                json!({
                    "frame": obs.frames[f.frame.index()].id,
                    "target": obs.target(f.target).name,
                    "points": f.points,
                    "rms": f.rms,
                })
            })
            .collect();
        let d = &acc.distances;
        json!({
            "fit_rms": fit,
            "distances": {"pairs": d.pairs, "rms": d.rms, "mean": d.mean, "max_abs": d.max_abs},
            "frames": frames,
        })
    });
    m.insert("target".into(), target);
    let failures: Vec<Value> = rec
        .failures
        .iter()
        .map(|f| {
            json!({
                "frame": obs.frames[f.key.frame.index()].id,
                "target": f.key.target.map(|t| obs.target(t).name.clone()),
                "id": f.key.id.0,
                "reason": f.reason,
            })
        })
        .collect();
    m.insert("failures".into(), failures.into());
    m.insert(
        "outputs".into(),
        json!({"points": settings.outputs.0, "ply": settings.outputs.1}),
    );
    Value::Object(m)
}
