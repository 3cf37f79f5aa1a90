//! Where the uncertainty of reconstructed points comes from: the pixel σ and the calibration's
//! covariance. The defaults are the honest ones: the calibration's σ0 scales each view's
//! `sigma_px` when the calibration has one, and its covariance block is propagated when it has
//! one (docs/FORMATS.md, `reconstruct-report/1`).

use super::{Rig, RigCovariance};
use crate::Result;
use crate::io::calibration::Calibration;

/// Where the pixel σ comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SigmaSource {
    /// This many pixels for every view.
    Px(f64),
    /// The calibration's σ0 times each view's `sigma_px` (default 1).
    Calibration,
    /// Each view's `sigma_px` (default 1 px), without the calibration's σ0.
    Observations,
}

impl SigmaSource {
    /// `calibration`, `observations` or a number of pixels > 0.
    pub fn parse(s: &str) -> std::result::Result<Self, String> {
        match s {
            "calibration" => return Ok(SigmaSource::Calibration),
            "observations" => return Ok(SigmaSource::Observations),
            _ => {}
        }
        match s.parse::<f64>() {
            Ok(x) if x.is_finite() && x > 0.0 => Ok(SigmaSource::Px(x)),
            _ => Err(format!(
                "`{s}` is neither a number of pixels > 0 nor `calibration` nor `observations`"
            )),
        }
    }
}

/// The pixel σ of the reconstruction: `per_view` for every view (else each view's
/// `sigma_px`), times `scale`; `source` names it in the report.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PixelSigma {
    /// One σ for every view (`None`: each view's `sigma_px`).
    pub per_view: Option<f64>,
    /// The factor on each view's σ (the calibration's σ0, else 1).
    pub scale: f64,
    /// `observations`, `flag` or `calibration`.
    pub source: &'static str,
}

/// Why the calibration's σ0 cannot be used.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Sigma0Problem {
    /// The calibration has no `sigma0`.
    Missing,
    /// Its `sigma0` is not a positive number.
    NotPositive(f64),
}

/// The pixel σ for `request`; `None` (the default) takes the calibration's σ0 when it is a
/// positive number, else each view's `sigma_px`.
pub fn pixel_sigma(
    request: Option<SigmaSource>,
    cal: &Calibration,
) -> std::result::Result<PixelSigma, Sigma0Problem> {
    let usable = |s: f64| s.is_finite() && s > 0.0;
    let request = request.unwrap_or(if cal.sigma0.is_some_and(usable) {
        SigmaSource::Calibration
    } else {
        SigmaSource::Observations
    });
    let sigma = |per_view, scale, source| PixelSigma {
        per_view,
        scale,
        source,
    };
    Ok(match request {
        SigmaSource::Observations => sigma(None, 1.0, "observations"),
        SigmaSource::Px(x) => sigma(Some(x), 1.0, "flag"),
        SigmaSource::Calibration => match cal.sigma0 {
            None => return Err(Sigma0Problem::Missing),
            Some(s0) if !usable(s0) => return Err(Sigma0Problem::NotPositive(s0)),
            Some(s0) => sigma(None, s0, "calibration"),
        },
    })
}

/// How the calibration's covariance enters the point covariances.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CovarianceUse {
    /// Not propagated, on request.
    NotRequested,
    /// Propagated.
    Propagated,
    /// Requested (or by default) but the calibration has no covariance block.
    Absent,
}

impl CovarianceUse {
    /// The report's name: `not requested`, `propagated`, `absent`.
    pub fn name(self) -> &'static str {
        match self {
            CovarianceUse::NotRequested => "not requested",
            CovarianceUse::Propagated => "propagated",
            CovarianceUse::Absent => "absent",
        }
    }
}

/// The calibration's covariance for `rig` when `propagate` (the default), and how it is used.
/// A returned covariance may lack parameters (`RigCovariance::unlisted`): they are held exact.
pub fn calibration_covariance(
    cal: &Calibration,
    rig: &Rig,
    propagate: bool,
) -> Result<(Option<RigCovariance>, CovarianceUse)> {
    if !propagate {
        return Ok((None, CovarianceUse::NotRequested));
    }
    Ok(match RigCovariance::from_calibration(cal, rig)? {
        Some(c) => (Some(c), CovarianceUse::Propagated),
        None => (None, CovarianceUse::Absent),
    })
}
