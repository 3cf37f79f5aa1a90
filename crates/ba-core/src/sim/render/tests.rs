use nalgebra::{UnitQuaternion, Vector2, Vector3};

use super::*;
use crate::detect::AprilGrid;

fn brown() -> Camera {
    Camera::from_name_and_params(
        "brown",
        &[500.0, 500.0, 319.5, 239.5, -0.3, 0.08, 0.0, 0.0, 0.0],
        640,
        480,
        None,
    )
    .unwrap()
}

fn board() -> Target {
    Target::Chessboard(Board {
        rows: 6,
        cols: 8,
        spacing: 30.0,
    })
}

fn pose(tilt: f64) -> Pose {
    // Board centre (105, 75) on the optical axis, 650 away, tilted about the board's x axis.
    let rot = UnitQuaternion::from_euler_angles(tilt, 0.0, 0.1);
    let centre = Vector3::new(105.0, 75.0, 0.0);
    Pose::new(rot, Vector3::new(0.0, 0.0, 650.0) - rot * centre)
}

fn settings(photometric: Photometric) -> RenderSettings {
    RenderSettings {
        width: 640,
        height: 480,
        supersample: 4,
        photometric,
    }
}

/// Every corner's truth is the centre of symmetry of its rendered X-junction: the symmetric
/// corner fit of the undistortion checks, started 0.9 px off, lands on it (what is left is
/// the sampling and the 8-bit rounding of the render), whatever the lens.
fn corners_sit_on_the_truth(target: &Target, lens: &Lens, pose: &Pose, half_window: u32) -> usize {
    let r = render(target, lens, pose, &settings(Photometric::default()));
    let (w, h) = r.image.dimensions();
    for (id, uv) in &r.truth {
        let start = uv + Vector2::new(0.7, -0.6);
        let pixel = |x: u32, y: u32| f64::from(r.image.get_pixel(x, y)[0]);
        let (found, _) =
            crate::undistort::render::refine_symmetric_corner(pixel, w, h, &start, half_window)
                .unwrap();
        let err = (found - uv).norm();
        assert!(err < 0.03, "corner {id} at {uv:?}: fit {err} px away");
    }
    r.truth.len()
}

#[test]
fn chessboard_corners_of_brown_and_fisheye_renders_sit_on_the_truth() {
    assert_eq!(
        corners_sit_on_the_truth(&board(), &Lens::Camera(brown()), &pose(0.6), 6),
        48
    );
    let fisheye = Lens::Equidistant(Equidistant {
        fx: 200.0,
        fy: 200.0,
        cx: 319.5,
        cy: 239.5,
    });
    let near = Pose::new(pose(0.3).rotation, pose(0.3).translation * 0.35);
    assert_eq!(corners_sit_on_the_truth(&board(), &fisheye, &near, 4), 48);
}

#[test]
fn aprilgrid_corners_sit_on_the_truth_and_tags_carry_their_codes() {
    let grid = AprilGrid {
        cols: 4,
        rows: 3,
        tag_size: 40.0,
        spacing: 0.3,
    };
    let target = Target::AprilGrid(grid);
    // Looking at the printed side (target z towards the camera), target y up in the image.
    let rot = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
    let centre = Vector3::new(100.0, 75.0, 0.0);
    let pose = Pose::new(rot, Vector3::new(0.0, 0.0, 500.0) - rot * centre);
    let lens = Lens::Camera(brown());
    assert_eq!(corners_sit_on_the_truth(&target, &lens, &pose, 3), 48);
    // Tag 0 is at the bottom-left of the image.
    let t = truth(&target, &lens, &pose, 640, 480);
    let (p0, p_last) = (t[0].1, t[t.len() - 1].1);
    assert!(p0.x < p_last.x && p0.y > p_last.y, "{p0:?} {p_last:?}");
}

#[test]
fn noise_is_seeded_and_has_its_sigma_lighting_and_gamma_change_levels() {
    let lens = Lens::Camera(brown());
    let far = Pose::new(UnitQuaternion::identity(), Vector3::new(1e5, 0.0, 100.0));
    let flat = |ph: Photometric| render(&board(), &lens, &far, &settings(ph)).image;
    let noisy = Photometric {
        noise_grey: 4.0,
        seed: 7,
        ..Photometric::default()
    };
    let (a, b) = (flat(noisy.clone()), flat(noisy.clone()));
    assert_eq!(a, b);
    let c = flat(Photometric { seed: 8, ..noisy });
    assert_ne!(a, c);
    let values: Vec<f64> = a.iter().map(|&v| f64::from(v) - 128.0).collect();
    let sd = (values.iter().map(|v| v * v).sum::<f64>() / values.len() as f64).sqrt();
    assert!((sd - 4.0).abs() < 0.1, "noise sd {sd}");
    // Gain: the darkest pixel gets about 1 − falloff of the light.
    let lit = flat(Photometric {
        falloff: 0.5,
        ..Photometric::default()
    });
    let (lo, hi) = lit
        .iter()
        .fold((255u8, 0u8), |(l, h), &v| (l.min(v), h.max(v)));
    assert!(
        hi == 128 && (f64::from(lo) - 64.0).abs() <= 8.0,
        "{lo} {hi}"
    );
    let curved = flat(Photometric {
        gamma: 2.0,
        ..Photometric::default()
    });
    let want = (255.0 * (128.0f64 / 255.0).powi(2)).round() as u8;
    assert!(curved.iter().all(|&v| v == want));
}
