use super::*;
use crate::Error;
use crate::geometry::OmegaPhiKappa;
use crate::geometry::quaternion::quat_to_matrix;
use crate::init::test_support::*;
use crate::testing::rng;
use nalgebra::Matrix3x4;
use rand::Rng;
use std::f64::consts::FRAC_PI_2;

/// A random camera at 3–8 units from the origin looking near it, and `n` points in the
/// cube `[-1, 1]³` (all in front).
struct Scene {
    k: Matrix3<f64>,
    rot: Matrix3<f64>,
    t: Vector3<f64>,
    points: Vec<Vector3<f64>>,
    pixels: Vec<Vector2<f64>>,
}

fn scene(r: &mut impl Rng, n: usize, k: Matrix3<f64>) -> Scene {
    scene_at(r, n, k, 3.0..8.0)
}

fn scene_at(r: &mut impl Rng, n: usize, k: Matrix3<f64>, dist: std::ops::Range<f64>) -> Scene {
    let dir = random_rotation(r) * Vector3::z();
    let center = dir * r.random_range(dist);
    let aim = Vector3::new(
        r.random_range(-0.3..0.3),
        r.random_range(-0.3..0.3),
        r.random_range(-0.3..0.3),
    );
    let (rot, t) = look_at(&center, &aim, r.random_range(-3.1..3.1));
    let points = cube_points(r, n, 1.0);
    let p = projection(&k, &rot, &t);
    let pixels = points.iter().map(|x| project(&p, x)).collect();
    Scene {
        k,
        rot,
        t,
        points,
        pixels,
    }
}

fn truth_p(s: &Scene) -> Matrix3x4<f64> {
    projection(&s.k, &s.rot, &s.t)
}

#[test]
fn noise_free_dlt_recovers_p_k_and_pose() {
    let mut r = rng(100);
    let (mut wp, mut wk, mut wr, mut wc, mut wrecomp) =
        (0.0_f64, 0.0_f64, 0.0_f64, 0.0_f64, 0.0_f64);
    for trial in 0..300 {
        let n = if trial % 3 == 0 {
            MIN_POINTS
        } else {
            r.random_range(7..60)
        };
        let k = random_k(&mut r);
        let s = scene(&mut r, n, k);
        let dlt = estimate(&s.points, &s.pixels).unwrap();
        let p = dlt.projection_matrix();
        wp = wp.max(rel_err(&p, &truth_p(&s)));
        let d = dlt.decompose().unwrap();
        wk = wk.max(rel_err(&d.k, &s.k));
        wr = wr.max(rotation_angle(
            &quat_to_matrix(&d.cam_from_world.rotation),
            &s.rot,
        ));
        let c_true = -(s.rot.transpose() * s.t);
        wc = wc.max((d.center - c_true).norm() / c_true.norm());
        wrecomp = wrecomp.max(rel_err(&d.projection_matrix(), &p));
        assert!(d.cam_from_world.transform_point(&d.center).norm() < 1e-9 * c_true.norm());
        assert!(d.skew().abs() < 1e-9 * d.k[(0, 0)]);
        assert!(dlt.rms(&s.points, &s.pixels).unwrap() < 1e-9);
    }
    assert!(wp < 1e-9, "P rel {wp:e}");
    assert!(wk < 1e-9, "K rel {wk:e}");
    assert!(wr < 1e-9, "R {wr:e} rad");
    assert!(wc < 1e-9, "C rel {wc:e}");
    assert!(wrecomp < 1e-12, "recomposition rel {wrecomp:e}");
}

#[test]
fn skew_is_recovered_and_reported() {
    let mut r = rng(101);
    let mut k = random_k(&mut r);
    k[(0, 1)] = 3.5;
    let s = scene(&mut r, 30, k);
    let d = estimate(&s.points, &s.pixels).unwrap().decompose().unwrap();
    assert!((d.skew() - 3.5).abs() < 1e-8, "skew {}", d.skew());
    assert!(rel_err(&d.k, &k) < 1e-9);
}

#[test]
fn noisy_dlt_is_close() {
    // 0.5 px noise, 50 points in the cube [-1, 1]³ seen from 3–5 units (the cube fills
    // 25°–40° of the view): the unrefined DLT over 200 random cameras.
    let mut r = rng(102);
    let (mut f_err, mut pp_err, mut r_err, mut c_err) = (vec![], vec![], vec![], vec![]);
    for _ in 0..200 {
        let k = random_k(&mut r);
        let s = scene_at(&mut r, 50, k, 3.0..5.0);
        let pix = add_noise(&mut r, &s.pixels, 0.5);
        let d = estimate(&s.points, &pix).unwrap().decompose().unwrap();
        f_err.push(
            (d.k[(0, 0)] / k[(0, 0)] - 1.0)
                .abs()
                .max((d.k[(1, 1)] / k[(1, 1)] - 1.0).abs()),
        );
        pp_err.push((d.k.fixed_view::<2, 1>(0, 2) - k.fixed_view::<2, 1>(0, 2)).norm());
        r_err
            .push(rotation_angle(&quat_to_matrix(&d.cam_from_world.rotation), &s.rot).to_degrees());
        let c_true = -(s.rot.transpose() * s.t);
        c_err.push((d.center - c_true).norm() / c_true.norm());
    }
    let (f, pp, rot, c) = (stats(f_err), stats(pp_err), stats(r_err), stats(c_err));
    eprintln!(
        "DLT 0.5 px (median / max): f rel {:.1e} / {:.1e}, pp {:.2} / {:.2} px, R {:.3} / {:.3} deg, C rel {:.1e} / {:.1e}",
        f.0, f.1, pp.0, pp.1, rot.0, rot.1, c.0, c.1
    );
    assert!(f.0 < 5e-3 && f.1 < 2e-2, "f rel {f:?}");
    assert!(pp.0 < 5.0 && pp.1 < 20.0, "pp {pp:?} px");
    assert!(rot.0 < 0.3 && rot.1 < 1.5, "R {rot:?} deg");
    assert!(c.0 < 5e-3 && c.1 < 2e-2, "C rel {c:?}");
}

/// (median, max).
fn stats(mut v: Vec<f64>) -> (f64, f64) {
    v.sort_by(f64::total_cmp);
    (v[v.len() / 2], v[v.len() - 1])
}

#[test]
fn l_coefficients_reproduce_the_seed_equations() {
    let mut r = rng(103);
    let k = random_k(&mut r);
    let s = scene(&mut r, 12, k);
    let dlt = estimate(&s.points, &s.pixels).unwrap();
    let l = dlt.l_coefficients().unwrap();
    for (x, uv) in s.points.iter().zip(&s.pixels) {
        let den = l[8] * x.x + l[9] * x.y + l[10] * x.z + 1.0;
        let u = (l[0] * x.x + l[1] * x.y + l[2] * x.z + l[3]) / den;
        let v = (l[4] * x.x + l[5] * x.y + l[6] * x.z + l[7]) / den;
        assert!((u - uv.x).abs() < 1e-9 && (v - uv.y).abs() < 1e-9);
    }
}

#[test]
fn origin_in_the_principal_plane_has_no_l_gauge_but_decomposes() {
    // Camera at (0, 0, -5) looking along +x: the world origin is in its principal plane.
    let mut r = rng(104);
    let k = random_k(&mut r);
    let center = Vector3::new(0.0, 0.0, -5.0);
    let (rot, t) = look_at(&center, &Vector3::new(5.0, 0.0, -5.0), 0.3);
    let points: Vec<_> = cube_points(&mut r, 20, 1.0)
        .into_iter()
        .map(|p| p + Vector3::new(5.0, 0.0, -5.0))
        .collect();
    let p = projection(&k, &rot, &t);
    let pixels: Vec<_> = points.iter().map(|x| project(&p, x)).collect();
    let dlt = estimate(&points, &pixels).unwrap();
    assert!(dlt.projection_matrix()[(2, 3)].abs() < 1e-12);
    assert!(matches!(dlt.l_coefficients(), Err(Error::Invalid(_))));
    let d = dlt.decompose().unwrap();
    assert!(rel_err(&d.k, &k) < 1e-9);
    assert!((d.center - center).norm() < 1e-9 * 5.0);
}

/// Pixels to photogrammetric image coordinates (mm, `y` up, origin at the image centre).
fn to_photo(uv: &Vector2<f64>, pitch: f64) -> Vector2<f64> {
    Vector2::new((uv.x - 639.5) * pitch, -(uv.y - 479.5) * pitch)
}

#[test]
fn photogrammetric_decomposition_matches_the_truth_and_the_rq_route() {
    let mut r = rng(105);
    let pitch = 0.0052; // mm per pixel
    let flip = Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, -1.0));
    let (mut wint, mut wm, mut wc, mut wrecomp) = (0.0_f64, 0.0_f64, 0.0_f64, 0.0_f64);
    for _ in 0..200 {
        let k = random_k(&mut r);
        let s = scene(&mut r, 25, k);
        let photo: Vec<_> = s.pixels.iter().map(|p| to_photo(p, pitch)).collect();
        let dlt = estimate(&s.points, &photo).unwrap();
        let d = dlt.decompose_photogrammetric().unwrap();
        let x0 = (k[(0, 2)] - 639.5) * pitch;
        let y0 = -(k[(1, 2)] - 479.5) * pitch;
        let (fx, fy) = (k[(0, 0)] * pitch, k[(1, 1)] * pitch);
        for (e, t) in [(d.x0, x0), (d.y0, y0), (d.fx, fx), (d.fy, fy)] {
            wint = wint.max((e - t).abs() / fx);
        }
        assert!((d.f - 0.5 * (fx + fy)).abs() < 1e-9 * fx);
        assert!(d.skew.abs() < 1e-9 * fx);
        let m_true = flip * s.rot;
        wm = wm.max((d.m - m_true).norm());
        assert!((quat_to_matrix(&d.cam_from_world.rotation) - s.rot).norm() < 1e-9);
        assert!((d.angles.matrix() - m_true).norm() < 1e-9);
        assert!((d.cam_from_world.translation - s.t).norm() < 1e-9 * s.t.norm());
        let c_true = -(s.rot.transpose() * s.t);
        wc = wc.max((d.center - c_true).norm() / c_true.norm());
        wrecomp = wrecomp.max(rel_err(&d.projection_matrix(), &dlt.projection_matrix()));

        // The RQ route on the y-flipped P gives the same numbers.
        let py = Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, 1.0)) * dlt.projection_matrix();
        let q = decompose_krt(&py).unwrap();
        assert!((q.k[(0, 2)] - d.x0).abs() < 1e-9 * fx);
        assert!((-q.k[(1, 2)] - d.y0).abs() < 1e-9 * fx);
        assert!((q.k[(0, 0)] - d.fx).abs() < 1e-9 * fx);
        assert!((q.k[(1, 1)] - d.fy).abs() < 1e-9 * fx);
        assert!((flip * quat_to_matrix(&q.cam_from_world.rotation) - d.m).norm() < 1e-9);
        assert!((q.center - d.center).norm() < 1e-9 * c_true.norm());
    }
    assert!(wint < 1e-9, "interior orientation rel {wint:e}");
    assert!(wm < 1e-9, "M {wm:e}");
    assert!(wc < 1e-9, "X_L rel {wc:e}");
    assert!(wrecomp < 1e-12, "recomposition rel {wrecomp:e}");
}

#[test]
fn photogrammetric_skew_recomposes() {
    let mut r = rng(106);
    let mut k = random_k(&mut r);
    k[(0, 1)] = -4.0;
    let s = scene(&mut r, 25, k);
    let photo: Vec<_> = s.pixels.iter().map(|p| to_photo(p, 0.01)).collect();
    let dlt = estimate(&s.points, &photo).unwrap();
    let d = dlt.decompose_photogrammetric().unwrap();
    assert!((d.skew - 0.04).abs() < 1e-9, "skew {}", d.skew);
    assert!(rel_err(&d.projection_matrix(), &dlt.projection_matrix()) < 1e-12);
    assert!((d.m * d.m.transpose() - Matrix3::identity()).norm() < 1e-12);
}

#[test]
fn mirrored_coordinates_are_reported() {
    let mut r = rng(107);
    let k = random_k(&mut r);
    let s = scene(&mut r, 20, k);
    let dlt = estimate(&s.points, &s.pixels).unwrap();
    assert!(matches!(
        dlt.decompose_photogrammetric(),
        Err(Error::Degenerate(Degeneracy::Mirrored { .. }))
    ));
    let photo: Vec<_> = s.pixels.iter().map(|p| to_photo(p, 0.01)).collect();
    let dlt = estimate(&s.points, &photo).unwrap();
    assert!(matches!(
        dlt.decompose(),
        Err(Error::Degenerate(Degeneracy::Mirrored { .. }))
    ));
}

#[test]
fn degenerate_inputs_are_errors() {
    let mut r = rng(108);
    let k = random_k(&mut r);
    let s = scene(&mut r, 20, k);
    let p = truth_p(&s);
    let proj = |pts: &[Vector3<f64>]| -> Vec<Vector2<f64>> {
        pts.iter().map(|x| project(&p, x)).collect()
    };

    // Too few points.
    assert!(matches!(
        estimate(&s.points[..5], &s.pixels[..5]),
        Err(Error::Degenerate(Degeneracy::TooFewPoints {
            needed: 6,
            got: 5,
            ..
        }))
    ));
    // Length mismatch.
    assert!(matches!(
        estimate(&s.points, &s.pixels[..10]),
        Err(Error::Degenerate(Degeneracy::LengthMismatch {
            first: 20,
            second: 10
        }))
    ));
    // NaN in either list.
    let mut bad = s.points.clone();
    bad[4].z = f64::NAN;
    assert!(matches!(
        estimate(&bad, &s.pixels),
        Err(Error::Degenerate(Degeneracy::NonFinite {
            what: "object point",
            index: 4
        }))
    ));
    let mut bad = s.pixels.clone();
    bad[7].x = f64::INFINITY;
    assert!(matches!(
        estimate(&s.points, &bad),
        Err(Error::Degenerate(Degeneracy::NonFinite {
            what: "image point",
            index: 7
        }))
    ));
    // Coplanar control points (a tilted plane through the cube).
    let n = Vector3::new(0.3, -0.5, 0.8).normalize();
    let plane: Vec<_> = s.points.iter().map(|x| x - n * n.dot(x)).collect();
    assert!(matches!(
        estimate(&plane, &proj(&plane)),
        Err(Error::Degenerate(Degeneracy::Coplanar { .. }))
    ));
    // Collinear control points.
    let line: Vec<_> = (0..10)
        .map(|i| Vector3::new(1.0, -2.0, 0.5) * (f64::from(i) / 10.0))
        .collect();
    assert!(matches!(
        estimate(&line, &proj(&line)),
        Err(Error::Degenerate(Degeneracy::Collinear { .. }))
    ));
    // Points on both sides of the camera (some behind it still "project").
    let c = -(s.rot.transpose() * s.t);
    let mut both = s.points.clone();
    for x in both.iter_mut().take(5) {
        *x = c + (c - *x);
    }
    assert!(matches!(
        estimate(&both, &proj(&both)),
        Err(Error::Degenerate(Degeneracy::Cheirality {
            behind: 5,
            total: 20
        }))
    ));
}

/// Photogrammetric coordinates of the cube seen by a camera with rotation `m` (seed §1.4.3)
/// whose object-space origin is 5 units ahead.
fn photo_scene(
    r: &mut impl Rng,
    m: &Matrix3<f64>,
) -> (Vec<Vector3<f64>>, Vec<Vector2<f64>>, Vector3<f64>) {
    let rot = Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, -1.0)) * m;
    let center = -(rot.transpose() * Vector3::z()) * 5.0;
    let k = random_k(r);
    let p = projection(&k, &rot, &(-(rot * center)));
    let points = cube_points(r, 30, 1.0);
    let photo = points
        .iter()
        .map(|x| to_photo(&project(&p, x), 0.01))
        .collect();
    (points, photo, center)
}

#[test]
fn omega_phi_kappa_from_the_dlt() {
    let mut r = rng(109);
    for _ in 0..100 {
        let truth = OmegaPhiKappa::new(
            r.random_range(-3.1..3.1),
            r.random_range(-1.5..1.5),
            r.random_range(-3.1..3.1),
        );
        let (points, photo, center) = photo_scene(&mut r, &truth.matrix());
        let d = estimate(&points, &photo)
            .unwrap()
            .decompose_photogrammetric()
            .unwrap();
        for (e, t) in [
            (d.angles.omega, truth.omega),
            (d.angles.phi, truth.phi),
            (d.angles.kappa, truth.kappa),
        ] {
            assert!((e - t).abs() < 1e-9, "{:?} vs {truth:?}", d.angles);
        }
        assert!((d.center - center).norm() < 5e-9);
    }
}

#[test]
fn omega_phi_kappa_at_gimbal_lock() {
    // φ = ±π/2: only κ ± ω is determined; the recovered angles must rebuild M.
    let mut r = rng(110);
    for sign in [1.0, -1.0] {
        for _ in 0..20 {
            let (w, k) = (r.random_range(-3.1..3.1), r.random_range(-3.1..3.1));
            let truth = OmegaPhiKappa::new(w, sign * FRAC_PI_2, k);
            let m = truth.matrix();
            let (points, photo, _) = photo_scene(&mut r, &m);
            let d = estimate(&points, &photo)
                .unwrap()
                .decompose_photogrammetric()
                .unwrap();
            assert!(
                (d.angles.phi - sign * FRAC_PI_2).abs() < 1e-6,
                "{:?}",
                d.angles
            );
            assert!(
                (d.angles.matrix() - m).norm() < 1e-9,
                "{:?} vs {truth:?}",
                d.angles
            );
            // κ + ω (φ = +π/2) or κ − ω (φ = −π/2), modulo 2π.
            let comb = |a: &OmegaPhiKappa| a.kappa + sign * a.omega;
            let diff = (comb(&d.angles) - comb(&truth)).rem_euclid(std::f64::consts::TAU);
            assert!(
                diff.min(std::f64::consts::TAU - diff) < 1e-6,
                "{:?} vs {truth:?}",
                d.angles
            );
        }
    }
}

#[test]
fn seed_formulas_on_l_coefficients_with_the_sign_of_d_fixed() {
    // Seed 4.2.7–4.2.13 evaluated literally on L1..L11, with D = ±1/|(L9, L10, L11)| signed
    // by cheirality instead of always positive, give the photogrammetric decomposition.
    let mut r = rng(111);
    for _ in 0..50 {
        let k = random_k(&mut r);
        let s = scene(&mut r, 20, k);
        let photo: Vec<_> = s.pixels.iter().map(|p| to_photo(p, 0.005)).collect();
        let dlt = estimate(&s.points, &photo).unwrap();
        let d = dlt.decompose_photogrammetric().unwrap();
        let l = dlt.l_coefficients().unwrap();
        let n2 = l[8] * l[8] + l[9] * l[9] + l[10] * l[10];
        let x0 = (l[0] * l[8] + l[1] * l[9] + l[2] * l[10]) / n2; // 4.2.8
        let y0 = (l[4] * l[8] + l[5] * l[9] + l[6] * l[10]) / n2; // 4.2.9
        let fx = (-x0 * x0 + (l[0] * l[0] + l[1] * l[1] + l[2] * l[2]) / n2).sqrt(); // 4.2.11
        let fy = (-y0 * y0 + (l[4] * l[4] + l[5] * l[5] + l[6] * l[6]) / n2).sqrt();
        let a = Matrix3::new(l[0], l[1], l[2], l[4], l[5], l[6], l[8], l[9], l[10]);
        let xl = a.try_inverse().unwrap() * Vector3::new(-l[3], -l[7], -1.0); // 4.2.7
        // D = −m3·X_L; a point X in front has m3·(X − X_L) < 0, and m3 = D (L9, L10, L11).
        let w = l[8] * s.points[0].x + l[9] * s.points[0].y + l[10] * s.points[0].z + 1.0;
        let dd = -w.signum() / n2.sqrt();
        let m = Matrix3::from_rows(&[
            (a.row(2) * x0 - a.row(0)) * (dd / fx), // 4.2.13, r11..r13
            (a.row(2) * y0 - a.row(1)) * (dd / fy), // r21..r23
            a.row(2) * dd,                          // r31..r33
        ]);
        let scale = d.fx;
        assert!((x0 - d.x0).abs() < 1e-9 * scale && (y0 - d.y0).abs() < 1e-9 * scale);
        assert!((fx - d.fx).abs() < 1e-9 * scale && (fy - d.fy).abs() < 1e-9 * scale);
        assert!((xl - d.center).norm() < 1e-9 * xl.norm());
        assert!((m - d.m).norm() < 1e-9, "{m} vs {}", d.m);
    }
}

#[test]
fn the_seeds_least_squares_recovers_p_on_projective_data_and_refuses_what_estimate_refuses() {
    let mut r = rng(101);
    let mut worst = 0.0f64;
    for _ in 0..50 {
        let k = random_k(&mut r);
        let n = r.random_range(MIN_POINTS..40);
        let s = scene(&mut r, n, k);
        let seed = estimate_seed(&s.points, &s.pixels).unwrap();
        worst = worst.max(rel_err(&seed.projection_matrix(), &truth_p(&s)));
    }
    // Unnormalised pixels (hundreds) and unit points: a condition number of ~1e6 or so.
    assert!(worst < 1e-7, "P rel {worst:e}");
    let k = random_k(&mut r);
    let s = scene(&mut r, 5, k);
    assert!(matches!(
        estimate_seed(&s.points, &s.pixels),
        Err(Error::Degenerate(Degeneracy::TooFewPoints { .. }))
    ));
}
