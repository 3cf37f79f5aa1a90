//! `bacal reconstruct`: simulated stereo rigs against their truth, and bad input.

use std::path::{Path, PathBuf};

use ba_core::geometry::Pose;
use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use serde_json::{Value, json};

use crate::util::{read_json, run, stderr};

/// Simulates a stereo chessboard scene into `dir` (`observations.json`, `truth.json`).
pub fn simulate_stereo(dir: &Path, views: u32, noise_px: f64, seed: u64) {
    let out = run(&[
        "simulate",
        "--preset",
        "chessboard",
        "--rig",
        "stereo",
        "--views",
        &views.to_string(),
        "--noise-px",
        &noise_px.to_string(),
        "--seed",
        &seed.to_string(),
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
}

/// The truth's cameras as a `bacal.calibration/1` file (they have its camera shape), until the
/// chain goes through `bacal calibrate`.
pub fn calibration_from_truth(truth: &Path, out: &Path) -> PathBuf {
    let mut t = read_json(truth);
    t["format"] = json!("bacal.calibration/1");
    std::fs::write(out, serde_json::to_string_pretty(&t).unwrap()).unwrap();
    out.to_path_buf()
}

fn pose(v: &Value) -> Pose {
    let q: Vec<f64> = v["rotation"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let t: Vec<f64> = v["translation"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    Pose::new(
        UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[0], q[1], q[2], q[3])),
        Vector3::new(t[0], t[1], t[2]),
    )
}

/// Per point: the error against the truth and its covariance.
pub fn errors_against_truth(points: &Path, truth: &Path) -> Vec<(Vector3<f64>, Matrix3<f64>)> {
    let cloud = ba_core::io::points::read_file(points).unwrap();
    let truth = read_json(truth);
    let frames: Vec<(String, Pose)> = truth["frames"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| {
            (
                f["id"].as_str().unwrap().to_owned(),
                pose(&f["rig_from_target"]),
            )
        })
        .collect();
    cloud
        .points
        .iter()
        .map(|p| {
            let (_, rig_from_target) = frames.iter().find(|(id, _)| *id == p.frame).unwrap();
            // The default simulated board: 6 × 9 corners 30 mm apart.
            let corner = Vector3::new(f64::from(p.id % 9) * 30.0, f64::from(p.id / 9) * 30.0, 0.0);
            (
                p.xyz - rig_from_target.transform_point(&corner),
                p.covariance().unwrap(),
            )
        })
        .collect()
}

fn mean_nees(errors: &[(Vector3<f64>, Matrix3<f64>)]) -> f64 {
    errors
        .iter()
        .map(|(e, c)| (e.transpose() * c.try_inverse().unwrap() * e)[(0, 0)])
        .sum::<f64>()
        / errors.len() as f64
}

#[test]
fn simulated_stereo_points_match_the_truth_with_honest_covariances() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    simulate_stereo(d, 8, 0.5, 21);
    let cal = calibration_from_truth(&d.join("truth.json"), &d.join("cal.json"));
    let (points, ply) = (d.join("points.json"), d.join("points.ply"));
    let out = run(&[
        "reconstruct",
        d.join("observations.json").to_str().unwrap(),
        "--calibration",
        cal.to_str().unwrap(),
        "--output",
        points.to_str().unwrap(),
        "--ply",
        ply.to_str().unwrap(),
        "--sigma-px",
        "0.5",
        "--no-propagate-calibration",
        "--json",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let report: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["format"], "bacal.reconstruct-report/1");
    assert_eq!(report["points"], 8 * 54);
    assert_eq!(report["single_view_skipped"], 0);
    assert_eq!(report["calibration_covariance"], "not requested");
    let log = stderr(&out);
    assert!(
        log.contains("432 points") && log.contains("rigid fit RMS"),
        "{log}"
    );

    let errors = errors_against_truth(&points, &d.join("truth.json"));
    assert_eq!(errors.len(), 432);
    let nees = mean_nees(&errors);
    // 432 points: the mean of χ²₃ has σ ≈ 0.12.
    assert!((2.5..3.5).contains(&nees), "mean NEES {nees}");
    let rms = (errors.iter().map(|(e, _)| e.norm_squared()).sum::<f64>() / 432.0).sqrt();
    assert!(rms < 2.0, "3-D RMS error {rms} mm");

    // The file carries what FORMATS.md promises, plus the target name.
    let doc = read_json(&points);
    assert_eq!(doc["format"], "bacal.points/1");
    assert_eq!(doc["frame"], "rig");
    assert_eq!(doc["units"], "mm");
    let p0 = &doc["points"][0];
    for key in [
        "frame",
        "id",
        "xyz",
        "cov",
        "rms_px",
        "views",
        "ray_angle_deg",
    ] {
        assert!(!p0[key].is_null(), "{key} missing in {p0}");
    }
    assert_eq!(p0["target"], "board");
    assert_eq!(p0["views"], 2);
    // The target's own accuracy: a rigid board, so the fit RMS is of the order of the errors.
    let fit = report["target"]["fit_rms"].as_f64().unwrap();
    assert!(fit > 0.2 * rms && fit < rms, "fit {fit} vs error {rms}");
    assert_eq!(report["target"]["distances"]["pairs"], 8 * 93);
    assert_eq!(report["target"]["frames"].as_array().unwrap().len(), 8);

    let ply_text = std::fs::read_to_string(&ply).unwrap();
    assert!(ply_text.contains("element vertex 432\n"));
    assert_eq!(
        ply_text
            .split("end_header\n")
            .nth(1)
            .unwrap()
            .lines()
            .count(),
        432
    );
}

fn edit_json(path: &Path, edit: impl FnOnce(&mut Value)) {
    let mut v = read_json(path);
    edit(&mut v);
    std::fs::write(path, serde_json::to_string(&v).unwrap()).unwrap();
}

#[test]
fn bad_input_is_named_and_exits_2() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    simulate_stereo(d, 2, 0.5, 3);
    let obs = d.join("observations.json");
    let obs_s = obs.to_str().unwrap();

    // A calibration without the right camera.
    let cal = calibration_from_truth(&d.join("truth.json"), &d.join("left-only.json"));
    edit_json(&cal, |v| {
        v["cameras"].as_object_mut().unwrap().remove("right");
    });
    let out = run(&["reconstruct", obs_s, "--calibration", cal.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("the calibration has no camera `right` (it has `left`)"),
        "{}",
        stderr(&out)
    );

    // Image sizes that disagree.
    let cal = calibration_from_truth(&d.join("truth.json"), &d.join("small.json"));
    edit_json(&cal, |v| v["cameras"]["right"]["width"] = json!(640));
    let out = run(&["reconstruct", obs_s, "--calibration", cal.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(
        stderr(&out).contains(
            "camera `right`: the observations' images are 1280×960 pixels but the calibration's are 640×960"
        ),
        "{}",
        stderr(&out)
    );

    // Only one camera: nothing to triangulate.
    let cal = calibration_from_truth(&d.join("truth.json"), &d.join("cal.json"));
    let mono = d.join("mono.json");
    std::fs::copy(&obs, &mono).unwrap();
    edit_json(&mono, |v| {
        for f in v["frames"].as_array_mut().unwrap() {
            f["views"]
                .as_array_mut()
                .unwrap()
                .retain(|w| w["camera"] == "left");
        }
    });
    let out = run(&[
        "reconstruct",
        mono.to_str().unwrap(),
        "--calibration",
        cal.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(
        stderr(&out).contains(
            "no point is seen by two or more cameras in one frame (108 seen by one camera only)"
        ),
        "{}",
        stderr(&out)
    );

    // An unreadable calibration.
    let out = run(&[
        "reconstruct",
        obs_s,
        "--calibration",
        "/nonexistent/cal.json",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        stderr(&out).contains("reading calibration"),
        "{}",
        stderr(&out)
    );
}

#[test]
fn points_seen_by_one_camera_are_skipped_and_counted() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    simulate_stereo(d, 2, 0.5, 4);
    let obs = d.join("observations.json");
    // The right camera loses 7 corners of the first frame.
    edit_json(&obs, |v| {
        let views = v["frames"][0]["views"].as_array_mut().unwrap();
        let right = views.iter_mut().find(|w| w["camera"] == "right").unwrap();
        right["points"].as_array_mut().unwrap().drain(0..7);
    });
    let cal = calibration_from_truth(&d.join("truth.json"), &d.join("cal.json"));
    let points = d.join("points.json");
    let out = run(&[
        "reconstruct",
        obs.to_str().unwrap(),
        "--calibration",
        cal.to_str().unwrap(),
        "--output",
        points.to_str().unwrap(),
        "--json",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let report: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["single_view_skipped"], 7);
    assert_eq!(report["points"], 2 * 54 - 7);
    assert!(stderr(&out).contains("7 seen by one camera only (skipped)"));
    assert_eq!(
        ba_core::io::points::read_file(&points)
            .unwrap()
            .points
            .len(),
        101
    );
}

#[test]
fn propagate_calibration_says_when_the_covariance_is_absent_and_uses_it_when_present() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    simulate_stereo(d, 2, 0.5, 5);
    let obs = d.join("observations.json");
    let cal = calibration_from_truth(&d.join("truth.json"), &d.join("cal.json"));
    let run_with = |cal: &Path, out_points: &Path| {
        run(&[
            "reconstruct",
            obs.to_str().unwrap(),
            "--calibration",
            cal.to_str().unwrap(),
            "--output",
            out_points.to_str().unwrap(),
            "--sigma-px",
            "0.5",
            "--propagate-calibration",
            "--json",
        ])
    };
    let plain = d.join("plain.json");
    let out = run_with(&cal, &plain);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        stderr(&out).contains(
            "has no `covariance` block, so the calibration's uncertainty is NOT included"
        ),
        "{}",
        stderr(&out)
    );
    let report: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["calibration_covariance"], "absent");

    // A covariance of the left focal lengths and the right camera's pose.
    let with_cov = d.join("cov.json");
    std::fs::copy(&cal, &with_cov).unwrap();
    let mut names = vec!["left.fx".to_string(), "left.fy".to_string()];
    let pose_names = ["wx", "wy", "wz", "vx", "vy", "vz"];
    names.extend(
        pose_names
            .iter()
            .map(|n| format!("right.rig_from_camera.{n}")),
    );
    let sigmas = [0.8, 0.8, 3e-4, 3e-4, 3e-4, 0.2, 0.2, 0.2];
    let matrix: Vec<Vec<f64>> = (0..8)
        .map(|i| {
            (0..8)
                .map(|j| if i == j { sigmas[i] * sigmas[i] } else { 0.0 })
                .collect()
        })
        .collect();
    edit_json(&with_cov, |v| {
        v["covariance"] = json!({"parameters": names, "matrix": matrix});
    });
    let propagated = d.join("propagated.json");
    let out = run_with(&with_cov, &propagated);
    assert!(out.status.success(), "{}", stderr(&out));
    let report: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["calibration_covariance"], "propagated");
    // Everything else is unlisted: named on stderr and in the report.
    let unlisted = report["unlisted_parameters"].as_array().unwrap();
    assert!(unlisted.contains(&json!("right.fx")), "{unlisted:?}");
    assert!(stderr(&out).contains("held exact"), "{}", stderr(&out));
    let a = ba_core::io::points::read_file(&plain).unwrap();
    let b = ba_core::io::points::read_file(&propagated).unwrap();
    for (p, q) in a.points.iter().zip(&b.points) {
        assert_eq!(p.xyz, q.xyz);
        let (cp, cq) = (p.covariance().unwrap(), q.covariance().unwrap());
        assert!(cq.trace() > cp.trace(), "{} vs {}", cq.trace(), cp.trace());
    }
}

/// Real data: OpenCV's stereo sample with OpenCV's own stereo calibration
/// (`fixtures/reconstruct/opencv-stereo-calibration.json`); board distances in squares.
#[test]
fn opencv_stereo_fixture_reconstructs_the_board_to_a_fiftieth_of_a_square() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let obs = root.join("fixtures/opencv-stereo/observations.json");
    let cal = root.join("fixtures/reconstruct/opencv-stereo-calibration.json");
    let dir = tempfile::tempdir().unwrap();
    let points = dir.path().join("points.json");
    let out = run(&[
        "reconstruct",
        obs.to_str().unwrap(),
        "--calibration",
        cal.to_str().unwrap(),
        "--sigma-px",
        "calibration",
        "--propagate-calibration",
        "--output",
        points.to_str().unwrap(),
        "--json",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let report: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["units"], "square");
    assert_eq!(report["points"], 13 * 54);
    assert_eq!(report["calibration_covariance"], "propagated");
    assert_eq!(report["unlisted_parameters"], json!([]));
    let d = &report["target"]["distances"];
    assert_eq!(d["pairs"], 13 * 93);
    // OpenCV's own triangulation with this calibration: RMS 0.01547 squares (fixtures/README.md).
    let rms = d["rms"].as_f64().unwrap();
    assert!(rms < 0.02, "neighbour-distance RMS {rms} squares");
    assert!(d["mean"].as_f64().unwrap().abs() < 0.003, "{d}");
    let fit = report["target"]["fit_rms"].as_f64().unwrap();
    assert!(fit < 0.05, "rigid fit RMS {fit} squares");
    let cloud = ba_core::io::points::read_file(&points).unwrap();
    assert!(cloud.points.iter().all(|p| p.cov.is_some() && p.views == 2));
}
