//! `bacal undistort`: points (exact inverse, consistent with `reconstruct`) and images
//! (straight board lines), and bad input.

use std::path::Path;

use ba_core::camera::{Camera, CameraModel, Pinhole};
use ba_core::geometry::Pose;
use ba_core::undistort::render::{
    Board, Gray16, line_fit_residuals, refine_corner, render_chessboard,
};
use nalgebra::{UnitQuaternion, Vector2, Vector3};
use serde_json::{Value, json};

use crate::reconstruct::{calibration_from_truth, simulate_stereo};
use crate::util::{read_json, run, stderr};

fn camera_of(calibration: &Value, name: &str) -> Camera {
    let c = &calibration["cameras"][name];
    let model = c["model"].as_str().unwrap();
    let names: &[&str] = match model {
        "pinhole" => &["fx", "fy", "cx", "cy"],
        "brown" => &["fx", "fy", "cx", "cy", "k1", "k2", "k3", "p1", "p2"],
        other => panic!("model {other}"),
    };
    let params: Vec<f64> = names
        .iter()
        .map(|n| c["intrinsics"][n].as_f64().unwrap())
        .collect();
    Camera::from_name_and_params(model, &params, 1280, 960, None).unwrap()
}

#[test]
fn undistorted_points_invert_the_model_and_reconstruct_identically() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    simulate_stereo(d, 3, 0.0, 8);
    let cal = calibration_from_truth(&d.join("truth.json"), &d.join("cal.json"));
    let (und, new) = (d.join("und.json"), d.join("new.json"));
    let out = run(&[
        "undistort",
        "--calibration",
        cal.to_str().unwrap(),
        "--points",
        d.join("observations.json").to_str().unwrap(),
        "--output",
        und.to_str().unwrap(),
        "--alpha",
        "0.3",
        "--new-camera",
        new.to_str().unwrap(),
        "--json",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let report: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["format"], "bacal.undistort-report/1");
    assert_eq!(report["points"], 2 * 3 * 54);
    assert_eq!(report["failed"], 0);

    // Every undistorted pixel, taken back through the source camera, is the original pixel.
    let source = read_json(&cal);
    let pinholes = read_json(&new);
    let original = ba_core::io::observations::read_file(&d.join("observations.json")).unwrap();
    let undistorted = ba_core::io::observations::read_file(&und).unwrap();
    assert_eq!(undistorted.cameras[0].model.as_deref(), Some("pinhole"));
    let mut worst: f64 = 0.0;
    for (fa, fb) in original.frames.iter().zip(&undistorted.frames) {
        for (va, vb) in fa.views.iter().zip(&fb.views) {
            let name = &original.camera(va.camera).name;
            let cam = camera_of(&source, name);
            let Camera::Pinhole(k) = camera_of(&pinholes, name) else {
                unreachable!()
            };
            let k = k.params();
            for (pa, pb) in va.points.iter().zip(&vb.points) {
                assert_eq!(pa.id, pb.id);
                let xn = Vector3::new((pb.uv_px.x - k[2]) / k[0], (pb.uv_px.y - k[3]) / k[1], 1.0);
                worst = worst.max((cam.project(&xn).unwrap() - pa.uv_px).norm());
            }
        }
    }
    assert!(worst < 1e-9, "round trip {worst:e} px");

    // Reconstructing the undistorted points with the new pinholes gives the same points.
    let (pa, pb) = (d.join("a.json"), d.join("b.json"));
    for (obs, c, p) in [
        (d.join("observations.json"), cal.clone(), &pa),
        (und.clone(), new.clone(), &pb),
    ] {
        let out = run(&[
            "reconstruct",
            obs.to_str().unwrap(),
            "--calibration",
            c.to_str().unwrap(),
            "--output",
            p.to_str().unwrap(),
        ]);
        assert!(out.status.success(), "{}", stderr(&out));
    }
    let a = ba_core::io::points::read_file(&pa).unwrap();
    let b = ba_core::io::points::read_file(&pb).unwrap();
    assert_eq!(a.points.len(), 162);
    let diff = a
        .points
        .iter()
        .zip(&b.points)
        .map(|(p, q)| (p.xyz - q.xyz).norm())
        .fold(0.0, f64::max);
    assert!(diff < 1e-6, "{diff} mm");

    // Normalised coordinates are the unit pinhole's pixels.
    let norm = d.join("norm.json");
    let out = run(&[
        "undistort",
        "--calibration",
        cal.to_str().unwrap(),
        "--points",
        d.join("observations.json").to_str().unwrap(),
        "--camera",
        "right",
        "--normalized",
        "--output",
        norm.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let n = ba_core::io::observations::read_file(&norm).unwrap();
    assert_eq!(n.cameras.len(), 1);
    assert_eq!(n.cameras[0].name, "right");
    let right = camera_of(&source, "right");
    let (va, vb) = (&original.frames[0].views[1], &n.frames[0].views[0]);
    assert_eq!(original.camera(va.camera).name, "right");
    for (pa, pb) in va.points.iter().zip(&vb.points) {
        let back = right
            .project(&Vector3::new(pb.uv_px.x, pb.uv_px.y, 1.0))
            .unwrap();
        assert!((back - pa.uv_px).norm() < 1e-9);
    }
}

#[test]
fn points_that_cannot_be_undistorted_are_reported_not_written() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // A strongly distorted camera whose fold lies inside the image corners.
    let cal = json!({
        "format": "bacal.calibration/1",
        "cameras": {"cam": {"width": 640, "height": 480, "model": "brown",
            "intrinsics": {"fx": 300.0, "fy": 300.0, "cx": 319.5, "cy": 239.5,
                           "k1": -0.6, "k2": 0.0, "k3": 0.0, "p1": 0.0, "p2": 0.0}}}
    });
    let obs = json!({
        "format": "bacal.observations/1",
        "cameras": {"cam": {"width": 640, "height": 480}},
        "frames": [{"id": "1", "views": [{"camera": "cam", "points": [
            [0, 330.0, 250.0], [1, 639.0, 479.0], [2, 200.0, 200.0]]}]}]
    });
    let (cal_p, obs_p, out_p) = (d.join("cal.json"), d.join("obs.json"), d.join("out.json"));
    std::fs::write(&cal_p, cal.to_string()).unwrap();
    std::fs::write(&obs_p, obs.to_string()).unwrap();
    let out = run(&[
        "undistort",
        "--calibration",
        cal_p.to_str().unwrap(),
        "--points",
        obs_p.to_str().unwrap(),
        "--output",
        out_p.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let log = stderr(&out);
    assert!(
        log.contains("2 of 3 points undistorted (pixels), 1 failed"),
        "{log}"
    );
    assert!(log.contains("point 1 at (639, 479)"), "{log}");
    let written = read_json(&out_p);
    let pts = written["frames"][0]["views"][0]["points"]
        .as_array()
        .unwrap();
    assert_eq!(pts.len(), 2);
    assert_eq!(written["undistortion"]["failures"][0]["id"], 1);
    assert!(
        written["undistortion"]["failures"][0]["reason"]
            .as_str()
            .unwrap()
            .contains("cannot be inverted")
    );
    // The image of this camera has no defined field of view with --alpha.
    let out = run(&[
        "undistort",
        "--calibration",
        cal_p.to_str().unwrap(),
        "--points",
        obs_p.to_str().unwrap(),
        "--output",
        out_p.to_str().unwrap(),
        "--alpha",
        "1",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        stderr(&out).contains("field of view of this calibration is undefined"),
        "{}",
        stderr(&out)
    );
}

const W: u32 = 640;
const H: u32 = 480;

fn strong_brown() -> (Camera, Value) {
    let p = [420.0, 422.0, 323.0, 236.5, -0.32, 0.11, -0.015, 8e-4, -6e-4];
    let cam = Camera::from_name_and_params("brown", &p, W, H, None).unwrap();
    let names = ["fx", "fy", "cx", "cy", "k1", "k2", "k3", "p1", "p2"];
    let intrinsics: serde_json::Map<String, Value> = names
        .iter()
        .zip(p)
        .map(|(n, v)| ((*n).to_string(), json!(v)))
        .collect();
    let cal = json!({
        "format": "bacal.calibration/1",
        "cameras": {"cam": {"width": W, "height": H, "model": "brown", "intrinsics": intrinsics}}
    });
    (cam, cal)
}

fn line_fit_worst(
    image: &Gray16,
    board: &Board,
    predict: &dyn Fn(&Vector3<f64>) -> Vector2<f64>,
) -> f64 {
    let grid: Vec<Vec<Vector2<f64>>> = (0..board.rows)
        .map(|r| {
            (0..board.cols)
                .map(|c| refine_corner(image, &predict(&board.corner(r, c)), 8).unwrap())
                .collect()
        })
        .collect();
    let mut worst: f64 = 0.0;
    for row in &grid {
        worst = line_fit_residuals(row)
            .iter()
            .fold(worst, |m, r| m.max(r.abs()));
    }
    for c in 0..board.cols as usize {
        let col: Vec<_> = grid.iter().map(|row| row[c]).collect();
        worst = line_fit_residuals(&col)
            .iter()
            .fold(worst, |m, r| m.max(r.abs()));
    }
    worst
}

#[test]
fn an_undistorted_board_image_has_straight_lines() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (cam, cal) = strong_brown();
    let board = Board {
        rows: 7,
        cols: 10,
        spacing: 40.0,
    };
    let pose = Pose::new(
        UnitQuaternion::from_euler_angles(0.2, 0.3, 0.05),
        Vector3::new(-190.0, -130.0, 480.0),
    );
    let image = render_chessboard(&cam, &pose, &board, W, H, 8);
    let (input, output, new, cal_p) = (
        d.join("board.png"),
        d.join("board-undistorted.png"),
        d.join("new.json"),
        d.join("cal.json"),
    );
    image.save(&input).unwrap();
    std::fs::write(&cal_p, cal.to_string()).unwrap();
    let out = run(&[
        "undistort",
        "--calibration",
        cal_p.to_str().unwrap(),
        "--image",
        input.to_str().unwrap(),
        "--output",
        output.to_str().unwrap(),
        "--alpha",
        "0.5",
        "--new-camera",
        new.to_str().unwrap(),
        "--json",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let report: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["mode"], "image");
    let newcal = ba_core::io::calibration::read_file(&new).unwrap();
    assert_eq!(newcal.cameras[0].model, "pinhole");
    let k: Vec<f64> = ["fx", "fy", "cx", "cy"]
        .iter()
        .map(|n| newcal.cameras[0].intrinsics[*n])
        .collect();
    let pinhole = Pinhole::from_params(&k).unwrap();
    let undistorted = image::open(&output).unwrap().into_luma16();
    assert_eq!(undistorted.dimensions(), (W, H));
    let worst = line_fit_worst(&undistorted, &board, &|p| {
        pinhole.project(&pose.transform_point(p)).unwrap()
    });
    let bent = line_fit_worst(&image, &board, &|p| {
        cam.project(&pose.transform_point(p)).unwrap()
    });
    eprintln!("line-fit residual: {worst:.4} px undistorted, {bent:.3} px distorted");
    assert!(worst < 0.05, "worst line-fit residual {worst} px");
    assert!(bent > 1.0, "{bent}");
    assert_eq!(
        read_json(&new)["cameras"]["cam"]["undistortion"]["alpha"],
        0.5
    );
}

#[test]
fn bad_image_input_exits_2() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (_, cal) = strong_brown();
    let cal_p = d.join("cal.json");
    std::fs::write(&cal_p, cal.to_string()).unwrap();
    let small = d.join("small.png");
    Gray16::new(320, 240).save(&small).unwrap();
    let output = d.join("o.png");
    let run_on = |cal: &Path, camera: Option<&str>| {
        let mut args = vec![
            "undistort",
            "--calibration",
            cal.to_str().unwrap(),
            "--image",
            small.to_str().unwrap(),
            "--output",
            output.to_str().unwrap(),
        ];
        if let Some(c) = camera {
            args.extend(["--camera", c]);
        }
        run(&args)
    };
    let out = run_on(&cal_p, None);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        stderr(&out)
            .contains("the input is 320×240 pixels but the calibration's images are 640×480"),
        "{}",
        stderr(&out)
    );
    let out = run_on(&cal_p, Some("left"));
    assert_eq!(out.status.code(), Some(2));
    assert!(
        stderr(&out).contains("has no camera `left` (it has cam)"),
        "{}",
        stderr(&out)
    );
    // Several cameras and no --camera.
    let two = d.join("two.json");
    let mut c2 = cal.clone();
    c2["cameras"]["other"] = c2["cameras"]["cam"].clone();
    c2["cameras"]["other"]["rig_from_camera"] =
        json!({"rotation": [1, 0, 0, 0], "translation": [100, 0, 0]});
    std::fs::write(&two, c2.to_string()).unwrap();
    let out = run_on(&two, None);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        stderr(&out).contains("choose one with --camera"),
        "{}",
        stderr(&out)
    );
    // --points and --image together is a usage error.
    let out = run(&[
        "undistort",
        "--calibration",
        "c",
        "--points",
        "p",
        "--image",
        "i",
        "--output",
        "o",
    ]);
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn a_truncated_jpeg_exits_2_naming_it_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (_, cal) = strong_brown();
    let cal_p = d.join("cal.json");
    std::fs::write(&cal_p, cal.to_string()).unwrap();
    let whole = d.join("whole.jpg");
    image::GrayImage::from_fn(640, 480, |u, v| {
        image::Luma([((u / 40 + v / 40) % 2 * 200) as u8])
    })
    .save(&whole)
    .unwrap();
    let bytes = std::fs::read(&whole).unwrap();
    let cut = d.join("cut.jpg");
    std::fs::write(&cut, &bytes[..bytes.len() * 6 / 10]).unwrap();
    let output = d.join("o.png");
    let run_on = |image: &Path| {
        run(&[
            "undistort",
            "--calibration",
            cal_p.to_str().unwrap(),
            "--image",
            image.to_str().unwrap(),
            "--output",
            output.to_str().unwrap(),
        ])
    };
    let out = run_on(&cut);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(stderr(&out).contains("cut.jpg"), "{}", stderr(&out));
    assert!(!output.exists());
    // The whole file is read and undistorted.
    let out = run_on(&whole);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    assert!(output.exists());
}
