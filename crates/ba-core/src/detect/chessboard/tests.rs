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
    // The fixture is OpenCV's cornerSubPix with its 23×23 window, which spans the next corners
    // on this set's smallest squares (d ≈ 12 px) and slides by up to 9 px there: OpenCV's
    // mode reproduces it; the default (`Refinement::LocalWindow`) departs there on purpose and
    // must find every board too.
    let options = ChessboardOptions {
        refinement: Refinement::GradientOrthogonality,
        ..ChessboardOptions::default()
    };
    let (cols, rows) = (4, 6);
    let per_image: Vec<Vec<f64>> = views
        .par_iter()
        .map(|(image, _camera, _frame, reference)| {
            let img = load(&dir.join(image));
            if let Err(e) = find_chessboard(&img, cols, rows, &ChessboardOptions::default()) {
                panic!("{image} (default refinement): {e}");
            }
            let found = find_chessboard(&img, cols, rows, &options)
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

/// Renders with known truth, through the camera models of [`crate::camera`] and an
/// equidistant fisheye lens, with the conventions of `undistort::render`.
mod renders {
    use nalgebra::{UnitQuaternion, Vector2, Vector3};

    use super::*;
    use crate::camera::Camera;
    use crate::geometry::Pose;
    use crate::undistort::render::{Board, Gray16, gaussian_blur};

    // Small renders: the tests run in a debug build.
    const W: u32 = 480;
    const H: u32 = 360;
    /// Samples per pixel (each way): 8 keeps the render's own aliasing near 0.005 px.
    const SS: u32 = 8;

    /// The 16-bit render as the detector's 0–255 grey image.
    fn to_gray(img: &Gray16) -> GrayImage {
        GrayImage::from_fn(img.width(), img.height(), |x, y| {
            image::Luma([f32::from(img.get_pixel(x, y)[0]) * (255.0 / 65535.0)])
        })
    }

    /// The pose that puts the board's centre at depth `z` on the optical axis, the board
    /// turned by `tilt_x`, `tilt_y` (out of plane) and `roll` (in plane), radians.
    fn pose(board: &Board, tilt_x: f64, tilt_y: f64, roll: f64, z: f64) -> Pose {
        let r = UnitQuaternion::from_euler_angles(tilt_x, tilt_y, roll);
        let centre = Vector3::new(
            0.5 * f64::from(board.cols - 1) * board.spacing,
            0.5 * f64::from(board.rows - 1) * board.spacing,
            0.0,
        );
        Pose::new(r, Vector3::new(0.0, 0.0, z) - r * centre)
    }

    /// Corner ids by the numbering rule from the truth (renderer ids `r·cols + c`): for
    /// `cols + rows` odd the renderer's board already has a dark square at corner 0; for
    /// `cols + rows` even the truth is turned by 180° when its diagonal points left.
    fn expected(truth: &[Vector2<f64>], cols: usize, rows: usize) -> Vec<Vector2<f64>> {
        let k = cols.min(rows) - 1;
        if (cols + rows) % 2 == 1 || truth[k * cols + k].x > truth[0].x {
            truth.to_vec()
        } else {
            truth.iter().rev().copied().collect()
        }
    }

    /// Detects and returns (mean, max) error against `truth` (rule-ordered).
    fn errors(image: &GrayImage, cols: usize, rows: usize, truth: &[Vector2<f64>]) -> (f64, f64) {
        // The more accurate refinement: OpenCV's (the default) is biased by its bilinear
        // window by 0.01–0.07 px on these renders (see `Refinement`).
        let options = ChessboardOptions {
            refinement: Refinement::CentralSymmetry,
            ..ChessboardOptions::default()
        };
        errors_with(image, cols, rows, truth, &options)
    }

    /// [`errors`] with the given options.
    fn errors_with(
        image: &GrayImage,
        cols: usize,
        rows: usize,
        truth: &[Vector2<f64>],
        options: &ChessboardOptions,
    ) -> (f64, f64) {
        let found = find_chessboard(image, cols, rows, options).unwrap_or_else(|e| panic!("{e}"));
        let want = expected(truth, cols, rows);
        let d: Vec<f64> = found
            .iter()
            .zip(&want)
            .map(|(p, q)| (Vector2::new(p.uv[0], p.uv[1]) - q).norm())
            .collect();
        let max = d.iter().copied().fold(0.0, f64::max);
        (d.iter().sum::<f64>() / d.len() as f64, max)
    }

    fn truth_of(
        project: impl Fn(&Vector3<f64>) -> Option<Vector2<f64>>,
        pose: &Pose,
        board: &Board,
    ) -> Vec<Vector2<f64>> {
        let mut out = Vec::new();
        for r in 0..board.rows {
            for c in 0..board.cols {
                let p = pose.transform_point(&board.corner(r, c));
                out.push(project(&p).expect("corner in view"));
            }
        }
        out
    }

    /// The board coordinates where the ray through pixel position `(u, v)` meets the board.
    fn board_hit(
        ray: &impl Fn(f64, f64) -> Option<Vector3<f64>>,
        board_from_cam: &Pose,
        u: f64,
        v: f64,
    ) -> Option<Vector2<f64>> {
        let rot = board_from_cam.rotation.to_rotation_matrix().into_inner();
        let origin = board_from_cam.translation;
        let d = rot * ray(u, v)?;
        let lambda = -origin.z / d.z;
        (lambda.is_finite() && lambda > 0.0).then(|| (origin + d * lambda).xy())
    }

    /// Renders `board` seen along the rays `ray(u, v)` (camera frame) with the conventions of
    /// `undistort::render::render_chessboard` (square `(−1, −1)` dark, a light margin of one
    /// square, mid-grey beyond, board coordinates interpolated bilinearly inside a pixel,
    /// `SS × SS` samples, a Gaussian PSF of σ = 1 px), but sampling only the pixels that an
    /// edge crosses (a pixel whose four corners lie in one square is uniform): the same image
    /// at a fraction of the cost, which a debug-build test needs.
    fn render(
        ray: impl Fn(f64, f64) -> Option<Vector3<f64>>,
        cam_from_board: &Pose,
        board: &Board,
    ) -> Gray16 {
        let board_from_cam = cam_from_board.inverse();
        let (w1, h1) = (W as usize + 1, H as usize + 1);
        let corners: Vec<Option<Vector2<f64>>> = (0..w1 * h1)
            .map(|k| {
                let (i, j) = ((k % w1) as f64, (k / w1) as f64);
                board_hit(&ray, &board_from_cam, i - 0.5, j - 0.5)
            })
            .collect();
        let (cols, rows) = (f64::from(board.cols), f64::from(board.rows));
        let square =
            |p: Vector2<f64>| ((p.x / board.spacing).floor(), (p.y / board.spacing).floor());
        let shade = |(i, j): (f64, f64)| -> f64 {
            if i < -2.0 || j < -2.0 || i > cols || j > rows {
                30000.0
            } else if i < -1.0 || j < -1.0 || i > cols - 1.0 || j > rows - 1.0 {
                60000.0
            } else if (i + j).rem_euclid(2.0) == 0.0 {
                4000.0
            } else {
                60000.0
            }
        };
        let img = Gray16::from_fn(W, H, |x, y| {
            let (x, y) = (x as usize, y as usize);
            let quad = [
                corners[y * w1 + x],
                corners[y * w1 + x + 1],
                corners[(y + 1) * w1 + x],
                corners[(y + 1) * w1 + x + 1],
            ];
            let [Some(p00), Some(p10), Some(p01), Some(p11)] = quad else {
                return image::Luma([30000]);
            };
            let s00 = square(p00);
            if [p10, p01, p11].iter().all(|p| square(*p) == s00) {
                return image::Luma([shade(s00) as u16]);
            }
            let n = f64::from(SS);
            let mut sum = 0.0;
            for sj in 0..SS {
                let b = (f64::from(sj) + 0.5) / n;
                for si in 0..SS {
                    let a = (f64::from(si) + 0.5) / n;
                    let p = p00 * ((1.0 - a) * (1.0 - b))
                        + p10 * (a * (1.0 - b))
                        + p01 * ((1.0 - a) * b)
                        + p11 * (a * b);
                    sum += shade(square(p));
                }
            }
            image::Luma([(sum / (n * n)).round() as u16])
        });
        gaussian_blur(&img, 1.0)
    }

    #[test]
    fn clean_renders_are_found_within_two_hundredths_of_a_pixel_up_to_70_degrees_and_k1_minus_0_4()
    {
        let board = Board {
            rows: 6,
            cols: 9,
            spacing: 30.0,
        };
        let pinhole =
            Camera::from_name_and_params("pinhole", &[450.0, 450.0, 239.5, 179.5], W, H, None)
                .expect("camera");
        let brown = Camera::from_name_and_params(
            "brown",
            &[315.0, 315.0, 241.0, 177.0, -0.4, 0.0, 0.0, 0.0, 0.0],
            W,
            H,
            None,
        )
        .expect("camera");
        let deg = std::f64::consts::PI / 180.0;
        // (name, camera, tilt x, tilt y, roll, depth)
        let cases = [
            ("fronto-parallel", &pinhole, 0.0, 0.0, 10.0 * deg, 500.0),
            (
                "tilt 40° about x",
                &pinhole,
                40.0 * deg,
                0.0,
                -25.0 * deg,
                480.0,
            ),
            (
                "tilt 60° about y",
                &pinhole,
                0.0,
                60.0 * deg,
                5.0 * deg,
                420.0,
            ),
            ("tilt 70°", &pinhole, 70.0 * deg, 0.0, 15.0 * deg, 400.0),
            (
                "tilt 70° upside down",
                &pinhole,
                0.0,
                -70.0 * deg,
                185.0 * deg,
                420.0,
            ),
            (
                "brown k1 −0.4",
                &brown,
                15.0 * deg,
                -10.0 * deg,
                3.0 * deg,
                300.0,
            ),
        ];
        let results: Vec<(&str, f64, f64)> = cases
            .par_iter()
            .map(|&(name, camera, tx, ty, roll, z)| {
                let pose = pose(&board, tx, ty, roll, z);
                let img = to_gray(&render(
                    |u, v| camera.unproject(&Vector2::new(u, v)),
                    &pose,
                    &board,
                ));
                let truth = truth_of(|p| camera.project(p), &pose, &board);
                let (mean, max) = errors(&img, 9, 6, &truth);
                (name, mean, max)
            })
            .collect();
        for (name, mean, max) in results {
            eprintln!("{name}: mean {mean:.4} px, max {max:.4} px");
            assert!(mean <= 0.02, "{name}: mean {mean:.4} px, max {max:.4} px");
        }
    }

    #[test]
    fn steeply_tilted_renders_are_found_with_the_default_refinement_and_no_corner_slides_to_a_neighbour()
     {
        // 60–70° of tilt about oblique axes: the squares are foreshortened to 10–15 px across,
        // less than OpenCV's 23-pixel window, which then reaches the next corners.
        let board = Board {
            rows: 6,
            cols: 9,
            spacing: 30.0,
        };
        let pinhole =
            Camera::from_name_and_params("pinhole", &[450.0, 450.0, 239.5, 179.5], W, H, None)
                .expect("camera");
        let deg = std::f64::consts::PI / 180.0;
        // (tilt x, tilt y, roll, depth)
        let cases = [
            (60.0 * deg, 0.0, 30.0 * deg, 400.0),
            (45.0 * deg, 45.0 * deg, -20.0 * deg, 420.0),
            (0.0, 70.0 * deg, 10.0 * deg, 380.0),
            (-50.0 * deg, 50.0 * deg, 60.0 * deg, 420.0),
            (70.0 * deg, 0.0, -35.0 * deg, 380.0),
        ];
        let options = ChessboardOptions::default();
        let results: Vec<(usize, f64, f64)> = cases
            .par_iter()
            .enumerate()
            .map(|(k, &(tx, ty, roll, z))| {
                let pose = pose(&board, tx, ty, roll, z);
                let img = to_gray(&render(
                    |u, v| pinhole.unproject(&Vector2::new(u, v)),
                    &pose,
                    &board,
                ));
                let truth = truth_of(|p| pinhole.project(p), &pose, &board);
                let (mean, max) = errors_with(&img, 9, 6, &truth, &options);
                (k, mean, max)
            })
            .collect();
        for (k, mean, max) in results {
            eprintln!("steep tilt case {k}: mean {mean:.4} px, max {max:.4} px");
            // OpenCV's 23×23 window (the former default) slides 1–9 px on such views.
            assert!(
                mean <= 0.03 && max <= 0.15,
                "case {k}: mean {mean:.4} px, max {max:.4} px"
            );
        }
    }

    #[test]
    fn clean_equidistant_fisheye_renders_are_found_and_numbered_by_the_rule() {
        // 9×6 (odd: numbered by colour) and 4×6 (even: numbered by the image rule), far off
        // the axis of an equidistant lens, where the board's lines curve strongly.
        let deg = std::f64::consts::PI / 180.0;
        let cases = [
            (9u32, 6u32, 0.0, 55.0 * deg, 20.0 * deg, 250.0),
            (4, 6, 50.0 * deg, 0.0, 100.0 * deg, 180.0),
            (4, 6, -30.0 * deg, -35.0 * deg, 250.0 * deg, 200.0),
        ];
        let (f, cx, cy) = (145.0, 240.0, 180.0);
        // The equidistant lens r = f θ, out to 108° off the axis.
        let ray = |u: f64, v: f64| -> Option<Vector3<f64>> {
            let (x, y) = ((u - cx) / f, (v - cy) / f);
            let theta = x.hypot(y);
            if theta >= 0.6 * std::f64::consts::PI {
                return None;
            }
            let s = if theta > 1e-12 {
                theta.sin() / theta
            } else {
                1.0
            };
            Some(Vector3::new(x * s, y * s, theta.cos()))
        };
        let project = |p: &Vector3<f64>| -> Option<Vector2<f64>> {
            let r = p.xy().norm();
            let theta = r.atan2(p.z);
            let s = if r > 1e-12 { theta / r } else { 1.0 / p.z };
            Some(Vector2::new(cx + f * p.x * s, cy + f * p.y * s))
        };
        let results: Vec<(u32, u32, f64, f64)> = cases
            .par_iter()
            .map(|&(cols, rows, off_x, off_y, roll, dist)| {
                let board = Board {
                    rows,
                    cols,
                    spacing: 30.0,
                };
                // The board's centre `dist` away in a direction off the axis, facing the
                // camera (its normal along the viewing direction), turned by `roll`.
                let centre_dir = UnitQuaternion::from_euler_angles(off_x, off_y, 0.0);
                let facing = centre_dir * UnitQuaternion::from_euler_angles(0.0, 0.0, roll);
                let centre = Vector3::new(
                    0.5 * f64::from(cols - 1) * board.spacing,
                    0.5 * f64::from(rows - 1) * board.spacing,
                    0.0,
                );
                let t = centre_dir * Vector3::new(0.0, 0.0, dist) - facing * centre;
                let pose = Pose::new(facing, t);
                let img = to_gray(&render(ray, &pose, &board));
                let truth = truth_of(project, &pose, &board);
                let (mean, max) = errors(&img, cols as usize, rows as usize, &truth);
                (cols, rows, mean, max)
            })
            .collect();
        for (cols, rows, mean, max) in results {
            eprintln!("equidistant {cols}×{rows}: mean {mean:.4} px, max {max:.4} px");
            // The symmetric fit follows the curved lines through the grid's second-order map
            // (0.017–0.022 px without it, 0.007–0.013 px with it).
            assert!(
                mean <= 0.02,
                "{cols}×{rows}: mean {mean:.4} px, max {max:.4} px"
            );
        }
    }
}
