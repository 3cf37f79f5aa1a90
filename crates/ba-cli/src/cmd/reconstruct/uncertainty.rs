//! Where the uncertainty of `bacal reconstruct`'s points comes from: the pixel σ
//! (`--sigma-px`) and the calibration's covariance (propagated by default).

use anyhow::Context;
use ba_core::io::calibration;
use ba_core::reconstruct::{Rig, RigCovariance};

use super::Args;

/// Where the pixel σ comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SigmaArg {
    /// This many pixels for every view.
    Px(f64),
    /// The calibration's σ0 times each view's `sigma_px` (default 1).
    Calibration,
    /// Each view's `sigma_px` (default 1 px), without the calibration's σ0.
    Observations,
}

pub(super) fn parse_sigma(s: &str) -> Result<SigmaArg, String> {
    match s {
        "calibration" => return Ok(SigmaArg::Calibration),
        "observations" => return Ok(SigmaArg::Observations),
        _ => {}
    }
    match s.parse::<f64>() {
        Ok(x) if x.is_finite() && x > 0.0 => Ok(SigmaArg::Px(x)),
        _ => Err(format!(
            "`{s}` is neither a number of pixels > 0 nor `calibration` nor `observations`"
        )),
    }
}

/// How the covariance was formed, for the report.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum CovarianceUse {
    NotRequested,
    Propagated,
    Absent,
}

impl CovarianceUse {
    pub(super) fn name(self) -> &'static str {
        match self {
            CovarianceUse::NotRequested => "not requested",
            CovarianceUse::Propagated => "propagated",
            CovarianceUse::Absent => "absent",
        }
    }
}

/// Where σ comes from: (a σ for every view, the scale of each view's σ, the report's source).
pub(super) fn sigma(
    args: &Args,
    cal: &calibration::Calibration,
) -> anyhow::Result<(Option<f64>, f64, &'static str)> {
    let request = match args.sigma_px {
        Some(s) => s,
        None if cal.sigma0.is_some_and(|s| s.is_finite() && s > 0.0) => SigmaArg::Calibration,
        None => SigmaArg::Observations,
    };
    Ok(match request {
        SigmaArg::Observations => (None, 1.0, "observations"),
        SigmaArg::Px(x) => (Some(x), 1.0, "flag"),
        SigmaArg::Calibration => {
            let s0 = cal.sigma0.with_context(|| {
                format!(
                    "--sigma-px calibration: {} has no `sigma0`",
                    args.calibration.display()
                )
            })?;
            if !(s0.is_finite() && s0 > 0.0) {
                anyhow::bail!(
                    "--sigma-px calibration: {} has sigma0 = {s0}, not a positive number",
                    args.calibration.display()
                );
            }
            (None, s0, "calibration")
        }
    })
}

/// The calibration's covariance, propagated unless `--no-propagate-calibration` (warnings on
/// stderr), how it was used and the parameters it lacks.
pub(super) fn rig_covariance(
    args: &Args,
    cal: &calibration::Calibration,
    rig: &Rig,
) -> anyhow::Result<(Option<RigCovariance>, CovarianceUse, Vec<String>)> {
    if args.no_propagate_calibration {
        return Ok((None, CovarianceUse::NotRequested, Vec::new()));
    }
    match RigCovariance::from_calibration(cal, rig)
        .with_context(|| format!("in calibration {}", args.calibration.display()))?
    {
        Some(c) => {
            let unlisted = c.unlisted.clone();
            if !c.unlisted.is_empty() {
                eprintln!(
                    "bacal reconstruct: warning: the calibration covariance lacks {} (neither listed nor fixed); they are held exact, which understates the uncertainty",
                    c.unlisted.join(", ")
                );
            }
            Ok((Some(c), CovarianceUse::Propagated, unlisted))
        }
        None => {
            eprintln!(
                "bacal reconstruct: warning: {}{} has no `covariance` block, so the calibration's uncertainty is NOT included; the point covariances hold the pixel noise only (`bacal calibrate` writes one unless --no-covariance; --no-propagate-calibration says this is intended)",
                if args.propagate_calibration {
                    "--propagate-calibration: "
                } else {
                    ""
                },
                args.calibration.display()
            );
            Ok((None, CovarianceUse::Absent, Vec::new()))
        }
    }
}
