//! `bacal.detect-summary/1` (docs/FORMATS.md): what a detection over a set of images found;
//! and the same as readable text ([`summary_text`]).

use std::fmt::Write as _;
use std::path::Path;

use serde_json::{Value, json};

use super::{DetectedSet, Outcome};

/// `bacal.detect-summary/1`.
pub fn summary_value(set: &DetectedSet, output: Option<&Path>, debug: Option<&Path>) -> Value {
    let obs = &set.observations;
    let cameras: serde_json::Map<String, Value> = obs
        .cameras
        .iter()
        .enumerate()
        .map(|(ci, c)| {
            let images = set.images.iter().filter(|r| r.camera == ci).count();
            let found = obs
                .frames
                .iter()
                .flat_map(|f| &f.views)
                .filter(|v| v.camera.index() == ci)
                .count();
            (
                c.name.clone(),
                json!({"width": c.width, "height": c.height, "images": images, "found": found}),
            )
        })
        .collect();
    let not_found: Vec<Value> = set
        .images
        .iter()
        .filter_map(|r| match &r.outcome {
            Outcome::NotFound(why) => Some(json!({
                "camera": obs.cameras[r.camera].name,
                "image": r.path.to_string_lossy(),
                "frame": r.frame,
                "reason": why.to_string(),
            })),
            Outcome::Found(_) => None,
        })
        .collect();
    let unmatched: Vec<Value> = set
        .unmatched
        .iter()
        .map(|u| {
            json!({"camera": u.camera, "image": u.path.to_string_lossy(), "frame": u.frame,
                   "missing": u.missing})
        })
        .collect();
    json!({
        "format": "bacal.detect-summary/1",
        "board": set.board.spec,
        "target": set.board.describe(),
        "output": output.map(|p| p.to_string_lossy().into_owned()),
        "debug_images": debug.map(|p| p.to_string_lossy().into_owned()),
        "images": set.images.len(),
        "found": set.found(),
        "frames": obs.frames.len(),
        "views": obs.frames.iter().map(|f| f.views.len()).sum::<usize>(),
        "points": obs.num_image_points(),
        "cameras": Value::Object(cameras),
        "not_found": not_found,
        "unmatched": unmatched,
    })
}

/// The readable summary of a detection (what `bacal detect` prints on stderr): the board, how
/// many images it was found in, per camera, the unmatched images and the totals.
pub fn summary_text(set: &DetectedSet) -> String {
    let mut s = String::new();
    let obs = &set.observations;
    let _ = writeln!(
        s,
        "detect: {} ({}) found in {} of {} images",
        set.board.describe(),
        set.board.spec,
        set.found(),
        set.images.len()
    );
    for (ci, c) in obs.cameras.iter().enumerate() {
        let n = set.images.iter().filter(|r| r.camera == ci).count();
        let found = obs
            .frames
            .iter()
            .flat_map(|f| &f.views)
            .filter(|v| v.camera.index() == ci)
            .count();
        let _ = writeln!(
            s,
            "  camera \"{}\" ({}×{}): found in {found} of {n} images",
            c.name, c.width, c.height
        );
    }
    for u in &set.unmatched {
        let _ = writeln!(
            s,
            "  unmatched: {} (frame {}: no image from {})",
            u.path.display(),
            u.frame,
            u.missing.join(", ")
        );
    }
    let _ = writeln!(
        s,
        "  {} frames, {} views, {} points",
        obs.frames.len(),
        obs.frames.iter().map(|f| f.views.len()).sum::<usize>(),
        obs.num_image_points()
    );
    s
}
