//! Gross outliers of a calibration: found by a robust pass, named, and (by default) left out
//! of the final least-squares fit, so that a few wrong corners cannot move the result and σ0
//! and every σ keep their meaning (they are the plain fit's, on the inliers).
//!
//! ```text
//! z_i  = ‖r_i‖ / σ_i                      r_i: pixel residual of observation i, σ_i its view's σ_px
//! ŝ    = √(m/(m−n)) · median_i z_i / √(2 ln 2)
//!                                         robust σ0: for r_i ~ N(0, σ0²σ_i² I₂), z_i is Rayleigh
//!                                         with median σ0 √(2 ln 2); m−n the redundancy
//! pass k = 1, 2, …: the fit with the Cauchy loss of scale a = 3 ŝ_k (in units of σ_i), started
//!        from the previous pass; ŝ_{k+1} from its residuals; until ŝ changes by < 1 % (≤ 8 passes
//!        of the full model)
//! outlier: z_i > t · ŝ                    t = `outlier_threshold` (default 5): a Gaussian inlier
//!                                         exceeds it with probability exp(−t²/2) = 3.7e-6
//! ```
//! The passes start from the linear start, not from the plain fit (which a corner hundreds of
//! pixels off can drag into a degenerate minimum), a single camera with one distortion-free
//! pass first, as the plain fit; the Cauchy loss's influence falls off as `1/z`, so such a
//! corner has next to none. What happens to the outliers is the
//! [`OutlierPolicy`]: `reject` (default) refits the plain least squares without them, `report`
//! names them and keeps the plain fit of every observation, `keep` skips the screening.

use nalgebra::Vector2;

use super::data::CalibrationData;
use super::fit::{CameraSetup, FitState, Layout, fit};
use super::quality::ObservationResidual;
use crate::camera::Camera;
use crate::solver::{Loss, LossKind, SolveOptions, SolveReport};
use crate::{Error, Result};

/// Scale of the Cauchy loss of the robust pass, in units of the robust σ0 `ŝ`.
pub const CAUCHY_SCALE: f64 = 3.0;

/// A robust σ0 below this is noise-free data (rounding only): no robust pass, and no residual
/// whose `z` is below it is an outlier.
pub const NOISE_FREE: f64 = 1e-6;

/// Largest number of robust passes.
pub const MAX_PASSES: usize = 8;

/// What the calibration does with the outliers it finds (`--outliers`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum OutlierPolicy {
    /// Name them and leave them out of the final fit (default).
    #[default]
    Reject,
    /// Name them, and keep every observation in the final fit.
    Report,
    /// No screening: every observation is used and none is named.
    Keep,
}

impl OutlierPolicy {
    /// `reject`, `report` or `keep`.
    pub fn name(self) -> &'static str {
        match self {
            OutlierPolicy::Reject => "reject",
            OutlierPolicy::Report => "report",
            OutlierPolicy::Keep => "keep",
        }
    }

    /// Parses [`OutlierPolicy::name`].
    pub fn parse(text: &str) -> Result<Self> {
        match text.trim() {
            "reject" => Ok(OutlierPolicy::Reject),
            "report" => Ok(OutlierPolicy::Report),
            "keep" => Ok(OutlierPolicy::Keep),
            other => Err(Error::Invalid(format!(
                "unknown outlier policy `{other}` (expected reject, report or keep)"
            ))),
        }
    }
}

/// One observation found to be an outlier.
#[derive(Debug, Clone, PartialEq)]
pub struct Outlier {
    /// Frame index.
    pub frame: usize,
    /// View index in the frame, as in the observations.
    pub view: usize,
    /// Camera index.
    pub camera: usize,
    /// Point id.
    pub id: u32,
    /// `projected − measured` at the robust fit, pixels.
    pub residual_px: Vector2<f64>,
    /// `z / ŝ`: the residual in units of the robust σ (module doc).
    pub normalised: f64,
}

/// What the screening found (empty with [`OutlierPolicy::Keep`]).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct OutlierReport {
    /// The policy in force.
    pub policy: OutlierPolicy,
    /// The threshold `t` in units of the robust σ0.
    pub threshold: f64,
    /// The robust σ0 `ŝ` of the last pass (`None` when the screening did not run).
    pub robust_sigma0: Option<f64>,
    /// The outliers, in the order of the observations.
    pub outliers: Vec<Outlier>,
}

/// The result of [`screen`].
pub(crate) struct Screened {
    /// The state of the last robust pass.
    pub state: FitState,
    /// Its robust σ0 `ŝ`.
    pub robust_sigma0: f64,
    /// The observations with `z > t ŝ`.
    pub outliers: Vec<Outlier>,
    /// The reports of the robust passes.
    pub reports: Vec<SolveReport>,
}

/// The robust σ0 `ŝ` of `list` (module doc); `None` without redundancy or residuals.
pub fn robust_sigma0(
    data: &CalibrationData,
    list: &[ObservationResidual],
    parameters: usize,
) -> Option<f64> {
    let mut z: Vec<f64> = list
        .iter()
        .map(|r| r.residual_px.norm() / data.frames[r.frame].views[r.view].sigma_px)
        .filter(|z| z.is_finite())
        .collect();
    let m = 2 * z.len();
    if z.is_empty() || m <= parameters {
        return None;
    }
    z.sort_by(f64::total_cmp);
    let k = z.len();
    let median = if k % 2 == 1 {
        z[k / 2]
    } else {
        0.5 * (z[k / 2 - 1] + z[k / 2])
    };
    let rayleigh_median = (2.0 * std::f64::consts::LN_2).sqrt();
    Some(median / rayleigh_median * (m as f64 / (m - parameters) as f64).sqrt())
}

/// The camera models at `state`'s intrinsics.
fn models(data: &CalibrationData, setups: &[CameraSetup], state: &FitState) -> Result<Vec<Camera>> {
    (0..data.cameras.len())
        .map(|c| {
            let info = &data.cameras[c];
            Camera::from_name_and_params(
                setups[c].family.name(),
                &state.intrinsics[c],
                info.width,
                info.height,
                Some(setups[c].geometry.pixel_size),
            )
        })
        .collect()
}

/// Every observation's pixel residual at `state` (order of the observations).
fn residuals_at(
    data: &CalibrationData,
    setups: &[CameraSetup],
    layout: &Layout,
    state: &FitState,
) -> Result<Vec<ObservationResidual>> {
    let cameras = models(data, setups, state)?;
    let mut list = Vec::new();
    for (f, frame) in data.frames.iter().enumerate() {
        for (v, view) in frame.views.iter().enumerate() {
            let Some(slot) = layout.slot_of_view[f][v] else {
                continue;
            };
            let c = view.camera;
            let cam_from_target = layout.cam_from_target(state, c, slot);
            for (p, x) in view.points.iter().enumerate() {
                let r = cameras[c]
                    .project(&cam_from_target.transform_point(x))
                    .map_or(Vector2::new(f64::NAN, f64::NAN), |uv| uv - view.pixels[p]);
                list.push(ObservationResidual {
                    frame: f,
                    view: v,
                    camera: c,
                    id: view.ids[p],
                    residual_px: r,
                });
            }
        }
    }
    Ok(list)
}

/// The robust passes from `state` (the linear start), first with `first_setups` (distortion
/// held at 0) when given, and the observations beyond `threshold · ŝ` at the last one (module
/// doc).
#[allow(clippy::too_many_arguments)]
pub(crate) fn screen(
    data: &CalibrationData,
    setups: &[CameraSetup],
    first_setups: Option<&[CameraSetup]>,
    layout: &Layout,
    state: &FitState,
    options: &SolveOptions,
    threshold: f64,
) -> Result<Screened> {
    let parameters: usize = setups
        .iter()
        .map(|s| s.family.param_names().len() - s.fixed_coords().len())
        .sum::<usize>()
        + 6 * (layout.slot_names.len() + usize::from(layout.joint) * (data.cameras.len() - 1));
    let no_scale = || Error::Numerical("no robust scale: no redundancy".into());
    let mut list = residuals_at(data, setups, layout, state)?;
    let mut s = robust_sigma0(data, &list, parameters).ok_or_else(no_scale)?;
    let mut state = state.clone();
    let mut reports = Vec::new();
    let stages = first_setups.into_iter().chain(std::iter::repeat(setups));
    for (pass, stage) in stages.take(MAX_PASSES + 1).enumerate() {
        if s < NOISE_FREE {
            break; // noise-free data: nothing to down-weight
        }
        let loss = Loss::try_new(LossKind::Cauchy, CAUCHY_SCALE * s)?;
        let out = fit(data, stage, layout, &mut state, loss, options)?;
        reports.push(out.report);
        list = residuals_at(data, setups, layout, &state)?;
        let next = robust_sigma0(data, &list, parameters).ok_or_else(no_scale)?;
        let settled = (next - s).abs() <= 0.01 * s;
        s = next;
        let full_model = first_setups.is_none() || pass > 0;
        if settled && full_model {
            break;
        }
    }
    let outliers = list
        .iter()
        .filter_map(|r| {
            let view = &data.frames[r.frame].views[r.view];
            let z = r.residual_px.norm() / view.sigma_px;
            // A residual that cannot be evaluated (NaN) is an outlier too.
            let beyond = z.is_nan() || z > (threshold * s).max(NOISE_FREE);
            beyond.then(|| Outlier {
                frame: r.frame,
                view: view.index,
                camera: r.camera,
                id: r.id,
                residual_px: r.residual_px,
                normalised: if s > 0.0 { z / s } else { f64::INFINITY },
            })
        })
        .collect();
    Ok(Screened {
        state,
        robust_sigma0: s,
        outliers,
        reports,
    })
}

/// `data` without the observations `outliers` names.
pub(crate) fn without(data: &CalibrationData, outliers: &[Outlier]) -> CalibrationData {
    let mut out = data.clone();
    for (f, frame) in out.frames.iter_mut().enumerate() {
        for view in &mut frame.views {
            let drop: Vec<u32> = outliers
                .iter()
                .filter(|o| o.frame == f && o.view == view.index)
                .map(|o| o.id)
                .collect();
            if drop.is_empty() {
                continue;
            }
            let keep: Vec<bool> = view.ids.iter().map(|id| !drop.contains(id)).collect();
            let mut k = keep.iter();
            view.ids.retain(|_| *k.next().unwrap_or(&true));
            let mut k = keep.iter();
            view.points.retain(|_| *k.next().unwrap_or(&true));
            let mut k = keep.iter();
            view.pixels.retain(|_| *k.next().unwrap_or(&true));
        }
    }
    out
}

/// `frame "03" camera "left" id 17 (|r| 45.2 px)` for the log.
pub fn describe(data: &CalibrationData, o: &Outlier) -> String {
    format!(
        "frame \"{}\" camera \"{}\" id {} (|r| {:.2} px)",
        data.frames[o.frame].id,
        data.cameras[o.camera].name,
        o.id,
        o.residual_px.norm()
    )
}
