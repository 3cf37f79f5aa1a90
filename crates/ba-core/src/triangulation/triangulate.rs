//! The whole pipeline for one point: bearings from the pixels, a linear estimate, the
//! reprojection refinement, the covariance and the diagnostics.
//!
//! ```text
//! b_i = unproject_i(uv_i)  →  rays (C_i, d_i) in the rig frame
//! X₀  = ray intersection (default) or DLT
//! X̂   = LM refinement of X₀ (unless disabled, or X₀ is not in front of every camera)
//! Σ   = Σ_noise(X̂) [+ Σ_calibration(X̂) when a calibration covariance is given]
//! ```
//! A point behind a camera is not an error: it is returned from the linear method, flagged,
//! unrefined and without covariance. Degenerate input (fewer than two views, a non-finite
//! number, a pixel that cannot be unprojected, parallel rays) is an error.

use nalgebra::{Matrix3, Vector3};

use super::covariance::{CalibrationCovariance, calibration_covariance, noise_covariance};
use super::diagnostics::{Diagnostics, NEAR_PARALLEL_DEG};
use super::dlt::triangulate_dlt;
use super::midpoint::intersect_rays;
use super::observation::{Observation, TriangulationCamera};
use super::ray::{NormalizedView, Ray};
use super::refine::{RefineOptions, Refinement, normal_equations, refine};
use crate::{Error, Result};

/// The linear method that gives the initial point.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum LinearMethod {
    /// The least-squares intersection of the rays ([`super::midpoint`]).
    #[default]
    RayIntersection,
    /// The homogeneous DLT on normalised coordinates ([`super::dlt`]).
    Dlt,
}

/// Options of [`triangulate`]; [`TriangulationOptions::validate`] checks them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TriangulationOptions {
    /// The initial estimate.
    pub linear: LinearMethod,
    /// Refinement options, or `None` to report the linear point.
    pub refine: Option<RefineOptions>,
    /// Flag the point near-parallel when its largest ray angle is below this many degrees;
    /// finite and ≥ 0 (default [`NEAR_PARALLEL_DEG`]).
    pub near_parallel_deg: f64,
}

impl Default for TriangulationOptions {
    fn default() -> Self {
        TriangulationOptions {
            linear: LinearMethod::default(),
            refine: Some(RefineOptions::default()),
            near_parallel_deg: NEAR_PARALLEL_DEG,
        }
    }
}

impl TriangulationOptions {
    /// Checks every field against the test its documentation states.
    pub fn validate(&self) -> Result<()> {
        if !(self.near_parallel_deg.is_finite() && self.near_parallel_deg >= 0.0) {
            return Err(Error::invalid_argument(
                "near_parallel_deg",
                format!("{} must be finite and ≥ 0", self.near_parallel_deg),
            ));
        }
        if let Some(r) = &self.refine {
            r.validate()?;
        }
        Ok(())
    }
}

/// A triangulated point (rig frame) with its uncertainty and diagnostics.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Triangulation {
    /// The reported point: refined when `refinement` is `Some`, else the linear one.
    pub point_rig: Vector3<f64>,
    /// The linear estimate.
    pub linear_point_rig: Vector3<f64>,
    /// How the refinement went, or `None` when it was disabled or impossible (a camera
    /// could not project the linear point).
    pub refinement: Option<Refinement>,
    /// `covariance_noise + covariance_calibration` (length units²), or `None` when the noise
    /// covariance is undefined.
    pub covariance: Option<Matrix3<f64>>,
    /// `(Σ J_iᵀ J_i)⁻¹` from the pixel σ at `point_rig`, or `None` when a camera cannot project
    /// the point or the information matrix is singular.
    pub covariance_noise: Option<Matrix3<f64>>,
    /// The propagated calibration covariance, when one was given (and the point projects).
    pub covariance_calibration: Option<Matrix3<f64>>,
    /// Ray angle, parallel and behind-camera flags, reprojection RMS.
    pub diagnostics: Diagnostics,
}

/// The rig-frame rays of the observations (camera bearings of the pixels), validating them.
pub fn observation_rays<C: TriangulationCamera>(
    observations: &[Observation<C>],
) -> Result<(Vec<NormalizedView>, Vec<Ray>)> {
    let mut views = Vec::with_capacity(observations.len());
    let mut rays = Vec::with_capacity(observations.len());
    for (i, obs) in observations.iter().enumerate() {
        obs.validate()
            .map_err(|e| e.during(format!("observation {i}")))?;
        let bearing = obs.camera.bearing(&obs.uv_px).ok_or_else(|| {
            Error::invalid_argument(
                format!("observation {i}"),
                format!(
                    "pixel ({}, {}) cannot be unprojected by its camera",
                    obs.uv_px.x, obs.uv_px.y
                ),
            )
        })?;
        let view = NormalizedView {
            cam_from_rig: obs.cam_from_rig,
            bearing_cam: bearing,
        };
        let ray = Ray::from_view(&view).map_err(|e| e.during(format!("observation {i}")))?;
        views.push(view);
        rays.push(ray);
    }
    Ok((views, rays))
}

/// Triangulates one point from its observations, see the [module documentation](self).
pub fn triangulate<C: TriangulationCamera>(
    observations: &[Observation<C>],
    options: &TriangulationOptions,
    calibration: Option<&CalibrationCovariance<'_>>,
) -> Result<Triangulation> {
    options.validate()?;
    if observations.len() < 2 {
        return Err(Error::Invalid(format!(
            "triangulation needs at least 2 observations, got {}",
            observations.len()
        )));
    }
    if let Some(cal) = calibration {
        cal.validate(observations)?;
    }
    let (views, rays) = observation_rays(observations)?;
    let linear = match options.linear {
        LinearMethod::RayIntersection => intersect_rays(&rays)?.point,
        LinearMethod::Dlt => triangulate_dlt(&views)?,
    };
    let in_front = |x: &Vector3<f64>| rays.iter().all(|r| r.depth_of(x) > 0.0);
    let projectable = |x: &Vector3<f64>| in_front(x) && normal_equations(observations, x).is_some();
    let refinement = match &options.refine {
        Some(ropts) if projectable(&linear) => Some(refine(observations, &linear, ropts)?),
        _ => None,
    };
    let point = refinement.as_ref().map_or(linear, |r| r.point);
    let rms = normal_equations(observations, &point)
        .map(|ne| (ne.sq_px / observations.len() as f64).sqrt());
    let diagnostics = Diagnostics::new(&rays, &point, options.near_parallel_deg, rms);

    let (mut covariance_noise, mut covariance_calibration) = (None, None);
    if projectable(&point) {
        covariance_noise = match noise_covariance(observations, &point) {
            Ok(c) => Some(c),
            Err(Error::RankDeficient { .. }) => None,
            Err(e) => return Err(e),
        };
        if let (Some(cal), Some(_)) = (calibration, covariance_noise) {
            covariance_calibration = Some(calibration_covariance(observations, &point, cal)?);
        }
    }
    let covariance =
        covariance_noise.map(|n| n + covariance_calibration.unwrap_or_else(Matrix3::zeros));
    Ok(Triangulation {
        point_rig: point,
        linear_point_rig: linear,
        refinement,
        covariance,
        covariance_noise,
        covariance_calibration,
        diagnostics,
    })
}
