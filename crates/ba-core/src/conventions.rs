//! The conventions of bacal, written down once. Every other module links here.
//!
//! # Frames
//! - All frames are right-handed.
//! - Camera frame: `x` right, `y` down, `z` forward (the camera looks along `+z`).
//!   A point is in front of a camera when its camera-frame `z` exceeds
//!   [`crate::camera::MIN_DEPTH`]. The one exception is the `bal` model, whose
//!   camera looks down `−z` as the BAL files define it. Wide-angle models (`kb4`, see
//!   [`crate::camera::registry`]) also image points beyond 90° off-axis: a point is projected
//!   when it is more than `MIN_DEPTH` from the camera centre and inside the model's field of
//!   view (below its angle limit), and `unproject` returns a unit vector rather than a
//!   point at `z = 1`.
//! - A pose named `a_from_b` maps coordinates in frame `b` to frame `a`:
//!   `X_a = R X_b + t`. Poses compose by name: `cam_from_world = cam_from_rig * rig_from_world`.
//! - The rig frame is the frame of the reference camera.
//!
//! # Pixels
//! `u` to the right, `v` down; `(0, 0)` is the *centre* of the top-left pixel (as in OpenCV).
//!
//! # Quaternions
//! Hamilton convention, unit norm, written `[w, x, y, z]` (scalar first) in every file and JSON
//! document. In code use nalgebra's `.w`, `.i`, `.j`, `.k` accessors, never `coords[..]`:
//! nalgebra *stores* `[x, y, z, w]`.
//!
//! # Tangent spaces and the update `x ⊞ δ`
//! - Rotation: `δ = ω ∈ R³` (radians), `R ⊞ ω = Exp(ω) · R` (left perturbation).
//! - Pose `b_from_a = (R, t)`: `δ = [ω, v]` (rotation first, radians then length units),
//!   `(R, t) ⊞ [ω, v] = (Exp(ω) R, Exp(ω) t + v)`. This is a left perturbation of the whole
//!   pose, so for `X_b = R X_a + t` the derivative at `δ = 0` is `dX_b/dδ = [−[X_b]×, I₃]`.
//! - Points and intrinsics: plain addition.
//!
//! # Jacobians
//! Named `d{out}_d{in}`; rows are outputs, columns are inputs (the layout of Ceres and mrcal).
//!
//! # Units
//! Angles in radians in code (degrees only in human-readable output and in the ω-φ-κ fields
//! that photogrammetrists read), time in seconds, pixels for image coordinates. Lengths are in
//! the observation file's `"units"` and carried to every output.
//!
//! # Camera models and their parameter order
//! Each model exposes `PARAM_NAMES` in this order, which is the order of its parameter block:
//! - `pinhole`: `[fx, fy, cx, cy]`
//! - `brown`: `[fx, fy, cx, cy, k1, k2, k3, p1, p2]` (the order of `shared/FORMATS.md`; note that
//!   OpenCV's own coefficient vector is `k1, k2, p1, p2, k3`)
//! - `photogrammetric`: `[x0, y0, f, K1, K2, K3, P1, P2]` (image-plane units; see
//!   [`crate::camera::photogrammetric`])
//! - `bal`: `[f, k1, k2]`
//! - `kb4`: `[fx, fy, cx, cy, k1, k2, k3, k4]` (Kannala–Brandt, OpenCV's `cv::fisheye` `K`
//!   and `D = (k1, k2, k3, k4)`; see [`crate::camera::kb4`])
//!
//! The list of models and everything a model declares (names, selectable terms, OpenCV
//! mapping) is [`crate::camera::registry`].
