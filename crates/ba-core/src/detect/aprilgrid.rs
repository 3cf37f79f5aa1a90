//! AprilGrid detection: Kalibr's grid of AprilTag 36h11 tags.

use super::{DetectedPoint, GrayImage, NotFound};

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

/// Finds the tags of `grid` in `image`: every tag found gives its four corners.
///
/// Partial views are normal: the ids are known from the tags' codes.
pub fn find_aprilgrid(image: &GrayImage, grid: &AprilGrid) -> Result<Vec<DetectedPoint>, NotFound> {
    let _ = image;
    Err(NotFound::NoTarget {
        target: format!("{}×{} AprilGrid", grid.cols, grid.rows),
        reason: "the AprilGrid detector is not built yet".into(),
    })
}
