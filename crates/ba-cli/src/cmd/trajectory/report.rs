//! What the moving-camera path of `bacal adjust` prints on stderr: the progress of the spacing
//! searches, the summary and the `--compare` table (the documents on stdout are
//! [`ba_spline::adjust::report`]'s).

use ba_spline::adjust::compare::ModelRun;
use ba_spline::adjust::report::label;
use ba_spline::adjust::{Adjusted, Model, MovingCamera, SpacingChoice, Trajectory};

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
