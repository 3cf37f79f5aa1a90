//! Undistorting an image through a calibration, and what `bacal undistort` reports: the
//! `bacal.undistort-report/1` documents (`docs/FORMATS.md`) and the summary lines.
//!
//! ```text
//! image:  choose the camera (the only one, or --camera) ─▶ observations::plan_camera (its new camera)
//!         ─▶ output_map (pinhole, cylindrical or equirectangular) ─▶ remap_image (bilinear)
//! ```

use std::path::Path;

use image::DynamicImage;
use serde_json::{Value, json};

use super::observations::{
    CameraPlan, UndistortOptions, UndistortedObservations, cameras_report, coordinates,
    failures_value,
};
use super::projection::output_map;
use super::remap_image;
use crate::camera::CameraModel;
use crate::reconstruct::Rig;
use crate::{Error, Result};

/// The camera of `rig` (read from `rig_path`) an image is undistorted with: `camera`, or the
/// only one.
pub fn image_camera(rig: &Rig, rig_path: &Path, camera: Option<&str>) -> Result<String> {
    match camera {
        Some(n) => Ok(n.to_string()),
        None if rig.cameras.len() == 1 => Ok(rig.cameras[0].name.clone()),
        None => Err(Error::Invalid(format!(
            "{} has cameras {}: choose one with --camera",
            rig_path.display(),
            rig.names().join(", ")
        ))),
    }
}

/// An undistorted image with its plan.
#[derive(Debug, Clone)]
pub struct UndistortedImage {
    /// The camera's plan (its new camera).
    pub plan: CameraPlan,
    /// The undistorted image (invalid pixels black).
    pub image: DynamicImage,
    /// Output pixels that have a source pixel.
    pub valid_pixels: usize,
    /// Output pixels.
    pub pixels: usize,
}

/// Undistorts `image` with the plan `plan` of a camera of `rig`. The size of the output is
/// checked against the memory limit (the map's 24 bytes a pixel and at most 8 of the image).
pub fn undistort_image(
    rig: &Rig,
    plan: CameraPlan,
    image: &DynamicImage,
    options: &UndistortOptions,
) -> Result<UndistortedImage> {
    if let Some((w, h)) = options.size {
        crate::limits::check_image("the undistorted image", w, h, 32)
            .map_err(|e| Error::invalid_argument("--size", e.to_string()))?;
    }
    let source = plan.source(rig);
    let map = output_map(&source.camera, source.width, source.height, &plan.new)?;
    let out = remap_image(image, &map)?;
    Ok(UndistortedImage {
        plan,
        image: out,
        valid_pixels: map.valid_count(),
        pixels: map.source.len(),
    })
}

/// The `bacal.undistort-report/1` of an image.
pub fn image_report(rig: &Rig, u: &UndistortedImage) -> Value {
    json!({
        "format": "bacal.undistort-report/1",
        "mode": "image",
        "cameras": cameras_report(rig, std::slice::from_ref(&u.plan)),
        "valid_pixels": u.valid_pixels,
        "pixels": u.pixels,
    })
}

/// The summary lines (stderr) of an undistorted image read from `input`, written to `output`.
pub fn image_summary(rig: &Rig, u: &UndistortedImage, input: &Path, output: &Path) -> Vec<String> {
    let source = u.plan.source(rig);
    let k = u.plan.new.camera.params();
    let mut lines = vec![format!(
        "bacal undistort: {} ({}×{}, {}) → {} ({}×{}, {} fx {:.6} fy {:.6} cx {:.6} cy {:.6}); {} of {} pixels valid",
        input.display(),
        source.width,
        source.height,
        source.camera.model_name(),
        output.display(),
        u.plan.new.width,
        u.plan.new.height,
        u.plan.new.projection.name(),
        k[0],
        k[1],
        k[2],
        k[3],
        u.valid_pixels,
        u.pixels
    )];
    lines.extend(u.plan.warnings.iter().map(|w| format!("  warning: {w}")));
    lines
}

/// The `bacal.undistort-report/1` of undistorted points.
pub fn points_report(rig: &Rig, u: &UndistortedObservations, options: &UndistortOptions) -> Value {
    let (total, failures) = (u.points, &u.failures);
    json!({
        "format": "bacal.undistort-report/1",
        "mode": "points",
        "coordinates": coordinates(options),
        "cameras": cameras_report(rig, &u.plans),
        "points": total,
        "undistorted": total - failures.len(),
        "failed": failures.len(),
        "failures": failures_value(failures),
    })
}

/// The summary lines (stderr) of undistorted points written to `output`: the counts, each
/// camera's new camera, its warnings, and the first 20 failures.
pub fn points_summary(
    rig: &Rig,
    u: &UndistortedObservations,
    options: &UndistortOptions,
    output: &Path,
) -> Vec<String> {
    let (total, failures) = (u.points, &u.failures);
    let mut lines = vec![format!(
        "bacal undistort: {} of {total} points undistorted ({}), {} failed",
        total - failures.len(),
        coordinates(options),
        failures.len()
    )];
    for p in &u.plans {
        let k = p.new.camera.params();
        let source = p.source(rig);
        lines.push(format!(
            "  camera {}: {} → pinhole fx {:.6} fy {:.6} cx {:.6} cy {:.6} ({}×{})",
            source.name,
            source.camera.model_name(),
            k[0],
            k[1],
            k[2],
            k[3],
            p.new.width,
            p.new.height
        ));
        lines.extend(p.warnings.iter().map(|w| format!("  warning: {w}")));
    }
    for f in failures.iter().take(20) {
        lines.push(format!(
            "  failed: frame \"{}\" camera {} point {} at ({}, {}): {}",
            f.frame, f.camera, f.id, f.uv.x, f.uv.y, f.reason
        ));
    }
    if failures.len() > 20 {
        lines.push(format!(
            "  … and {} more (see --json or the output's \"undistortion\")",
            failures.len() - 20
        ));
    }
    lines.push(format!("  wrote {}", output.display()));
    lines
}
