//! The readable summary of `bacal reconstruct` (stderr).

use ba_core::io::observations::Observations;
use ba_core::reconstruct::report::{near_parallel_count, ray_angles, rms_px};
use ba_core::reconstruct::{ReconstructOptions, Reconstruction, TargetAccuracy};

use super::{Args, CovarianceUse};

#[allow(clippy::too_many_arguments)]
pub(super) fn print_summary(
    args: &Args,
    obs: &Observations,
    rec: &Reconstruction,
    acc: &TargetAccuracy,
    units: Option<&str>,
    sigma_source: &str,
    options: ReconstructOptions,
    covariance_use: CovarianceUse,
    wrote: bool,
) {
    let u = units.unwrap_or("units");
    let near = near_parallel_count(rec);
    eprintln!(
        "bacal reconstruct: {} points (rig frame of {}, {u}) from {} frames; {} seen by one camera only (skipped), {} failed, {} near-parallel (< {}°)",
        rec.points.len(),
        args.calibration.display(),
        obs.frames.len(),
        rec.single_view,
        rec.failures.len(),
        near,
        options.triangulation.near_parallel_deg
    );
    if let (Some(rms), Some((lo, mid, hi))) = (rms_px(rec), ray_angles(rec)) {
        eprintln!(
            "  reprojection RMS {rms:.4} px; ray angle min {lo:.2}°, median {mid:.2}°, max {hi:.2}°"
        );
    }
    let sigma = match (sigma_source, options.sigma_px) {
        ("flag", Some(s)) => format!("{s} px for every view (--sigma-px)"),
        ("calibration", _) => format!(
            "calibration σ0 = {:.4} × each view's sigma_px (default 1 px)",
            options.sigma_scale
        ),
        _ => "each view's sigma_px (default 1 px)".to_owned(),
    };
    let cov = match covariance_use {
        CovarianceUse::NotRequested => "pixel noise only (--no-propagate-calibration)",
        CovarianceUse::Propagated => "pixel noise + the calibration's covariance",
        CovarianceUse::Absent => "pixel noise only: the calibration has no covariance block",
    };
    eprintln!("  pixel σ: {sigma}; point covariance: {cov}");
    for f in rec.failures.iter().take(10) {
        eprintln!(
            "  failed: frame \"{}\" point {}{}: {}",
            obs.frames[f.key.frame.index()].id,
            f.key.id.0,
            f.key
                .target
                .map_or(String::new(), |t| format!(" of \"{}\"", obs.target(t).name)),
            f.reason
        );
    }
    if rec.failures.len() > 10 {
        eprintln!(
            "  … and {} more failures (see --json)",
            rec.failures.len() - 10
        );
    }
    if let Some(fit) = acc.fit_rms {
        let d = &acc.distances;
        eprintln!(
            "  target: rigid fit RMS {fit:.5} {u} over {} frames; neighbour distances: {} pairs, error RMS {:.5} {u}, mean {:+.5} {u}, max |·| {:.5} {u}",
            acc.fits.len(),
            d.pairs,
            d.rms,
            d.mean,
            d.max_abs
        );
    }
    for (what, path) in [("points", &args.output), ("PLY", &args.ply)] {
        if let Some(p) = path.as_ref().filter(|_| wrote) {
            eprintln!("  wrote {what} {}", p.display());
        }
    }
}
