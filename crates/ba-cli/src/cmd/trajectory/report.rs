//! What the moving-camera path of `bacal adjust` prints: the progress of the spacing searches,
//! the summary, the `--compare` table (stderr), and the `bacal.solve-summary/1` document with its
//! added fields (stdout).

use ba_core::io::summary::SolveSummary;
use ba_core::solver::Loss;
use ba_spline::adjust::compare::{ModelRun, frames_estimated};
use ba_spline::adjust::{Adjusted, Model, MovingCamera, PoseErrors, SpacingChoice, Trajectory};
use serde_json::{Value, json};

pub(super) fn label(model: &Model) -> String {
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

pub(super) fn curve_value(choice: &SpacingChoice) -> Value {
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

pub(super) fn print_curve(choice: &SpacingChoice, frames: usize, what: &str) {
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

pub(super) fn summary_value(data: &MovingCamera, a: &Adjusted, loss: Loss, model: &Model) -> Value {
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

pub(super) fn errors_value(e: &PoseErrors) -> Value {
    json!({
        "frames": e.frames,
        "position_rms": e.position_rms,
        "angle_rms_deg": e.angle_rms_rad.to_degrees(),
        "alignment_scale": e.alignment.scale,
    })
}

pub(super) fn row_value(data: &MovingCamera, r: &ModelRun) -> Value {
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

pub(super) fn print_summary(a: &Adjusted, model: &Model) {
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

pub(super) fn print_table(rows: &[ModelRun], frames: usize) {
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

fn finite(x: f64) -> Value {
    if x.is_finite() { json!(x) } else { Value::Null }
}

/// The warnings and summary of the main (last) run, the other runs' warnings, and the table.
pub(super) fn report_runs(runs: &[ModelRun], data: &MovingCamera, table: bool) {
    let Some(main) = runs.last() else {
        return;
    };
    if let Ok(a) = &main.result {
        for w in &a.warnings {
            eprintln!("warning: {w}");
        }
        print_summary(a, &main.model);
    }
    for run in runs {
        if let Ok(a) = &run.result
            && run.model != main.model
        {
            for w in &a.warnings {
                eprintln!("warning ({}): {w}", run.model.name());
            }
        }
    }
    if table {
        print_table(runs, data.frames.len());
    }
}
