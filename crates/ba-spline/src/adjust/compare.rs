//! The whole moving-camera job above one [`adjust()`]: the knot spacings asked for
//! ([`resolve_spacings`]: given, or chosen by held-out frames), solving one model or comparing
//! several ([`solve_models`]), and each model's pose errors against a truth, on its own frames
//! and on the frames every solved model estimates ([`add_pose_errors`]).
//!
//! This is what `bacal adjust` does on observations with times; the CLI only parses flags and
//! prints.

use ba_core::geometry::Pose;
use ba_core::solver::{IterationSummary, SolveOptions};
use ba_core::{Error, Result};

use super::align::{PoseErrors, pose_errors};
use super::build::{BuildOptions, Model};
use super::data::MovingCamera;
use super::solution::Trajectory;
use super::solve::{Adjusted, adjust};
use super::spacing::{
    SpacingChoice, SpacingOptions, choose_knot_spacing, choose_position_knot_spacing,
};

/// A knot spacing as asked for: chosen by held-out frames, or given.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum KnotSpacing {
    /// Chosen by held-out frames ([`choose_knot_spacing`]).
    Auto,
    /// Given, seconds (> 0).
    Seconds(f64),
}

/// The spacing of the control centres as asked for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PositionSpacing {
    /// The rotation spacing.
    Same,
    /// Its own: seconds, or `Auto` (chosen by held-out frames at multiples of the rotation
    /// spacing, [`choose_position_knot_spacing`]).
    Own(KnotSpacing),
}

impl PositionSpacing {
    /// The default for a rotation spacing: `Own(Auto)` after `Auto`, `Same` after given seconds.
    pub fn default_for(rotation: KnotSpacing) -> Self {
        match rotation {
            KnotSpacing::Auto => PositionSpacing::Own(KnotSpacing::Auto),
            KnotSpacing::Seconds(_) => PositionSpacing::Same,
        }
    }
}

/// The B-spline's knot spacings in seconds, with the held-out searches that chose them.
#[derive(Debug, Clone)]
pub struct Spacings {
    /// Spacing of the control rotations (NaN when no B-spline is solved).
    pub knot_spacing_s: f64,
    /// Spacing of the control centres (NaN when no B-spline is solved).
    pub position_knot_spacing_s: f64,
    /// The rotation spacing's search, when it was chosen.
    pub curve: Option<SpacingChoice>,
    /// The position spacing's search, when it was chosen.
    pub position_curve: Option<SpacingChoice>,
}

impl Spacings {
    /// No B-spline: both spacings NaN.
    pub fn none() -> Self {
        Spacings {
            knot_spacing_s: f64::NAN,
            position_knot_spacing_s: f64::NAN,
            curve: None,
            position_curve: None,
        }
    }
}

/// The spacings of `rotation` and `position` (default [`PositionSpacing::default_for`]) on
/// `data`: the rotation spacing first (a search uses `base` with the default candidates of
/// [`SpacingOptions::for_data`]), then the position spacing at multiples of it
/// ([`SpacingOptions::for_positions`]). `chosen(choice, what)` is called after each search
/// (`what` is `"knot spacing"` or `"position knot spacing"`), before the next starts.
pub fn resolve_spacings(
    data: &MovingCamera,
    base: &BuildOptions,
    options: &SolveOptions,
    rotation: KnotSpacing,
    position: Option<PositionSpacing>,
    mut chosen: impl FnMut(&SpacingChoice, &str),
) -> Result<Spacings> {
    let mut out = Spacings::none();
    out.knot_spacing_s = match rotation {
        KnotSpacing::Seconds(s) => s,
        KnotSpacing::Auto => {
            data.times("B-spline")?;
            let spacing = SpacingOptions::for_data(data)?;
            let choice = choose_knot_spacing(data, base, options, &spacing)?;
            chosen(&choice, "knot spacing");
            let s = choice.knot_spacing_s();
            out.curve = Some(choice);
            s
        }
    };
    out.position_knot_spacing_s = match position.unwrap_or(PositionSpacing::default_for(rotation)) {
        PositionSpacing::Same => out.knot_spacing_s,
        PositionSpacing::Own(KnotSpacing::Seconds(s)) => s,
        PositionSpacing::Own(KnotSpacing::Auto) => {
            let spacing = SpacingOptions::for_positions(data, out.knot_spacing_s)?;
            let choice =
                choose_position_knot_spacing(data, base, options, &spacing, out.knot_spacing_s)?;
            chosen(&choice, "position knot spacing");
            let s = choice.knot_spacing_s();
            out.position_curve = Some(choice);
            s
        }
    };
    Ok(out)
}

/// The three models in the order a comparison solves them: the others first, `chosen` last.
pub fn comparison_order(chosen: Model, spacings: &Spacings) -> Vec<Model> {
    let bspline = Model::BSpline {
        knot_spacing_s: spacings.knot_spacing_s,
        position_knot_spacing_s: spacings.position_knot_spacing_s,
    };
    let mut models = vec![Model::PerFrame, Model::NaturalSpline, bspline];
    models.retain(|m| std::mem::discriminant(m) != std::mem::discriminant(&chosen));
    models.push(chosen);
    models
}

/// One model solved: its result and, with a truth, its pose errors (on its own frames, and on
/// the frames every solved model estimates when those are fewer).
pub struct ModelRun {
    /// The model.
    pub model: Model,
    /// The adjustment, or why it failed.
    pub result: Result<Adjusted>,
    /// Pose errors against the truth ([`add_pose_errors`]).
    pub errors: Option<(PoseErrors, Option<PoseErrors>)>,
}

/// Solves each of `models` on `data` (`base` with the model replaced) in turn; the last is the
/// main one. `start(model, main)` is called before each solve and returns its progress
/// callback. With `stop_on_main_error`, the main model's error is returned (as "the MODEL
/// model: …"); otherwise every error stays in its run.
pub fn solve_models<S, P>(
    data: &MovingCamera,
    base: &BuildOptions,
    options: &SolveOptions,
    models: &[Model],
    stop_on_main_error: bool,
    mut start: S,
) -> Result<Vec<ModelRun>>
where
    S: FnMut(&Model, bool) -> P,
    P: FnMut(&IterationSummary) + Send,
{
    let mut runs = Vec::with_capacity(models.len());
    for (k, model) in models.iter().enumerate() {
        let mut o = base.clone();
        o.model = *model;
        let main = k + 1 == models.len();
        let result = adjust(data, &o, options, start(model, main));
        let result = match result {
            Err(e) if main && stop_on_main_error => {
                return Err(e.during(format!("the {} model", model.name())));
            }
            r => r,
        };
        runs.push(ModelRun {
            model: *model,
            result,
            errors: None,
        });
    }
    Ok(runs)
}

/// Estimated `cam_from_world` of every frame (`None`: not estimated).
pub fn frame_poses(data: &MovingCamera, a: &Adjusted) -> Result<Vec<Option<Pose>>> {
    (0..data.frames.len())
        .map(|k| a.solution.trajectory.frame_pose(k, data.frames[k].time_s))
        .collect()
}

/// How many frames the adjustment estimates (per-frame BA may exclude some).
pub fn frames_estimated(data: &MovingCamera, a: &Adjusted) -> usize {
    match &a.solution.trajectory {
        Trajectory::PerFrame(p) => p.iter().flatten().count(),
        _ => data.frames.len(),
    }
}

/// Sets the pose errors of every successful run against `truth` (`cam_from_world` per frame):
/// on the run's own frames, and on the frames every successful run estimates when those are
/// fewer than its own.
pub fn add_pose_errors(runs: &mut [ModelRun], data: &MovingCamera, truth: &[Pose]) -> Result<()> {
    let poses: Vec<Option<Vec<Option<Pose>>>> = runs
        .iter()
        .map(|r| {
            r.result
                .as_ref()
                .ok()
                .map(|a| frame_poses(data, a))
                .transpose()
        })
        .collect::<Result<_>>()?;
    let common: Vec<usize> = (0..data.frames.len())
        .filter(|&k| poses.iter().flatten().all(|p| p[k].is_some()))
        .collect();
    for (run, p) in runs.iter_mut().zip(&poses) {
        if let Some(p) = p {
            let own = pose_errors(p, truth, None)?;
            let masked: Vec<Option<Pose>> = (0..p.len())
                .map(|k| p[k].filter(|_| common.contains(&k)))
                .collect();
            let on_common = (common.len() < p.iter().flatten().count())
                .then(|| pose_errors(&masked, truth, None).ok())
                .flatten();
            run.errors = Some((own, on_common));
        }
    }
    Ok(())
}

/// The main (last) run's adjustment, or its error as "the MODEL model: …".
pub fn into_main(runs: &mut Vec<ModelRun>) -> Result<(Adjusted, Model)> {
    let run = runs
        .pop()
        .ok_or_else(|| Error::Invalid("no model was solved".into()))?;
    match run.result {
        Ok(a) => Ok((a, run.model)),
        Err(e) => Err(e.during(format!("the {} model", run.model.name()))),
    }
}
