//! The detection study's Rust half (`scripts/study_detection.py` drives it).
//!
//! ```text
//! detection_study render SCENES.json OUT_DIR   renders every scene to OUT_DIR/NAME.png and
//!                                              writes OUT_DIR/truth.json
//! detection_study detect OUT_DIR               runs find_chessboard / find_aprilgrid (and the
//!                                              aprilgrid crate's raw corners) on every image of
//!                                              OUT_DIR/truth.json, prints JSON to stdout
//! ```
//! A scene (one JSON object of SCENES.json's list):
//! `{"name", "width", "height", "target": {"type": "chessboard", "rows", "cols", "spacing"} |
//! {"type": "aprilgrid", "rows", "cols", "tag_size", "spacing"}, "lens": {"type": "brown" |
//! "pinhole" | "equidistant", "params": [...]}, "tilt_deg", "axis_deg", "roll_deg", "depth",
//! "offset": [x, y] (lateral shift of the target centre, same units), "blur", "noise", "gamma",
//! "falloff", "seed"}`. The target's centre is put on the optical axis at `depth` (plus
//! `offset`), printed side towards the camera (target y up in the image), turned by `roll` about
//! the axis and tilted by `tilt` about an in-plane axis at `axis` from the target's x axis.

use std::path::{Path, PathBuf};
use std::time::Instant;

use ba_core::camera::Camera;
use ba_core::detect::{AprilGrid, ChessboardOptions, find_aprilgrid, find_chessboard};
use ba_core::geometry::Pose;
use ba_core::sim::render::{
    Board, Equidistant, Lens, Photometric, RenderSettings, Target, render, to_detector_image,
};
use nalgebra::{Unit, UnitQuaternion, Vector3};
use serde_json::{Value, json};

type Res<T> = Result<T, Box<dyn std::error::Error>>;

fn num(v: &Value, key: &str, default: f64) -> f64 {
    v.get(key).and_then(Value::as_f64).unwrap_or(default)
}

fn target_of(v: &Value) -> Res<Target> {
    let n = |k: &str| {
        v.get(k)
            .and_then(Value::as_u64)
            .ok_or(format!("target.{k}"))
    };
    Ok(match v.get("type").and_then(Value::as_str) {
        Some("chessboard") => Target::Chessboard(Board {
            rows: n("rows")? as u32,
            cols: n("cols")? as u32,
            spacing: num(v, "spacing", 30.0),
        }),
        Some("aprilgrid") => Target::AprilGrid(AprilGrid {
            rows: n("rows")? as usize,
            cols: n("cols")? as usize,
            tag_size: num(v, "tag_size", 30.0),
            spacing: num(v, "spacing", 0.3),
        }),
        other => return Err(format!("unknown target type {other:?}").into()),
    })
}

fn lens_of(v: &Value, width: u32, height: u32) -> Res<Lens> {
    let params: Vec<f64> = v
        .get("params")
        .and_then(Value::as_array)
        .ok_or("lens.params")?
        .iter()
        .filter_map(Value::as_f64)
        .collect();
    match v.get("type").and_then(Value::as_str) {
        Some("equidistant") if params.len() == 4 => Ok(Lens::Equidistant(Equidistant {
            fx: params[0],
            fy: params[1],
            cx: params[2],
            cy: params[3],
        })),
        Some(name) => Ok(Lens::Camera(Camera::from_name_and_params(
            name, &params, width, height, None,
        )?)),
        None => Err("lens.type".into()),
    }
}

fn centre_of(target: &Target) -> Vector3<f64> {
    let pts = target.points();
    let (lo, hi) = pts.iter().fold(
        (Vector3::repeat(f64::MAX), Vector3::repeat(f64::MIN)),
        |(lo, hi), (_, p)| (lo.inf(p), hi.sup(p)),
    );
    0.5 * (lo + hi)
}

fn pose_of(scene: &Value, target: &Target) -> Pose {
    let rad = |k: &str| num(scene, k, 0.0).to_radians();
    let axis_angle = rad("axis_deg");
    let axis = Unit::new_normalize(Vector3::new(axis_angle.cos(), axis_angle.sin(), 0.0));
    // Printed side towards the camera: target x right, y up (image v down), z to the camera.
    let face = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
    let roll = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), rad("roll_deg"));
    let tilt = UnitQuaternion::from_axis_angle(&axis, rad("tilt_deg"));
    let rot = face * roll * tilt;
    let offset = scene.get("offset").and_then(Value::as_array);
    let off = |i: usize| {
        offset
            .and_then(|o| o.get(i))
            .and_then(Value::as_f64)
            .unwrap_or(0.0)
    };
    let at = Vector3::new(off(0), off(1), num(scene, "depth", 500.0));
    Pose::new(rot, at - rot * centre_of(target))
}

fn render_all(scenes_path: &Path, out: &Path) -> Res<()> {
    let scenes: Vec<Value> = serde_json::from_str(&std::fs::read_to_string(scenes_path)?)?;
    std::fs::create_dir_all(out)?;
    let mut truths = Vec::new();
    for scene in &scenes {
        let name = scene.get("name").and_then(Value::as_str).ok_or("name")?;
        let width = num(scene, "width", 640.0) as u32;
        let height = num(scene, "height", 480.0) as u32;
        let target = target_of(scene.get("target").ok_or("target")?)?;
        let lens = lens_of(scene.get("lens").ok_or("lens")?, width, height)?;
        let pose = pose_of(scene, &target);
        let settings = RenderSettings {
            width,
            height,
            supersample: num(scene, "supersample", 4.0) as u32,
            photometric: Photometric {
                blur_sigma_px: num(scene, "blur", 1.0),
                noise_grey: num(scene, "noise", 0.0),
                gamma: num(scene, "gamma", 1.0),
                falloff: num(scene, "falloff", 0.0),
                seed: num(scene, "seed", 1.0) as u64,
                ..Photometric::default()
            },
        };
        let r = render(&target, &lens, &pose, &settings);
        let file = format!("{name}.png");
        r.image.save(out.join(&file))?;
        let truth: Vec<Value> = r
            .truth
            .iter()
            .map(|(id, uv)| json!([id, uv.x, uv.y]))
            .collect();
        truths.push(json!({"image": file, "scene": scene, "truth": truth}));
    }
    std::fs::write(out.join("truth.json"), serde_json::to_string(&truths)?)?;
    eprintln!("rendered {} images into {}", scenes.len(), out.display());
    Ok(())
}

fn detect_all(dir: &Path) -> Res<()> {
    let truths: Vec<Value> =
        serde_json::from_str(&std::fs::read_to_string(dir.join("truth.json"))?)?;
    let mut results = Vec::new();
    for t in &truths {
        let file = t.get("image").and_then(Value::as_str).ok_or("image")?;
        let scene = t.get("scene").ok_or("scene")?;
        let target = target_of(scene.get("target").ok_or("target")?)?;
        let img = to_detector_image(&image::open(dir.join(file))?.to_luma8());
        let start = Instant::now();
        let (found, seconds, raw, crate_seconds) = match target {
            Target::Chessboard(b) => {
                let options = ChessboardOptions::default();
                let found = find_chessboard(&img, b.cols as usize, b.rows as usize, &options);
                (found, start.elapsed().as_secs_f64(), None, None)
            }
            Target::AprilGrid(g) => {
                let found = find_aprilgrid(&img, &g);
                let seconds = start.elapsed().as_secs_f64();
                let crate_start = Instant::now();
                let raw = crate_raw(&img, &g);
                (
                    found,
                    seconds,
                    Some(raw),
                    Some(crate_start.elapsed().as_secs_f64()),
                )
            }
        };
        let points = found.as_ref().map(|pts| {
            pts.iter()
                .map(|p| json!([p.id, p.uv[0], p.uv[1], p.sigma_px]))
                .collect::<Vec<_>>()
        });
        results.push(json!({
            "image": file,
            "found": points.as_ref().is_ok(),
            "points": points.unwrap_or_default(),
            "reason": found.err().map(|e| e.to_string()),
            "crate_raw": raw,
            "seconds": seconds,
            "crate_seconds": crate_seconds,
        }));
    }
    println!("{}", serde_json::to_string(&results)?);
    Ok(())
}

/// The `aprilgrid` crate's corners `[id, u, v]` (Kalibr ids; the crate gives a tag's corners
/// in Kalibr's order), unrefined.
fn crate_raw(img: &ba_core::detect::GrayImage, g: &AprilGrid) -> Vec<Value> {
    let (w, h) = img.dimensions();
    let bytes = img
        .as_raw()
        .iter()
        .map(|&v| v.round().clamp(0.0, 255.0) as u8)
        .collect();
    let Some(gray) = image::GrayImage::from_raw(w, h, bytes) else {
        return Vec::new();
    };
    let params = aprilgrid::detector::DetectorParams {
        tag_spacing_ratio: g.spacing as f32,
        ..aprilgrid::detector::DetectorParams::default_params()
    };
    let detector =
        aprilgrid::detector::TagDetector::new(&aprilgrid::TagFamily::T36H11, Some(params));
    let tags = std::panic::catch_unwind(|| detector.detect(&image::DynamicImage::ImageLuma8(gray)))
        .unwrap_or_default();
    let mut out = Vec::new();
    for (tag, corners) in tags {
        if (tag as usize) < g.cols * g.rows {
            for (id, (u, v)) in g.tag_corner_ids(tag as usize).into_iter().zip(corners) {
                out.push(json!([id, u, v]));
            }
        }
    }
    out
}

fn main() -> Res<()> {
    let args: Vec<String> = std::env::args().collect();
    match args.get(1).map(String::as_str) {
        Some("render") if args.len() == 4 => {
            render_all(Path::new(&args[2]), &PathBuf::from(&args[3]))
        }
        Some("detect") if args.len() == 3 => detect_all(Path::new(&args[2])),
        _ => Err("usage: detection_study render SCENES.json OUT_DIR | detect OUT_DIR".into()),
    }
}
