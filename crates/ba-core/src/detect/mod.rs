//! Target detection in images: chessboards and AprilGrids.
//!
//! A detector reads a [`GrayImage`] and returns the target's points it found, each with its id
//! in the target's numbering and a sub-pixel position in the pixel convention of
//! [`crate::conventions`] (`(0, 0)` is the centre of the top-left pixel).
//!
//! ```text
//! chessboard  rows × cols inner corners, id = r·cols + c  (see chessboard/ for the rule that
//!             fixes r and c in every view)
//! aprilgrid   Kalibr's grid of 36h11 tags (see aprilgrid.rs; ids in board.rs)
//! ```
//!
//! Around the detectors: [`board`] parses a board spec (`chessboard:9x6:25mm`,
//! `aprilgrid:6x6:88mm:0.3`) into a target, [`load`] reads PNG and JPEG files, [`set`] detects
//! a whole set of images of one or several cameras into a `bacal.observations/1` document, and
//! [`draw`] writes debug images and [`summary`] describes a detected set (`bacal.detect-summary/1`).

pub mod aprilgrid;
pub mod board;
pub mod chessboard;
pub mod draw;
pub mod error;
pub mod load;
pub mod set;
pub mod summary;

pub use aprilgrid::{AprilGrid, find_aprilgrid};
pub use board::{Board, BoardKind, BoardSpecError};
pub use chessboard::{ChessboardOptions, Refinement, find_chessboard};
pub use error::DetectError;
pub use load::read_gray;
pub use set::{CameraImages, DetectOptions, DetectedSet, Outcome, Progress, detect_set};

/// A grey image as the detectors read it: `f32` grey levels on a 0–255 scale (16-bit images
/// are scaled by 255/65535, colour is converted to luma), pixel `(u, v)` at column `u`, row `v`.
pub type GrayImage = image::ImageBuffer<image::Luma<f32>, Vec<f32>>;

/// One target point found in an image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DetectedPoint {
    /// Id in the target's numbering (chessboard: `r·cols + c`).
    pub id: usize,
    /// Sub-pixel position `[u, v]` in pixels.
    pub uv: [f64; 2],
    /// Quality of the sub-pixel fit: the estimated standard deviation of the position, in
    /// pixels (from the fit's residuals and its normal matrix). Smaller is better.
    pub sigma_px: f64,
}

/// Why a detector found no target in an image.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum NotFound {
    /// No candidate structure of the target was found at all.
    #[error("no {target} found: {reason}")]
    NoTarget {
        /// What was looked for, e.g. `9×6 chessboard`.
        target: String,
        /// Why, in a few words (e.g. `only 31 of 54 corners`).
        reason: String,
    },
    /// A board was found but its numbering is not certain (partial chessboard, ambiguity).
    #[error("{target} found but rejected: {reason}")]
    Rejected {
        /// What was looked for.
        target: String,
        /// Why it was rejected.
        reason: String,
    },
}
