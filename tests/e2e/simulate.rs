//! `bacal simulate`.

use crate::util::{read_json, run, stderr};

#[test]
fn every_preset_writes_valid_observations_and_truth() {
    let dir = tempfile::tempdir().unwrap();
    let cases: [&[&str]; 5] = [
        &["--preset", "thesis-two-plane"],
        &["--preset", "chessboard", "--views", "6", "--rig", "stereo"],
        &[
            "--preset",
            "chessboard",
            "--views",
            "4",
            "--model",
            "photogrammetric",
        ],
        &[
            "--preset",
            "sfm",
            "--cameras",
            "10",
            "--points",
            "200",
            "--max-views",
            "4",
        ],
        &[
            "--preset", "vehicle", "--frames", "20", "--points", "150", "--sparse",
        ],
    ];
    for (k, flags) in cases.iter().enumerate() {
        let out_dir = dir.path().join(k.to_string());
        let mut args = vec![
            "simulate",
            "--out",
            out_dir.to_str().unwrap(),
            "--seed",
            "5",
        ];
        args.extend_from_slice(flags);
        let out = run(&args);
        assert!(out.status.success(), "{flags:?}: {}", stderr(&out));
        let obs = read_json(&out_dir.join("observations.json"));
        assert_eq!(obs["format"], "bacal.observations/1");
        assert!(!obs["frames"].as_array().unwrap().is_empty());
        let truth = read_json(&out_dir.join("truth.json"));
        assert_eq!(truth["format"], "bacal.truth/1");
        // The library reader accepts what the binary wrote.
        ba_core::io::observations::read_file(&out_dir.join("observations.json")).unwrap();
    }
    assert!(dir.path().join("3/problem.bal").exists());
}

#[test]
fn thesis_two_plane_without_noise_has_zero_truth_residual() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().to_str().unwrap();
    let out = run(&[
        "simulate",
        "--preset",
        "thesis-two-plane",
        "--noise-px",
        "0",
        "--out",
        d,
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let obs = ba_core::io::observations::read_file(&dir.path().join("observations.json")).unwrap();
    let truth = read_json(&dir.path().join("truth.json"));
    let frame = &truth["frames"][0];
    let rig_from_target = pose(&frame["rig_from_target"]);
    let mut worst: f64 = 0.0;
    let mut n = 0;
    for view in &obs.frames[0].views {
        let spec = obs.camera(view.camera);
        let t = &truth["cameras"][&spec.name];
        let names: Vec<&str> = ["x0", "y0", "f", "K1", "K2", "K3", "P1", "P2"].to_vec();
        let params: Vec<f64> = names
            .iter()
            .map(|n| t["intrinsics"][n].as_f64().unwrap())
            .collect();
        let pixel = t["constants"]["pixel_size"].as_f64();
        let camera = ba_core::camera::Camera::from_name_and_params(
            "photogrammetric",
            &params,
            spec.width,
            spec.height,
            pixel,
        )
        .unwrap();
        let cam_from_target = pose(&t["rig_from_camera"]).inverse() * rig_from_target;
        let target = obs.target(view.target.unwrap());
        for p in &view.points {
            let xyz = target.point(p.id).unwrap();
            let uv = camera
                .project(&cam_from_target.transform_point(&xyz))
                .unwrap();
            worst = worst.max((uv - p.uv_px).norm());
            n += 1;
        }
    }
    assert_eq!(n, 120);
    assert!(worst < 1e-8, "worst truth residual {worst:e} px");
}

fn pose(v: &serde_json::Value) -> ba_core::geometry::Pose {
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
    let mut a = q;
    a.extend(t);
    ba_core::geometry::Pose::from_slice(&a).unwrap()
}

#[test]
fn unknown_preset_and_bad_flag_values_exit_2_naming_them() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().to_str().unwrap();
    let out = run(&["simulate", "--preset", "fisheye-dome", "--out", d]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("fisheye-dome"), "{}", stderr(&out));
    let out = run(&[
        "simulate",
        "--preset",
        "chessboard",
        "--noise-px=-1",
        "--out",
        d,
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("--noise-px"), "{}", stderr(&out));
    let out = run(&[
        "simulate",
        "--preset",
        "chessboard",
        "--views",
        "zero",
        "--out",
        d,
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("--views"), "{}", stderr(&out));
}

#[test]
fn same_seed_same_files() {
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("a");
    let b = dir.path().join("b");
    for d in [&a, &b] {
        let out = run(&[
            "simulate",
            "--preset",
            "chessboard",
            "--views",
            "3",
            "--seed",
            "9",
            "--out",
            d.to_str().unwrap(),
        ]);
        assert!(out.status.success());
    }
    for f in ["observations.json", "truth.json"] {
        assert_eq!(
            std::fs::read(a.join(f)).unwrap(),
            std::fs::read(b.join(f)).unwrap(),
            "{f}"
        );
    }
}

/// The largest distance (px) between an observation and the truth's reprojection of a mono
/// target scene, and the largest angle (degrees) between a corner's ray and the optical axis.
fn truth_residual_and_widest_ray(dir: &std::path::Path) -> (f64, f64) {
    let obs = ba_core::io::observations::read_file(&dir.join("observations.json")).unwrap();
    let truth = ba_core::io::truth::read_file(&dir.join("truth.json")).unwrap();
    let (mut worst, mut widest) = (0.0f64, 0.0f64);
    for frame in &obs.frames {
        let cam_from_target = truth.frames[&frame.id];
        for view in &frame.views {
            let camera = truth.camera(&obs.camera(view.camera).name).unwrap();
            let target = obs.target(view.target.unwrap());
            for p in &view.points {
                let x = cam_from_target.transform_point(&target.point(p.id).unwrap());
                let uv = camera.project(&x).unwrap();
                worst = worst.max((uv - p.uv_px).norm());
                widest = widest.max(x.xy().norm().atan2(x.z).to_degrees());
            }
        }
    }
    (worst, widest)
}

#[test]
fn the_chessboard_preset_simulates_every_calibratable_model_of_the_registry() {
    let dir = tempfile::tempdir().unwrap();
    let models = ba_core::sim::chessboard_models();
    assert!(models.len() >= 8, "{models:?}");
    for model in models {
        let out_dir = dir.path().join(model);
        let out = run(&[
            "simulate",
            "--preset",
            "chessboard",
            "--model",
            model,
            "--views",
            "3",
            "--noise-px",
            "0",
            "--out",
            out_dir.to_str().unwrap(),
        ]);
        assert!(out.status.success(), "{model}: {}", stderr(&out));
        let truth = read_json(&out_dir.join("truth.json"));
        assert_eq!(truth["cameras"]["left"]["model"], model);
        let (worst, _) = truth_residual_and_widest_ray(&out_dir);
        assert!(worst < 1e-9, "{model}: truth residual {worst:e} px");
    }
}

#[test]
fn a_190_degree_kb4_lens_sees_boards_beyond_90_degrees_and_calibrates_back() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let out = run(&[
        "simulate",
        "--preset",
        "chessboard",
        "--model",
        "kb4",
        "--fov",
        "190",
        "--views",
        "12",
        "--noise-px",
        "0",
        "--seed",
        "3",
        "--out",
        d.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let (worst, widest) = truth_residual_and_widest_ray(d);
    assert!(worst < 1e-9, "truth residual {worst:e} px");
    assert!(
        widest > 90.0,
        "the widest corner ray is {widest}° off the axis"
    );
    // The ray 95° off the axis lands on the image's side border: (W − 1)/2 from cx.
    let truth = ba_core::io::truth::read_file(&d.join("truth.json")).unwrap();
    let camera = truth.camera("left").unwrap();
    let p = camera.params();
    let half = 95f64.to_radians();
    let uv = camera
        .project(&nalgebra::Vector3::new(half.sin(), 0.0, half.cos()))
        .unwrap();
    assert!((uv.x - p[2] - 639.5).abs() < 1e-9, "{uv} with cx {}", p[2]);
    assert!(p[0] < 420.0 && p[0] > 360.0, "fx {}", p[0]);
    // Noise-free: kb4 calibrated from bacal's own start recovers every intrinsic.
    let cal = d.join("cal.json");
    let out = run(&[
        "calibrate",
        d.join("observations.json").to_str().unwrap(),
        "--model",
        "kb4",
        "-q",
        "-o",
        cal.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let fitted = ba_core::io::calibration::read_file(&cal).unwrap();
    let intrinsics = &fitted.camera("left").unwrap().intrinsics;
    for (name, truth) in camera.param_names().iter().zip(&p) {
        let got = intrinsics[*name];
        let scale = truth.abs().max(1e-3);
        assert!(
            (got - truth).abs() < 1e-6 * scale,
            "{name}: {got} vs truth {truth}"
        );
    }
}

#[test]
fn a_field_of_view_the_model_cannot_image_and_added_distortion_on_brown_exit_2_naming_the_flag() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().join("sim");
    let d = d.to_str().unwrap();
    for (flags, msg) in [
        (
            &["--model", "brown", "--fov", "190"][..],
            "--fov: the `brown` model cannot image a ray 95° off the axis",
        ),
        (&["--fov", "360"][..], "invalid value '360' for '--fov"),
        (
            &["--distortion", "added"][..],
            "--distortion: the correction can be added",
        ),
        (&["--model", "bal"][..], "invalid value 'bal' for '--model"),
    ] {
        let mut args = vec![
            "simulate",
            "--preset",
            "chessboard",
            "--views",
            "2",
            "--out",
            d,
        ];
        args.extend_from_slice(flags);
        let out = run(&args);
        assert_eq!(out.status.code(), Some(2), "{flags:?}: {}", stderr(&out));
        assert!(stderr(&out).contains(msg), "{flags:?}: {}", stderr(&out));
        assert!(!dir.path().join("sim").exists(), "{flags:?} wrote files");
    }
}

#[test]
fn thesis_scene_with_the_correction_added_reproduces_the_thesis_dlt() {
    // Seed 001 §6.2's DLT figures (photo 1, photo 2): X_L Y_L Z_L x0 y0 ω φ κ f.
    let thesis = [
        [
            48.85, 49.43, 1494.73, 0.23, 0.19, 14.9884, 30.8577, 9.679, 1.18,
        ],
        [
            -30.52, -39.53, 1396.31, -0.15, -0.09, -14.81, 20.43, -9.87, 1.09,
        ],
    ];
    let dir = tempfile::tempdir().unwrap();
    let worst = |how: &str| {
        let out_dir = dir.path().join(how);
        let out = run(&[
            "simulate",
            "--preset",
            "thesis-two-plane",
            "--noise-px",
            "0",
            "--distortion",
            how,
            "--out",
            out_dir.to_str().unwrap(),
        ]);
        assert!(out.status.success(), "{}", stderr(&out));
        let obs = ba_core::io::observations::read_file(&out_dir.join("observations.json")).unwrap();
        let mut worst = 0.0f64;
        for (view, want) in obs.frames[0].views.iter().zip(&thesis) {
            let spec = obs.camera(view.camera);
            let target = obs.target(view.target.unwrap());
            let (xyz, uv): (Vec<_>, Vec<_>) = view
                .points
                .iter()
                .map(|p| (target.point(p.id).unwrap(), p.uv_px))
                .unzip();
            let geometry =
                ba_core::camera::ImageGeometry::try_new(spec.width, spec.height, Some(0.001))
                    .unwrap();
            // The seed's own DLT (L12 = 1 least squares, eq. 4.2.5) on plane coordinates.
            let plane = ba_core::init::photogrammetric::image_plane_coordinates(&geometry, &uv);
            let d = ba_core::init::dlt::estimate_seed(&xyz, &plane)
                .unwrap()
                .decompose_photogrammetric()
                .unwrap();
            // The seed's decomposition has no skew term: its κ = atan2(−m21, m11) with the
            // first row not orthogonalised, fx m1 + s m2 normalised (bacal's differs by 0.011°).
            let m = &d.m;
            let m11 = (d.fx * m[(0, 0)] + d.skew * m[(1, 0)]) / d.fx.hypot(d.skew);
            let kappa = (-m[(1, 0)]).atan2(m11);
            let got = [
                d.center.x,
                d.center.y,
                d.center.z,
                d.x0,
                d.y0,
                d.angles.omega.to_degrees(),
                d.angles.phi.to_degrees(),
                kappa.to_degrees(),
                d.f,
            ];
            for (g, w) in got.iter().zip(want) {
                worst = worst.max((g - w).abs());
            }
        }
        worst
    };
    // The thesis truncates to two decimals: within 0.01 the added way, far off the model's.
    let added = worst("added");
    assert!(added < 0.01, "largest difference {added}");
    let model = worst("model");
    assert!(model > 1.0, "largest difference {model}");
}
