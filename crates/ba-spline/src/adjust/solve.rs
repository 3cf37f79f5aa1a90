//! Adjusting a moving camera: build, solve with the engine's rank check, and for the per-frame
//! model exclude the frames the data cannot determine.
//!
//! Frames with fewer than [`MIN_POINTS_PER_FRAME`] points, frames not rigidly linked to the
//! largest group and points seen in fewer than two frames are found by counting before the
//! solve ([`super::exclusions`]); whatever else the engine's
//! rank check ([`ba_core::solver::Gauge::Fixed`]) names as undetermined — it names blocks,
//! `frame <id> pose` and `point <id>` — is excluded too and the solve repeated, up to
//! [`MAX_EXCLUSION_ROUNDS`] times. Every exclusion becomes a warning naming the frames. The
//! spline models never drop frames: a frame without enough points takes its pose from the
//! curve; a rank deficiency there (a gap longer than the knot spacing) is an error.

use std::time::Instant;

use ba_core::solver::{self, IterationSummary, SolveOptions, SolveReport};
use ba_core::{Error, Result};

use super::build::{
    BuildOptions, Model, TrajectoryProblem, build, frame_block_name, point_block_name,
};
use super::data::MovingCamera;
use super::exclusions::{
    Exclusions, FrameExclusion, MIN_FRAMES_PER_POINT, MIN_POINTS_PER_FRAME, MIN_SHARED_POINTS,
    structural_exclusions,
};
use super::solution::{Reprojection, Solution};

/// Most rank-check rounds of the per-frame model.
pub const MAX_EXCLUSION_ROUNDS: usize = 8;

/// Most point ids listed in one warning (excluded frames are always all listed).
const MAX_LISTED: usize = 12;

/// The result of [`adjust`].
pub struct Adjusted {
    /// The solved problem (its values are the solution).
    pub problem: TrajectoryProblem,
    /// The engine's report of the last solve.
    pub report: SolveReport,
    /// The solution.
    pub solution: Solution,
    /// Reprojection over the observations that entered the problem, at the start.
    pub initial_reprojection: Reprojection,
    /// Reprojection over the observations that entered the problem, at the solution.
    pub reprojection: Reprojection,
    /// Human sentences about what was excluded and why.
    pub warnings: Vec<String>,
    /// Wall time including building and exclusion rounds, seconds.
    pub time_s: f64,
}

fn listed(names: impl Iterator<Item = String>) -> String {
    let names: Vec<String> = names.collect();
    let mut s: Vec<String> = names
        .iter()
        .take(MAX_LISTED)
        .map(|n| format!("`{n}`"))
        .collect();
    if names.len() > MAX_LISTED {
        s.push(format!("and {} more", names.len() - MAX_LISTED));
    }
    s.join(", ")
}

/// Maps the blocks the rank check names to frames and points of `data`.
fn named_exclusions(data: &MovingCamera, names: &[String]) -> Exclusions {
    let mut out = Exclusions::default();
    for (f, frame) in data.frames.iter().enumerate() {
        if names.contains(&frame_block_name(&frame.name)) {
            out.frames.push(f);
        }
    }
    for (p, point) in data.points.iter().enumerate() {
        if names.contains(&point_block_name(point.id)) {
            out.points.push(p);
        }
    }
    out
}

fn frame_list(data: &MovingCamera, frames: &[usize], counts: Option<&[usize]>) -> String {
    frames
        .iter()
        .map(|&f| match counts {
            Some(c) => format!(
                "`{}` ({} point{})",
                data.frames[f].name,
                c[f],
                if c[f] == 1 { "" } else { "s" }
            ),
            None => format!("`{}`", data.frames[f].name),
        })
        .collect::<Vec<_>>()
        .join(", ")
}

fn structural_warnings(data: &MovingCamera, model: Model, excluded: &Exclusions) -> Vec<String> {
    let mut warnings = Vec::new();
    let of_kind = |kind: fn(&FrameExclusion) -> bool| -> Vec<usize> {
        excluded
            .frames
            .iter()
            .zip(&excluded.frame_reasons)
            .filter(|(_, r)| kind(r))
            .map(|(f, _)| *f)
            .collect()
    };
    let few = of_kind(|r| matches!(r, FrameExclusion::FewPoints(_)));
    if !few.is_empty() {
        let counts = data.points_per_frame();
        warnings.push(format!(
            "{} BA: {} of {} frames have fewer than {MIN_POINTS_PER_FRAME} points and are rank \
             deficient (a 6-dof pose needs at least {MIN_POINTS_PER_FRAME} points); excluded: {}",
            model.name(),
            few.len(),
            data.frames.len(),
            frame_list(data, &few, Some(&counts))
        ));
    }
    let loose = of_kind(|r| matches!(r, FrameExclusion::Disconnected));
    if !loose.is_empty() {
        warnings.push(format!(
            "{} BA: {} frames share fewer than {MIN_SHARED_POINTS} points with the largest rigidly \
             linked group of frames, so their poses can turn against it (rank deficient); \
             excluded: {}",
            model.name(),
            loose.len(),
            frame_list(data, &loose, None)
        ));
    }
    // Points nobody observed are simply absent; the ones some frame saw are worth a word.
    let mut observed = vec![false; data.points.len()];
    for o in &data.observations {
        observed[o.point] = true;
    }
    let starved: Vec<usize> = excluded
        .points
        .iter()
        .copied()
        .filter(|&p| observed[p])
        .collect();
    if !starved.is_empty() {
        warnings.push(format!(
            "{} BA: {} points are seen in fewer than {MIN_FRAMES_PER_POINT} usable frames and are \
             excluded: {}",
            model.name(),
            starved.len(),
            listed(starved.iter().map(|&p| data.points[p].id.to_string()))
        ));
    }
    warnings
}

/// For a spline model: the frames per-frame BA would drop as not rigidly linked to the largest
/// group. The curve's continuity links them, so they are estimated, but only that continuity
/// and fewer than [`MIN_SHARED_POINTS`] shared points place them against the rest: their
/// relative scale and rotation are weakly determined (issue #6, seed 1: 0.55 m against the
/// truth after a global alignment, 0.17 m after their own).
fn weak_link_warning(data: &MovingCamera, model: Model) -> Option<String> {
    let rigid = structural_exclusions(data, true, &Exclusions::default());
    let loose: Vec<usize> = rigid
        .frames
        .iter()
        .zip(&rigid.frame_reasons)
        .filter(|(_, r)| matches!(r, FrameExclusion::Disconnected))
        .map(|(f, _)| *f)
        .collect();
    (!loose.is_empty()).then(|| {
        format!(
            "{} BA: {} frames share fewer than {MIN_SHARED_POINTS} points with the largest \
             rigidly linked group of frames; only the curve's continuity links them, so their \
             placement against the rest (scale, rotation) is weakly determined: {}",
            model.name(),
            loose.len(),
            frame_list(data, &loose, None)
        )
    })
}

/// Builds and solves `data` with `build_options`, excluding undetermined per-frame poses (see
/// the [module documentation](self)). `progress` receives every iteration of every solve.
///
/// Errors for invalid input ([`build`]), a rank deficiency that names no frame or point (or a
/// spline model's), and engine failures.
pub fn adjust<F>(
    data: &MovingCamera,
    build_options: &BuildOptions,
    solve_options: &SolveOptions,
    mut progress: F,
) -> Result<Adjusted>
where
    F: FnMut(&IterationSummary) + Send,
{
    let start = Instant::now();
    let mut options = build_options.clone();
    let per_frame = options.model == Model::PerFrame;
    let mut warnings = structural_warnings(
        data,
        options.model,
        &structural_exclusions(data, per_frame, &Exclusions::default()),
    );
    if !per_frame {
        warnings.extend(weak_link_warning(data, options.model));
    }
    for round in 0..=MAX_EXCLUSION_ROUNDS {
        let mut problem = build(data, &options)?;
        let initial_reprojection = problem
            .solution()?
            .reprojection(data, &problem.used_observations)?;
        match solver::solve(&mut problem.problem, solve_options, &mut progress) {
            Ok(report) => {
                let solution = problem.solution()?;
                let reprojection = solution.reprojection(data, &problem.used_observations)?;
                return Ok(Adjusted {
                    problem,
                    report,
                    solution,
                    initial_reprojection,
                    reprojection,
                    warnings,
                    time_s: start.elapsed().as_secs_f64(),
                });
            }
            Err(Error::RankDeficient {
                blocks,
                more,
                detail,
            }) if per_frame && round < MAX_EXCLUSION_ROUNDS => {
                // A truncated list ("… and N more") names a large free direction, not a few
                // undetermined blocks: excluding the first names would not remove it.
                let named = named_exclusions(data, &blocks);
                if more > 0 || (named.frames.is_empty() && named.points.is_empty()) {
                    return Err(Error::RankDeficient {
                        blocks,
                        more,
                        detail,
                    });
                }
                if !named.frames.is_empty() {
                    warnings.push(format!(
                        "per-frame BA: the rank check finds the poses of {} undetermined; \
                         excluded",
                        frame_list(data, &named.frames, None)
                    ));
                }
                if !named.points.is_empty() {
                    warnings.push(format!(
                        "per-frame BA: the rank check finds points {} undetermined; excluded",
                        listed(named.points.iter().map(|&p| data.points[p].id.to_string()))
                    ));
                }
                options.exclude_frames.extend(named.frames);
                options.exclude_points.extend(named.points);
            }
            Err(e) => return Err(e),
        }
    }
    Err(Error::rank_deficient(format!(
        "still rank deficient after {MAX_EXCLUSION_ROUNDS} rounds of exclusions"
    )))
}
