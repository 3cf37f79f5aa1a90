//! `bacal undistort --calibration CAL.json (--points OBS.json | --image IN) --output OUT`:
//! pixels and images re-expressed in an ideal pinhole camera (see `ba_core::undistort`).
//!
//! # The new camera
//! Without `--alpha`, the new camera is the source camera's own `fx fy cx cy` at the source
//! size (OpenCV's `undistortPoints(…, P = K)` / `undistort(…, K)`). With `--alpha A`
//! (0 … 1), it is OpenCV's `getOptimalNewCameraMatrix`: 0 keeps only valid pixels, 1 the whole
//! field of view; `--size WxH` sets the output size (default: the source size). With
//! `--balance B` (0 … 1, default 0) and/or `--fov-scale S` (> 0, default 1) it is OpenCV's
//! `fisheye.estimateNewCameraMatrixForUndistortRectify`, for every model (kb4, double-sphere,
//! eucm, rational, brown, …): 0 fills the image along its axes, 1 keeps the whole field of view
//! along them, `S > 1` zooms out. `--projection cylindrical|equirectangular` (images only) draws
//! the output on a cylinder or a sphere instead, for lenses that see 180° and more (`fx fy cx cy`
//! then in pixels per radian; chosen with the balance as above). A pinhole output of a lens
//! whose image border sees 90° or more off the axis is not silently cropped: the command warns
//! (stderr, `--json` `"warnings"`), and `--balance` refuses it. `--new-camera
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
use ba_core::io::calibration::{self, Calibration};
use ba_core::io::commit::{Outputs, Slot};
use ba_core::io::{json as bjson, observations};
use ba_core::reconstruct::Rig;
use ba_core::undistort::OutputProjection;
use ba_core::undistort::observations::{
    CameraPlan, UndistortOptions, new_cameras_value, observations_value, plan_camera,
    undistort_observations,
};
use ba_core::undistort::report;
use serde_json::Value;

use super::outputs as out;

fn unit_interval(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(x) if (0.0..=1.0).contains(&x) => Ok(x),
        _ => Err(format!("`{s}` must be a number in [0, 1]")),
    }
}

fn positive(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(x) if x.is_finite() && x > 0.0 => Ok(x),
        _ => Err(format!("`{s}` must be a positive number")),
    }
}

fn projection(s: &str) -> Result<OutputProjection, String> {
    OutputProjection::from_name(s).map_err(|e| e.to_string())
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
    /// OpenCV's fisheye balance: 0 fills the image along its axes, 1 keeps the whole view.
    #[arg(long, value_parser = unit_interval, conflicts_with = "alpha")]
    pub balance: Option<f64>,
    /// Divides the focal length of the balanced new camera (> 1 zooms out; default 1).
    #[arg(long, value_parser = positive, conflicts_with = "alpha")]
    pub fov_scale: Option<f64>,
    /// Images: pinhole (default), cylindrical or equirectangular (for lenses ≥ 180°).
    #[arg(long, value_parser = projection, conflicts_with = "alpha")]
    pub projection: Option<OutputProjection>,
    /// Size of the undistorted image, WIDTHxHEIGHT (default: the source size).
    #[arg(long, value_parser = parse_size)]
    pub size: Option<(u32, u32)>,
    /// Write the new pinhole camera(s) here (`bacal.calibration/1`).
    #[arg(long)]
    pub new_camera: Option<PathBuf>,
    /// Points: write normalised coordinates (X/Z, Y/Z) instead of pixels.
    #[arg(long, conflicts_with_all = ["image", "alpha", "size", "balance", "fov_scale"])]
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
            balance: self.balance,
            fov_scale: self.fov_scale,
            projection: self.projection.unwrap_or_default(),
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

    for line in report::points_summary(rig, &u, &options, &args.output) {
        eprintln!("{line}");
    }
    Ok(report::points_report(rig, &u, &options))
}

fn run_image(
    args: &Args,
    path: &Path,
    cal: &Calibration,
    rig: &Rig,
    outputs: &Outputs,
    slots: &Slots,
) -> anyhow::Result<Value> {
    let name = report::image_camera(rig, &args.calibration, args.camera.as_deref())?;
    // The error names the file.
    let image = ba_core::detect::load::read_image(path).map_err(ba_core::Error::from)?;
    let size = (image.width(), image.height());
    let options = args.options();
    let plan = plan_camera(rig, &args.calibration, &name, size, &options)
        .with_context(|| format!("undistorting {}", path.display()))?;
    let u = report::undistort_image(rig, plan, &image, &options)?;
    let format = image::ImageFormat::from_path(&args.output).with_context(|| {
        format!(
            "{}: cannot tell the image format from the extension",
            args.output.display()
        )
    })?;
    let mut bytes = std::io::Cursor::new(Vec::new());
    u.image
        .write_to(&mut bytes, format)
        .with_context(|| format!("encoding {}", args.output.display()))?;
    out::stage(outputs, slots.output, bytes.get_ref())?;
    stage_new_cameras(outputs, slots, cal, rig, std::slice::from_ref(&u.plan))?;
    for line in report::image_summary(rig, &u, path, &args.output) {
        eprintln!("{line}");
    }
    Ok(report::image_report(rig, &u))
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
        assert_eq!(positive("1.5"), Ok(1.5));
        assert!(positive("0").is_err() && positive("inf").is_err());
    }
}
