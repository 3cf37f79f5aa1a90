//! Wide-angle lenses end to end (issue #11): the fisheye new camera of `bacal undistort`
//! against OpenCV's, undistorted wide-angle images in each output projection, the OpenCV YAML
//! of `kb4` and `rational` read by OpenCV, and detection plus calibration on fisheye renders.

use std::path::{Path, PathBuf};

use ba_core::camera::Camera;
use ba_core::geometry::Pose;
use ba_core::undistort::OutputProjection;
use ba_core::undistort::render::{Board, refine_corner, render_chessboard};
use nalgebra::{UnitQuaternion, Vector2, Vector3};
use serde_json::{Value, json};

use crate::util::{read_json, run, stderr};

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn fixture(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../fixtures")
        .join(rel)
}

fn num(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

const KB4: [&str; 8] = ["fx", "fy", "cx", "cy", "k1", "k2", "k3", "k4"];

/// A one-camera `bacal.calibration/1` of `model` with `params` (in `names` order).
fn calibration(model: &str, names: &[&str], params: &[f64], w: u32, h: u32) -> Value {
    let intrinsics: serde_json::Map<String, Value> = names
        .iter()
        .zip(params)
        .map(|(n, v)| ((*n).to_string(), json!(v)))
        .collect();
    json!({
        "format": "bacal.calibration/1",
        "cameras": {"cam": {"width": w, "height": h, "model": model, "intrinsics": intrinsics}}
    })
}

/// `bacal undistort --balance/--fov-scale/--size` on a kb4 camera gives OpenCV's
/// `fisheye.estimateNewCameraMatrixForUndistortRectify` (the fixture holds OpenCV's values,
/// written by scripts/opencv_fisheye_new_camera.py).
#[test]
fn the_kb4_balance_camera_is_opencvs_fisheye_new_camera() {
    let reference = read_json(&fixture("undistort/opencv-fisheye-new-camera.json"));
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let mut worst: f64 = 0.0;
    let cases = reference["cases"].as_array().unwrap();
    assert!(cases.len() >= 30);
    for (i, case) in cases.iter().enumerate() {
        let (w, h) = (
            case["width"].as_u64().unwrap() as u32,
            case["height"].as_u64().unwrap() as u32,
        );
        let params: Vec<f64> = KB4.iter().map(|n| num(&case["intrinsics"][n])).collect();
        let cal = calibration("kb4", &KB4, &params, w, h);
        let obs = json!({
            "format": "bacal.observations/1",
            "cameras": {"cam": {"width": w, "height": h}},
            "frames": [{"id": "1", "views": [{"camera": "cam", "points": [[0, 100.0, 120.0]]}]}]
        });
        let (cal_p, obs_p, out_p) = (d.join("cal.json"), d.join("obs.json"), d.join("out.json"));
        std::fs::write(&cal_p, cal.to_string()).unwrap();
        std::fs::write(&obs_p, obs.to_string()).unwrap();
        let (balance, fov) = (
            num(&case["balance"]).to_string(),
            num(&case["fov_scale"]).to_string(),
        );
        let mut args = vec![
            "undistort",
            "--calibration",
            s(&cal_p),
            "--points",
            s(&obs_p),
            "--output",
            s(&out_p),
            "--balance",
            &balance,
            "--fov-scale",
            &fov,
            "--json",
        ];
        let size = case["new_size"]
            .as_array()
            .map(|a| format!("{}x{}", a[0], a[1]));
        if let Some(sz) = &size {
            args.extend(["--size", sz]);
        }
        let out = run(&args);
        assert!(out.status.success(), "case {i}: {}", stderr(&out));
        let report: Value = serde_json::from_slice(&out.stdout).unwrap();
        let got = &report["cameras"]["cam"];
        assert_eq!(got["projection"], "pinhole");
        assert_eq!(num(&got["balance"]), num(&case["balance"]));
        for n in ["fx", "fy", "cx", "cy"] {
            let (a, b) = (num(&got[n]), num(&case["new_camera"][n]));
            worst = worst.max((a - b).abs());
            assert!(
                (a - b).abs() < 1e-9 * b.abs().max(1.0),
                "case {i} {n}: {a} vs OpenCV {b}"
            );
        }
    }
    eprintln!(
        "{} cases: largest difference to OpenCV {worst:.2e} px",
        cases.len()
    );
}

/// A 130° kb4 lens: the rendered board, undistorted by the binary into each output
/// projection, has its corners where that projection of the true corners says.
#[test]
fn undistorted_wide_images_land_where_the_output_projection_says() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (w, h) = (640, 480);
    let params = [250.0, 251.0, 321.2, 238.4, -0.015, 0.004, -0.0012, 0.0002];
    let cam = Camera::from_name_and_params("kb4", &params, w, h, None).unwrap();
    let board = Board {
        rows: 6,
        cols: 8,
        spacing: 40.0,
    };
    let pose = Pose::new(
        UnitQuaternion::from_euler_angles(0.25, -0.5, 0.1),
        Vector3::new(-60.0, -90.0, 330.0),
    );
    let image = render_chessboard(&cam, &pose, &board, w, h, 6);
    let (input, cal_p) = (d.join("board.png"), d.join("cal.json"));
    image.save(&input).unwrap();
    std::fs::write(&cal_p, calibration("kb4", &KB4, &params, w, h).to_string()).unwrap();
    for (projection, balance) in [
        (OutputProjection::Pinhole, "0.5"),
        (OutputProjection::Cylindrical, "1"),
        (OutputProjection::Equirectangular, "1"),
    ] {
        let output = d.join(format!("{}.png", projection.name()));
        let out = run(&[
            "undistort",
            "--calibration",
            s(&cal_p),
            "--image",
            s(&input),
            "--output",
            s(&output),
            "--projection",
            projection.name(),
            "--balance",
            balance,
            "--json",
        ]);
        assert!(out.status.success(), "{}", stderr(&out));
        let report: Value = serde_json::from_slice(&out.stdout).unwrap();
        let c = &report["cameras"]["cam"];
        assert_eq!(c["projection"], projection.name());
        let k: Vec<f64> = ["fx", "fy", "cx", "cy"]
            .iter()
            .map(|n| num(&c[n]))
            .collect();
        let undistorted = image::open(&output).unwrap().into_luma16();
        let (mut worst, mut mean) = (0.0_f64, Vector2::zeros());
        for r in 0..board.rows {
            for col in 0..board.cols {
                let ab = projection
                    .coordinates(&pose.transform_point(&board.corner(r, col)))
                    .unwrap();
                let truth = Vector2::new(k[0] * ab.x + k[2], k[1] * ab.y + k[3]);
                let found = refine_corner(&undistorted, &(truth + Vector2::new(0.4, -0.4)), 6)
                    .unwrap_or_else(|| panic!("{projection:?}: corner ({r}, {col}) not found"));
                worst = worst.max((found - truth).norm());
                mean += found - truth;
            }
        }
        mean /= f64::from(board.rows * board.cols);
        eprintln!(
            "{}: worst {worst:.4} px, mean offset {:.4} px",
            projection.name(),
            mean.norm()
        );
        assert!(mean.norm() < 0.01, "{projection:?}: mean offset {mean:?}");
        assert!(worst < 0.1, "{projection:?}: worst {worst} px");
    }
}

/// A 190° lens: a pinhole output warns that it leaves the rays beyond 90° out, `--balance`
/// refuses a pinhole there (naming the edge midpoint), and the sphere holds everything.
#[test]
fn a_lens_beyond_180_degrees_is_not_cropped_silently() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let params = [190.0, 190.0, 319.5, 319.5, 0.0, 0.0, 0.0, 0.0];
    let cal_p = d.join("cal.json");
    std::fs::write(
        &cal_p,
        calibration("kb4", &KB4, &params, 640, 640).to_string(),
    )
    .unwrap();
    let input = d.join("grey.png");
    image::GrayImage::from_pixel(640, 640, image::Luma([200]))
        .save(&input)
        .unwrap();
    let out_p = d.join("out.png");
    let undistort = |extra: &[&str]| {
        let mut args = vec![
            "undistort",
            "--calibration",
            s(&cal_p),
            "--image",
            s(&input),
            "--output",
            s(&out_p),
            "--json",
        ];
        args.extend_from_slice(extra);
        run(&args)
    };
    let out = undistort(&[]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("warning: camera `cam`: the lens sees"),
        "{}",
        stderr(&out)
    );
    let report: Value = serde_json::from_slice(&out.stdout).unwrap();
    let warning = report["cameras"]["cam"]["warnings"][0].as_str().unwrap();
    assert!(
        warning.contains("--projection equirectangular"),
        "{warning}"
    );

    let _ = std::fs::remove_file(&out_p);
    let out = undistort(&["--balance", "1"]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("edge midpoint (320, 0)"),
        "{}",
        stderr(&out)
    );
    assert!(!out_p.exists(), "nothing written on error");

    let out = undistort(&["--projection", "equirectangular", "--balance", "1"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let report: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(report["cameras"]["cam"].get("warnings").is_none());
    // The sphere keeps the directions beyond 90°: on the equator, 95° left and right of the
    // axis, the output pixels hold source pixels (200; invalid pixels are black).
    let c = &report["cameras"]["cam"];
    let sphere = image::open(&out_p).unwrap().into_luma8();
    for longitude in [-95.0_f64, 95.0] {
        let u = num(&c["fx"]) * longitude.to_radians() + num(&c["cx"]);
        let v = num(&c["cy"]);
        let value = sphere.get_pixel(u.round() as u32, v.round() as u32)[0];
        assert_eq!(value, 200, "longitude {longitude}° at ({u}, {v})");
    }
    // Bad flags: points take no projection, the new camera file holds pinholes only.
    let obs_p = d.join("obs.json");
    std::fs::write(
        &obs_p,
        json!({"format": "bacal.observations/1", "cameras": {"cam": {"width": 640, "height": 640}},
               "frames": [{"id": "1", "views": [{"camera": "cam", "points": [[0, 10.0, 20.0]]}]}]})
        .to_string(),
    )
    .unwrap();
    let out = run(&[
        "undistort",
        "--calibration",
        s(&cal_p),
        "--points",
        s(&obs_p),
        "--output",
        s(&d.join("u.json")),
        "--projection",
        "cylindrical",
    ]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(stderr(&out).contains("--projection"), "{}", stderr(&out));
    let out = undistort(&["--projection", "sphere"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        stderr(&out).contains("not an output projection"),
        "{}",
        stderr(&out)
    );
    // The cylinder cannot hold the top and bottom of this lens (they look over its poles).
    let out = undistort(&["--projection", "cylindrical"]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(stderr(&out).contains("over the pole"), "{}", stderr(&out));
    let out = undistort(&[
        "--projection",
        "equirectangular",
        "--new-camera",
        s(&d.join("n.json")),
    ]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(stderr(&out).contains("--new-camera"), "{}", stderr(&out));
    let out = undistort(&["--alpha", "0.5", "--balance", "0.5"]);
    assert_eq!(out.status.code(), Some(2));
}

/// Whether `python3 -c 'import cv2'` works; when it does not, BACAL_REQUIRE_OPENCV (set in
/// CI) makes that a failure rather than a skip.
fn opencv_available() -> bool {
    let ok = std::process::Command::new("python3")
        .args(["-c", "import cv2"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    if !ok {
        assert!(
            std::env::var_os("BACAL_REQUIRE_OPENCV").is_none(),
            "BACAL_REQUIRE_OPENCV is set but `python3 -c 'import cv2'` fails"
        );
        eprintln!("python3 with cv2 not available: the OpenCV YAML check is skipped");
    }
    ok
}

/// Camera-frame points up to 75° off the axis (cv::fisheye images only Z > 0).
fn probe_points() -> Vec<Vector3<f64>> {
    let mut pts = Vec::new();
    for i in 0..6 {
        for j in 0..8 {
            let off = (5.0 + 14.0 * f64::from(i)).to_radians();
            let az = f64::from(j) * std::f64::consts::TAU / 8.0 + 0.1;
            pts.push(Vector3::new(off.sin() * az.cos(), off.sin() * az.sin(), off.cos()) * 2.0);
        }
    }
    pts
}

/// Reads the top-level camera of `yaml` with `cv2.FileStorage` and projects `points` with
/// OpenCV: `cv2.fisheye.projectPoints` when `fisheye`, else `cv2.projectPoints`. Returns
/// (shape of K, shape of D, the pixels).
fn opencv_projects(yaml: &Path, fisheye: bool, points: &[Vector3<f64>]) -> Value {
    let pts: Vec<[f64; 3]> = points.iter().map(|p| [p.x, p.y, p.z]).collect();
    let project = if fisheye {
        "cv2.fisheye.projectPoints(p.reshape(-1, 1, 3), z, z, K, D)[0]"
    } else {
        "cv2.projectPoints(p, z, z, K, D)[0]"
    };
    let script = format!(
        "import cv2, json, numpy as np\nfs = cv2.FileStorage({:?}, cv2.FILE_STORAGE_READ)\n\
         K = fs.getNode('camera_matrix').mat()\nD = fs.getNode('distortion_coefficients').mat()\n\
         p = np.array({}, float)\nz = np.zeros(3)\nuv = {project}\n\
         print(json.dumps({{'K': list(K.shape), 'D': list(D.shape), 'uv': uv.reshape(-1, 2).tolist()}}))\n",
        s(yaml),
        serde_json::to_string(&pts).unwrap()
    );
    let out = std::process::Command::new("python3")
        .args(["-c", &script])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// The camera `name` of a `bacal.calibration/1` file.
fn calibrated_camera(cal: &Value, name: &str) -> Camera {
    let c = &cal["cameras"][name];
    let model = c["model"].as_str().unwrap();
    let entry = ba_core::camera::registry::lookup(model).unwrap();
    let params: Vec<f64> = entry
        .param_names
        .iter()
        .map(|n| num(&c["intrinsics"][n]))
        .collect();
    let (w, h) = (num(&c["width"]) as u32, num(&c["height"]) as u32);
    Camera::from_entry_and_params(entry, &params, w, h, None).unwrap()
}

/// `calibrate --opencv-yaml` of a kb4 camera is what `cv2.fisheye` reads (K 3 × 3, D 4 × 1),
/// of a rational camera what `cv2.projectPoints` reads (D 1 × 8, with the prism 1 × 12):
/// OpenCV's projections through the file's K and D are bacal's, to 1e-9 px.
#[test]
fn opencv_reads_the_yaml_of_kb4_and_rational_cameras_as_its_own() {
    if !opencv_available() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let scene = d.join("scene");
    let out = run(&[
        "simulate",
        "--preset",
        "chessboard",
        "--model",
        "kb4",
        "--views",
        "10",
        "--noise-px",
        "0.3",
        "--seed",
        "5",
        "--out",
        s(&scene),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let left = fixture("opencv-stereo/left.json");
    let cases = [
        (scene.join("observations.json"), "kb4", true, [3, 3], [4, 1]),
        // k4 … k6 and s1 … s4 held at 0: with them free `calibrate` reports this set rank
        // deficient on main (their order in D is checked by camera::rational's OpenCV fixture).
        (
            left.clone(),
            "rational:k1,k2,k3,p1,p2",
            false,
            [3, 3],
            [1, 8],
        ),
        (left, "rational-prism:k1,k2,p1,p2", false, [3, 3], [1, 12]),
    ];
    let points = probe_points();
    for (obs, model, fisheye, k_shape, d_shape) in cases {
        let family = model.split(':').next().unwrap();
        let (cal_p, yaml) = (
            d.join(format!("{family}.json")),
            d.join(format!("{family}.yaml")),
        );
        let out = run(&[
            "calibrate",
            s(&obs),
            "--model",
            model,
            "-o",
            s(&cal_p),
            "--opencv-yaml",
            s(&yaml),
            "-q",
        ]);
        assert!(out.status.success(), "{model}: {}", stderr(&out));
        let cal = read_json(&cal_p);
        let name = cal["cameras"]
            .as_object()
            .unwrap()
            .keys()
            .next()
            .unwrap()
            .clone();
        let camera = calibrated_camera(&cal, &name);
        assert_eq!(camera.model_name(), family);
        let got = opencv_projects(&yaml, fisheye, &points);
        assert_eq!(got["K"], json!(k_shape), "{model}");
        assert_eq!(got["D"], json!(d_shape), "{model}");
        let (mut worst, mut compared) = (0.0_f64, 0);
        for (p, uv) in points.iter().zip(got["uv"].as_array().unwrap()) {
            let Some(want) = camera.project(p) else {
                continue;
            };
            worst = worst.max((want - Vector2::new(num(&uv[0]), num(&uv[1]))).norm());
            compared += 1;
        }
        assert!(compared >= 40, "{model}: only {compared} points imaged");
        eprintln!("{model}: OpenCV's projections through the YAML vs bacal's: {worst:.2e} px");
        assert!(worst < 1e-9, "{model}: {worst} px");
    }
}

/// Renders `poses.len()` views of `board` through `camera` as 16-bit PNGs `view01…` in `dir`.
fn render_views(dir: &Path, camera: &Camera, board: &Board, poses: &[Pose]) {
    for (i, pose) in poses.iter().enumerate() {
        render_chessboard(camera, pose, board, 640, 480, 3)
            .save(dir.join(format!("view{:02}.png", i + 1)))
            .unwrap();
    }
}

/// Poses of a 9 × 6 board (30 mm) spread over a fisheye's field of view: the board's centre
/// `off` degrees off the axis at azimuth `az`, turned halfway towards the camera and tilted.
fn fisheye_poses() -> Vec<Pose> {
    let centre = Vector3::new(4.0 * 30.0, 2.5 * 30.0, 0.0);
    let views: [(f64, f64, f64); 9] = [
        (0.0, 0.0, 280.0),
        (0.0, 30.0, 300.0),
        (90.0, 26.0, 290.0),
        (180.0, 30.0, 310.0),
        (270.0, 26.0, 300.0),
        (20.0, 52.0, 300.0),
        (160.0, 52.0, 320.0),
        (200.0, 50.0, 300.0),
        (340.0, 50.0, 320.0),
    ];
    views
        .iter()
        .enumerate()
        .map(|(i, &(az, off, dist))| {
            let (az, off) = (az.to_radians(), off.to_radians());
            let dir = Vector3::new(off.sin() * az.cos(), off.sin() * az.sin(), off.cos());
            let face = UnitQuaternion::rotation_between(&Vector3::z(), &dir)
                .unwrap_or_else(UnitQuaternion::identity)
                .powf(0.5);
            let a = i as f64 * 2.1;
            let tilt = (15.0 + 10.0 * (i % 2) as f64).to_radians();
            let q = face
                * UnitQuaternion::from_euler_angles(tilt * a.cos(), tilt * a.sin(), 0.2 * a.sin());
            Pose::new(q, dir * dist - q * centre)
        })
        .collect()
}

/// The acceptance of issue #11 with bacal's own detector: fisheye renders (a 640 × 480
/// kb4 lens, about 115° across), `bacal detect`, then `bacal calibrate --model kb4` from its
/// own start: every board found with every corner, and every intrinsic within 3 σ of the truth.
#[test]
fn fisheye_renders_are_detected_and_calibrated_end_to_end() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let imgs = d.join("imgs");
    std::fs::create_dir(&imgs).unwrap();
    let truth = [232.0, 231.0, 322.5, 241.2, -0.02, 0.006, -0.002, 0.0003];
    let camera = Camera::from_name_and_params("kb4", &truth, 640, 480, None).unwrap();
    let board = Board {
        rows: 6,
        cols: 9,
        spacing: 30.0,
    };
    let poses = fisheye_poses();
    render_views(&imgs, &camera, &board, &poses);
    let (obs, cal) = (d.join("obs.json"), d.join("cal.json"));
    let out = run(&[
        "detect",
        s(&imgs),
        "--board",
        "chessboard:9x6:30mm",
        "--camera",
        "fish",
        "--output",
        s(&obs),
        "--json",
        "-q",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let summary: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(summary["found"], json!(poses.len()), "{summary}");
    assert_eq!(summary["points"], json!(54 * poses.len()), "{summary}");
    let out = run(&["calibrate", s(&obs), "--model", "kb4", "-o", s(&cal), "-q"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let cal = read_json(&cal);
    let c = &cal["cameras"]["fish"];
    assert_eq!(c["model"], "kb4");
    eprintln!("RMS {} px", cal["rms_px"]);
    for (k, name) in KB4.iter().enumerate() {
        let got = num(&c["intrinsics"][name]);
        let sd = num(&c["std"][name]);
        eprintln!(
            "{name}: {got:.6} (truth {:.6}, σ {sd:.2e}, {:+.2} σ)",
            truth[k],
            (got - truth[k]) / sd
        );
        assert!(
            (got - truth[k]).abs() <= 3.0 * sd,
            "{name}: {got} vs truth {} (σ {sd})",
            truth[k]
        );
    }
}

/// `kb4` on all 26 views of the real > 180° BoofCV set, from bacal's own start, reaches the
/// optimum of OpenCV's fisheye model extended beyond 90° (θ = atan2(ρ, Z)): OpenCV's
/// 23-view solution polished in numpy on all 26 views, stored by
/// `scripts/compare_opencv_fisheye.py --all-views --write-fixture-all` (cv2.fisheye.calibrate
/// itself cannot image the two views that reach beyond 90°).
#[test]
fn kb4_reaches_the_fisheye_optimum_on_all_26_views_of_the_boofcv_set() {
    let optimum = read_json(&fixture("boofcv-fisheye/kb4-optimum-all-views.json"));
    assert_eq!(optimum["views"].as_array().unwrap().len(), 26);
    let obs = fixture("boofcv-fisheye/observations.json");
    let dir = tempfile::tempdir().unwrap();
    let cal_p = dir.path().join("cal.json");
    let out = run(&[
        "calibrate",
        s(&obs),
        "--model",
        "kb4",
        // OpenCV's optimum uses every corner; the default leaves out the corners it names.
        "--outliers",
        "keep",
        "-o",
        s(&cal_p),
        "-q",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let cal = read_json(&cal_p);
    assert_eq!(
        cal["frames"].as_array().unwrap().len(),
        26,
        "every view used"
    );
    let cam = &cal["cameras"]["fisheye"];
    let (rms, want) = (num(&cal["rms_px"]), num(&optimum["rms_px"]));
    assert!(
        (rms - want).abs() <= 1e-4,
        "RMS {rms} vs the optimum {want}"
    );
    for name in KB4 {
        let (got, opt, sd) = (
            num(&cam["intrinsics"][name]),
            num(&optimum["intrinsics"][name]),
            num(&cam["std"][name]),
        );
        assert!(
            (got - opt).abs() <= 0.1 * sd,
            "{name}: {got} vs the optimum {opt} (σ {sd})"
        );
    }
}
