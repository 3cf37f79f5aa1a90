//! Tests of the chessboard detector on real images (OpenCV's stereo sample, BoofCV's fisheye
//! set) against OpenCV's corners stored as fixtures, and on renders with known truth.

use std::path::{Path, PathBuf};

use rayon::prelude::*;

use super::*;

/// The folder of a shared data set: `$BACAL_DATA/NAME` when `BACAL_DATA` is set, else the
/// first `shared/data/NAME` beside the repository or one of its ancestors (CI puts `shared/`
/// beside the clone); `None` (and a note) when it is absent.
fn data_dir(name: &str) -> Option<PathBuf> {
    let found = match std::env::var_os("BACAL_DATA") {
        Some(root) => Some(PathBuf::from(root).join(name)).filter(|p| p.is_dir()),
        None => Path::new(env!("CARGO_MANIFEST_DIR"))
            .ancestors()
            .map(|a| a.join("shared").join("data").join(name))
            .find(|p| p.is_dir()),
    };
    if found.is_none() {
        eprintln!("note: data set {name} not found (set BACAL_DATA); test skipped");
    }
    found
}

/// An 8-bit image file as the detector's grey image (0–255).
fn load(path: &Path) -> GrayImage {
    let grey = image::open(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .to_luma32f();
    GrayImage::from_fn(grey.width(), grey.height(), |x, y| {
        image::Luma([grey.get_pixel(x, y)[0] * 255.0])
    })
}

/// The views of a `bacal.observations/1` fixture: (image file, camera, frame, points by id).
fn fixture_views(path: &Path) -> Vec<(String, String, String, Vec<[f64; 2]>)> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let json: serde_json::Value = serde_json::from_str(&text).expect("fixture is JSON");
    let mut out = Vec::new();
    for frame in json["frames"].as_array().expect("frames") {
        for view in frame["views"].as_array().expect("views") {
            let mut points: Vec<(usize, [f64; 2])> = view["points"]
                .as_array()
                .expect("points")
                .iter()
                .map(|p| {
                    let id = p[0].as_u64().expect("id") as usize;
                    (id, [p[1].as_f64().expect("u"), p[2].as_f64().expect("v")])
                })
                .collect();
            points.sort_by_key(|p| p.0);
            assert!(points.iter().enumerate().all(|(k, p)| p.0 == k));
            out.push((
                view["image"].as_str().expect("image").to_string(),
                view["camera"].as_str().expect("camera").to_string(),
                frame["id"].as_str().expect("frame id").to_string(),
                points.into_iter().map(|p| p.1).collect(),
            ));
        }
    }
    out
}

fn fixture(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../fixtures")
        .join(rel)
}

/// Distances between detected and reference corners, id by id.
fn distances(found: &[DetectedPoint], reference: &[[f64; 2]]) -> Vec<f64> {
    assert_eq!(found.len(), reference.len());
    found
        .iter()
        .zip(reference)
        .map(|(p, q)| (p.uv[0] - q[0]).hypot(p.uv[1] - q[1]))
        .collect()
}

#[test]
fn opencv_stereo_sample_is_found_in_all_26_images_at_opencv_accuracy_and_numbering() {
    let Some(dir) = data_dir("opencv-stereo-chessboard") else {
        return;
    };
    let views = fixture_views(&fixture("opencv-stereo/observations.json"));
    assert_eq!(views.len(), 26);
    let options = ChessboardOptions::default();
    // Images in parallel: the test runs in a debug build.
    let per_image: Vec<Vec<f64>> = views
        .par_iter()
        .map(|(image, _camera, _frame, reference)| {
            let found = find_chessboard(&load(&dir.join(image)), 9, 6, &options)
                .unwrap_or_else(|e| panic!("{image}: {e}"));
            assert!(
                found
                    .iter()
                    .all(|p| p.sigma_px.is_finite() && p.sigma_px > 0.0)
            );
            // Same ids as OpenCV in every view (hence the same in both cameras of each
            // frame): a wrong numbering would put corners whole squares (≥ 20 px) away and
            // fail the max below.
            distances(&found, reference)
        })
        .collect();
    let all: Vec<f64> = per_image.concat();
    let (sum, count) = (all.iter().sum::<f64>(), all.len());
    let worst = all.iter().copied().fold(0.0, f64::max);
    let mean = sum / count as f64;
    eprintln!("opencv stereo: {count} corners, mean {mean:.4} px, max {worst:.4} px from OpenCV");
    assert!(mean <= 0.05, "mean distance {mean:.4} px");
    assert!(worst <= 0.3, "worst corner {worst:.3} px from OpenCV's");
}

#[test]
fn boofcv_fisheye_set_is_found_in_all_26_images_numbered_by_the_rule_near_opencv() {
    let Some(dir) = data_dir("boofcv-fisheye-chessboard") else {
        return;
    };
    let views = fixture_views(&fixture("boofcv-fisheye/observations.json"));
    assert_eq!(views.len(), 26);
    let options = ChessboardOptions::default();
    let (cols, rows) = (4, 6);
    let per_image: Vec<Vec<f64>> = views
        .par_iter()
        .map(|(image, _camera, _frame, reference)| {
            let found = find_chessboard(&load(&dir.join(image)), cols, rows, &options)
                .unwrap_or_else(|e| panic!("{image}: {e}"));
            // OpenCV's own numbering flips between views (cols + rows is even); bring it to
            // the rule of `numbering` (diagonal corner 0 → corner (3, 3) points right) and
            // compare id by id: the rule is then checked view by view, independently of the
            // detector, and a wrong turn would put corners whole squares away.
            let n = reference.len();
            let k = cols.min(rows) - 1;
            let reference: Vec<[f64; 2]> = if reference[k * cols + k][0] > reference[0][0] {
                reference.clone()
            } else {
                (0..n).map(|id| reference[n - 1 - id]).collect()
            };
            let d = distances(&found, &reference);
            let image_worst = d.iter().copied().fold(0.0, f64::max);
            assert!(
                image_worst < 1.0,
                "{image}: worst corner {image_worst:.3} px from OpenCV's"
            );
            d
        })
        .collect();
    let all: Vec<f64> = per_image.concat();
    let (sum, count) = (all.iter().sum::<f64>(), all.len());
    let worst = all.iter().copied().fold(0.0, f64::max);
    let mean = sum / count as f64;
    eprintln!("boofcv fisheye: {count} corners, mean {mean:.4} px, max {worst:.4} px from OpenCV");
    assert!(mean <= 0.1, "mean distance {mean:.4} px");
}
