//! `bacal simulate`: scenes with known truth.
//!
//! Writes into `--out DIR`:
//! - `observations.json` (`bacal.observations/1`): what the cameras saw, with noise;
//! - `truth.json` (`bacal.truth/1`): cameras, intrinsics, `rig_from_camera`, per-frame poses,
//!   points;
//! - for `sfm`: `problem.bal` (the perturbed start, BAL text) and `truth.bal` (the truth);
//! - for `sfm` and `vehicle`: `initial.json` (`bacal.truth/1` holding the perturbed start);
//! - with `--images DIR` (chessboard preset): one PNG per view, `DIR/CAMERA_FRAME.png`,
//!   rendered by `ba_core::sim::render`, each view's `image` field in `observations.json`
//!   naming it (use `--noise-px 0` for the exact corner positions as observations).

use std::path::PathBuf;

use anyhow::Context;
use ba_core::io::commit::Outputs;
use ba_core::sim::{
    self, ChessboardOptions, Preset, RigKind, SfmOptions, SimOptions, VehicleOptions,
};

use super::outputs as out;

/// The presets `--preset` accepts.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum PresetArg {
    /// Seed 001 §6.2: a control grid on two planes, two photogrammetric cameras.
    ThesisTwoPlane,
    /// Views of a planar chessboard by one camera or a stereo rig.
    Chessboard,
    /// A BAL-like structure-from-motion scene with a perturbed start.
    Sfm,
    /// A camera on a vehicle on a gently curved road, with timestamps.
    Vehicle,
}

/// One camera or a stereo rig.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum RigArg {
    /// One camera.
    Mono,
    /// A stereo pair.
    Stereo,
}

/// Camera models for the chessboard preset.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum ModelArg {
    /// fx fy cx cy.
    Pinhole,
    /// OpenCV's 5-coefficient model.
    Brown,
    /// Seed 001's collinearity model with correction terms.
    Photogrammetric,
    /// Kannala–Brandt fisheye (OpenCV's cv::fisheye).
    Kb4,
}

impl ModelArg {
    fn name(self) -> &'static str {
        match self {
            ModelArg::Pinhole => "pinhole",
            ModelArg::Brown => "brown",
            ModelArg::Photogrammetric => "photogrammetric",
            ModelArg::Kb4 => "kb4",
        }
    }
}

fn non_negative(s: &str) -> Result<f64, String> {
    let x: f64 = s.parse().map_err(|_| format!("`{s}` is not a number"))?;
    if x.is_finite() && x >= 0.0 {
        Ok(x)
    } else {
        Err(format!("`{s}` must be a finite number ≥ 0"))
    }
}

fn positive(s: &str) -> Result<f64, String> {
    let x: f64 = s.parse().map_err(|_| format!("`{s}` is not a number"))?;
    if x.is_finite() && x > 0.0 {
        Ok(x)
    } else {
        Err(format!("`{s}` must be a finite number > 0"))
    }
}

fn tilt(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(x) if x > 0.0 && x <= 80.0 => Ok(x),
        _ => Err(format!("`{s}` must be a number of degrees in (0, 80]")),
    }
}

/// Flags of `bacal simulate`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The scene to simulate.
    #[arg(long, value_enum)]
    pub preset: PresetArg,
    /// Output directory (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Standard deviation of the Gaussian pixel noise.
    #[arg(long, default_value = "0.5", value_parser = non_negative)]
    pub noise_px: f64,
    /// Seed of the random number generator (the same seed gives the same files).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// chessboard: number of board poses (frames).
    #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u32).range(1..))]
    pub views: u32,
    /// chessboard: inner-corner rows.
    #[arg(long, default_value_t = 6, value_parser = clap::value_parser!(u32).range(2..))]
    pub board_rows: u32,
    /// chessboard: inner-corner columns.
    #[arg(long, default_value_t = 9, value_parser = clap::value_parser!(u32).range(2..))]
    pub board_cols: u32,
    /// chessboard: corner spacing in mm.
    #[arg(long, default_value = "30", value_parser = positive)]
    pub spacing: f64,
    /// chessboard: camera model.
    #[arg(long, value_enum, default_value = "brown")]
    pub model: ModelArg,
    /// chessboard: one camera or a stereo rig.
    #[arg(long, value_enum, default_value = "mono")]
    pub rig: RigArg,
    /// chessboard: largest tilt of the board out of the fronto-parallel pose, degrees, in (0, 80].
    #[arg(long, default_value = "45", value_parser = tilt)]
    pub max_tilt_deg: f64,
    /// sfm: number of cameras.
    #[arg(long, default_value_t = 50, value_parser = clap::value_parser!(u32).range(2..))]
    pub cameras: u32,
    /// sfm (default 8000) and vehicle (default 600): number of points.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    pub points: Option<u32>,
    /// sfm: largest number of cameras that see one point.
    #[arg(long, default_value_t = 7, value_parser = clap::value_parser!(u32).range(2..))]
    pub max_views: u32,
    /// vehicle: number of frames.
    #[arg(long, default_value_t = 120, value_parser = clap::value_parser!(u32).range(2..))]
    pub frames: u32,
    /// vehicle: frame rate (frames per second).
    #[arg(long, default_value = "10", value_parser = positive)]
    pub fps: f64,
    /// vehicle: the sparse variant (few points per frame, some frames with fewer than 3).
    #[arg(long)]
    pub sparse: bool,
    /// vehicle: timestamp jitter as a fraction of the frame interval, in [0, 0.5).
    #[arg(long, default_value = "0", value_parser = non_negative)]
    pub time_jitter: f64,
    /// vehicle: amplitude (m/s) of a speed oscillation of period 7 s around 10 m/s (the driver
    /// speeding up and braking), in [0, 10); 0 keeps the constant speed.
    #[arg(long, default_value = "0", value_parser = non_negative)]
    pub speed_variation: f64,
    /// chessboard: also render every view as an 8-bit PNG into this directory.
    #[arg(long)]
    pub images: Option<PathBuf>,
    /// with --images: σ of the optical blur in pixels.
    #[arg(long, default_value = "1", value_parser = non_negative)]
    pub image_blur: f64,
    /// with --images: σ of the sensor noise in grey levels (0–255).
    #[arg(long, default_value = "0", value_parser = non_negative)]
    pub image_noise: f64,
}

impl Args {
    fn preset(&self) -> Preset {
        match self.preset {
            PresetArg::ThesisTwoPlane => Preset::ThesisTwoPlane,
            PresetArg::Chessboard => Preset::Chessboard(ChessboardOptions {
                views: self.views as usize,
                rows: self.board_rows,
                cols: self.board_cols,
                spacing: self.spacing,
                model: self.model.name().to_string(),
                rig: match self.rig {
                    RigArg::Mono => RigKind::Mono,
                    RigArg::Stereo => RigKind::Stereo,
                },
                max_tilt_deg: self.max_tilt_deg,
            }),
            PresetArg::Sfm => Preset::Sfm(SfmOptions {
                cameras: self.cameras as usize,
                points: self
                    .points
                    .map_or(SfmOptions::default().points, |p| p as usize),
                max_views: self.max_views as usize,
            }),
            PresetArg::Vehicle => Preset::Vehicle(VehicleOptions {
                frames: self.frames as usize,
                fps: self.fps,
                points: self
                    .points
                    .map_or(VehicleOptions::default().points, |p| p as usize),
                sparse: self.sparse,
                time_jitter: self.time_jitter,
                speed_variation_m_s: self.speed_variation,
                ..VehicleOptions::default()
            }),
        }
    }
}

/// Bytes one simulated observation claims (the scene, its JSON text), one sfm camera, and one
/// rendered chessboard view (a 1280×960 image as `f32` and as 8-bit PNG data), for the checks
/// against the memory budget ([`ba_core::limits`]).
const OBSERVATION_BYTES: u64 = 512;
const CAMERA_BYTES: u64 = 4096;
const RENDERED_VIEW_BYTES: u64 = 1280 * 960 * 6;

impl Args {
    /// Checks the counts of the preset against the memory budget, naming the flag at fault.
    fn check_budget(&self) -> Result<(), ba_core::Error> {
        use ba_core::limits::check;
        let over = |flag: &str, e: ba_core::limits::Exceeded| {
            ba_core::Error::invalid_argument(flag, e.to_string())
        };
        match self.preset {
            PresetArg::ThesisTwoPlane => Ok(()),
            PresetArg::Chessboard => {
                let corners = u64::from(self.board_rows) * u64::from(self.board_cols);
                let views = u64::from(self.views) * 2;
                check("board corners", corners, OBSERVATION_BYTES)
                    .map_err(|e| over("--board-rows/--board-cols", e))?;
                check(
                    "simulated observations (views × corners × cameras)",
                    views.saturating_mul(corners),
                    OBSERVATION_BYTES,
                )
                .map_err(|e| over("--views", e))?;
                if self.images.is_some() {
                    check("rendered views", views, RENDERED_VIEW_BYTES)
                        .map_err(|e| over("--views", e))?;
                }
                Ok(())
            }
            PresetArg::Sfm => {
                let points = u64::from(self.points.unwrap_or(8000));
                check("cameras", u64::from(self.cameras), CAMERA_BYTES)
                    .map_err(|e| over("--cameras", e))?;
                check(
                    "simulated observations (points × max-views)",
                    points.saturating_mul(u64::from(self.max_views.min(self.cameras))),
                    OBSERVATION_BYTES,
                )
                .map_err(|e| over("--points", e))
            }
            PresetArg::Vehicle => {
                let points = u64::from(self.points.unwrap_or(600));
                check("points", points, OBSERVATION_BYTES).map_err(|e| over("--points", e))?;
                check(
                    "simulated observations (frames × points)",
                    u64::from(self.frames).saturating_mul(points),
                    OBSERVATION_BYTES,
                )
                .map_err(|e| over("--frames", e))
            }
        }
    }
}

/// Runs `bacal simulate`.
pub fn run(args: Args) -> anyhow::Result<()> {
    args.check_budget()?;
    let preset = args.preset();
    let options = SimOptions {
        noise_px: args.noise_px,
        seed: args.seed,
    };
    let scene = sim::generate(&preset, &options)
        .with_context(|| format!("simulating preset `{}`", preset.name()))?;
    let images = match &args.images {
        Some(_) => {
            let photometric = ba_core::sim::render::Photometric {
                blur_sigma_px: args.image_blur,
                noise_grey: args.image_noise,
                seed: args.seed,
                ..Default::default()
            };
            Some(
                ba_core::sim::render::render_scene_views(&scene, &photometric, 4)
                    .context("--images")?,
            )
        }
        None => None,
    };
    // Nothing is written unless every file can be: the scene's files and images are staged,
    // then renamed into place (missing folders created then).
    let mut outputs = Outputs::new();
    let mut files = sim::write::scene_files(&scene)?;
    let mut slots = Vec::with_capacity(files.len());
    for (name, _) in &files {
        slots.push(out::declare_creating_dirs(
            &mut outputs,
            "--out",
            &args.out.join(name),
        )?);
    }
    if let (Some(dir), Some(images)) = (&args.images, images) {
        let observations = stage_images(&scene, &images, dir, &args.out, &mut outputs)?;
        if let Some(entry) = files.iter_mut().find(|(n, _)| *n == "observations.json") {
            entry.1 = ba_core::io::observations::to_string(&observations)?.into_bytes();
        }
    }
    for (slot, (_, bytes)) in slots.into_iter().zip(&files) {
        out::stage(&outputs, slot, bytes)?;
    }
    let written = out::commit(outputs)?;
    eprintln!(
        "bacal simulate: preset {}, seed {}, noise {} px: {} cameras, {} frames, {} observations",
        scene.preset,
        scene.seed,
        scene.noise_px,
        scene.cameras.len(),
        scene.frames.len(),
        scene.observation_count()
    );
    for path in written {
        eprintln!("  wrote {}", path.display());
    }
    Ok(())
}

/// Stages the rendered views as PNGs in `dir` and returns the observations with each view's
/// `image` field (relative to `out` when `dir` is inside it, else absolute).
fn stage_images(
    scene: &sim::Scene,
    images: &[Vec<image::GrayImage>],
    dir: &std::path::Path,
    out: &std::path::Path,
    outputs: &mut Outputs,
) -> anyhow::Result<ba_core::io::observations::Observations> {
    let mut observations = sim::write::to_observations(scene);
    for ((frame, sim_frame), row) in observations
        .frames
        .iter_mut()
        .zip(&scene.frames)
        .zip(images)
    {
        for ((view, sim_view), img) in frame.views.iter_mut().zip(&sim_frame.views).zip(row) {
            let camera = &scene.cameras[sim_view.camera].name;
            let path = dir.join(format!("{camera}_{}.png", sim_frame.id));
            let mut png = Vec::new();
            img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
                .with_context(|| format!("encoding {}", path.display()))?;
            let slot = out::declare_creating_dirs(outputs, "--images", &path)?;
            out::stage(outputs, slot, &png)?;
            let shown = path.strip_prefix(out).unwrap_or(&path);
            view.image = Some(shown.to_string_lossy().into_owned());
        }
    }
    Ok(observations)
}
