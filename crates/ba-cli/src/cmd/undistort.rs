//! `bacal undistort --calibration CAL.json (--points OBS.json | --image IN) --output OUT`:
//! pixels and images re-expressed in an ideal pinhole camera (see `ba_core::undistort`).
//!
//! # The new camera
//! Without `--alpha`, the new camera is the source camera's own `fx fy cx cy` at the source
//! size (OpenCV's `undistortPoints(…, P = K)` / `undistort(…, K)`). With `--alpha A`
//! (0 … 1), it is OpenCV's `getOptimalNewCameraMatrix`: 0 keeps only valid pixels, 1 the whole
//! field of view; `--size WxH` sets the output size (default: the source size). `--new-camera
//! FILE` writes the new camera(s) as a `bacal.calibration/1` of `pinhole` cameras with the
//! source cameras' `rig_from_camera` (undistortion does not rotate the camera), so the
//! undistorted observations can be reconstructed with it; each camera gets an added
//! `"undistortion"` object `{"source_model", "alpha", "valid_roi": [x0, y0, x1, y1]}` (the
//! inclusive pixel bounds of the region holding only valid pixels, or null).
//!
//! # Points (`--points OBS.json`)
//! Writes the observations (`bacal.observations/1`) with every pixel replaced by its pixel in
//! the new pinhole camera (each camera's `model` becomes `pinhole`), or with `--normalized` by
//! the normalised coordinates `(X/Z, Y/Z)` (the pixels of the unit pinhole `fx = fy = 1,
//! cx = cy = 0`, which `--new-camera` then writes). `--camera NAME` keeps only that camera's
//! views (the others are dropped, not copied distorted). Each point goes through the model's
//! Newton inverse and is checked by projecting it back (1e-6 px); a point that fails is left
//! out and reported (stderr, `--json`, and the output's added `"undistortion"."failures"`),
//! never written wrong. `sigma_px` is scaled by the ratio of the new to the source focal length
//! (√(fx fy)); the local stretch of the distortion itself is not applied. `"image"` is
//! dropped: the coordinates no longer refer to the distorted image.
//!
//! # Images (`--image IN`)
//! Bilinear resampling of any 8/16-bit or float grey, grey-alpha, RGB or RGBA image the `image`
//! crate reads; pixels with no source are black. The output format follows the extension of
//! `--output` (PNG keeps 16 bits). `--camera` may be omitted when the calibration has one
//! camera. The image must have the calibration's size.
//!
//! The summary goes to stderr; `--json` prints a `bacal.undistort-report/1` document on stdout
//! (specified in `docs/FORMATS.md`). The work is [`ba_core::undistort::observations`] and
//! [`ba_core::undistort::remap`]; this module parses the flags and prints. When every point
//! fails, nothing is written and the command exits 1 (no result).

use std::path::{Path, PathBuf};

use anyhow::Context;
use ba_core::camera::CameraModel;
use ba_core::io::calibration::{self, Calibration};
use ba_core::io::commit::{Outputs, Slot};
use ba_core::io::{json as bjson, observations};
use ba_core::reconstruct::Rig;
use ba_core::undistort::observations::{
    CameraPlan, UndistortOptions, cameras_report, coordinates, failures_value, new_cameras_value,
    observations_value, plan_camera, undistort_observations,
};
use ba_core::undistort::{self};
use serde_json::{Value, json};

use super::outputs as out;

fn unit_interval(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(x) if (0.0..=1.0).contains(&x) => Ok(x),
        _ => Err(format!("`{s}` must be a number in [0, 1]")),
    }
}

fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let bad = || format!("`{s}` is not WIDTHxHEIGHT (e.g. 1280x960, each ≥ 2)");
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(bad)?;
    let (w, h): (u32, u32) = (w.parse().map_err(|_| bad())?, h.parse().map_err(|_| bad())?);
    if w < 2 || h < 2 {
        return Err(bad());
    }
    Ok((w, h))
}

/// Flags of `bacal undistort`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The calibration (`bacal.calibration/1`).
    #[arg(long)]
    pub calibration: PathBuf,
    /// The camera to undistort (points: only its views; images: required with several cameras).
    #[arg(long)]
    pub camera: Option<String>,
    /// Undistort the points of these observations (`bacal.observations/1`).
    #[arg(long, conflicts_with = "image", required_unless_present = "image")]
    pub points: Option<PathBuf>,
    /// Undistort this image.
    #[arg(long)]
    pub image: Option<PathBuf>,
    /// Where to write the undistorted observations or image.
    #[arg(long)]
    pub output: PathBuf,
    /// 0: keep only valid pixels; 1: keep the whole field of view (default: the source's K).
    #[arg(long, value_parser = unit_interval)]
    pub alpha: Option<f64>,
    /// Size of the undistorted image, WIDTHxHEIGHT (default: the source size).
    #[arg(long, value_parser = parse_size)]
    pub size: Option<(u32, u32)>,
    /// Write the new pinhole camera(s) here (`bacal.calibration/1`).
    #[arg(long)]
    pub new_camera: Option<PathBuf>,
    /// Points: write normalised coordinates (X/Z, Y/Z) instead of pixels.
    #[arg(long, conflicts_with_all = ["image", "alpha", "size"])]
    pub normalized: bool,
    /// Print a `bacal.undistort-report/1` document on stdout.
    #[arg(long)]
    pub json: bool,
}

impl Args {
    fn options(&self) -> UndistortOptions {
        UndistortOptions {
            alpha: self.alpha,
            size: self.size,
            normalized: self.normalized,
        }
    }
}

/// Runs `bacal undistort`.
pub fn run(args: Args) -> anyhow::Result<()> {
    // Every destination is checked before the work; nothing is written unless it succeeds.
    let mut outputs = Outputs::new();
    for p in [
        Some(&args.calibration),
        args.points.as_ref(),
        args.image.as_ref(),
    ]
    .into_iter()
    .flatten()
    {
        outputs.input(p);
    }
    let slots = Slots {
        output: out::declare(&mut outputs, "--output", &args.output)?,
        new_camera: out::declare_opt(&mut outputs, "--new-camera", args.new_camera.as_deref())?,
    };
    let cal = calibration::read_file(&args.calibration)
        .with_context(|| format!("reading calibration {}", args.calibration.display()))?;
    let rig = Rig::from_calibration(&cal)
        .with_context(|| format!("in calibration {}", args.calibration.display()))?;
    let report = match (&args.points, &args.image) {
        (Some(points), _) => run_points(&args, points, &cal, &rig, &outputs, &slots)?,
        (None, Some(image)) => run_image(&args, image, &cal, &rig, &outputs, &slots)?,
        (None, None) => anyhow::bail!("give --points OBS.json or --image FILE"),
    };
    out::commit(outputs)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    }
    Ok(())
}

/// The declared `--output` and `--new-camera`.
struct Slots {
    output: Slot,
    new_camera: Option<Slot>,
}

/// Stages the new cameras (`--new-camera`).
fn stage_new_cameras(
    outputs: &Outputs,
    slots: &Slots,
    cal: &Calibration,
    rig: &Rig,
    plans: &[CameraPlan],
) -> anyhow::Result<()> {
    if let Some(slot) = slots.new_camera {
        let value = new_cameras_value(cal, rig, plans)?;
        out::stage(outputs, slot, bjson::to_pretty_string(&value).as_bytes())?;
    }
    Ok(())
}

fn run_points(
    args: &Args,
    path: &Path,
    cal: &Calibration,
    rig: &Rig,
    outputs: &Outputs,
    slots: &Slots,
) -> anyhow::Result<Value> {
    let obs = observations::read_file(path)
        .with_context(|| format!("reading observations {}", path.display()))?;
    let options = args.options();
    let u = undistort_observations(
        &obs,
        path,
        rig,
        &args.calibration,
        args.camera.as_deref(),
        &options,
    )?;
    let value = observations_value(&u, &args.calibration.display().to_string(), &options)?;
    out::stage(
        outputs,
        slots.output,
        bjson::to_pretty_string(&value).as_bytes(),
    )?;
    stage_new_cameras(outputs, slots, cal, rig, &u.plans)?;

    let (total, failures, coordinates) = (u.points, &u.failures, coordinates(&options));
    eprintln!(
        "bacal undistort: {} of {total} points undistorted ({coordinates}), {} failed",
        total - failures.len(),
        failures.len()
    );
    for p in &u.plans {
        let k = p.new.camera.params();
        let source = p.source(rig);
        eprintln!(
            "  camera {}: {} → pinhole fx {:.6} fy {:.6} cx {:.6} cy {:.6} ({}×{})",
            source.name,
            source.camera.model_name(),
            k[0],
            k[1],
            k[2],
            k[3],
            p.new.width,
            p.new.height
        );
    }
    for f in failures.iter().take(20) {
        eprintln!(
            "  failed: frame \"{}\" camera {} point {} at ({}, {}): {}",
            f.frame, f.camera, f.id, f.uv.x, f.uv.y, f.reason
        );
    }
    if failures.len() > 20 {
        eprintln!(
            "  … and {} more (see --json or the output's \"undistortion\")",
            failures.len() - 20
        );
    }
    eprintln!("  wrote {}", args.output.display());
    Ok(json!({
        "format": "bacal.undistort-report/1",
        "mode": "points",
        "coordinates": coordinates,
        "cameras": cameras_report(rig, &u.plans),
        "points": total,
        "undistorted": total - failures.len(),
        "failed": failures.len(),
        "failures": failures_value(failures),
    }))
}

fn run_image(
    args: &Args,
    path: &Path,
    cal: &Calibration,
    rig: &Rig,
    outputs: &Outputs,
    slots: &Slots,
) -> anyhow::Result<Value> {
    let name = match &args.camera {
        Some(n) => n.clone(),
        None if rig.cameras.len() == 1 => rig.cameras[0].name.clone(),
        None => anyhow::bail!(
            "{} has cameras {}: choose one with --camera",
            args.calibration.display(),
            rig.names().join(", ")
        ),
    };
    // The error names the file.
    let image = ba_core::detect::load::read_image(path).map_err(ba_core::Error::from)?;
    let size = (image.width(), image.height());
    let plan = plan_camera(rig, &args.calibration, &name, size, &args.options())
        .with_context(|| format!("undistorting {}", path.display()))?;
    if let Some((w, h)) = args.size {
        // The map (24 bytes a pixel) and the output image (at most 8).
        ba_core::limits::check_image("the undistorted image", w, h, 32)
            .map_err(|e| ba_core::Error::invalid_argument("--size", e.to_string()))?;
    }
    let source = plan.source(rig);
    let map = undistort::undistortion_map(
        &source.camera,
        source.width,
        source.height,
        &plan.new.camera,
        plan.new.width,
        plan.new.height,
    )?;
    let out = undistort::remap_image(&image, &map)?;
    let format = image::ImageFormat::from_path(&args.output).with_context(|| {
        format!(
            "{}: cannot tell the image format from the extension",
            args.output.display()
        )
    })?;
    let mut bytes = std::io::Cursor::new(Vec::new());
    out.write_to(&mut bytes, format)
        .with_context(|| format!("encoding {}", args.output.display()))?;
    out::stage(outputs, slots.output, bytes.get_ref())?;
    let plans = [plan];
    stage_new_cameras(outputs, slots, cal, rig, &plans)?;
    let valid = map.valid_count();
    let k = plans[0].new.camera.params();
    eprintln!(
        "bacal undistort: {} ({}×{}, {}) → {} ({}×{}, pinhole fx {:.6} fy {:.6} cx {:.6} cy {:.6}); {valid} of {} pixels valid",
        path.display(),
        image.width(),
        image.height(),
        source.camera.model_name(),
        args.output.display(),
        plans[0].new.width,
        plans[0].new.height,
        k[0],
        k[1],
        k[2],
        k[3],
        map.source.len()
    );
    Ok(json!({
        "format": "bacal.undistort-report/1",
        "mode": "image",
        "cameras": cameras_report(rig, &plans),
        "valid_pixels": valid,
        "pixels": map.source.len(),
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_and_alphas_parse() {
        assert_eq!(parse_size("640x480"), Ok((640, 480)));
        assert!(parse_size("640").is_err());
        assert!(parse_size("1x480").is_err());
        assert_eq!(unit_interval("0.5"), Ok(0.5));
        assert!(unit_interval("1.5").is_err());
        assert!(unit_interval("nan").is_err());
    }
}
