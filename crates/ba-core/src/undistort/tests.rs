//! Undistortion of a rendered, strongly distorted chessboard image: the board lines come out
//! straight.

use nalgebra::{UnitQuaternion, Vector2, Vector3};

use super::render::{Board, Gray16, line_fit_residuals, refine_corner, render_chessboard};
use super::{optimal_new_camera, remap, undistortion_map};
use crate::camera::{Camera, CameraModel, Pinhole};
use crate::geometry::Pose;

const W: u32 = 640;
const H: u32 = 480;

/// Strong barrel distortion: the corners of the image move by about 60 px.
fn strong_brown() -> Camera {
    Camera::from_name_and_params(
        "brown",
        &[420.0, 422.0, 323.0, 236.5, -0.32, 0.11, -0.015, 8e-4, -6e-4],
        W,
        H,
        None,
    )
    .unwrap()
}

/// The board, its pose, and the corner pixels a pinhole `k` predicts.
fn scene() -> (Board, Pose) {
    let board = Board {
        rows: 7,
        cols: 10,
        spacing: 40.0,
    };
    let pose = Pose::new(
        UnitQuaternion::from_euler_angles(0.2, 0.3, 0.05),
        Vector3::new(-190.0, -130.0, 480.0),
    );
    (board, pose)
}

/// Worst and RMS line-fit residual over every corner row and column of the board, with the
/// corners located in `image` from guesses `predict(corner)`.
fn line_residuals(
    image: &Gray16,
    board: &Board,
    predict: &dyn Fn(&Vector3<f64>) -> Vector2<f64>,
) -> (f64, f64) {
    let mut grid = vec![vec![Vector2::zeros(); board.cols as usize]; board.rows as usize];
    for r in 0..board.rows {
        for c in 0..board.cols {
            let guess = predict(&board.corner(r, c)) + Vector2::new(0.4, -0.3);
            grid[r as usize][c as usize] = refine_corner(image, &guess, 8)
                .unwrap_or_else(|| panic!("corner ({r}, {c}) not found near {guess:?}"));
        }
    }
    let mut all = Vec::new();
    for row in &grid {
        all.extend(line_fit_residuals(row));
    }
    for c in 0..board.cols as usize {
        let column: Vec<_> = grid.iter().map(|row| row[c]).collect();
        all.extend(line_fit_residuals(&column));
    }
    let worst = all.iter().fold(0.0_f64, |m, r| m.max(r.abs()));
    let rms = (all.iter().map(|r| r * r).sum::<f64>() / all.len() as f64).sqrt();
    (worst, rms)
}

#[test]
fn undistorting_a_distorted_board_image_straightens_its_lines() {
    let cam = strong_brown();
    let (board, pose) = scene();
    let distorted = render_chessboard(&cam, &pose, &board, W, H, 8);
    // In the distorted image the board rows are visibly curved.
    let (bent, _) = line_residuals(&distorted, &board, &|p| {
        cam.project(&pose.transform_point(p)).unwrap()
    });
    assert!(bent > 1.0, "distorted lines bend by only {bent} px");

    for alpha in [0.0, 1.0] {
        let new = optimal_new_camera(&cam, W, H, Some(alpha), None).unwrap();
        let map = undistortion_map(&cam, W, H, &new.camera, new.width, new.height).unwrap();
        let out = remap::remap(&distorted, &map, image::Luma([0])).unwrap();
        let pinhole = Camera::Pinhole(new.camera);
        let (worst, rms) = line_residuals(&out, &board, &|p| {
            pinhole.project(&pose.transform_point(p)).unwrap()
        });
        eprintln!(
            "alpha {alpha}: line-fit residual worst {worst:.4} px, RMS {rms:.4} px (distorted: {bent:.2} px)"
        );
        assert!(
            worst < 0.05,
            "alpha {alpha}: worst line-fit residual {worst} px"
        );
    }
}

/// Beyond straightness: the corners sit where the new pinhole camera projects them. The
/// worst corner carries the error of bilinear resampling (about 0.05 px on edges blurred by a
/// 1 px point-spread function), but the mean offset must vanish: a half-pixel convention slip
/// or a wrong principal point would show there.
#[test]
fn the_undistorted_corners_are_where_the_new_pinhole_puts_them() {
    let cam = strong_brown();
    let (board, pose) = scene();
    let distorted = render_chessboard(&cam, &pose, &board, W, H, 8);
    let new = optimal_new_camera(&cam, W, H, Some(0.0), None).unwrap();
    let map = undistortion_map(&cam, W, H, &new.camera, W, H).unwrap();
    let out = remap::remap(&distorted, &map, image::Luma([0])).unwrap();
    let k: Pinhole = new.camera;
    let (mut worst, mut mean, mut n) = (0.0_f64, Vector2::zeros(), 0.0);
    for r in 0..board.rows {
        for c in 0..board.cols {
            let truth = k
                .project(&pose.transform_point(&board.corner(r, c)))
                .unwrap();
            let found = refine_corner(&out, &(truth + Vector2::new(0.5, 0.5)), 8).unwrap();
            worst = worst.max((found - truth).norm());
            mean += found - truth;
            n += 1.0;
        }
    }
    mean /= n;
    eprintln!(
        "undistorted corners: worst {worst:.4} px, mean offset {:.4} px",
        mean.norm()
    );
    assert!(mean.norm() < 0.01, "mean corner offset {mean:?} px");
    assert!(worst < 0.1, "worst corner position error {worst} px");
}

/// A wide kb4 lens (about 130° across the image diagonal).
fn wide_kb4() -> Camera {
    Camera::from_name_and_params(
        "kb4",
        &[250.0, 251.0, 321.2, 238.4, -0.015, 0.004, -0.0012, 0.0002],
        W,
        H,
        None,
    )
    .unwrap()
}

/// Points, for kb4, double-sphere, eucm and rational: the pixel of the output camera maps
/// back, through its projection's ray and the source model, onto the source pixel (1e-9 px),
/// and a true point's pixel is the output projection of its ray.
#[test]
fn undistorted_points_are_the_output_projection_of_their_rays() {
    use super::projection::{OutputProjection, to_output};
    use super::{Balance, balanced_new_camera};
    let (board, pose) = scene();
    let others = [
        ("double-sphere", vec![250.0, 251.0, 321.2, 238.4, -0.2, 0.6]),
        ("eucm", vec![250.0, 251.0, 321.2, 238.4, 0.6, 1.1]),
        (
            "rational",
            vec![
                420.0, 422.0, 323.0, 236.5, -0.3, 0.1, 0.0, 0.05, 0.0, 0.0, 1e-4, -2e-4,
            ],
        ),
    ];
    let mut cameras = vec![wide_kb4()];
    for (name, p) in others {
        cameras.push(Camera::from_name_and_params(name, &p, W, H, None).unwrap());
    }
    for (cam, projection) in cameras
        .iter()
        .flat_map(|c| OutputProjection::ALL.map(|p| (c, p)))
    {
        let cam = *cam;
        let new = balanced_new_camera(&cam, W, H, projection, Balance::default(), None).unwrap();
        let k = new.camera.params();
        let mut worst: f64 = 0.0;
        for r in 0..board.rows {
            for c in 0..board.cols {
                let p = pose.transform_point(&board.corner(r, c));
                let uv = cam.project(&p).unwrap();
                let got = to_output(&cam, projection, &new.camera, &uv).unwrap();
                let ab = projection.coordinates(&p).unwrap();
                let want = Vector2::new(k[0] * ab.x + k[2], k[1] * ab.y + k[3]);
                worst = worst.max((got - want).norm());
                let back_ab = Vector2::new((got.x - k[2]) / k[0], (got.y - k[3]) / k[1]);
                let back = cam.project(&projection.ray(&back_ab).unwrap()).unwrap();
                worst = worst.max((back - uv).norm());
            }
        }
        assert!(
            worst < 1e-9,
            "{} {projection:?}: {worst:e} px",
            cam.model_name()
        );
    }
}

/// Images: the corners of a rendered wide-angle board, undistorted into each output
/// projection, sit where that projection puts them (mean offset ≤ 0.01 px: no half-pixel
/// slip; worst ≤ 0.1 px: bilinear resampling of a blurred edge).
#[test]
fn an_undistorted_wide_image_lands_where_the_output_projection_says() {
    use super::projection::{OutputProjection, output_map};
    use super::{Balance, balanced_new_camera};
    let cam = wide_kb4();
    let (board, pose) = scene();
    let distorted = render_chessboard(&cam, &pose, &board, W, H, 8);
    for (projection, balance) in [
        (OutputProjection::Pinhole, 0.5),
        (OutputProjection::Cylindrical, 1.0),
        (OutputProjection::Equirectangular, 1.0),
    ] {
        let b = Balance {
            balance,
            fov_scale: 1.0,
        };
        let new = balanced_new_camera(&cam, W, H, projection, b, None).unwrap();
        let map = output_map(&cam, W, H, &new).unwrap();
        let out = remap::remap(&distorted, &map, image::Luma([0])).unwrap();
        let k = new.camera.params();
        let (mut worst, mut mean, mut n) = (0.0_f64, Vector2::zeros(), 0.0);
        for r in 0..board.rows {
            for c in 0..board.cols {
                let ab = projection
                    .coordinates(&pose.transform_point(&board.corner(r, c)))
                    .unwrap();
                let truth = Vector2::new(k[0] * ab.x + k[2], k[1] * ab.y + k[3]);
                let found = refine_corner(&out, &(truth + Vector2::new(0.5, 0.5)), 6).unwrap();
                worst = worst.max((found - truth).norm());
                mean += found - truth;
                n += 1.0;
            }
        }
        mean /= n;
        eprintln!(
            "{projection:?} (balance {balance}): worst {worst:.4} px, mean offset {:.4} px",
            mean.norm()
        );
        assert!(
            mean.norm() < 0.01,
            "{projection:?}: mean offset {mean:?} px"
        );
        assert!(worst < 0.1, "{projection:?}: worst {worst} px");
    }
}
