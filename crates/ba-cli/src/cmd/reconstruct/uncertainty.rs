//! The uncertainty sources of `bacal reconstruct` (`ba_core::reconstruct::uncertainty`) from
//! the flags, with their messages and warnings.

use anyhow::Context;
use ba_core::io::calibration;
use ba_core::reconstruct::{
    CovarianceUse, PixelSigma, Rig, RigCovariance, Sigma0Problem, calibration_covariance,
    pixel_sigma,
};

use super::Args;

/// The pixel σ the flags ask for (`--sigma-px`, default the calibration's σ0 when it has one).
pub(super) fn sigma(args: &Args, cal: &calibration::Calibration) -> anyhow::Result<PixelSigma> {
    pixel_sigma(args.sigma_px, cal).map_err(|problem| {
        let path = args.calibration.display();
        match problem {
            Sigma0Problem::Missing => {
                anyhow::anyhow!("--sigma-px calibration: {path} has no `sigma0`")
            }
            Sigma0Problem::NotPositive(s0) => anyhow::anyhow!(
                "--sigma-px calibration: {path} has sigma0 = {s0}, not a positive number"
            ),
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
    let (covariance, used) = calibration_covariance(cal, rig, !args.no_propagate_calibration)
        .with_context(|| format!("in calibration {}", args.calibration.display()))?;
    let unlisted = covariance
        .as_ref()
        .map_or_else(Vec::new, |c| c.unlisted.clone());
    if !unlisted.is_empty() {
        eprintln!(
            "bacal reconstruct: warning: the calibration covariance lacks {} (neither listed nor fixed); they are held exact, which understates the uncertainty",
            unlisted.join(", ")
        );
    }
    if used == CovarianceUse::Absent {
        eprintln!(
            "bacal reconstruct: warning: {}{} has no `covariance` block, so the calibration's uncertainty is NOT included; the point covariances hold the pixel noise only (`bacal calibrate` writes one unless --no-covariance; --no-propagate-calibration says this is intended)",
            if args.propagate_calibration {
                "--propagate-calibration: "
            } else {
                ""
            },
            args.calibration.display()
        );
    }
    Ok((covariance, used, unlisted))
}
