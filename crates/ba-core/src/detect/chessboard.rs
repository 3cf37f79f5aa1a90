//! Chessboard detection: the inner corners of a `cols × rows` board, numbered `r·cols + c`.

use super::{DetectedPoint, GrayImage, NotFound};

/// Settings of [`find_chessboard`].
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct ChessboardOptions {
    /// Half-width in pixels of the sub-pixel refinement window (OpenCV's cornerSubPix 11×11
    /// window is a half-width of 5).
    pub refine_half_width: usize,
}

impl Default for ChessboardOptions {
    fn default() -> Self {
        ChessboardOptions {
            refine_half_width: 5,
        }
    }
}

/// Finds the `cols × rows` inner corners of a chessboard in `image`.
///
/// On success every one of the `cols·rows` corners is returned, sorted by id.
pub fn find_chessboard(
    image: &GrayImage,
    cols: usize,
    rows: usize,
    options: &ChessboardOptions,
) -> Result<Vec<DetectedPoint>, NotFound> {
    let _ = (image, options);
    Err(NotFound::NoTarget {
        target: format!("{cols}×{rows} chessboard"),
        reason: "the chessboard detector is not built yet".into(),
    })
}
