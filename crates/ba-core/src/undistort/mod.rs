//! Undistortion: pixels and images of a calibrated camera re-expressed in an ideal pinhole
//! camera that looks the same way.
//!
//! ```text
//! points:  uv ──unproject (model's Newton inverse)──▶ x_n = (X/Z, Y/Z) ──K'──▶ uv' = K' [x_n; 1]
//!          checked: project(x_n) must return to uv within MAX_ROUND_TRIP_PX, else a failure
//! images:  for every output pixel uv':  x_n = K'⁻¹ uv'  ──project──▶ uv (source), bilinear sample
//!          an output pixel is valid when uv lies in [0, W−1]×[0, H−1] and x_n is on the inner
//!          branch of the distortion (unproject(uv) returns x_n), otherwise it is filled
//! new camera (K'):  OpenCV's getOptimalNewCameraMatrix:  alpha = 0 keeps only valid pixels,
//!          alpha = 1 the whole field of view, in between the parameters are interpolated linearly;
//!          or OpenCV's fisheye estimateNewCameraMatrixForUndistortRectify (balance, fov_scale)
//! output:  the pinhole, or a cylindrical or equirectangular image for lenses that see 180° and
//!          more (the pinhole cannot hold a ray 90° off the axis: a pinhole of such a lens warns)
//! ```
//! [`points`] undistorts single pixels and says why one fails; [`new_camera`] chooses `K'`
//! (alpha), [`balance`] the fisheye new camera of any model in any [`projection`];
//! [`remap`] builds the pixel map and resamples images (the `image` crate's buffers);
//! [`report`] undistorts an image and writes what `bacal undistort` reports. Pixels
//! follow [`crate::conventions`]: `(0, 0)` is the centre of the top-left pixel, so an image of
//! width `W` spans the pixel centres `0 ..= W − 1`. The new camera keeps the source camera's
//! frame (no rotation), so a calibration's `rig_from_camera` stays valid for it. The `bal`
//! model (looking down `−z`) is not supported.

pub mod balance;
pub mod new_camera;
pub mod observations;
pub mod points;
pub mod projection;
pub mod remap;
pub mod report;

pub mod render;

pub use balance::{Balance, balanced_new_camera};
pub use new_camera::{NewCamera, PixelRect, optimal_new_camera, pinhole_part};
pub use points::{MAX_ROUND_TRIP_PX, PointFailure, normalized, to_pinhole};
pub use projection::{OutputProjection, output_map, to_output};
pub use remap::{PixelMap, remap_image, undistortion_map};

#[cfg(test)]
mod tests;
