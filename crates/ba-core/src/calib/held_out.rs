//! Held-out views: how well a model predicts views it was not fitted to (cross-validation
//! over frames), the score of `--criterion held-out` and of the family choice of `--model auto`.
//!
//! ```text
//! frames used by the layout, in order: F₀ F₁ … F_{n−1};  K = min(FOLDS, n) folds, fold k = { F_i : i mod K = k }
//! per fold k:
//!   training fit: the model on every frame not in fold k (joint layout, started from the
//!                 fit on all frames)
//!   prediction:   each held-out view's own cam_from_target fitted with the camera's
//!                 intrinsics held at the training values (one pose per view: the 6 pose
//!                 coordinates are the only thing the held-out view determines)
//!   e_v = Σ_points ‖projected − measured‖² of each held-out view v (pixels²)
//! held-out RMS = √(Σ_v e_v / Σ_v n_v)      (n_v points of view v)
//! ```
//! Unavailable (a reason instead of a score) when fewer than [`MIN_FRAMES`] frames are used,
//! when a camera seen in a fold is not seen in the rest, or when a training fit fails.

// Index loops over cameras address several parallel per-camera arrays.
#![allow(clippy::needless_range_loop)]

use super::data::CalibrationData;
use super::fit::{CameraSetup, FitState, Layout, fit};
use super::quality::residuals;
use crate::camera::Camera;
use crate::geometry::Pose;
use crate::solver::{Loss, SolveOptions};
use crate::{Error, Result};

/// Number of folds (fewer when there are fewer frames).
pub const FOLDS: usize = 5;
/// Fewest used frames for a held-out score.
pub const MIN_FRAMES: usize = 5;

/// One held-out view's prediction: `(frame, view, e_v, n_v)`.
pub type ViewScore = (usize, usize, f64, usize);

/// The held-out prediction of one model.
#[derive(Debug, Clone, PartialEq)]
pub struct HeldOut {
    /// `√(Σ e_v / Σ n_v)`, pixels.
    pub rms_px: f64,
    /// Folds used.
    pub folds: usize,
    /// Per held-out view, in frame order: `(frame, view, e_v, n_v)`.
    pub views: Vec<ViewScore>,
}

impl HeldOut {
    /// Number of held-out views.
    pub fn num_views(&self) -> usize {
        self.views.len()
    }
}

/// The layout and state restricted to the frames `keep` selects (slots renumbered).
fn restrict(layout: &Layout, state: &FitState, keep: impl Fn(usize) -> bool) -> (Layout, FitState) {
    let mut slot_of_view = Vec::with_capacity(layout.slot_of_view.len());
    let mut slot_names = Vec::new();
    let mut poses = Vec::new();
    let mut renumber = vec![None; layout.slot_names.len()];
    for (f, row) in layout.slot_of_view.iter().enumerate() {
        let mut new_row = vec![None; row.len()];
        if keep(f) {
            for (v, s) in row.iter().enumerate() {
                if let Some(s) = *s {
                    let n = *renumber[s].get_or_insert_with(|| {
                        slot_names.push(layout.slot_names[s].clone());
                        poses.push(state.poses[s]);
                        poses.len() - 1
                    });
                    new_row[v] = Some(n);
                }
            }
        }
        slot_of_view.push(new_row);
    }
    (
        Layout {
            slot_of_view,
            slot_names,
            joint: layout.joint,
        },
        FitState {
            intrinsics: state.intrinsics.clone(),
            rig_from_camera: state.rig_from_camera.clone(),
            poses,
        },
    )
}

/// The camera models of `setups` at `intrinsics`.
fn cameras(
    data: &CalibrationData,
    setups: &[CameraSetup],
    intrinsics: &[Vec<f64>],
) -> Result<Vec<Camera>> {
    (0..data.cameras.len())
        .map(|c| {
            let g = setups[c].geometry;
            Camera::from_entry_and_params(
                setups[c].family.entry(),
                &intrinsics[c],
                g.width,
                g.height,
                Some(g.pixel_size),
            )
        })
        .collect()
}

/// The held-out score of the model `setups` fitted as `state` on `layout` (see the module
/// doc): `Ok(Err(reason))` when it cannot be computed.
pub fn held_out_views(
    data: &CalibrationData,
    setups: &[CameraSetup],
    layout: &Layout,
    state: &FitState,
    loss: Loss,
    options: &SolveOptions,
) -> Result<std::result::Result<HeldOut, String>> {
    let used: Vec<usize> = (0..data.frames.len())
        .filter(|&f| layout.slot_of_view[f].iter().any(Option::is_some))
        .collect();
    if used.len() < MIN_FRAMES {
        return Ok(Err(format!(
            "{} frame{} used, fewer than {MIN_FRAMES}",
            used.len(),
            if used.len() == 1 { "" } else { "s" }
        )));
    }
    let k_folds = FOLDS.min(used.len());
    let mut views = Vec::new();
    for k in 0..k_folds {
        let test: Vec<usize> = (k..used.len()).step_by(k_folds).map(|i| used[i]).collect();
        match fold(data, setups, layout, state, &test, loss, options)? {
            Ok(mut v) => views.append(&mut v),
            Err(reason) => return Ok(Err(format!("fold {}: {reason}", k + 1))),
        }
    }
    views.sort_by_key(|&(f, v, _, _)| (f, v));
    let (sum, n) = views
        .iter()
        .fold((0.0, 0usize), |(s, n), &(_, _, e, m)| (s + e, n + m));
    if n == 0 || !sum.is_finite() {
        return Ok(Err("no held-out view could be predicted".into()));
    }
    Ok(Ok(HeldOut {
        rms_px: (sum / n as f64).sqrt(),
        folds: k_folds,
        views,
    }))
}

/// One fold: the training fit without the frames `test`, then the prediction of their views.
#[allow(clippy::too_many_arguments)]
fn fold(
    data: &CalibrationData,
    setups: &[CameraSetup],
    layout: &Layout,
    state: &FitState,
    test: &[usize],
    loss: Loss,
    options: &SolveOptions,
) -> Result<std::result::Result<Vec<ViewScore>, String>> {
    let (train_layout, mut train) = restrict(layout, state, |f| !test.contains(&f));
    // Every camera seen in the fold must be seen in the training frames.
    let seen = |lay: &Layout, c: usize, f: usize| {
        data.frames[f]
            .views
            .iter()
            .enumerate()
            .any(|(v, view)| view.camera == c && lay.slot_of_view[f][v].is_some())
    };
    for c in 0..data.cameras.len() {
        if test.iter().any(|&f| seen(layout, c, f))
            && !(0..data.frames.len()).any(|f| seen(&train_layout, c, f))
        {
            return Ok(Err(format!(
                "camera \"{}\" is seen only in the held-out frames",
                data.cameras[c].name
            )));
        }
    }
    match fit(data, setups, &train_layout, &mut train, loss, options) {
        Ok(_) => {}
        Err(e @ (Error::RankDeficient { .. } | Error::Numerical(_))) => {
            return Ok(Err(format!("the training fit failed ({e})")));
        }
        Err(e) => return Err(e),
    }
    // The prediction: one pose per held-out view, the intrinsics held.
    let mut slot_of_view: Vec<Vec<Option<usize>>> = data
        .frames
        .iter()
        .map(|f| vec![None; f.views.len()])
        .collect();
    let mut slot_names = Vec::new();
    let mut poses = Vec::new();
    for &f in test {
        for (v, view) in data.frames[f].views.iter().enumerate() {
            let Some(s) = layout.slot_of_view[f][v] else {
                continue;
            };
            let c = view.camera;
            let rig_from_camera = if layout.joint {
                train.rig_from_camera[c]
            } else {
                Pose::identity()
            };
            slot_of_view[f][v] = Some(poses.len());
            slot_names.push(format!(
                "frame \"{}\" camera \"{}\" cam_from_target",
                data.frames[f].id, data.cameras[c].name
            ));
            poses.push(rig_from_camera.inverse() * state.poses[s]);
        }
    }
    let predict_layout = Layout {
        slot_of_view,
        slot_names,
        joint: false,
    };
    let held: Vec<CameraSetup> = setups
        .iter()
        .map(|s| CameraSetup {
            user_fixed: (0..s.family.param_names().len()).collect(),
            tie_aspect: false,
            ..s.clone()
        })
        .collect();
    let mut predicted = FitState {
        intrinsics: train.intrinsics.clone(),
        rig_from_camera: vec![Pose::identity(); data.cameras.len()],
        poses,
    };
    let out = match fit(data, &held, &predict_layout, &mut predicted, loss, options) {
        Ok(out) => out,
        Err(e @ (Error::RankDeficient { .. } | Error::Numerical(_))) => {
            return Ok(Err(format!("a held-out pose fit failed ({e})")));
        }
        Err(e) => return Err(e),
    };
    let models = cameras(data, setups, &train.intrinsics)?;
    let list = residuals(data, &models, &predict_layout, &predicted, &out);
    let mut per_view: Vec<ViewScore> = Vec::new();
    for r in &list {
        match per_view.last_mut() {
            Some(last) if last.0 == r.frame && last.1 == r.view => {
                last.2 += r.residual_px.norm_squared();
                last.3 += 1;
            }
            _ => per_view.push((r.frame, r.view, r.residual_px.norm_squared(), 1)),
        }
    }
    Ok(Ok(per_view))
}
