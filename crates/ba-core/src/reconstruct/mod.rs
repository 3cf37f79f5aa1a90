//! 3-D reconstruction with a calibrated rig: every point seen by at least two cameras in one
//! frame is triangulated ([`crate::triangulation`]), with its covariance from the pixel noise
//! and, optionally, from the calibration's own uncertainty.
//!
//! ```text
//! observations ──group (frame, target, id)──▶ tracks          (tracks)
//! calibration  ──────────────────────────────▶ rig, Σ_θ        (rig)
//! track with ≥ 2 cameras ──triangulate──▶ X (rig frame), Σ = Σ_noise [+ Σ_calibration]
//! known targets: rigid fit per frame, neighbour distances     (target_error)
//! ```
//! The pixel σ of a view is `sigma_scale · (sigma_px override, else the view's sigma_px, else
//! 1 px)` ([`ReconstructOptions`]). A point seen by one camera is skipped and counted; a point
//! whose triangulation fails (parallel rays, a pixel the model cannot invert) or lands behind a
//! camera is skipped and reported with the reason ([`Failure`]); neither is an error. Input that
//! does not fit the rig (a camera the calibration lacks, a different image size) is an
//! [`Error::Invalid`].
//!
//! # Are the calibration's and the points' errors independent?
//! `Σ = Σ_noise + Σ_calibration` assumes the calibration was estimated from *other* images
//! than the pixels being triangulated. When the very same pixels calibrated the rig (a stereo
//! calibration on a board, then reconstructing that board), the calibration has partly fitted
//! their noise: the errors are correlated, and the sum is not the covariance of the result.
//! The figures measured on simulated rigs are in the tests of this module
//! (`reconstruct/tests.rs`) and in the report of the `reconstruct` branch.

pub mod report;
pub mod rig;
pub mod target_error;
pub mod tracks;
pub mod uncertainty;

#[cfg(test)]
mod tests;

use nalgebra::Vector3;
use rayon::prelude::*;

pub use rig::{POSE_TANGENT_NAMES, Rig, RigCamera, RigCovariance, camera_from_calibration};
pub use target_error::{DistanceStats, FrameFit, TargetAccuracy, rigid_fit, target_accuracy};
pub use tracks::{PointKey, PointTrack, PointView};
pub use uncertainty::{
    CovarianceUse, PixelSigma, Sigma0Problem, SigmaSource, calibration_covariance, pixel_sigma,
};

use crate::io::observations::{DEFAULT_SIGMA_PX, Observations};
use crate::triangulation::{
    CalibrationCovariance, Observation, ParameterBlocks, Triangulation, TriangulationOptions,
    triangulate,
};
use crate::{Error, Result};

/// Options of [`reconstruct`]; [`ReconstructOptions::validate`] checks them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReconstructOptions {
    /// Triangulation options (linear method, refinement, near-parallel threshold).
    pub triangulation: TriangulationOptions,
    /// The pixel σ of every view, replacing the views' own; finite and > 0 when given.
    pub sigma_px: Option<f64>,
    /// Multiplies every pixel σ (e.g. a calibration's σ0); finite and > 0 (default 1).
    pub sigma_scale: f64,
}

impl Default for ReconstructOptions {
    fn default() -> Self {
        ReconstructOptions {
            triangulation: TriangulationOptions::default(),
            sigma_px: None,
            sigma_scale: 1.0,
        }
    }
}

impl ReconstructOptions {
    /// Checks every field against the test its documentation states.
    pub fn validate(&self) -> Result<()> {
        self.triangulation.validate()?;
        if let Some(s) = self.sigma_px
            && !(s.is_finite() && s > 0.0)
        {
            return Err(Error::invalid_argument(
                "sigma_px",
                format!("{s} must be finite and > 0"),
            ));
        }
        if !(self.sigma_scale.is_finite() && self.sigma_scale > 0.0) {
            return Err(Error::invalid_argument(
                "sigma_scale",
                format!("{} must be finite and > 0", self.sigma_scale),
            ));
        }
        Ok(())
    }
}

/// One reconstructed point.
#[derive(Clone, Debug, PartialEq)]
pub struct Point {
    /// Which point.
    pub key: PointKey,
    /// The triangulation (rig frame), with covariance and diagnostics.
    pub triangulation: Triangulation,
    /// The rig cameras that saw it, in view order.
    pub cameras: Vec<usize>,
}

/// A point seen by two or more cameras that could not be reconstructed.
#[derive(Clone, Debug, PartialEq)]
pub struct Failure {
    /// Which point.
    pub key: PointKey,
    /// Why, in words.
    pub reason: String,
}

/// What [`reconstruct`] produced.
#[derive(Clone, Debug, PartialEq)]
pub struct Reconstruction {
    /// The reconstructed points, in the order they first appear in the observations.
    pub points: Vec<Point>,
    /// Points seen by only one camera (skipped).
    pub single_view: usize,
    /// Points seen by two or more cameras that failed.
    pub failures: Vec<Failure>,
}

impl Reconstruction {
    /// Points seen by at least two cameras (reconstructed or failed).
    pub fn candidates(&self) -> usize {
        self.points.len() + self.failures.len()
    }
}

/// For each camera of the observations, its index in the rig; checks that the calibration
/// has every camera the observations name, with the same image size.
pub fn camera_map(obs: &Observations, rig: &Rig) -> Result<Vec<usize>> {
    let mut missing = Vec::new();
    let mut out = Vec::with_capacity(obs.cameras.len());
    for spec in &obs.cameras {
        match rig.index(&spec.name) {
            Some(k) => {
                let cam = &rig.cameras[k];
                if (cam.width, cam.height) != (spec.width, spec.height) {
                    return Err(Error::invalid_argument(
                        format!("camera `{}`", spec.name),
                        format!(
                            "the observations' images are {}×{} pixels but the calibration's are {}×{}",
                            spec.width, spec.height, cam.width, cam.height
                        ),
                    ));
                }
                out.push(k);
            }
            None => missing.push(spec.name.as_str()),
        }
    }
    if !missing.is_empty() {
        return Err(Error::Invalid(format!(
            "the calibration has no camera {} (it has {})",
            missing
                .iter()
                .map(|m| format!("`{m}`"))
                .collect::<Vec<_>>()
                .join(", "),
            rig.names()
                .iter()
                .map(|m| format!("`{m}`"))
                .collect::<Vec<_>>()
                .join(", ")
        )));
    }
    Ok(out)
}

/// Triangulates every point of `obs` seen by two or more cameras of `rig`, adding the
/// calibration covariance when `covariance` is given; see the [module documentation](self).
pub fn reconstruct(
    obs: &Observations,
    rig: &Rig,
    covariance: Option<&RigCovariance>,
    options: &ReconstructOptions,
) -> Result<Reconstruction> {
    options.validate()?;
    let map = camera_map(obs, rig)?;
    if let Some(c) = covariance
        && c.blocks.len() != rig.cameras.len()
    {
        return Err(Error::Invalid(format!(
            "calibration covariance describes {} cameras, the rig has {}",
            c.blocks.len(),
            rig.cameras.len()
        )));
    }
    let tracks = tracks::group(obs);
    let single_view = tracks.iter().filter(|t| t.views.len() < 2).count();
    let sigma_of = |v: &PointView| {
        options.sigma_scale
            * options
                .sigma_px
                .unwrap_or(v.sigma_px.unwrap_or(DEFAULT_SIGMA_PX))
    };
    let results: Vec<std::result::Result<Point, Failure>> = tracks
        .par_iter()
        .filter(|t| t.views.len() >= 2)
        .map(|t| {
            let fail = |reason: String| Failure { key: t.key, reason };
            let cameras: Vec<usize> = t.views.iter().map(|v| map[v.camera.index()]).collect();
            let observations: Vec<Observation<&crate::camera::Camera>> = t
                .views
                .iter()
                .zip(&cameras)
                .map(|(v, &k)| Observation {
                    camera: &rig.cameras[k].camera,
                    cam_from_rig: rig.cameras[k].cam_from_rig,
                    uv_px: v.uv_px,
                    sigma_px: sigma_of(v),
                })
                .collect();
            let blocks: Vec<ParameterBlocks>;
            let calibration = match covariance {
                Some(c) => {
                    blocks = cameras.iter().map(|&k| c.blocks[k]).collect();
                    Some(CalibrationCovariance {
                        covariance: &c.covariance,
                        blocks: &blocks,
                    })
                }
                None => None,
            };
            if zero_baseline(&observations) {
                return Err(fail(
                    "the cameras that see it share one centre (zero baseline): its depth is \
                     undetermined"
                        .to_owned(),
                ));
            }
            let tri = triangulate(&observations, &options.triangulation, calibration.as_ref())
                .map_err(|e| fail(e.to_string()))?;
            if tri.diagnostics.behind_camera {
                return Err(fail(format!(
                    "the point lies behind a camera (smallest depth {:.4e})",
                    tri.diagnostics.min_depth
                )));
            }
            Ok(Point {
                key: t.key,
                triangulation: tri,
                cameras,
            })
        })
        .collect();
    let mut points = Vec::with_capacity(results.len());
    let mut failures = Vec::new();
    for r in results {
        match r {
            Ok(p) => points.push(p),
            Err(f) => failures.push(f),
        }
    }
    Ok(Reconstruction {
        points,
        single_view,
        failures,
    })
}

/// Whether every camera of `observations` has the same centre (to 1e-12 of the centres'
/// magnitude): the rays then meet only at that centre and the point's depth is undetermined.
fn zero_baseline(observations: &[Observation<&crate::camera::Camera>]) -> bool {
    let centres: Vec<_> = observations
        .iter()
        .map(|o| o.cam_from_rig.inverse().translation)
        .collect();
    let scale = centres.iter().fold(1.0f64, |m, c| m.max(c.norm()));
    centres
        .iter()
        .all(|c| (c - centres[0]).norm() <= 1e-12 * scale)
}

/// The accuracy of the reconstructed points of known targets (see [`target_error`]).
pub fn accuracy(obs: &Observations, reconstruction: &Reconstruction) -> TargetAccuracy {
    let pts: Vec<(PointKey, Vector3<f64>)> = reconstruction
        .points
        .iter()
        .map(|p| (p.key, p.triangulation.point_rig))
        .collect();
    target_accuracy(obs, &pts)
}
