//! `bacal adjust` on a moving camera: observations with frame times (a `"scene"` target of
//! static unknown points) or a libmv camera track, with the camera's motion modelled per frame,
//! by the seed's natural splines or by a B-spline (see `docs/trajectories.md` and
//! [`ba_spline::adjust`]).
//!
//! `bacal adjust` dispatches here when the problem is not a BAL file or `--trajectory` is
//! given. Progress and summaries go to stderr; `--json` prints a `bacal.solve-summary/1` on
//! stdout (reprojection-only RMS, `pose_parameters`, plus `model`, `knot_spacing_s`,
//! `warnings`, and with `--compare` a `comparison` array, with `--truth` the `pose_errors`).
//! Exit codes: 2 for bad input (missing or non-increasing times, fewer frames than control
//! poses, a natural spline above its size), 1 when the requested model's solve fails.

mod output;
mod report;

use std::path::PathBuf;

use anyhow::{Context, bail};
use ba_core::io::commit::{Outputs, Slot};
use ba_core::io::json::to_pretty_string;
use ba_core::io::points;
use ba_core::solver::{Gauge, Termination};
use ba_spline::adjust::compare::{
    KnotSpacing, PositionSpacing, Spacings, add_pose_errors, comparison_order, into_main,
    resolve_spacings, solve_models,
};
use ba_spline::adjust::input::{self, InputKind, LoadOptions};
use ba_spline::adjust::{BuildOptions, Intrinsics, Model, MotionPrior, MovingCamera, build};
use serde_json::Value;

use super::adjust::Args;
use super::outputs as out;
use super::solve_flags::check_jacobian;
use crate::exit::SolveFailed;
use report::{
    curve_value, errors_value, label, print_curve, report_runs, row_value, summary_value,
};

/// The pose models of `--trajectory`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ModelArg {
    /// One free pose per frame (classic bundle adjustment).
    PerFrame,
    /// The seed's natural cubic splines through the frames (small problems only).
    NaturalSpline,
    /// A uniform cubic B-spline on SO(3) × R³ with knot spacing `--knot-spacing`.
    Bspline,
}

fn parse_spacing(s: &str) -> Result<KnotSpacing, String> {
    if s == "auto" {
        return Ok(KnotSpacing::Auto);
    }
    match s.parse::<f64>() {
        Ok(x) if x.is_finite() && x > 0.0 => Ok(KnotSpacing::Seconds(x)),
        _ => Err(format!("`{s}` is not `auto` or a number of seconds > 0")),
    }
}

fn parse_position_spacing(s: &str) -> Result<PositionSpacing, String> {
    if s == "same" {
        return Ok(PositionSpacing::Same);
    }
    parse_spacing(s)
        .map(PositionSpacing::Own)
        .map_err(|_| format!("`{s}` is not `auto`, `same` or a number of seconds > 0"))
}

fn parse_motion_prior(s: &str) -> Result<MotionPrior, String> {
    MotionPrior::parse(s).map_err(|e| e.to_string())
}

fn parse_rate(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(x) if x.is_finite() && x > 0.0 => Ok(x),
        _ => Err(format!("`{s}` is not a rate in Hz > 0")),
    }
}

/// The moving-camera flags of `bacal adjust`.
#[derive(Debug, Clone, clap::Args)]
pub struct TrajectoryArgs {
    /// Pose model of a moving camera (default `bspline` for observations and libmv tracks).
    #[arg(long, value_enum)]
    pub trajectory: Option<ModelArg>,
    /// B-spline knot spacing in seconds, or `auto` (chosen by held-out frames). It is the
    /// spacing of the control rotations, and of the control centres unless
    /// `--position-knot-spacing` says otherwise.
    #[arg(long, default_value = "auto", value_parser = parse_spacing)]
    pub knot_spacing: KnotSpacing,
    /// B-spline knot spacing of the positions (camera centres): seconds, `auto` (chosen by
    /// held-out frames at multiples of the rotation spacing, after it) or `same` (the rotation
    /// spacing). Default: `auto` with `--knot-spacing auto`, `same` otherwise.
    #[arg(long, value_parser = parse_position_spacing, value_name = "SECONDS|auto|same")]
    pub position_knot_spacing: Option<PositionSpacing>,
    /// B-spline only: a Gaussian prior on the trajectory's acceleration at the interior
    /// controls, `SIGMA_ACC[,SIGMA_ANGACC]` in m/s² (the data's length unit) and rad/s² (one
    /// value sets both). Off by default; it adds information that is not in the images.
    #[arg(long, value_parser = parse_motion_prior, value_name = "SIGMA_ACC[,SIGMA_ANGACC]")]
    pub motion_prior: Option<MotionPrior>,
    /// Solve every model and print a table (RMS px, pose parameters, iterations, time).
    #[arg(long)]
    pub compare: bool,
    /// Also sample the trajectory at this rate (Hz) for the outputs.
    #[arg(long, value_parser = parse_rate)]
    pub rate: Option<f64>,
    /// Write the trajectory as TUM text (`time tx ty tz qx qy qz qw`, world_from_camera).
    #[arg(long)]
    pub tum: Option<PathBuf>,
    /// Write the adjusted points (`bacal.points/1`, world frame).
    #[arg(long)]
    pub points: Option<PathBuf>,
    /// Start poses, points and intrinsics (`bacal.truth/1` such as `initial.json`, or a
    /// `bacal.trajectory/1` written by `--output`).
    #[arg(long)]
    pub initial: Option<PathBuf>,
    /// Intrinsics from a `bacal.calibration/1` file (overrides `--initial`'s).
    #[arg(long)]
    pub calibration: Option<PathBuf>,
    /// Refine the shared intrinsics (default: held constant).
    #[arg(long)]
    pub refine_intrinsics: bool,
    /// With `--refine-intrinsics`: parameters to hold, e.g. `k3,p1,p2`.
    #[arg(long, value_delimiter = ',')]
    pub fix_intrinsics: Vec<String>,
    /// Frame rate of a libmv track (frame = image id / fps seconds; default 24).
    #[arg(long, value_parser = parse_rate)]
    pub fps: Option<f64>,
    /// A `bacal.truth/1` file: report pose errors (position and angle RMS after a similarity
    /// alignment) of every model solved.
    #[arg(long)]
    pub truth: Option<PathBuf>,
}

/// Whether `bacal adjust` should run the moving-camera path.
pub fn wants(args: &Args) -> bool {
    args.trajectory.trajectory.is_some() || input::kind(&args.problem) != InputKind::Other
}

fn model_of(arg: ModelArg, s: &Spacings) -> Model {
    match arg {
        ModelArg::PerFrame => Model::PerFrame,
        ModelArg::NaturalSpline => Model::NaturalSpline,
        ModelArg::Bspline => Model::BSpline {
            knot_spacing_s: s.knot_spacing_s,
            position_knot_spacing_s: s.position_knot_spacing_s,
        },
    }
}

fn intrinsics_policy(t: &TrajectoryArgs, data: &MovingCamera) -> anyhow::Result<Intrinsics> {
    if !t.refine_intrinsics {
        if !t.fix_intrinsics.is_empty() {
            bail!("--fix-intrinsics needs --refine-intrinsics");
        }
        return Ok(Intrinsics::Fixed);
    }
    let names = data.camera.param_names();
    let fixed = t
        .fix_intrinsics
        .iter()
        .map(|n| {
            names.iter().position(|m| m == n).with_context(|| {
                format!(
                    "--fix-intrinsics: `{n}` is not a parameter of the {} model ({})",
                    data.camera.model_name(),
                    names.join(", ")
                )
            })
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    Ok(Intrinsics::Refine { fixed })
}

/// Runs the moving-camera adjustment.
pub fn run(args: &Args) -> anyhow::Result<()> {
    let (t, flags) = (&args.trajectory, &args.solve);
    let kind = input::kind(&args.problem);
    if kind == InputKind::Other {
        bail!(
            "{}: --trajectory needs observations with frame times (bacal.observations/1 JSON \
             with a \"scene\" target) or a libmv camera track (.bin); a BAL file has no frame \
             times",
            args.problem.display()
        );
    }
    let loss = flags.loss()?;
    // Every destination is checked before the work; nothing is written unless it succeeds.
    let mut outputs = Outputs::new();
    for p in [
        Some(&args.problem),
        t.initial.as_ref(),
        t.calibration.as_ref(),
        t.truth.as_ref(),
    ]
    .into_iter()
    .flatten()
    {
        outputs.input(p);
    }
    let slots = Slots {
        output: out::declare_opt(&mut outputs, "--output", flags.output.as_deref())?,
        tum: out::declare_opt(&mut outputs, "--tum", t.tum.as_deref())?,
        points: out::declare_opt(&mut outputs, "--points", t.points.as_deref())?,
    };
    let options = LoadOptions {
        initial: t.initial.as_deref(),
        calibration: t.calibration.as_deref(),
        fps: t.fps,
    };
    let loaded = input::load(&args.problem, kind, &options)
        .map_err(|e| e.during(format!("reading {}", args.problem.display())))?;
    let data = &loaded.data;
    data.validate()?;
    if let Some(rate) = t.rate {
        output::check_rate(data, rate)?;
    }
    let truth = t
        .truth
        .as_deref()
        .map(|p| input::truth_poses(data, p))
        .transpose()?;
    let options = flags.options(Gauge::Fixed);
    let chosen = t.trajectory.unwrap_or(ModelArg::Bspline);
    let mut base = BuildOptions::new(Model::PerFrame);
    base.intrinsics = intrinsics_policy(t, data)?;
    base.loss = loss;
    base.motion_prior = t.motion_prior;
    if t.motion_prior.is_some() && chosen != ModelArg::Bspline && !t.compare {
        bail!("--motion-prior applies to --trajectory bspline only");
    }
    let spacings = if chosen == ModelArg::Bspline || t.compare {
        let frames = data.frames.len();
        resolve_spacings(
            data,
            &base,
            &options,
            t.knot_spacing,
            t.position_knot_spacing,
            |choice, what| print_curve(choice, frames, what),
        )?
    } else {
        Spacings::none()
    };
    let chosen = model_of(chosen, &spacings);
    if flags.check_jacobian {
        let mut o = base.clone();
        o.model = chosen;
        let built = build(data, &o)?;
        return check_jacobian(&built.problem, Some(&label(&o.model)));
    }
    let models = if t.compare {
        comparison_order(chosen, &spacings)
    } else {
        vec![chosen]
    };
    // Without --compare the requested model's error is the command's error; with it, the table
    // shows every model first.
    let mut runs = solve_models(data, &base, &options, &models, !t.compare, |m, main| {
        if !flags.quiet && main {
            eprintln!("adjusting with the {} model", label(m));
        }
        flags.progress(!main, false)
    })?;
    if let Some(truth) = &truth {
        add_pose_errors(&mut runs, data, truth)?;
    }
    let main = runs.last().map(|r| (r.model, r.errors));
    let (main_model, main_errors) = main.ok_or_else(|| anyhow::anyhow!("no model was solved"))?;
    report_runs(&runs, data, t.compare || truth.is_some());
    let comparison: Option<Vec<Value>> = t
        .compare
        .then(|| runs.iter().map(|r| row_value(data, r)).collect());
    let (adjusted, _) = into_main(&mut runs)?;

    let mut summary = summary_value(data, &adjusted, loss, &main_model);
    if let Value::Object(m) = &mut summary {
        if let Some(choice) = &spacings.curve {
            m.insert("knot_spacing_curve".into(), curve_value(choice));
        }
        if let Some(choice) = &spacings.position_curve {
            m.insert("position_knot_spacing_curve".into(), curve_value(choice));
        }
        if let Some((own, _)) = &main_errors {
            m.insert("pose_errors".into(), errors_value(own));
        }
        if let Some(list) = comparison {
            m.insert("comparison".into(), Value::Array(list));
        }
    }
    let failed = adjusted.report.termination == Termination::Failed
        || !adjusted.report.final_cost.is_finite();
    if !failed {
        stage_outputs(
            args, &outputs, &slots, &loaded, &adjusted, &summary, main_model,
        )?;
        out::commit(outputs)?;
    }
    if flags.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    }
    if failed {
        return Err(anyhow::Error::new(SolveFailed(format!(
            "solve failed: {}",
            adjusted.report.message
        ))));
    }
    Ok(())
}

/// The declared `--output`, `--tum`, `--points`.
struct Slots {
    output: Option<Slot>,
    tum: Option<Slot>,
    points: Option<Slot>,
}

/// Stages `--output`, `--tum`, `--points`.
fn stage_outputs(
    args: &Args,
    outputs: &Outputs,
    slots: &Slots,
    loaded: &ba_spline::adjust::Loaded,
    adjusted: &ba_spline::adjust::Adjusted,
    summary: &Value,
    model: Model,
) -> anyhow::Result<()> {
    let (t, data) = (&args.trajectory, &loaded.data);
    let trajectory = &adjusted.solution.trajectory;
    let samples = match t.rate {
        Some(rate) => Some((rate, output::sampled_poses(data, trajectory, Some(rate))?)),
        None => None,
    };
    if let Some(slot) = slots.output {
        let samples = samples.as_ref().map(|(r, p)| (*r, p.as_slice()));
        let doc = output::trajectory_value(loaded, adjusted, samples, summary.clone())?;
        out::stage(outputs, slot, to_pretty_string(&doc).as_bytes())?;
    }
    if let Some(slot) = slots.tum {
        let poses = match &samples {
            Some((_, p)) => p,
            None => &output::sampled_poses(data, trajectory, None)?,
        };
        out::stage(
            outputs,
            slot,
            output::tum_text(poses, model.name()).as_bytes(),
        )?;
    }
    if let Some(slot) = slots.points {
        let cloud = output::points_cloud(loaded, adjusted)?;
        out::stage(outputs, slot, points::to_string(&cloud)?.as_bytes())?;
    }
    Ok(())
}
