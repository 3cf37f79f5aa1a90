//! `bacal calibrate`: intrinsics of every camera, rig extrinsics and target poses from views of
//! known targets (see `ba_core::calib` and `docs/calibration.md`).
//!
//! Input: a `bacal.observations/1` file, or seed 001's plain-text pair: a control-point file
//! (`--control`, lines `id X Y Z`) and one image-point file per photo (`--image-points`,
//! lines `id x y`, repeated) with `--width` and `--height`; or images with `--images … --board
//! SPEC` (the flags of `bacal detect`, see `cmd/detect.rs`), detected first, the corners kept
//! with `--save-observations FILE`.
//!
//! Outputs: `--output` (`bacal.calibration/1`), `--opencv-yaml` (OpenCV FileStorage YAML),
//! both written atomically and only after a successful calibration; a readable summary on
//! stderr (notes and warnings as they happen); `--json` prints a `bacal.solve-summary/1`
//! document with an added `"calibration"` object on stdout. Exit 2 on bad input, 1 when the
//! solve fails (rank deficient, diverged).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::Context;
use ba_core::Error;
use ba_core::calib::text::{self, TextOptions};
use ba_core::calib::{
    self, CalibrateOptions, Calibrated, CalibrationData, FixedParam, LogLevel, ModelRequest,
};
use ba_core::io::atomic::write_atomic;
use ba_core::io::json::to_pretty_string;
use ba_core::io::observations;
use ba_core::io::summary::{SolveSummary, Timings};
use ba_core::solver::Loss;
use serde_json::{Map, Value, json};

use super::detect;
use crate::exit::SolveFailed;

/// Flags of `bacal calibrate`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Observations (`bacal.observations/1`). Omit it when giving `--control` and
    /// `--image-points`.
    pub observations: Option<PathBuf>,
    /// Write the calibration (`bacal.calibration/1`) here, atomically.
    #[arg(long, short)]
    pub output: Option<PathBuf>,
    /// Camera model: auto (model selection; the observations' per-camera model, else brown),
    /// auto:brown, auto:photogrammetric, pinhole, brown, brown:k1,k2,…, photogrammetric,
    /// photogrammetric:K1,K2,….
    #[arg(long, default_value = "auto")]
    pub model: String,
    /// Hold parameters constant: `cx,cy,k3`, `left.fx=1000`. Without a value the principal
    /// point is held at the image centre, distortion terms at 0, focal lengths at their
    /// initial estimate. Repeatable.
    #[arg(long, value_name = "LIST")]
    pub fix: Vec<String>,
    /// Estimate one focal length: fx = fy (pinhole and brown).
    #[arg(long)]
    pub fix_aspect: bool,
    /// Robust loss `NAME[:SCALE]` (trivial, huber, soft_l1, cauchy, tukey), scale in units of σ.
    #[arg(long, default_value = "trivial")]
    pub loss: String,
    /// Plane units per pixel of photogrammetric cameras (default 1: plane units are pixels).
    #[arg(long)]
    pub pixel_size: Option<f64>,
    /// Warn about parameter pairs with |ρ| above this.
    #[arg(long, default_value_t = 0.9)]
    pub correlation_warning: f64,
    /// Warn when the normal matrix's condition number exceeds this.
    #[arg(long, default_value_t = 1.2e12)]
    pub condition_warning: f64,
    /// Significance level α of model selection (F test).
    #[arg(long, default_value_t = 0.01)]
    pub significance: f64,
    /// Print a machine summary (`bacal.solve-summary/1` + calibration figures) on stdout.
    #[arg(long)]
    pub json: bool,
    /// Also write OpenCV FileStorage YAML (camera_matrix, distortion_coefficients; R, T for
    /// a stereo pair), atomically.
    #[arg(long, value_name = "FILE")]
    pub opencv_yaml: Option<PathBuf>,
    /// Include the full covariance of the intrinsics and extrinsics in the calibration file.
    #[arg(long)]
    pub covariance: bool,
    /// Number of worst observations listed.
    #[arg(long, default_value_t = 10)]
    pub worst: usize,
    /// Iteration limit of each solve.
    #[arg(long, default_value_t = 200)]
    pub max_iterations: usize,
    /// Worker threads (0: all cores).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Only warnings on stderr (no notes, no summary).
    #[arg(long, short)]
    pub quiet: bool,
    /// Text input: the control-point file (`id X Y Z` per line).
    #[arg(long, value_name = "FILE", requires = "image_points")]
    pub control: Option<PathBuf>,
    /// Text input: an image-point file (`id x y` per line), one per photo; repeatable.
    #[arg(long, value_name = "FILE", requires = "control")]
    pub image_points: Vec<PathBuf>,
    /// Text input: image width in pixels.
    #[arg(long, requires = "control")]
    pub width: Option<u32>,
    /// Text input: image height in pixels.
    #[arg(long, requires = "control")]
    pub height: Option<u32>,
    /// Text input: every photo is its own camera (all in one frame, a rig) instead of one
    /// camera taking every photo.
    #[arg(long, requires = "control")]
    pub camera_per_photo: bool,
    /// Text input: `x y` are image-plane coordinates (origin at the image centre, y up, plane
    /// units; converted with --pixel-size) instead of pixels.
    #[arg(long, requires = "control")]
    pub plane_coordinates: bool,
    /// Text input: length units of the control points.
    #[arg(long, requires = "control")]
    pub units: Option<String>,
    /// Image input: `--images`, `--board`, `--camera`, `--debug-images`, `--save-observations`.
    #[command(flatten)]
    pub from_images: detect::CalibrateImages,
}

/// A library error as the CLI reports it: a failed solve exits 1, anything else 2.
fn classify(e: Error) -> anyhow::Error {
    match e {
        Error::RankDeficient(_) | Error::Numerical(_) => {
            anyhow::Error::new(SolveFailed(format!("calibration failed: {e}")))
        }
        other => anyhow::Error::new(other),
    }
}

fn options(args: &Args) -> anyhow::Result<CalibrateOptions> {
    let mut fix = Vec::new();
    for f in &args.fix {
        fix.extend(FixedParam::parse_list(f).context("--fix")?);
    }
    let options = CalibrateOptions {
        model: ModelRequest::parse(&args.model).context("--model")?,
        fix,
        fix_aspect: args.fix_aspect,
        loss: Loss::parse(&args.loss).context("--loss")?,
        pixel_size: args.pixel_size,
        correlation_warning: args.correlation_warning,
        condition_warning: args.condition_warning,
        significance: args.significance,
        max_iterations: args.max_iterations,
        threads: args.threads,
        ..CalibrateOptions::default()
    };
    options.validate()?;
    Ok(options)
}

fn input(
    args: &Args,
    detected: Option<&observations::Observations>,
) -> anyhow::Result<CalibrationData> {
    if let Some(obs) = detected {
        return Ok(CalibrationData::from_observations(obs)?);
    }
    let obs = match (&args.observations, &args.control) {
        (Some(_), Some(_)) => anyhow::bail!(
            "give either an observations file or --control with --image-points, not both"
        ),
        (None, None) => anyhow::bail!(
            "give an observations file (bacal.observations/1), images (--images IMAGE… \
             --board SPEC), or --control FILE with --image-points FILE … --width W --height H"
        ),
        (Some(path), None) => observations::read_file(path)?,
        (None, Some(control)) => {
            let (Some(width), Some(height)) = (args.width, args.height) else {
                anyhow::bail!("--control needs --width and --height (pixels)");
            };
            let plane_pixel_size = if args.plane_coordinates {
                Some(args.pixel_size.unwrap_or(1.0))
            } else {
                None
            };
            text::read(
                control,
                &args.image_points,
                &TextOptions {
                    width,
                    height,
                    camera_per_photo: args.camera_per_photo,
                    plane_pixel_size,
                    units: args.units.clone(),
                },
            )?
        }
    };
    Ok(CalibrationData::from_observations(&obs)?)
}

/// Runs `bacal calibrate`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let options = options(&args)?;
    let outputs: Vec<&Path> = args
        .output
        .iter()
        .chain(&args.opencv_yaml)
        .map(PathBuf::as_path)
        .collect();
    let detected = detect::detect_for_calibrate(
        &args.from_images,
        args.observations.is_some() || args.control.is_some(),
        &outputs,
        args.quiet,
    )?;
    let data = input(&args, detected.as_ref().map(|d| d.detection.observations()))?;
    let quiet = args.quiet;
    let mut log = |level: LogLevel, msg: &str| match level {
        LogLevel::Warning => eprintln!("bacal: warning: {msg}"),
        LogLevel::Info if !quiet => eprintln!("bacal: {msg}"),
        LogLevel::Info => {}
    };
    let cal = calib::calibrate_with_log(data, &options, &mut log).map_err(classify)?;

    // Every output is prepared before anything is written.
    let document = cal
        .to_json(args.covariance)
        .context("preparing the calibration file")?;
    let yaml = match &args.opencv_yaml {
        Some(_) => {
            let (text, notes) =
                calib::opencv_yaml::to_string(&cal).context("preparing the OpenCV YAML")?;
            for n in notes {
                eprintln!("bacal: warning: --opencv-yaml: {n}");
            }
            Some(text)
        }
        None => None,
    };
    let summary = args.json.then(|| summary_json(&cal, args.worst));
    if let Some(d) = &detected {
        d.write(quiet)?;
    }
    if let Some(path) = &args.output {
        write_atomic(path, to_pretty_string(&document).as_bytes())
            .with_context(|| format!("writing {}", path.display()))?;
    }
    if let (Some(path), Some(text)) = (&args.opencv_yaml, &yaml) {
        write_atomic(path, text.as_bytes())
            .with_context(|| format!("writing {}", path.display()))?;
    }
    if !quiet {
        eprint!("{}", summary_text(&cal, args.worst));
    }
    if let Some(s) = summary {
        println!("{}", to_pretty_string(&s).trim_end());
    }
    Ok(())
}

fn fmt_value(x: f64) -> String {
    if x == 0.0 {
        "0".into()
    } else if x.abs() >= 1e-3 && x.abs() < 1e6 {
        format!("{x:.6}")
    } else {
        format!("{x:.6e}")
    }
}

fn fmt_sigma(x: f64) -> String {
    if x.abs() >= 1e-3 && x.abs() < 1e6 {
        format!("{x:.4}")
    } else {
        format!("{x:.3e}")
    }
}

/// The readable summary printed on stderr.
pub fn summary_text(cal: &Calibrated, worst: usize) -> String {
    let mut s = String::new();
    let d = &cal.data;
    let r = &cal.report;
    let units = d.units.as_deref().unwrap_or("units");
    let used_frames = cal
        .frames
        .iter()
        .filter(|f| f.rig_from_target.is_some())
        .count();
    let _ = writeln!(
        s,
        "\ncalibration: {} camera{}, {used_frames} of {} frames, {} points ({} residuals), {} parameters",
        d.cameras.len(),
        if d.cameras.len() == 1 { "" } else { "s" },
        d.frames.len(),
        r.observations,
        r.residual_rows,
        r.parameters
    );
    let _ = writeln!(
        s,
        "  solve: {} after {} iterations ({} solves, {} iterations in all, {:.3} s); RMS {:.4} → {:.6} px",
        r.termination.name(),
        r.iterations,
        cal.totals.solves,
        cal.totals.iterations,
        cal.totals.wall_s,
        cal.totals.initial_rms_px,
        cal.rms_px
    );
    let _ = writeln!(
        s,
        "  σ0 = {:.6} (√(vᵀv/(m−n)), per coordinate, residuals divided by σ_px), redundancy {}",
        cal.quality.sigma0, cal.quality.redundancy
    );
    match (cal.quality.condition_number, cal.quality.rank) {
        (Some(c), Some(k)) => {
            let _ = writeln!(
                s,
                "  normal matrix (unit-diagonal scaling): condition number {c:.3e} (warning above {:.1e}), rank {k} of {}",
                cal.options.condition_warning, r.parameters
            );
        }
        _ => {
            let _ = writeln!(s, "  normal matrix: too large for the condition number");
        }
    }
    for c in &cal.cameras {
        let _ = writeln!(
            s,
            "\ncamera \"{}\" ({}, {}×{}): RMS {} px, {} views, {} points",
            c.name,
            c.setup.spec.spec_string(),
            c.width,
            c.height,
            c.rms_px.map_or("—".into(), |x| format!("{x:.6}")),
            c.views,
            c.points
        );
        let names = c.setup.family.param_names();
        for ((n, v), sd) in names.iter().zip(c.camera.params()).zip(&c.std) {
            match sd {
                Some(sd) => {
                    let _ = writeln!(s, "  {n:<4} {:>16} ± {}", fmt_value(v), fmt_sigma(*sd));
                }
                None => {
                    let _ = writeln!(s, "  {n:<4} {:>16}   (fixed)", fmt_value(v));
                }
            }
        }
        if let Some(g) = c.camera.geometry() {
            let _ = writeln!(s, "  (pixel size {} plane units)", g.pixel_size);
        }
        if let (Some((b, sb)), Some((rot, sr))) = (c.baseline, c.rotation_rad) {
            let t = c.rig_from_camera.translation;
            let _ = writeln!(
                s,
                "  rig_from_camera: baseline {} ± {} {units}, rotation {:.6}° ± {:.6}°, t = ({:.6}, {:.6}, {:.6})",
                fmt_value(b),
                fmt_sigma(sb),
                rot.to_degrees(),
                sr.to_degrees(),
                t.x,
                t.y,
                t.z
            );
        } else {
            let _ = writeln!(s, "  reference camera (rig frame)");
        }
    }
    if !cal.selection.is_empty() {
        let _ = writeln!(s, "\nmodel selection (α = {}):", cal.options.significance);
        for st in &cal.selection {
            let _ = writeln!(s, "  {} {}", st.parameter, st.reason);
        }
    }
    if !cal.quality.correlations.is_empty() {
        let _ = writeln!(
            s,
            "\ncorrelations |ρ| > {}:",
            cal.options.correlation_warning
        );
        for (a, b, rho) in &cal.quality.correlations {
            let _ = writeln!(s, "  {a:<28} {b:<28} {rho:+.4}");
        }
    }
    let _ = writeln!(s, "\nRMS per view (px):");
    for v in cal.view_stats() {
        let _ = writeln!(
            s,
            "  frame {:<8} view {} camera {:<12} {:>4} points  {:.4}",
            d.frames[v.frame].id, v.view, d.cameras[v.camera].name, v.points, v.rms_px
        );
    }
    if worst > 0 {
        let _ = writeln!(s, "\nworst observations:");
        for w in cal.worst(worst) {
            let _ = writeln!(
                s,
                "  frame {:<8} camera {:<12} id {:>5}  residual ({:+.4}, {:+.4}) |r| = {:.4} px",
                d.frames[w.frame].id,
                d.cameras[w.camera].name,
                w.id,
                w.residual_px.x,
                w.residual_px.y,
                w.residual_px.norm()
            );
        }
    }
    if !cal.warnings.is_empty() {
        let _ = writeln!(s, "\n{} warning(s), listed above.", cal.warnings.len());
    }
    s
}

/// `bacal.solve-summary/1` of the final solve, with a `"calibration"` object.
pub fn summary_json(cal: &Calibrated, worst: usize) -> Value {
    let r = &cal.report;
    let t = &cal.totals;
    let loss = cal.options.loss;
    // Initial figures and timings over every stage of the staged solve; the RMS of the final
    // model; the rest from the final stage's report.
    let summary = SolveSummary {
        initial_cost: t.initial_cost,
        initial_rms_px: t.initial_rms_px,
        final_rms_px: cal.rms_px,
        time_s: Timings {
            total: t.wall_s,
            ..(&t.time).into()
        },
        ..SolveSummary::from_report(r, loss)
    };
    let d = &cal.data;
    let finite = |x: f64| if x.is_finite() { json!(x) } else { Value::Null };
    let mut cameras = Map::new();
    for c in &cal.cameras {
        let names = c.setup.family.param_names();
        let params = c.camera.params();
        let mut intr = Map::new();
        let mut std = Map::new();
        let mut fixed = Vec::new();
        for ((n, v), sd) in names.iter().zip(&params).zip(&c.std) {
            intr.insert((*n).into(), finite(*v));
            match sd {
                Some(sd) => {
                    std.insert((*n).into(), finite(*sd));
                }
                None => fixed.push(json!(n)),
            }
        }
        let mut m = Map::new();
        m.insert("model".into(), json!(c.setup.family.name()));
        m.insert("model_spec".into(), json!(c.setup.spec.spec_string()));
        m.insert("intrinsics".into(), Value::Object(intr));
        m.insert("std".into(), Value::Object(std));
        m.insert("fixed".into(), Value::Array(fixed));
        m.insert("rms_px".into(), c.rms_px.map_or(Value::Null, finite));
        m.insert("views".into(), json!(c.views));
        m.insert("points".into(), json!(c.points));
        if let (Some((b, sb)), Some((rot, sr))) = (c.baseline, c.rotation_rad) {
            m.insert(
                "baseline".into(),
                json!({"value": finite(b), "std": finite(sb)}),
            );
            m.insert(
                "rotation_deg".into(),
                json!({"value": finite(rot.to_degrees()), "std": finite(sr.to_degrees())}),
            );
        }
        cameras.insert(c.name.clone(), Value::Object(m));
    }
    let views: Vec<Value> = cal
        .view_stats()
        .iter()
        .map(|v| {
            json!({"frame": d.frames[v.frame].id, "view": v.view,
                   "camera": d.cameras[v.camera].name, "points": v.points,
                   "rms_px": finite(v.rms_px)})
        })
        .collect();
    let worst_list: Vec<Value> = cal
        .worst(worst)
        .iter()
        .map(|w| {
            json!({"frame": d.frames[w.frame].id,
                   "view": d.frames[w.frame].views[w.view].index,
                   "camera": d.cameras[w.camera].name, "id": w.id,
                   "residual_px": [finite(w.residual_px.x), finite(w.residual_px.y)],
                   "norm_px": finite(w.residual_px.norm())})
        })
        .collect();
    let correlations: Vec<Value> = cal
        .quality
        .correlations
        .iter()
        .map(|(a, b, rho)| json!({"a": a, "b": b, "rho": finite(*rho)}))
        .collect();
    let excluded: Vec<Value> = cal
        .excluded
        .iter()
        .map(|e| {
            json!({"frame": d.frames[e.frame].id, "view": e.view,
                   "camera": d.cameras[e.camera].name, "reason": e.reason})
        })
        .collect();
    let calibration = json!({
        "rms_px": finite(cal.rms_px),
        "sigma0": finite(cal.quality.sigma0),
        "redundancy": cal.quality.redundancy,
        "residuals": r.residual_rows,
        "condition_number": cal.quality.condition_number.map_or(Value::Null, finite),
        "rank": cal.quality.rank,
        "solves": t.solves,
        "iterations_total": t.iterations,
        "cameras": Value::Object(cameras),
        "model_selection": cal.selection_json().unwrap_or(Value::Null),
        "correlations": correlations,
        "views": views,
        "worst": worst_list,
        "excluded_views": excluded,
        "warnings": cal.warnings,
        "notes": cal.notes,
    });
    let mut v = summary.to_value();
    if let Value::Object(m) = &mut v {
        m.insert("calibration".into(), calibration);
    }
    v
}
