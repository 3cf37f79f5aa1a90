//! What can go wrong detecting a set of images, before or besides a board not being found.

use std::path::PathBuf;

use super::board::BoardSpecError;
use super::set::ImageFailure;

/// A detection job that cannot run or found nothing. Every variant but [`DetectError::NoBoard`]
/// is bad input; `NoBoard` is a job that ran and failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DetectError {
    /// The board spec does not parse.
    #[error(transparent)]
    BoardSpec(#[from] BoardSpecError),
    /// An image could not be read: missing, not a PNG or JPEG, truncated, corrupt or too large.
    #[error("{path}: {msg}")]
    Image {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        msg: String,
    },
    /// An input (a file, folder or glob of `--camera`) names no images, or the inputs
    /// contradict each other (a frame number given twice, images of one camera of different
    /// sizes, two cameras of one name).
    #[error("{0}")]
    Input(String),
    /// The board cannot appear in the images at all (more squares than they could hold).
    #[error("camera \"{camera}\" ({width}×{height} images): {msg}")]
    BoardTooLarge {
        /// The camera.
        camera: String,
        /// Its image width in pixels.
        width: u32,
        /// Its image height in pixels.
        height: u32,
        /// What the board needs.
        msg: String,
    },
    /// The board was found in no image at all: the reason for every image.
    #[error("{}", no_board_message(.target, .failures))]
    NoBoard {
        /// The board, e.g. `9×6 chessboard`.
        target: String,
        /// Every image and why nothing was found in it.
        failures: Vec<ImageFailure>,
    },
}

impl DetectError {
    /// Whether the job ran and failed (no board anywhere) rather than having bad input.
    pub fn is_job_failure(&self) -> bool {
        matches!(self, DetectError::NoBoard { .. })
    }
}

fn no_board_message(target: &str, failures: &[ImageFailure]) -> String {
    let mut s = format!("no {target} found in any of the {} images:", failures.len());
    for f in failures {
        s.push_str(&format!("\n  {}: {}", f.path.display(), f.reason));
    }
    s
}
