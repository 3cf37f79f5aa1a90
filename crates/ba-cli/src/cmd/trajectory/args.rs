//! The moving-camera flags of `bacal adjust` and their parsers.

use std::path::PathBuf;

use ba_spline::adjust::MotionPrior;
use ba_spline::adjust::compare::{KnotSpacing, PositionSpacing};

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
