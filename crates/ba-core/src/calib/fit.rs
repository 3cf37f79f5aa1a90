//! One self-calibrating bundle adjustment on the engine.
//!
//! Blocks (see [`super::residual`]):
//! - per camera, its intrinsics ([`BlockKind::Intrinsics`], Euclidean), with the coordinates
//!   the model holds at 0 or the user fixes held constant ([`Problem::fix_coordinates`]) and
//!   `fx = fy` tied for `--fix-aspect` ([`Problem::tie_coordinates`]);
//! - per camera other than the reference, `rig_from_camera` ([`BlockKind::Extrinsics`]);
//! - per pose slot, a target pose ([`BlockKind::TargetPose`]), eliminated by the Schur
//!   complement ([`Elimination::Kind`]).
//!
//! A [`Layout`] says which pose slot each view uses: in a *joint* fit one slot per frame
//! (`rig_from_target`, shared by every camera of the frame); in a *per-view* fit (one camera's
//! own calibration, used to initialise a rig) one slot per view (`cam_from_target`) and no
//! extrinsics.

// Index loops over cameras address several parallel per-camera arrays.
#![allow(clippy::needless_range_loop)]

use super::data::CalibrationData;
use super::model::{Family, ModelSpec};
use super::residual::TargetReprojection;
use crate::camera::registry::ModelVisitor;
use crate::camera::{Camera, CameraModel, ImageGeometry};
use crate::geometry::Pose;
use crate::solver::{
    BlockId, BlockKind, Elimination, Gauge, Loss, Manifold, Problem, Residual, ResidualOptions,
    SolveOptions, SolveReport, solve,
};
use crate::{Error, Result};

/// How one camera is parameterised.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraSetup {
    /// Model family.
    pub family: Family,
    /// Image geometry (the constants of `photogrammetric`).
    pub geometry: ImageGeometry,
    /// The distortion terms estimated.
    pub spec: ModelSpec,
    /// Block coordinates the user fixes (their values are already in the state).
    pub user_fixed: Vec<usize>,
    /// Tie `fx = fy` (pinhole, brown).
    pub tie_aspect: bool,
}

impl CameraSetup {
    /// Every coordinate held constant: the user's and the distortion terms held at 0.
    pub fn fixed_coords(&self) -> Vec<usize> {
        let n = self.family.param_names().len();
        (0..n)
            .filter(|&i| self.user_fixed.contains(&i) || self.spec.holds_at_zero(i))
            .collect()
    }

    /// The focal lengths `fx, fy` tied by `--fix-aspect` (`None`: not tied, or one focal).
    pub fn aspect_pair(&self) -> Option<[usize; 2]> {
        if self.tie_aspect {
            self.family.calibration().focal_pair
        } else {
            None
        }
    }

    /// Puts the values the setup implies into `params`: held-at-zero terms to 0 (except those
    /// the user fixed, which keep their value), tied focal lengths to their mean.
    pub fn normalise(&self, params: &mut [f64]) {
        for i in 0..params.len() {
            if self.spec.holds_at_zero(i) && !self.user_fixed.contains(&i) {
                params[i] = 0.0;
            }
        }
        if let Some([a, b]) = self.aspect_pair() {
            let m = 0.5 * (params[a] + params[b]);
            params[a] = m;
            params[b] = m;
        }
    }
}

/// Which pose slot each view uses.
#[derive(Debug, Clone, PartialEq)]
pub struct Layout {
    /// Per frame, per view: the pose slot, or `None` when the view is not used.
    pub slot_of_view: Vec<Vec<Option<usize>>>,
    /// Per slot, its block name.
    pub slot_names: Vec<String>,
    /// Joint (extrinsics for non-reference cameras) or per-view (no extrinsics).
    pub joint: bool,
}

impl Layout {
    /// `cam_from_target` of the view in pose slot `slot` seen by camera `camera`: the slot's
    /// pose, composed with the camera's `rig_from_camera` in a joint layout.
    pub fn cam_from_target(&self, state: &FitState, camera: usize, slot: usize) -> Pose {
        if self.joint {
            state.rig_from_camera[camera].inverse() * state.poses[slot]
        } else {
            state.poses[slot]
        }
    }
}

/// The values a fit reads and writes.
#[derive(Debug, Clone, PartialEq)]
pub struct FitState {
    /// Per camera, its parameter block.
    pub intrinsics: Vec<Vec<f64>>,
    /// Per camera, `rig_from_camera` (identity for the reference).
    pub rig_from_camera: Vec<Pose>,
    /// Per pose slot of the layout.
    pub poses: Vec<Pose>,
}

/// A built problem and where its blocks are.
pub struct Built {
    /// The problem (at the solution, after [`fit`]).
    pub problem: Problem,
    /// Per camera, its intrinsics block (`None`: the camera has no view in the layout).
    pub intrinsics: Vec<Option<BlockId>>,
    /// Per camera, its `rig_from_camera` block (`None` for the reference camera or a
    /// per-view layout).
    pub extrinsics: Vec<Option<BlockId>>,
    /// Per pose slot, its block.
    pub poses: Vec<BlockId>,
    /// Per residual (in order): `(frame, view, point)`.
    pub residuals: Vec<(usize, usize, usize)>,
}

/// A solved problem, kept for the statistics.
pub struct FitOutcome {
    /// The engine's report.
    pub report: SolveReport,
    /// The problem and its blocks.
    pub built: Built,
}

/// The engine options of every calibration solve: eliminate the target poses, a fixed gauge
/// (rank checked), tight tolerances (small problems: a few more iterations are cheap).
pub fn solve_options(threads: usize, max_iterations: usize) -> SolveOptions {
    SolveOptions {
        max_iterations,
        function_tolerance: 1e-12,
        gradient_tolerance: 1e-12,
        parameter_tolerance: 1e-12,
        elimination: Elimination::Kind(BlockKind::TargetPose),
        gauge: Gauge::Fixed,
        threads,
        ..SolveOptions::default()
    }
}

/// The typed reprojection residual of one target point (see [`ModelVisitor`]).
struct TargetResidual {
    point: nalgebra::Vector3<f64>,
    uv: nalgebra::Vector2<f64>,
    has_extrinsics: bool,
}

impl ModelVisitor for TargetResidual {
    type Output = Box<dyn Residual>;

    fn visit<C, const N: usize>(self, camera: &C) -> Box<dyn Residual>
    where
        C: CameraModel<N> + Send + Sync + 'static,
        C::Constants: Send + Sync + 'static,
    {
        Box::new(TargetReprojection::<C, N> {
            constants: camera.constants(),
            point: self.point,
            uv: self.uv,
            has_extrinsics: self.has_extrinsics,
        })
    }
}

/// A camera of `setup`'s model and constants, the template its residuals are typed by: its
/// parameters (a unit pinhole start) are never used, the residuals read theirs from the
/// intrinsics block (so an invalid start is reported by the solver, as for any state).
fn template_camera(setup: &CameraSetup) -> Result<Camera> {
    let g = setup.geometry;
    let unit = nalgebra::Matrix3::identity();
    let params = (setup.family.calibration().from_pinhole)(&unit, g.width, g.height, g.pixel_size);
    Camera::from_entry_and_params(
        setup.family.entry(),
        &params,
        g.width,
        g.height,
        Some(g.pixel_size),
    )
}

/// Builds the problem of `layout` from `state` (already normalised by the setups).
pub fn build(
    data: &CalibrationData,
    setups: &[CameraSetup],
    layout: &Layout,
    state: &FitState,
    loss: Loss,
) -> Result<Built> {
    let n_cams = data.cameras.len();
    let mut used = vec![false; n_cams];
    for (f, frame) in data.frames.iter().enumerate() {
        for (v, view) in frame.views.iter().enumerate() {
            if layout.slot_of_view[f][v].is_some() {
                used[view.camera] = true;
            }
        }
    }
    let mut problem = Problem::new();
    let mut intrinsics = vec![None; n_cams];
    let mut extrinsics = vec![None; n_cams];
    let mut templates: Vec<Option<Camera>> = vec![None; n_cams];
    for c in 0..n_cams {
        if !used[c] {
            continue;
        }
        let name = &data.cameras[c].name;
        let id = problem.add_block(
            format!("camera \"{name}\" intrinsics"),
            BlockKind::Intrinsics,
            Manifold::Euclidean,
            &state.intrinsics[c],
        )?;
        let fixed = setups[c].fixed_coords();
        if !fixed.is_empty() {
            problem.fix_coordinates(id, &fixed)?;
        }
        if let Some(pair) = setups[c].aspect_pair() {
            problem.tie_coordinates(id, &pair)?;
        }
        intrinsics[c] = Some(id);
        templates[c] = Some(template_camera(&setups[c])?);
        if layout.joint && c != data.reference {
            extrinsics[c] = Some(problem.add_block(
                format!("camera \"{name}\" rig_from_camera"),
                BlockKind::Extrinsics,
                Manifold::Pose,
                &state.rig_from_camera[c].to_array(),
            )?);
        }
    }
    let mut poses = Vec::with_capacity(layout.slot_names.len());
    for (s, name) in layout.slot_names.iter().enumerate() {
        poses.push(problem.add_block(
            name.clone(),
            BlockKind::TargetPose,
            Manifold::Pose,
            &state.poses[s].to_array(),
        )?);
    }
    let mut residuals = Vec::new();
    for (f, frame) in data.frames.iter().enumerate() {
        for (v, view) in frame.views.iter().enumerate() {
            let Some(slot) = layout.slot_of_view[f][v] else {
                continue;
            };
            let c = view.camera;
            let (Some(intr), Some(template)) = (intrinsics[c], &templates[c]) else {
                continue;
            };
            let options = ResidualOptions {
                sigma: view.sigma_px,
                loss,
            };
            for (p, (x, uv)) in view.points.iter().zip(&view.pixels).enumerate() {
                let has_extrinsics = extrinsics[c].is_some();
                let boxed = template.visit(TargetResidual {
                    point: *x,
                    uv: *uv,
                    has_extrinsics,
                });
                match extrinsics[c] {
                    Some(e) => {
                        problem.add_boxed_residual(boxed, &[intr, e, poses[slot]], options)?
                    }
                    None => problem.add_boxed_residual(boxed, &[intr, poses[slot]], options)?,
                };
                residuals.push((f, v, p));
            }
        }
    }
    if residuals.is_empty() {
        return Err(Error::Invalid("no observations to calibrate from".into()));
    }
    Ok(Built {
        problem,
        intrinsics,
        extrinsics,
        poses,
        residuals,
    })
}

/// Builds, solves and writes the solution back into `state`.
pub fn fit(
    data: &CalibrationData,
    setups: &[CameraSetup],
    layout: &Layout,
    state: &mut FitState,
    loss: Loss,
    options: &SolveOptions,
) -> Result<FitOutcome> {
    for (c, s) in setups.iter().enumerate() {
        s.normalise(&mut state.intrinsics[c]);
    }
    let mut built = build(data, setups, layout, state, loss)?;
    let report = solve(&mut built.problem, options, |_| {})?;
    for c in 0..data.cameras.len() {
        if let Some(id) = built.intrinsics[c] {
            state.intrinsics[c] = built.problem.values(id)?.to_vec();
        }
        if let Some(id) = built.extrinsics[c] {
            state.rig_from_camera[c] = Pose::from_slice(built.problem.values(id)?)?;
        }
    }
    for (s, id) in built.poses.iter().enumerate() {
        state.poses[s] = Pose::from_slice(built.problem.values(*id)?)?;
    }
    Ok(FitOutcome { report, built })
}
