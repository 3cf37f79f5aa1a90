use super::*;

const PROBLEM_01: &[u8] = include_bytes!("../testdata/libmv_problem_01.bin");

fn parse_bytes(bytes: &[u8]) -> Result<LibmvProblem> {
    parse(bytes, Path::new("problem.bin"))
}

fn error_message(bytes: &[u8]) -> String {
    match parse_bytes(bytes) {
        Err(e @ Error::Field { .. }) => e.to_string(),
        other => panic!("expected an error, got {other:?}"),
    }
}

/// RMS reprojection error (pixels) of the stored solution and the number of markers used.
fn stored_rms(
    p: &LibmvProblem,
    rotate: impl Fn(&Pose, &Vector3<f64>) -> Vector3<f64>,
) -> (f64, usize) {
    let (markers, skipped) = p.resolve_markers();
    assert_eq!(skipped, 0);
    let mut sum = 0.0;
    for m in &markers {
        let cam = &p.cameras[m.camera].cam_from_world;
        let p_cam = rotate(cam, &p.points[m.point].xyz);
        let uv = p
            .intrinsics
            .project(&p_cam)
            .unwrap_or(Vector2::new(f64::INFINITY, 0.0));
        sum += (uv - m.xy).norm_squared();
    }
    ((sum / markers.len() as f64).sqrt(), markers.len())
}

#[test]
fn reads_tears_of_steel_problem_01() {
    let p = parse_bytes(PROBLEM_01).unwrap();
    assert_eq!(p.marker_space, MarkerSpace::Pixels);
    assert_eq!(p.cameras.len(), 333);
    assert_eq!(p.points.len(), 26);
    assert_eq!(p.markers.len(), 5421);
    assert!(
        (p.intrinsics.focal_px - 6313.19).abs() < 0.01,
        "{}",
        p.intrinsics.focal_px
    );
    assert_eq!((p.intrinsics.cx, p.intrinsics.cy), (1024.0, 540.0));
    assert_eq!(
        [
            p.intrinsics.k1,
            p.intrinsics.k2,
            p.intrinsics.k3,
            p.intrinsics.p1,
            p.intrinsics.p2
        ],
        [0.0; 5]
    );
    let images: Vec<u32> = p.cameras.iter().map(|c| c.image).collect();
    assert_eq!(*images.iter().min().unwrap(), 1);
    assert_eq!(*images.iter().max().unwrap(), 333);
}

#[test]
fn stored_solution_reprojects_with_small_rms() {
    let p = parse_bytes(PROBLEM_01).unwrap();
    // x_cam = R X + t with R read column-major.
    let (rms, n) = stored_rms(&p, |pose, x| pose.rotation * x + pose.translation);
    println!("libmv problem_01: stored-solution RMS = {rms:.4} px over {n} markers");
    assert_eq!(n, 5421);
    assert!(rms < 2.0, "RMS {rms} px");
    // The transposed convention is grossly wrong, so the test can tell them apart.
    let (rms_t, _) = stored_rms(&p, |pose, x| pose.rotation.inverse() * x + pose.translation);
    assert!(rms_t > 100.0 * rms, "transposed RMS {rms_t} px");
}

#[test]
fn projection_applies_brown_distortion() {
    let k = LibmvIntrinsics {
        focal_px: 1000.0,
        cx: 500.0,
        cy: 400.0,
        k1: 0.1,
        k2: 0.01,
        k3: 0.001,
        p1: 0.002,
        p2: -0.003,
    };
    let (x, y) = (0.2, -0.1);
    let r2: f64 = x * x + y * y;
    let radial = 1.0 + 0.1 * r2 + 0.01 * r2 * r2 + 0.001 * r2 * r2 * r2;
    let xd = x * radial + 2.0 * 0.002 * x * y - 0.003 * (r2 + 2.0 * x * x);
    let yd = y * radial + 0.002 * (r2 + 2.0 * y * y) + 2.0 * -0.003 * x * y;
    let uv = k.project(&Vector3::new(2.0 * x, 2.0 * y, 2.0)).unwrap();
    assert!((uv - Vector2::new(1000.0 * xd + 500.0, 1000.0 * yd + 400.0)).norm() < 1e-9);
    assert!(k.project(&Vector3::new(0.0, 0.0, -1.0)).is_none());
}

/// Builds a tiny problem: one camera, one point, one marker.
pub(crate) fn tiny(big_endian: bool) -> Vec<u8> {
    let mut b = vec![if big_endian { b'V' } else { b'v' }, b'P'];
    let f = |b: &mut Vec<u8>, x: f32| {
        b.extend(if big_endian {
            x.to_be_bytes()
        } else {
            x.to_le_bytes()
        })
    };
    let i = |b: &mut Vec<u8>, x: i32| {
        b.extend(if big_endian {
            x.to_be_bytes()
        } else {
            x.to_le_bytes()
        })
    };
    for x in [500.0, 320.0, 240.0, 0.0, 0.0, 0.0, 0.0, 0.0] {
        f(&mut b, x);
    }
    i(&mut b, 1);
    i(&mut b, 7);
    // A rotation of 90° about z, column-major: columns (0,1,0), (-1,0,0), (0,0,1).
    for x in [0.0, 1.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.5, 0.25, 2.0] {
        f(&mut b, x);
    }
    i(&mut b, 1);
    i(&mut b, 3);
    for x in [1.0, 2.0, 3.0] {
        f(&mut b, x);
    }
    i(&mut b, 1);
    i(&mut b, 7);
    i(&mut b, 3);
    f(&mut b, 10.5);
    f(&mut b, -4.25);
    b
}

#[test]
fn both_endiannesses_and_column_major_rotation() {
    let little = parse_bytes(&tiny(false)).unwrap();
    let big = parse_bytes(&tiny(true)).unwrap();
    assert_eq!(little, big);
    let cam = &little.cameras[0];
    assert_eq!(cam.image, 7);
    // Column-major: R e_x is the first stored column (0, 1, 0).
    let rx = cam.cam_from_world.rotation * Vector3::x();
    assert!((rx - Vector3::y()).norm() < 1e-7, "{rx}");
    assert_eq!(cam.cam_from_world.translation, Vector3::new(0.5, 0.25, 2.0));
    assert_eq!(
        little.points[0],
        LibmvPoint {
            track: 3,
            xyz: Vector3::new(1.0, 2.0, 3.0)
        }
    );
    assert_eq!(
        little.markers[0],
        LibmvMarker {
            image: 7,
            track: 3,
            xy: Vector2::new(10.5, -4.25)
        }
    );
}

#[test]
fn errors_name_the_byte_offset() {
    let good = tiny(false);
    assert!(error_message(&good[..1]).contains("too short"));
    let mut bad = good.clone();
    bad[0] = b'x';
    assert!(error_message(&bad).contains("endianness"));
    let mut bad = good.clone();
    bad[1] = b'Q';
    assert!(error_message(&bad).contains("marker space"));
    // Truncated inside the last marker.
    let msg = error_message(&good[..good.len() - 2]);
    assert!(
        msg.contains("declares 1 markers") && msg.contains("truncated"),
        "{msg}"
    );
    // Trailing bytes.
    let mut bad = good.clone();
    bad.push(0);
    assert!(error_message(&bad).contains("1 unexpected bytes"));
    // A count that cannot fit, at byte 34 (2 + 8 × 4).
    let mut bad = good.clone();
    bad[34..38].copy_from_slice(&1_000_000i32.to_le_bytes());
    let msg = error_message(&bad);
    assert!(
        msg.starts_with("problem.bin: byte 34:") && msg.contains("1000000 cameras"),
        "{msg}"
    );
    // A negative image id.
    let mut bad = good.clone();
    bad[38..42].copy_from_slice(&(-5i32).to_le_bytes());
    let msg = error_message(&bad);
    assert!(msg.contains("byte 38") && msg.contains("-5"), "{msg}");
    // A non-rotation (scaled first column), and NaN.
    let mut bad = good.clone();
    bad[46..50].copy_from_slice(&2.0f32.to_le_bytes());
    assert!(error_message(&bad).contains("not orthonormal"));
    let mut bad = good.clone();
    bad[46..50].copy_from_slice(&f32::NAN.to_le_bytes());
    assert!(error_message(&bad).contains("NaN"));
    // A reflection.
    let mut bad = good.clone();
    bad[74..78].copy_from_slice(&(-1.0f32).to_le_bytes());
    assert!(error_message(&bad).contains("reflection"));
}

#[test]
fn unresolved_markers_are_counted() {
    let mut p = parse_bytes(&tiny(false)).unwrap();
    p.markers.push(LibmvMarker {
        image: 8,
        track: 3,
        xy: Vector2::zeros(),
    });
    p.markers.push(LibmvMarker {
        image: 7,
        track: 4,
        xy: Vector2::zeros(),
    });
    let (resolved, skipped) = p.resolve_markers();
    assert_eq!(resolved.len(), 1);
    assert_eq!(skipped, 2);
    assert_eq!(
        resolved[0],
        ResolvedMarker {
            camera: 0,
            point: 0,
            xy: Vector2::new(10.5, -4.25)
        }
    );
}
