//! AprilGrid detection: Kalibr's grid of AprilTag 36h11 tags.
//!
//! ```text
//! tags:     the `aprilgrid` crate (powei-lin/aprilgrid-rs): saddle points of the Hessian,
//!           grown into a grid of quads, each quad decoded as a 36h11 tag with a 2-cell border
//!           (≤ 2 bit errors); gives each tag's id and its four corners
//! numbering Kalibr's: tag t's corners (lower-left, lower-right, upper-right, upper-left in the
//!           target frame, x right, y up on the printed sheet) are the points
//!           b, b + 1, b + 2·cols + 1, b + 2·cols with b = 4·cols·⌊t/cols⌋ + 2·(t mod cols);
//!           coordinates in [`AprilGrid::point`] (crate::sim::render::target documents the layout)
//! refine:   every corner is an X-junction (Kalibr's corner squares), refined by our
//!           centrally-symmetric fit (crate::undistort::render::refine_symmetric_corner) in a
//!           window of ±⌊0.15·side⌋ px (2 ≤ · ≤ 6), side = the tag's shortest edge in pixels,
//!           so the window stays inside the symmetric part around the corner; a corner whose
//!           fit fails or moves by more than 1.5 px keeps the crate's position
//! ```
//! Tags whose id is outside the grid are ignored. Partial views are normal: every decoded tag
//! gives its four corners; a view with no tag is [`NotFound::NoTarget`]. Images smaller than
//! 16 × 16 px are rejected before the crate sees them, and a panic inside the crate is caught
//! and reported as [`NotFound::NoTarget`].
//!
//! Evaluation of the crate (v0.8.0) on our renders: see `scripts/README.md` (detection rate
//! per tilt, corner error with and without our refinement, time per image).

use std::collections::BTreeMap;

use image::{DynamicImage, GrayImage as Gray8};
use nalgebra::Vector2;

use super::{DetectedPoint, GrayImage, NotFound};
use crate::undistort::render::refine_symmetric_corner;

/// An AprilGrid as Kalibr defines it: `cols × rows` tags of side `tag_size`, separated by
/// gaps of `spacing · tag_size`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AprilGrid {
    /// Tags per row.
    pub cols: usize,
    /// Rows of tags.
    pub rows: usize,
    /// Side of one tag (its black border included), in target units.
    pub tag_size: f64,
    /// Gap between tags as a fraction of `tag_size` (Kalibr's `tagSpacing`).
    pub spacing: f64,
}

/// Which of Kalibr's tag corners (0 lower-left, 1 lower-right, 2 upper-right, 3 upper-left)
/// the crate's corner `k` is.
const CRATE_TO_KALIBR: [usize; 4] = [0, 1, 2, 3];

/// One tag as the crate found it: its id and its corners in Kalibr's order.
pub type RawTag = (usize, [Vector2<f64>; 4]);

/// The tags the `aprilgrid` crate finds in `image`, unrefined, corners in Kalibr's order
/// (the crate's raw output, for comparisons).
pub fn aprilgrid_crate_tags(image: &GrayImage, grid: &AprilGrid) -> Result<Vec<RawTag>, NotFound> {
    let not_found = |reason: &str| NotFound::NoTarget {
        target: format!("{}×{} AprilGrid", grid.cols, grid.rows),
        reason: reason.into(),
    };
    let (w, h) = image.dimensions();
    if w < 16 || h < 16 {
        return Err(not_found("image smaller than 16×16 px"));
    }
    let bytes: Vec<u8> = image
        .as_raw()
        .iter()
        .map(|&v| v.round().clamp(0.0, 255.0) as u8)
        .collect();
    let gray = Gray8::from_raw(w, h, bytes).ok_or_else(|| not_found("image buffer size"))?;
    let dynamic = DynamicImage::ImageLuma8(gray);
    let params = aprilgrid::detector::DetectorParams {
        tag_spacing_ratio: grid.spacing as f32,
        ..aprilgrid::detector::DetectorParams::default_params()
    };
    let detected = std::panic::catch_unwind(|| {
        aprilgrid::detector::TagDetector::new(&aprilgrid::TagFamily::T36H11, Some(params))
            .detect(&dynamic)
    })
    .map_err(|_| not_found("the tag detector failed on this image"))?;
    let tags = grid.cols * grid.rows;
    let mut out: BTreeMap<usize, [Vector2<f64>; 4]> = BTreeMap::new();
    for (id, corners) in detected {
        let id = id as usize;
        if id >= tags {
            continue;
        }
        let mut kalibr = [Vector2::zeros(); 4];
        for (k, (u, v)) in corners.iter().enumerate() {
            kalibr[CRATE_TO_KALIBR[k]] = Vector2::new(f64::from(*u), f64::from(*v));
        }
        out.insert(id, kalibr);
    }
    if out.is_empty() {
        return Err(not_found("no tag of the grid decoded"));
    }
    Ok(out.into_iter().collect())
}

/// Finds the tags of `grid` in `image`: every tag found gives its four corners, sorted by id
/// (Kalibr's numbering); see the [module documentation](self).
///
/// Partial views are normal: the ids are known from the tags' codes.
pub fn find_aprilgrid(image: &GrayImage, grid: &AprilGrid) -> Result<Vec<DetectedPoint>, NotFound> {
    let tags = aprilgrid_crate_tags(image, grid)?;
    let (w, h) = image.dimensions();
    let mut points = Vec::with_capacity(4 * tags.len());
    for (tag, corners) in tags {
        let side = (0..4)
            .map(|k| (corners[k] - corners[(k + 1) % 4]).norm())
            .fold(f64::INFINITY, f64::min);
        let half_window = (0.15 * side).floor().clamp(2.0, 6.0) as u32;
        for (id, raw) in grid.tag_corner_ids(tag).into_iter().zip(corners) {
            let refined = refine_symmetric_corner(
                |x, y| f64::from(image.get_pixel(x, y)[0]),
                w,
                h,
                &raw,
                half_window,
            )
            .filter(|(q, _)| (q - raw).norm() <= 1.5);
            let (uv, sigma_px) = refined.unwrap_or((raw, 1.0));
            points.push(DetectedPoint {
                id,
                uv: [uv.x, uv.y],
                sigma_px,
            });
        }
    }
    points.sort_by_key(|p| p.id);
    Ok(points)
}

#[cfg(test)]
mod tests;
