//! `calibrate --images …`: the detection `bacal calibrate` runs first, its flags and outputs.

use std::path::PathBuf;

use anyhow::Context;
use ba_core::detect::summary::summary_text;
use ba_core::io::commit::{Outputs, Slot};

use super::super::outputs as out;
use super::{Detection, ImageArgs, ImageInputs, declare_debug, detect, stage_debug};

/// `calibrate --images …`: the image flags and `--save-observations`.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct CalibrateImages {
    /// Image inputs, board and debug images (as `bacal detect`).
    #[command(flatten)]
    pub input: ImageArgs,
    /// With --images: also write the detected corners (`bacal.observations/1`) here.
    #[arg(long, value_name = "FILE")]
    pub save_observations: Option<PathBuf>,
}

/// A detection made for `calibrate`, and its outputs.
#[derive(Debug)]
pub struct CalibrateDetection {
    /// The detection.
    pub detection: Detection,
    /// `--save-observations`: its slot and the document to write there.
    save: Option<(Slot, String)>,
}

impl CalibrateDetection {
    /// Stages the debug images and `--save-observations` (call once the calibration has
    /// succeeded).
    pub fn stage(&self, outputs: &Outputs, quiet: bool) -> anyhow::Result<()> {
        stage_debug(&self.detection, outputs, quiet)?;
        if let Some((slot, text)) = &self.save {
            out::stage(outputs, *slot, text.as_bytes())?;
        }
        Ok(())
    }
}

/// For `calibrate`: the image inputs when image flags are given (`None` otherwise), checked.
/// `other_input`: an observations file or `--control` was given too (an error with images).
pub fn calibrate_inputs(
    args: &CalibrateImages,
    other_input: bool,
) -> anyhow::Result<Option<ImageInputs>> {
    if args.input.any() && other_input {
        anyhow::bail!("--images replaces the observations file and --control: give one input");
    }
    if !args.input.any() {
        if args.save_observations.is_some() {
            anyhow::bail!("--save-observations needs --images and --board");
        }
        return Ok(None);
    }
    if args.input.images.is_empty() && !args.input.camera.iter().any(|c| c.contains('=')) {
        anyhow::bail!(
            "--board, --camera and --debug-images need --images IMAGE… (or --camera \
             NAME=IMAGES for each camera)"
        );
    }
    Ok(Some(ImageInputs::parse(&[], &args.input)?))
}

/// For `calibrate`: declares `--save-observations` and the debug images of `inputs` in
/// `outputs` (the images registered as inputs first), then runs the detection.
pub fn detect_for_calibrate(
    args: &CalibrateImages,
    inputs: ImageInputs,
    outputs: &mut Outputs,
    quiet: bool,
) -> anyhow::Result<CalibrateDetection> {
    let save = args.save_observations.as_deref();
    let save_slot = out::declare_opt(outputs, "--save-observations", save)?;
    let debug = declare_debug(outputs, &inputs, args.input.debug_images.as_deref())?;
    let detection = detect(inputs, debug, save, quiet)?;
    if !quiet {
        eprint!("{}", summary_text(&detection.set));
    }
    let save = match save_slot {
        Some(slot) => Some((
            slot,
            detection
                .set
                .to_json_string()
                .context("preparing --save-observations")?,
        )),
        None => None,
    };
    Ok(CalibrateDetection { detection, save })
}
