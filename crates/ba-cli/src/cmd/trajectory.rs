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

mod input;
mod output;

use std::path::PathBuf;

use anyhow::{Context, bail};
use ba_core::geometry::Pose;
use ba_core::io::summary::SolveSummary;
use ba_core::solver::{
    self, Gauge, IterationSummary, LinearSolver, Loss, SolveOptions, Termination,
};
use ba_spline::adjust::{
    Adjusted, BuildOptions, Intrinsics, Model, MotionPrior, MovingCamera, PoseErrors,
    SpacingChoice, SpacingOptions, Trajectory, adjust, build, choose_knot_spacing,
    choose_position_knot_spacing, pose_errors,
};
use serde_json::{Value, json};

use super::adjust::{Args, SolverArg};
use crate::exit::SolveFailed;
use input::{InputKind, LoadOptions};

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

/// `--knot-spacing`: seconds, or `auto`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum KnotSpacing {
    /// Chosen by held-out frames.
    Auto,
    /// Fixed, seconds.
    Seconds(f64),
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

/// `--position-knot-spacing`: `same` or a [`KnotSpacing`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PositionSpacing {
    /// The rotation spacing.
    Same,
    /// Its own: seconds, or `auto` (chosen by held-out frames at multiples of the rotation
    /// spacing).
    Own(KnotSpacing),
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

fn model_of(arg: ModelArg, (spacing_s, position_spacing_s): (f64, f64)) -> Model {
    match arg {
        ModelArg::PerFrame => Model::PerFrame,
        ModelArg::NaturalSpline => Model::NaturalSpline,
        ModelArg::Bspline => Model::BSpline {
            knot_spacing_s: spacing_s,
            position_knot_spacing_s: position_spacing_s,
        },
    }
}

fn label(model: &Model) -> String {
    match model {
        Model::BSpline {
            knot_spacing_s,
            position_knot_spacing_s,
        } if knot_spacing_s != position_knot_spacing_s => {
            format!("bspline ({knot_spacing_s:.4} s, positions {position_knot_spacing_s:.4} s)")
        }
        Model::BSpline { knot_spacing_s, .. } => format!("bspline ({knot_spacing_s:.4} s)"),
        m => m.name().to_string(),
    }
}

/// The spacing fields of a B-spline model for the JSON outputs.
fn insert_spacings(m: &mut serde_json::Map<String, Value>, model: &Model) {
    if let Model::BSpline {
        knot_spacing_s,
        position_knot_spacing_s,
    } = model
    {
        m.insert("knot_spacing_s".into(), json!(knot_spacing_s));
        m.insert(
            "position_knot_spacing_s".into(),
            json!(position_knot_spacing_s),
        );
    }
}

fn curve_value(choice: &SpacingChoice) -> Value {
    Value::Array(
        choice
            .trials
            .iter()
            .map(|t| {
                json!({
                    "knot_spacing_s": t.knot_spacing_s,
                    "controls": t.controls,
                    "pose_parameters": t.pose_parameters,
                    "train_rms_px": finite(t.train_rms_px),
                    "heldout_rms_px": finite(t.heldout_rms_px),
                    "refused": t.refused,
                })
            })
            .collect(),
    )
}

/// A library error for the CLI (its exit code follows the error, `crate::exit`).
fn classify(e: ba_core::Error) -> anyhow::Error {
    anyhow::Error::new(e)
}

/// [`classify`] for a borrowed error.
fn classify_ref(e: &ba_core::Error) -> anyhow::Error {
    if e.is_bad_input() {
        anyhow::anyhow!("{e}")
    } else {
        anyhow::Error::new(SolveFailed(e.to_string()))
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

fn solve_options(args: &Args) -> SolveOptions {
    SolveOptions {
        linear_solver: match args.solver {
            SolverArg::Auto => LinearSolver::Auto,
            SolverArg::Dense => LinearSolver::Dense,
            SolverArg::Sparse => LinearSolver::Sparse,
            SolverArg::Iterative => LinearSolver::Iterative,
        },
        threads: args.threads,
        max_iterations: args.max_iterations,
        gauge: Gauge::Fixed,
        ..SolveOptions::default()
    }
}

fn print_curve(choice: &SpacingChoice, frames: usize, what: &str) {
    let rule = if choice.tolerance > 0.0 {
        format!(
            "the largest spacing within {:.0}% of the best held-out RMS",
            100.0 * choice.tolerance
        )
    } else {
        "the spacing with the best held-out RMS".to_string()
    };
    eprintln!(
        "{what} by held-out frames ({} folds holding out {} of {} frames in turn; chosen: \
         {rule}):",
        choice.folds,
        choice.heldout_frames.len(),
        frames,
    );
    eprintln!("  spacing s  controls  pose params  train RMS px  held-out RMS px");
    for (k, t) in choice.trials.iter().enumerate() {
        match &t.refused {
            Some(why) => eprintln!("  {:9.4}  refused: {why}", t.knot_spacing_s),
            None => eprintln!(
                "  {:9.4}  {:8}  {:11}  {:12.4}  {:15.4}{}",
                t.knot_spacing_s,
                t.controls,
                t.pose_parameters,
                t.train_rms_px,
                t.heldout_rms_px,
                if k == choice.chosen {
                    "  <- chosen"
                } else {
                    ""
                }
            ),
        }
    }
}

fn progress_printer(quiet: bool) -> impl FnMut(&IterationSummary) + Send {
    if !quiet {
        eprintln!(
            "iter      cost      cost_change  |gradient|   |step|    tr_radius  iter_time  total_time"
        );
    }
    move |it: &IterationSummary| {
        if !quiet {
            eprintln!(
                "{:4} {:12.6e} {:12.2e} {:11.2e} {:9.2e} {:10.2e} {:9.2e} {:10.2e}",
                it.iteration,
                it.cost,
                it.cost_change,
                it.gradient_max_norm,
                it.step_norm,
                it.trust_region_radius,
                it.iteration_time_s,
                it.cumulative_time_s
            );
        }
    }
}

/// Estimated `cam_from_world` of every frame (`None`: not estimated).
fn frame_poses(data: &MovingCamera, a: &Adjusted) -> anyhow::Result<Vec<Option<Pose>>> {
    (0..data.frames.len())
        .map(|k| {
            a.solution
                .trajectory
                .frame_pose(k, data.frames[k].time_s)
                .map_err(anyhow::Error::new)
        })
        .collect()
}

fn summary_value(data: &MovingCamera, a: &Adjusted, loss: Loss, model: &Model) -> Value {
    let r = &a.report;
    // Reprojection figures over the image observations only (the prior's residuals excluded).
    let summary = SolveSummary {
        initial_rms_px: a.initial_reprojection.rms_px,
        final_rms_px: a.reprojection.rms_px,
        observations: a.reprojection.count as u64,
        ..SolveSummary::from_report(r, loss)
    };
    let mut v = summary.to_value();
    if let Value::Object(m) = &mut v {
        m.insert("model".into(), json!(model.name()));
        insert_spacings(m, model);
        if let Some(p) = a.problem.motion_prior {
            m.insert(
                "motion_prior".into(),
                json!({"sigma_acc": p.sigma_acc, "sigma_angacc_rad": p.sigma_angacc}),
            );
        }
        m.insert("linear_solver".into(), json!(r.linear_solver.name()));
        m.insert("message".into(), json!(r.message));
        m.insert("gauge".into(), json!(a.problem.gauge));
        let excluded: Vec<&str> = a
            .problem
            .excluded
            .frames
            .iter()
            .map(|&f| data.frames[f].name.as_str())
            .collect();
        m.insert("frames_estimated".into(), json!(frames_estimated(data, a)));
        m.insert("excluded_frames".into(), json!(excluded));
        m.insert("warnings".into(), json!(a.warnings));
        m.insert("wall_time_s".into(), json!(a.time_s));
    }
    v
}

fn errors_value(e: &PoseErrors) -> Value {
    json!({
        "frames": e.frames,
        "position_rms": e.position_rms,
        "angle_rms_deg": e.angle_rms_rad.to_degrees(),
        "alignment_scale": e.alignment.scale,
    })
}

/// One row of `--compare`.
struct Row {
    model: Model,
    result: Result<Adjusted, ba_core::Error>,
    errors: Option<(PoseErrors, Option<PoseErrors>)>,
}

/// Runs the moving-camera adjustment.
pub fn run(args: &Args) -> anyhow::Result<()> {
    let t = &args.trajectory;
    let kind = input::kind(&args.problem);
    if kind == InputKind::Other {
        bail!(
            "{}: --trajectory needs observations with frame times (bacal.observations/1 JSON \
             with a \"scene\" target) or a libmv camera track (.bin); a BAL file has no frame \
             times",
            args.problem.display()
        );
    }
    let loss = Loss::parse(&args.loss).context("--loss")?;
    let loaded = input::load(
        &args.problem,
        kind,
        &LoadOptions {
            initial: t.initial.as_deref(),
            calibration: t.calibration.as_deref(),
            fps: t.fps,
        },
    )
    .with_context(|| format!("reading {}", args.problem.display()))?;
    let data = &loaded.data;
    data.validate().map_err(classify)?;
    let truth = t
        .truth
        .as_deref()
        .map(|p| input::truth_poses(data, p))
        .transpose()?;
    let intrinsics = intrinsics_policy(t, data)?;
    let options = solve_options(args);
    let chosen = t.trajectory.unwrap_or(ModelArg::Bspline);
    let mut base = BuildOptions::new(Model::PerFrame);
    base.intrinsics = intrinsics;
    base.loss = loss;
    base.motion_prior = t.motion_prior;
    if t.motion_prior.is_some() && chosen != ModelArg::Bspline && !t.compare {
        bail!("--motion-prior applies to --trajectory bspline only");
    }

    // The knot spacings (rotations, then positions), when a B-spline is solved.
    let needs_spline = chosen == ModelArg::Bspline || t.compare;
    let mut curve: Option<SpacingChoice> = None;
    let mut position_curve: Option<SpacingChoice> = None;
    let spacing_s = match (needs_spline, t.knot_spacing) {
        (false, _) => f64::NAN,
        (true, KnotSpacing::Seconds(s)) => s,
        (true, KnotSpacing::Auto) => {
            data.times("B-spline").map_err(classify)?;
            let spacing = SpacingOptions::for_data(data).map_err(classify)?;
            let choice = choose_knot_spacing(data, &base, &options, &spacing).map_err(classify)?;
            print_curve(&choice, data.frames.len(), "knot spacing");
            let s = choice.knot_spacing_s();
            curve = Some(choice);
            s
        }
    };
    let position = t.position_knot_spacing.unwrap_or(match t.knot_spacing {
        KnotSpacing::Auto => PositionSpacing::Own(KnotSpacing::Auto),
        KnotSpacing::Seconds(_) => PositionSpacing::Same,
    });
    let position_spacing_s = match (needs_spline, position) {
        (false, _) | (true, PositionSpacing::Same) => spacing_s,
        (true, PositionSpacing::Own(KnotSpacing::Seconds(s))) => s,
        (true, PositionSpacing::Own(KnotSpacing::Auto)) => {
            let spacing = SpacingOptions::for_positions(data, spacing_s).map_err(classify)?;
            let choice = choose_position_knot_spacing(data, &base, &options, &spacing, spacing_s)
                .map_err(classify)?;
            print_curve(&choice, data.frames.len(), "position knot spacing");
            let s = choice.knot_spacing_s();
            position_curve = Some(choice);
            s
        }
    };
    let spacings = (spacing_s, position_spacing_s);

    if args.check_jacobian {
        let mut o = base.clone();
        o.model = model_of(chosen, spacings);
        let built = build(data, &o).map_err(classify)?;
        let c = solver::check::jacobian(&built.problem)?;
        eprintln!(
            "Jacobian check ({}): {} entries, max abs error {:.3e}, max rel error {:.3e}, {} failing blocks",
            label(&o.model),
            c.entries,
            c.max_abs_error,
            c.max_rel_error,
            c.failed_blocks
        );
        if let Some(w) = &c.worst {
            return Err(anyhow::Error::new(SolveFailed(format!(
                "Jacobian mismatch: residual {} row {} block `{}` coordinate {}: analytic {:e}, numeric {:e}",
                w.residual.0,
                w.row,
                built.problem.name(w.block)?,
                w.coordinate,
                w.analytic,
                w.numeric
            ))));
        }
        return Ok(());
    }

    let models: Vec<ModelArg> = if t.compare {
        let mut m = vec![
            ModelArg::PerFrame,
            ModelArg::NaturalSpline,
            ModelArg::Bspline,
        ];
        m.retain(|&x| x != chosen);
        m.push(chosen);
        m
    } else {
        vec![chosen]
    };
    let mut rows: Vec<Row> = Vec::new();
    for m in models {
        let mut o = base.clone();
        o.model = model_of(m, spacings);
        let main = m == chosen;
        if !args.quiet && main {
            eprintln!("adjusting with the {} model", label(&o.model));
        }
        let result = adjust(data, &o, &options, progress_printer(args.quiet || !main));
        let result = match result {
            // Without --compare the requested model's error is the command's error; with it,
            // the table shows every model first.
            Err(e) if main && !t.compare => {
                return Err(classify(e)).with_context(|| format!("the {} model", o.model.name()));
            }
            Err(e) => Err(e),
            Ok(a) => Ok(a),
        };
        rows.push(Row {
            model: o.model,
            result,
            errors: None,
        });
    }

    // Pose errors against the truth: on each model's own frames, and on the frames every
    // solved model estimates.
    if let Some(truth) = &truth {
        let poses: Vec<Option<Vec<Option<Pose>>>> = rows
            .iter()
            .map(|r| {
                r.result
                    .as_ref()
                    .ok()
                    .map(|a| frame_poses(data, a))
                    .transpose()
            })
            .collect::<anyhow::Result<_>>()?;
        let common: Vec<usize> = (0..data.frames.len())
            .filter(|&k| poses.iter().flatten().all(|p| p[k].is_some()))
            .collect();
        for (row, p) in rows.iter_mut().zip(&poses) {
            if let Some(p) = p {
                let own = pose_errors(p, truth, None).map_err(classify)?;
                let masked: Vec<Option<Pose>> = (0..p.len())
                    .map(|k| p[k].filter(|_| common.contains(&k)))
                    .collect();
                let on_common = (common.len() < p.iter().flatten().count())
                    .then(|| pose_errors(&masked, truth, None).ok())
                    .flatten();
                row.errors = Some((own, on_common));
            }
        }
    }

    let main_row = rows.last().context("no model was solved")?;
    if let Ok(a) = &main_row.result {
        for w in &a.warnings {
            eprintln!("warning: {w}");
        }
        print_summary(a, &main_row.model);
    }
    for row in &rows {
        if let Ok(a) = &row.result {
            if row.model != main_row.model {
                for w in &a.warnings {
                    eprintln!("warning ({}): {w}", row.model.name());
                }
            }
        }
    }
    if t.compare || truth.is_some() {
        print_table(&rows, data.frames.len());
    }
    let main_model = main_row.model;
    let main_errors = main_row.errors;
    let adjusted = match &main_row.result {
        Ok(a) => a,
        Err(e) => {
            return Err(classify_ref(e))
                .with_context(|| format!("the {} model", main_model.name()));
        }
    };

    let mut summary = summary_value(data, adjusted, loss, &main_model);
    if let Value::Object(m) = &mut summary {
        if let Some(choice) = &curve {
            m.insert("knot_spacing_curve".into(), curve_value(choice));
        }
        if let Some(choice) = &position_curve {
            m.insert("position_knot_spacing_curve".into(), curve_value(choice));
        }
        if let Some((own, _)) = &main_errors {
            m.insert("pose_errors".into(), errors_value(own));
        }
        if t.compare {
            let list: Vec<Value> = rows.iter().map(|r| row_value(data, r)).collect();
            m.insert("comparison".into(), Value::Array(list));
        }
    }
    let samples = match t.rate {
        Some(rate) => Some((
            rate,
            output::sampled_poses(data, &adjusted.solution.trajectory, Some(rate))?,
        )),
        None => None,
    };
    if let Some(path) = &args.output {
        let doc = output::trajectory_value(
            &loaded,
            adjusted,
            samples.as_ref().map(|(r, p)| (*r, p.as_slice())),
            summary.clone(),
        )?;
        output::write_trajectory(path, &doc)?;
    }
    if let Some(path) = &t.tum {
        let poses = match &samples {
            Some((_, p)) => p,
            None => &output::sampled_poses(data, &adjusted.solution.trajectory, None)?,
        };
        output::write_tum(path, poses, main_model.name())?;
    }
    if let Some(path) = &t.points {
        output::write_points(path, &loaded, adjusted)?;
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    }
    if adjusted.report.termination == Termination::Failed || !adjusted.report.final_cost.is_finite()
    {
        return Err(anyhow::Error::new(SolveFailed(format!(
            "solve failed: {}",
            adjusted.report.message
        ))));
    }
    Ok(())
}

fn finite(x: f64) -> Value {
    if x.is_finite() { json!(x) } else { Value::Null }
}

fn row_value(data: &MovingCamera, r: &Row) -> Value {
    let mut v = json!({"model": r.model.name()});
    if let Value::Object(m) = &mut v {
        insert_spacings(m, &r.model);
        match &r.result {
            Ok(a) => {
                m.insert("final_rms_px".into(), json!(a.reprojection.rms_px));
                m.insert("pose_parameters".into(), json!(a.report.pose_parameters));
                m.insert("iterations".into(), json!(a.report.iterations));
                m.insert("time_s".into(), json!(a.time_s));
                m.insert("termination".into(), json!(a.report.termination.name()));
                m.insert("frames_estimated".into(), json!(frames_estimated(data, a)));
            }
            Err(e) => {
                m.insert("error".into(), json!(e.to_string()));
            }
        }
        if let Some((own, common)) = &r.errors {
            m.insert("pose_errors".into(), errors_value(own));
            if let Some(c) = common {
                m.insert("pose_errors_common_frames".into(), errors_value(c));
            }
        }
    }
    v
}

fn frames_estimated(data: &MovingCamera, a: &Adjusted) -> usize {
    match &a.solution.trajectory {
        Trajectory::PerFrame(p) => p.iter().flatten().count(),
        _ => data.frames.len(),
    }
}

fn print_summary(a: &Adjusted, model: &Model) {
    let r = &a.report;
    eprintln!(
        "{}: {} ({} iterations, {} solver)\n  RMS {:.4} -> {:.4} px over {} observations; {} parameters, {} of them pose parameters\n  gauge: {}\n  time {:.3} s",
        label(model),
        r.termination.name(),
        r.iterations,
        r.linear_solver.name(),
        a.initial_reprojection.rms_px,
        a.reprojection.rms_px,
        a.reprojection.count,
        r.parameters,
        r.pose_parameters,
        a.problem.gauge,
        a.time_s
    );
}

fn print_table(rows: &[Row], frames: usize) {
    let truth = rows.iter().any(|r| r.errors.is_some());
    let mut header = format!(
        "{:<22} {:>9} {:>11} {:>9} {:>10} {:>8}  {:<14}",
        "model", "RMS px", "pose params", "frames", "iterations", "time s", "termination"
    );
    if truth {
        header.push_str(&format!(
            " {:>10} {:>10} {:>12} {:>12}",
            "pos RMS", "angle °", "pos (common)", "angle (common)"
        ));
    }
    eprintln!("{header}");
    for r in rows {
        match &r.result {
            Ok(a) => {
                let estimated = match &a.solution.trajectory {
                    Trajectory::PerFrame(p) => p.iter().flatten().count(),
                    _ => frames,
                };
                let mut line = format!(
                    "{:<22} {:>9.4} {:>11} {:>9} {:>10} {:>8.3}  {:<14}",
                    label(&r.model),
                    a.reprojection.rms_px,
                    a.report.pose_parameters,
                    format!("{estimated}/{frames}"),
                    a.report.iterations,
                    a.time_s,
                    a.report.termination.name()
                );
                if let Some((own, common)) = &r.errors {
                    line.push_str(&format!(
                        " {:>10.4} {:>10.4}",
                        own.position_rms,
                        own.angle_rms_rad.to_degrees()
                    ));
                    if let Some(c) = common {
                        line.push_str(&format!(
                            " {:>12.4} {:>12.4}",
                            c.position_rms,
                            c.angle_rms_rad.to_degrees()
                        ));
                    }
                }
                eprintln!("{line}");
            }
            Err(e) => eprintln!("{:<22} failed: {e}", label(&r.model)),
        }
    }
}
