//! Building the engine problem of a [`MovingCamera`] for one pose [`Model`]: blocks, residuals,
//! structural exclusions and the gauge (see the [module documentation](super)).

use ba_core::camera::Camera;
use ba_core::geometry::Pose;
use ba_core::solver::{BlockId, BlockKind, Loss, Manifold, Problem, ResidualOptions};
use ba_core::{Error, Result};
use nalgebra::Vector3;

use super::data::MovingCamera;
use super::exclusions::{
    Exclusions, MIN_FRAMES_PER_POINT, MIN_POINTS_PER_FRAME, structural_exclusions,
};
use super::norm::QuaternionNorm;
use super::prior::{AngularAccelerationPrior, LinearAccelerationPrior, MotionPrior};
use super::residuals::{BSplineReprojection, NaturalSplineReprojection, PerFrameReprojection};
use crate::knots::UniformKnots;
use crate::natural::NaturalSplineLayout;
use crate::natural_trajectory::NaturalSplineTrajectory;

/// Most coefficient chunks of the natural-spline model (a residual touches at most
/// `MAX_NATURAL_CHUNKS + 2` blocks: the chunks, the point and the intrinsics).
pub const MAX_NATURAL_CHUNKS: usize = 8;

/// σ of the unit-norm residual `|q_k|² − 1` of the natural-spline model (dimensionless).
pub const QUATERNION_NORM_SIGMA: f64 = 1e-3;

/// Prior weight of the B-spline's starting fit to the per-frame start poses
/// ([`crate::fit::fit_on_knots`]): it keeps controls the frames barely determine near the
/// interpolated start instead of letting the noise of the start swing them.
pub const START_PRIOR_WEIGHT: f64 = 1e-3;

/// Relative tolerance on equal frame spacing for the natural-spline model.
pub const EQUAL_SPACING_TOLERANCE: f64 = 1e-6;

/// The pose model of an adjustment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Model {
    /// One free `cam_from_world` pose per frame (classic bundle adjustment).
    PerFrame,
    /// A uniform cubic B-spline ([`BSplineTrajectory`](crate::trajectory::BSplineTrajectory)):
    /// control rotations every `knot_spacing_s`, control centres every
    /// `position_knot_spacing_s` seconds ([`Model::bspline`] makes them equal).
    BSpline {
        /// Knot spacing `Δt` of the rotations, seconds.
        knot_spacing_s: f64,
        /// Knot spacing of the centres (positions), seconds.
        position_knot_spacing_s: f64,
    },
    /// The seed's natural cubic splines through the frames ([`NaturalSplineTrajectory`]).
    NaturalSpline,
}

impl Model {
    /// The B-spline with rotations and centres on the same knots, `knot_spacing_s` apart.
    pub fn bspline(knot_spacing_s: f64) -> Self {
        Model::BSpline {
            knot_spacing_s,
            position_knot_spacing_s: knot_spacing_s,
        }
    }

    /// The model's name as the command line writes it.
    pub fn name(&self) -> &'static str {
        match self {
            Model::PerFrame => "per-frame",
            Model::BSpline { .. } => "bspline",
            Model::NaturalSpline => "natural-spline",
        }
    }
}

/// How the shared intrinsics are treated.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum Intrinsics {
    /// Held constant.
    #[default]
    Fixed,
    /// Refined, except the listed parameter indices (in the model's `PARAM_NAMES` order).
    Refine {
        /// Parameter indices held constant.
        fixed: Vec<usize>,
    },
}

impl Intrinsics {
    /// Refined, holding the parameters named in `fixed` (names of `camera`'s model, e.g.
    /// `k3`, `p1`); an unknown name is an [`Error::InvalidArgument`] about `what` (the caller's
    /// name for the list, e.g. `--fix-intrinsics`) listing the model's parameters.
    pub fn refine_holding(fixed: &[String], camera: &Camera, what: &str) -> Result<Self> {
        let names = camera.param_names();
        let fixed = fixed
            .iter()
            .map(|n| {
                names.iter().position(|m| m == n).ok_or_else(|| {
                    Error::invalid_argument(
                        what,
                        format!(
                            "`{n}` is not a parameter of the {} model ({})",
                            camera.model_name(),
                            names.join(", ")
                        ),
                    )
                })
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Intrinsics::Refine { fixed })
    }
}

/// Options of [`build`].
#[derive(Debug, Clone)]
pub struct BuildOptions {
    /// The pose model.
    pub model: Model,
    /// The intrinsics policy.
    pub intrinsics: Intrinsics,
    /// Robust loss of every reprojection (scale in units of σ).
    pub loss: Loss,
    /// Frames to leave out in addition to the structural exclusions (per-frame model only;
    /// the spline models have no per-frame blocks to leave out).
    pub exclude_frames: Vec<usize>,
    /// Points to leave out in addition to the structural exclusions.
    pub exclude_points: Vec<usize>,
    /// An optional acceleration prior on the B-spline's controls ([`super::prior`]); ignored
    /// by the other models. `None` (the default) adds nothing.
    pub motion_prior: Option<MotionPrior>,
}

impl BuildOptions {
    /// Options for `model` with fixed intrinsics, no robust loss and no extra exclusions.
    pub fn new(model: Model) -> Self {
        BuildOptions {
            model,
            intrinsics: Intrinsics::Fixed,
            loss: Loss::TRIVIAL,
            exclude_frames: Vec::new(),
            exclude_points: Vec::new(),
            motion_prior: None,
        }
    }
}

/// The pose blocks of a built problem.
#[derive(Debug, Clone)]
pub enum PoseBlocks {
    /// One block per frame, `None` for an excluded frame.
    PerFrame(Vec<Option<BlockId>>),
    /// The control rotations and control centres of a B-spline with these knots.
    BSpline {
        /// Knots of the rotations (start time, spacing, number of controls).
        rotation_knots: UniformKnots,
        /// One rotation block (`[qw, qx, qy, qz]`) per rotation knot.
        rotations: Vec<BlockId>,
        /// Knots of the centres.
        position_knots: UniformKnots,
        /// One centre block (world frame) per position knot.
        centres: Vec<BlockId>,
    },
    /// The natural-spline coefficients in chunks of coefficient positions.
    NaturalSpline {
        /// Number of frames `M` (the spline's knots).
        frames: usize,
        /// Time of frame 0 and the frame spacing, seconds.
        t0_s: f64,
        /// Frame spacing, seconds.
        dt_s: f64,
        /// One block per chunk.
        chunks: Vec<BlockId>,
        /// First coefficient position of each chunk, then `M`.
        chunk_starts: Vec<usize>,
    },
}

/// The engine problem of a moving camera with its block layout.
pub struct TrajectoryProblem {
    /// The engine problem.
    pub problem: Problem,
    /// The model it was built for.
    pub model: Model,
    /// The pose blocks.
    pub poses: PoseBlocks,
    /// One block per point, `None` for an excluded point.
    pub points: Vec<Option<BlockId>>,
    /// The shared intrinsics block.
    pub intrinsics: BlockId,
    /// The camera model (its parameters are the intrinsics block's start).
    pub camera: Camera,
    /// What was excluded.
    pub excluded: Exclusions,
    /// Observations that entered the problem (indices into [`MovingCamera::observations`]).
    pub used_observations: Vec<usize>,
    /// A sentence describing the gauge fix.
    pub gauge: String,
    /// The motion prior in the problem (B-spline only).
    pub motion_prior: Option<MotionPrior>,
}

/// Block name of frame `name`'s pose (the rank check quotes it).
pub fn frame_block_name(name: &str) -> String {
    format!("frame {name} pose")
}

/// Block name of point `id`.
pub fn point_block_name(id: u32) -> String {
    format!("point {id}")
}

fn pose_values(p: &Pose) -> [f64; 7] {
    p.to_array()
}

fn centre(p: &Pose) -> Vector3<f64> {
    -(p.rotation.inverse() * p.translation)
}

/// The tangent coordinate `3 + axis` of the pose (among `candidates`) that moves most along
/// the scale gauge about `c0`: scaling the world about `c0` moves `(Q, t)` by
/// `v = t + Q c0 = −Q (c − c0)` per unit of log-scale.
fn scale_coordinate(
    candidates: &[(BlockId, Pose)],
    c0: &Vector3<f64>,
) -> Option<(BlockId, usize, f64)> {
    let mut best: Option<(BlockId, usize, f64)> = None;
    for (id, pose) in candidates {
        let v = pose.translation + pose.rotation * c0;
        for axis in 0..3 {
            if best.is_none_or(|b| v[axis].abs() > b.2) {
                best = Some((*id, axis, v[axis].abs()));
            }
        }
    }
    best
}

const AXES: [&str; 3] = ["x", "y", "z"];

/// Builds the engine problem of `data` for `options.model`.
///
/// Errors for invalid data, missing or non-increasing times (splines), a B-spline with more
/// control poses than observed frames, a natural spline on unequally spaced frames or above
/// the reference model's size ([`crate::natural`]), and when nothing is left to solve.
pub fn build(data: &MovingCamera, options: &BuildOptions) -> Result<TrajectoryProblem> {
    data.validate()?;
    let model = options.model;
    let per_frame = model == Model::PerFrame;
    let extra = Exclusions::requested(
        if per_frame {
            &options.exclude_frames
        } else {
            &[]
        },
        &options.exclude_points,
    );
    let excluded = structural_exclusions(data, per_frame, &extra);
    let frame_in: Vec<bool> = (0..data.frames.len())
        .map(|f| !excluded.frames.contains(&f))
        .collect();
    let point_in: Vec<bool> = (0..data.points.len())
        .map(|p| !excluded.points.contains(&p))
        .collect();
    let used_observations: Vec<usize> = (0..data.observations.len())
        .filter(|&k| {
            let o = &data.observations[k];
            frame_in[o.frame] && point_in[o.point]
        })
        .collect();
    if used_observations.is_empty() {
        return Err(Error::Invalid(format!(
            "nothing to adjust with the {} model: no observation is left after excluding \
             frames with fewer than {MIN_POINTS_PER_FRAME} points and points seen in fewer \
             than {MIN_FRAMES_PER_POINT} frames",
            model.name()
        )));
    }

    let mut problem = Problem::new();
    let camera = data.camera;
    let intrinsics = add_intrinsics(&mut problem, &camera, &options.intrinsics)?;
    let points = add_points(&mut problem, data, &point_in)?;
    let residual_options = |sigma_px: f64| ResidualOptions {
        sigma: sigma_px,
        loss: options.loss,
    };

    let (poses, gauge) = match model {
        Model::PerFrame => build_per_frame(
            data,
            &mut problem,
            &used_observations,
            &frame_in,
            &points,
            intrinsics,
            &residual_options,
        )?,
        Model::BSpline {
            knot_spacing_s,
            position_knot_spacing_s,
        } => build_bspline(
            data,
            &mut problem,
            &used_observations,
            &points,
            intrinsics,
            (knot_spacing_s, position_knot_spacing_s),
            &residual_options,
        )?,
        Model::NaturalSpline => build_natural(
            data,
            &mut problem,
            &used_observations,
            &points,
            intrinsics,
            &residual_options,
        )?,
    };
    // The optional acceleration prior (B-spline): one 3-row residual per interior control
    // rotation and one per interior control centre. It only adds information, so the gauge
    // and the rank check are unchanged.
    let motion_prior = match (&poses, options.motion_prior) {
        (
            PoseBlocks::BSpline {
                rotation_knots,
                rotations,
                position_knots,
                centres,
            },
            Some(prior),
        ) => {
            add_motion_prior(
                &mut problem,
                (rotations, rotation_knots.dt()),
                (centres, position_knots.dt()),
                prior,
            )?;
            Some(prior)
        }
        _ => None,
    };
    Ok(TrajectoryProblem {
        problem,
        model,
        poses,
        points,
        intrinsics,
        camera,
        excluded,
        used_observations,
        gauge,
        motion_prior,
    })
}

/// The camera's intrinsics block, fixed or with the requested coordinates fixed.
fn add_intrinsics(
    problem: &mut Problem,
    camera: &Camera,
    intrinsics: &Intrinsics,
) -> Result<BlockId> {
    let id = problem.add_block(
        "intrinsics",
        BlockKind::Intrinsics,
        Manifold::Euclidean,
        &camera.params(),
    )?;
    match intrinsics {
        Intrinsics::Fixed => problem.set_fixed(id, true)?,
        Intrinsics::Refine { fixed } => {
            if !fixed.is_empty() {
                problem.fix_coordinates(id, fixed)?;
            }
        }
    }
    Ok(id)
}

/// One block per point kept (`None` for the excluded ones).
fn add_points(
    problem: &mut Problem,
    data: &MovingCamera,
    point_in: &[bool],
) -> Result<Vec<Option<BlockId>>> {
    let mut points = Vec::with_capacity(data.points.len());
    for (p, point) in data.points.iter().enumerate() {
        points.push(if point_in[p] {
            Some(problem.add_block(
                point_block_name(point.id),
                BlockKind::Point,
                Manifold::Euclidean,
                point.xyz.as_slice(),
            )?)
        } else {
            None
        });
    }
    Ok(points)
}

/// The per-frame model: one pose block per kept frame, one reprojection per used
/// observation, the gauge fixed on the frames.
fn build_per_frame(
    data: &MovingCamera,
    problem: &mut Problem,
    used_observations: &[usize],
    frame_in: &[bool],
    points: &[Option<BlockId>],
    intrinsics: BlockId,
    residual_options: &SigmaOptions<'_>,
) -> Result<(PoseBlocks, String)> {
    let camera = data.camera;
    let mut blocks = Vec::with_capacity(data.frames.len());
    for (f, frame) in data.frames.iter().enumerate() {
        blocks.push(if frame_in[f] {
            Some(problem.add_block(
                frame_block_name(&frame.name),
                BlockKind::CameraPose,
                Manifold::Pose,
                &pose_values(&frame.cam_from_world),
            )?)
        } else {
            None
        });
    }
    for &k in used_observations {
        let o = &data.observations[k];
        let (Some(pose), Some(point)) = (blocks[o.frame], points[o.point]) else {
            continue;
        };
        problem.add_residual(
            PerFrameReprojection {
                camera,
                uv_px: o.uv_px,
            },
            &[pose, point, intrinsics],
            residual_options(o.sigma_px),
        )?;
    }
    let kept: Vec<(BlockId, Pose)> = blocks
        .iter()
        .zip(&data.frames)
        .filter_map(|(b, f)| b.map(|b| (b, f.cam_from_world)))
        .collect();
    let gauge = fix_pose_gauge(problem, &kept, "frame")?;
    Ok((PoseBlocks::PerFrame(blocks), gauge))
}

/// Fixes the first pose of `kept` and the scale coordinate; returns the description.
fn fix_pose_gauge(problem: &mut Problem, kept: &[(BlockId, Pose)], what: &str) -> Result<String> {
    let Some(&(first, first_pose)) = kept.first() else {
        return Err(Error::Invalid("no pose block to fix the gauge on".into()));
    };
    problem.set_fixed(first, true)?;
    let c0 = centre(&first_pose);
    let mut gauge = format!("`{}` fixed (the world frame)", problem.name(first)?);
    if let Some((id, axis, size)) = scale_coordinate(&kept[1..], &c0) {
        if size > 0.0 {
            problem.fix_coordinates(id, &[3 + axis])?;
            gauge.push_str(&format!(
                "; scale fixed by the {} translation coordinate of `{}` ({what} farthest along the scale direction)",
                AXES[axis],
                problem.name(id)?
            ));
        }
    }
    Ok(gauge)
}

/// Adds one [`AngularAccelerationPrior`] on every three consecutive control rotations and one
/// [`LinearAccelerationPrior`] on every three consecutive control centres.
fn add_motion_prior(
    problem: &mut Problem,
    (rotations, rotation_spacing_s): (&[BlockId], f64),
    (centres, position_spacing_s): (&[BlockId], f64),
    prior: MotionPrior,
) -> Result<()> {
    let unit = ResidualOptions {
        sigma: 1.0,
        loss: Loss::TRIVIAL,
    };
    for w in rotations.windows(3) {
        let r = AngularAccelerationPrior {
            knot_spacing_s: rotation_spacing_s,
            sigma: prior.sigma_angacc,
        };
        problem.add_residual(r, w, unit)?;
    }
    for w in centres.windows(3) {
        let r = LinearAccelerationPrior {
            knot_spacing_s: position_spacing_s,
            sigma: prior.sigma_acc,
        };
        problem.add_residual(r, w, unit)?;
    }
    Ok(())
}

type SigmaOptions<'a> = dyn Fn(f64) -> ResidualOptions + 'a;

fn build_bspline(
    data: &MovingCamera,
    problem: &mut Problem,
    used: &[usize],
    points: &[Option<BlockId>],
    intrinsics: BlockId,
    (rotation_spacing_s, position_spacing_s): (f64, f64),
    residual_options: &SigmaOptions<'_>,
) -> Result<(PoseBlocks, String)> {
    let times = data.times("B-spline")?;
    check_controls_observed(data, used, &times, rotation_spacing_s, position_spacing_s)?;
    let (t_first, t_last) = (times[0], times[times.len() - 1]);
    let start: Vec<Pose> = data.frames.iter().map(|f| f.cam_from_world).collect();
    let rotation_knots = UniformKnots::centred(t_first, t_last, rotation_spacing_s)?;
    let position_knots = UniformKnots::centred(t_first, t_last, position_spacing_s)?;
    let (fitted, _) = crate::fit::fit_on_split_knots(
        &times,
        &start,
        &rotation_knots,
        &position_knots,
        START_PRIOR_WEIGHT,
    )?;
    let mut rotations = Vec::with_capacity(rotation_knots.n_controls());
    for (k, q) in fitted.rotations().iter().enumerate() {
        rotations.push(problem.add_block(
            format!("control rotation {k}"),
            BlockKind::ControlPose,
            Manifold::Rotation,
            &[q.w, q.i, q.j, q.k],
        )?);
    }
    let mut centres = Vec::with_capacity(position_knots.n_controls());
    for (k, c) in fitted.centres().iter().enumerate() {
        centres.push(problem.add_block(
            format!("control centre {k}"),
            BlockKind::ControlPose,
            Manifold::Euclidean,
            c.as_slice(),
        )?);
    }
    for &k in used {
        let o = &data.observations[k];
        let Some(point) = points[o.point] else {
            continue;
        };
        let (i, u_rot) = rotation_knots.segment(times[o.frame])?;
        let (j, u_pos) = position_knots.segment(times[o.frame])?;
        let mut blocks = [intrinsics; 10];
        blocks[..4].copy_from_slice(&rotations[i..i + 4]);
        blocks[4..8].copy_from_slice(&centres[j..j + 4]);
        blocks[8] = point;
        problem.add_residual(
            BSplineReprojection {
                camera: data.camera,
                uv_px: o.uv_px,
                u_rot,
                u_pos,
            },
            &blocks,
            residual_options(o.sigma_px),
        )?;
    }
    let gauge = fix_bspline_gauge(problem, &rotations, &centres, fitted.centres())?;
    Ok((
        PoseBlocks::BSpline {
            rotation_knots,
            rotations,
            position_knots,
            centres,
        },
        gauge,
    ))
}

/// Refuses knot spacings with more control rotations or centres than frames that observe
/// points (the trajectory would be undetermined), naming the smallest spacing that works.
fn check_controls_observed(
    data: &MovingCamera,
    used: &[usize],
    times: &[f64],
    rotation_spacing_s: f64,
    position_spacing_s: f64,
) -> Result<()> {
    let mut observed = vec![false; data.frames.len()];
    for &k in used {
        observed[data.observations[k].frame] = true;
    }
    let n_observed = observed.iter().filter(|&&x| x).count();
    let (t_first, t_last) = (times[0], times[times.len() - 1]);
    for (what, spacing) in [
        ("control rotations", rotation_spacing_s),
        ("control centres", position_spacing_s),
    ] {
        let n = crate::knots::controls_needed(t_first, t_last, spacing)?;
        if n > n_observed {
            let min_spacing = if n_observed > 3 {
                format!(
                    "a spacing of at least {:.4} s",
                    (t_last - t_first) / (n_observed - 3) as f64
                )
            } else {
                "at least 4 observed frames".to_string()
            };
            return Err(Error::Invalid(format!(
                "a B-spline with knot spacing {spacing} s over [{t_first}, {t_last}] s has {n} \
                 {what}, but only {n_observed} frames observe points: fewer frames than \
                 control points leave the trajectory undetermined (need {min_spacing})"
            )));
        }
    }
    Ok(())
}

/// Fixes the B-spline's gauge and describes it.
///
/// Control 1 carries the largest weight at the first frame (at least 23/48 with centred
/// knots), control 0 at most 1/6: fixing rotation 1 and centre 1 puts the world where the
/// start has it and keeps the solve from rotating everything towards an extrapolated
/// control. Scaling the world about c_1 moves centre k by c_k − c_1; the scale is fixed by
/// the interior centre coordinate that moves most.
fn fix_bspline_gauge(
    problem: &mut Problem,
    rotations: &[BlockId],
    centres: &[BlockId],
    start_centres: &[Vector3<f64>],
) -> Result<String> {
    problem.set_fixed(rotations[1], true)?;
    problem.set_fixed(centres[1], true)?;
    let c1 = start_centres[1];
    let mut gauge = format!(
        "`{}` and `{}` fixed (the world frame)",
        problem.name(rotations[1])?,
        problem.name(centres[1])?
    );
    let interior = 2..centres.len() - 1;
    let scale = interior
        .flat_map(|k| (0..3).map(move |axis| (k, axis)))
        .map(|(k, axis)| (k, axis, (start_centres[k] - c1)[axis].abs()))
        .max_by(|a, b| a.2.total_cmp(&b.2));
    if let Some((k, axis, size)) = scale.filter(|s| s.2 > 0.0) {
        problem.fix_coordinates(centres[k], &[axis])?;
        gauge.push_str(&format!(
            "; scale fixed by the {} coordinate of `{}` (the control centre farthest along the \
             scale direction, {size:.3} from centre 1)",
            AXES[axis],
            problem.name(centres[k])?
        ));
    }
    Ok(gauge)
}

/// Chunk boundaries of `m` coefficient positions in at most [`MAX_NATURAL_CHUNKS`] chunks.
pub fn natural_chunk_starts(m: usize) -> Vec<usize> {
    let n = m.clamp(1, MAX_NATURAL_CHUNKS);
    (0..=n).map(|j| j * m / n).collect()
}

fn build_natural(
    data: &MovingCamera,
    problem: &mut Problem,
    used: &[usize],
    points: &[Option<BlockId>],
    intrinsics: BlockId,
    residual_options: &SigmaOptions<'_>,
) -> Result<(PoseBlocks, String)> {
    let times = data.times("natural-spline")?;
    let m = data.frames.len();
    let layout = NaturalSplineLayout::new(m, NaturalSplineTrajectory::CHANNELS)?;
    let dt = (times[m - 1] - times[0]) / (m - 1) as f64;
    check_equal_spacing(data, &times, dt)?;
    let start: Vec<Pose> = data.frames.iter().map(|f| f.cam_from_world).collect();
    let spline = NaturalSplineTrajectory::interpolating(&start)?;
    let c = NaturalSplineTrajectory::CHANNELS;
    let starts = natural_chunk_starts(m);
    let mut chunks = Vec::with_capacity(starts.len() - 1);
    for j in 0..starts.len() - 1 {
        let (a, b) = (starts[j], starts[j + 1]);
        let values = &spline.coefficients()[a * c..b * c];
        chunks.push(problem.add_block(
            format!("natural-spline coefficients {a}..{b}"),
            BlockKind::ControlPose,
            Manifold::Euclidean,
            values,
        )?);
    }
    let chunk_of = |position: usize| starts.partition_point(|&s| s <= position) - 1;
    for &k in used {
        let o = &data.observations[k];
        let Some(point) = points[o.point] else {
            continue;
        };
        let count = layout.dependency_count(o.frame)?;
        let last_chunk = chunk_of(count - 1);
        let weights = layout.frame_weights(o.frame)?[..count].to_vec();
        let mut blocks: Vec<BlockId> = chunks[..=last_chunk].to_vec();
        blocks.push(point);
        blocks.push(intrinsics);
        problem.add_residual(
            NaturalSplineReprojection {
                camera: data.camera,
                uv_px: o.uv_px,
                weights,
                chunk_starts: starts[..=last_chunk + 1].to_vec(),
            },
            &blocks,
            residual_options(o.sigma_px),
        )?;
    }
    // The quaternion channels are free in scale at every frame: `q/|q|` is what the pose
    // uses. One unit-norm residual per frame removes those M directions (the seed's
    // renormalisation, §4.4 step 7, as a least-squares term that is zero at the solution).
    for k in 0..m {
        let count = layout.dependency_count(k)?;
        let last_chunk = chunk_of(count - 1);
        problem.add_residual(
            QuaternionNorm {
                weights: layout.frame_weights(k)?[..count].to_vec(),
                chunk_starts: starts[..=last_chunk + 1].to_vec(),
            },
            &chunks[..=last_chunk],
            ResidualOptions {
                sigma: QUATERNION_NORM_SIGMA,
                loss: Loss::TRIVIAL,
            },
        )?;
    }
    let gauge = fix_natural_gauge(problem, &layout, &chunks, &starts, &start)?;
    Ok((
        PoseBlocks::NaturalSpline {
            frames: m,
            t0_s: times[0],
            dt_s: dt,
            chunks,
            chunk_starts: starts,
        },
        gauge,
    ))
}

/// Refuses frames that are not equally spaced in time (to [`EQUAL_SPACING_TOLERANCE`] of
/// the mean spacing `dt`): the natural-spline model places frame k at abscissa k.
fn check_equal_spacing(data: &MovingCamera, times: &[f64], dt: f64) -> Result<()> {
    for (k, w) in times.windows(2).enumerate() {
        if ((w[1] - w[0]) - dt).abs() > EQUAL_SPACING_TOLERANCE * dt {
            return Err(Error::Invalid(format!(
                "the natural-spline model (seed 000 §4) places frame k at abscissa k and needs \
                 equally spaced frames; frames `{}` and `{}` are {} s apart, the mean spacing \
                 is {dt} s (use --trajectory bspline for irregular times)",
                data.frames[k].name,
                data.frames[k + 1].name,
                w[1] - w[0]
            )));
        }
    }
    Ok(())
}

/// Fixes the natural spline's gauge and describes it: frame 0's pose is its `a`
/// coefficients (positions 0, all 7 channels); the scale direction moves the translation
/// channels by `t_k + Q_k c_0` at frame k, and its largest coordinate is fixed.
fn fix_natural_gauge(
    problem: &mut Problem,
    layout: &NaturalSplineLayout,
    chunks: &[BlockId],
    starts: &[usize],
    start: &[Pose],
) -> Result<String> {
    let c = NaturalSplineTrajectory::CHANNELS;
    let m = start.len();
    let chunk_of = |position: usize| starts.partition_point(|&s| s <= position) - 1;
    problem.fix_coordinates(chunks[0], &(0..c).collect::<Vec<_>>())?;
    let c0 = centre(&start[0]);
    let mut direction = vec![0.0; m * c];
    for axis in 0..3 {
        let values: Vec<f64> = start
            .iter()
            .map(|p| (p.translation + p.rotation * c0)[axis])
            .collect();
        for (pos, x) in layout.fit_channel(&values)?.into_iter().enumerate() {
            direction[pos * c + 4 + axis] = x;
        }
    }
    let mut gauge = "frame 0's coefficients `a` fixed (the world frame)".to_string();
    let best = (c..m * c)
        .filter(|i| i % c >= 4)
        .max_by(|&a, &b| direction[a].abs().total_cmp(&direction[b].abs()));
    if let Some(i) = best.filter(|&i| direction[i].abs() > 0.0) {
        let pos = i / c;
        let j = chunk_of(pos);
        problem.fix_coordinates(chunks[j], &[i - starts[j] * c])?;
        let (coefficient, channel) = layout
            .coefficient_at(i)
            .ok_or_else(|| Error::Invalid("natural-spline gauge index out of range".into()))?;
        gauge.push_str(&format!(
            "; scale fixed by coefficient {coefficient:?} of channel t{}",
            AXES[channel - 4]
        ));
    }
    Ok(gauge)
}
