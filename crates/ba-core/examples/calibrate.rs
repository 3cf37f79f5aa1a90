//! Calibrates the camera(s) of an observations file (`bacal.observations/1`) and prints the
//! fitted models with their uncertainties.
//!
//! ```text
//! cargo run -p ba-core --example calibrate -- [OBSERVATIONS.json] [OUT.cal.json]
//! ```
//! Default input: `fixtures/calibration/chessboard/observations.json` (a simulated chessboard
//! seen by one camera). With `OUT`, the calibration document is written there.

use ba_core::io::{calibration, observations};
use ba_core::{CalibrateOptions, calibrate};
use std::path::PathBuf;

fn main() -> Result<(), ba_core::Error> {
    let mut args = std::env::args().skip(1);
    let input = args.next().map_or_else(
        || {
            PathBuf::from(env!("CARGO_MANIFEST_DIR"))
                .join("../../fixtures/calibration/chessboard/observations.json")
        },
        PathBuf::from,
    );
    let obs = observations::read_file(&input)?;
    // The default model request selects the distortion terms the data support.
    let result = calibrate(&obs, &CalibrateOptions::default())?;
    for w in &result.warnings {
        eprintln!("warning: {w}");
    }
    println!(
        "{}: RMS {:.4} px over {} cameras, {} frames",
        input.display(),
        result.rms_px,
        result.cameras.len(),
        result.frames.len()
    );
    for camera in &result.cameras {
        println!(
            "camera \"{}\" ({}x{}), model {}:",
            camera.name,
            camera.width,
            camera.height,
            camera.setup.spec.spec_string()
        );
        let names = camera.setup.family.param_names();
        let values = camera.camera.params();
        for (k, name) in names.iter().enumerate() {
            let std = camera.std.get(k).copied().flatten();
            match std {
                Some(s) => println!("  {name:>4} = {:14.6} ± {s:.2e}", values[k]),
                None => println!("  {name:>4} = {:14.6}", values[k]),
            }
        }
    }
    if let Some(out) = args.next() {
        calibration::write_file(out.as_ref(), &result.to_document(true))?;
        println!("wrote {out}");
    }
    Ok(())
}
