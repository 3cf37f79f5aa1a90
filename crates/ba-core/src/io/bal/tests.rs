use super::*;

const SMALL: &str = "2 3 4
0 0 -3.859900e+02 3.871200e+02
1 0 -3.844000e+01 4.921200e+02
0 1 -6.679200e+02 1.231100e+02
1 2 5.0 -6.5
1.5741515942940262e-02
-1.2790936163850642e-02
-4.4008498081980789e-03
-3.4093839577186584e-02
-1.0751387104921525e-01
1.1202240291236032e+00
3.9975152639358436e+02
-3.1770643852803579e-07
5.8820490534594022e-13
1.6e-2 -1.3e-2 -4.4e-3 -3.4e-2 -1.1e-1 1.1 400 -3e-7 6e-13
-0.6120001571722636
0.5717590477602829
-1.847081276454462
1.7
-0.3
-2.2
0 0 1
";

fn parse_str(text: &str) -> Result<BalProblem> {
    parse(text.as_bytes(), Path::new("problem.txt"))
}

/// The (line, msg) of a Parse error.
fn parse_error(text: &str) -> (usize, String) {
    match parse_str(text) {
        Err(Error::Parse { line, msg, path }) => {
            assert_eq!(path, Path::new("problem.txt"));
            (line, msg)
        }
        other => panic!("expected a parse error, got {other:?}"),
    }
}

fn random_problem(seed: u64, cameras: usize, points: usize, observations: usize) -> BalProblem {
    use rand::Rng;
    let mut rng = crate::testing::rng(seed);
    BalProblem {
        cameras: (0..cameras)
            .map(|_| {
                std::array::from_fn(|_| {
                    rng.random_range(-2.0..2.0) * 10f64.powi(rng.random_range(-12..4))
                })
            })
            .collect(),
        points: (0..points)
            .map(|_| std::array::from_fn(|_| rng.random_range(-50.0..50.0)))
            .collect(),
        observations: (0..observations)
            .map(|_| BalObservation {
                camera: rng.random_range(0..cameras as u32),
                point: rng.random_range(0..points as u32),
                uv: [rng.random_range(-1e3..1e3), rng.random_range(-1e3..1e3)],
            })
            .collect(),
    }
}

#[test]
fn reads_the_authors_layout_and_any_other() {
    let p = parse_str(SMALL).unwrap();
    assert_eq!(p.cameras.len(), 2);
    assert_eq!(p.points.len(), 3);
    assert_eq!(p.observations.len(), 4);
    assert_eq!(
        p.observations[0],
        BalObservation {
            camera: 0,
            point: 0,
            uv: [-385.99, 387.12]
        }
    );
    assert_eq!(p.observations[3].uv, [5.0, -6.5]);
    assert_eq!(p.cameras[0][6], 3.9975152639358436e+02);
    assert_eq!(p.cameras[1][6], 400.0);
    assert_eq!(p.points[1], [1.7, -0.3, -2.2]);
    assert_eq!(p.points[2], [0.0, 0.0, 1.0]);
    // CRLF line ends, tabs and no final newline are fine too.
    let odd = SMALL.replace('\n', "\r\n\t").trim_end().to_owned();
    assert_eq!(parse_str(&odd).unwrap(), p);
}

#[test]
fn text_round_trip_is_exact() {
    let p = random_problem(7, 5, 40, 300);
    let text = to_text(&p).unwrap();
    assert_eq!(parse(&text, Path::new("x.txt")).unwrap(), p);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("problem.txt");
    write_file(&path, &p).unwrap();
    assert_eq!(read_file(&path).unwrap(), p);
}

#[test]
fn bz2_round_trip_by_extension_and_by_magic() {
    let p = random_problem(11, 4, 30, 200);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("problem-4-30.txt.bz2");
    write_file(&path, &p).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    assert!(bytes.starts_with(b"BZh"));
    assert!(bytes.len() < to_text(&p).unwrap().len());
    assert_eq!(read_file(&path).unwrap(), p);
    // Detected by the magic bytes even without the extension.
    let renamed = dir.path().join("problem.txt");
    std::fs::rename(&path, &renamed).unwrap();
    assert_eq!(read_file(&renamed).unwrap(), p);
    // A .bz2 name on plain text, and corrupt compressed data, are errors.
    std::fs::write(&path, SMALL).unwrap();
    assert!(matches!(read_file(&path), Err(Error::Parse { .. })));
    let mut corrupt = bytes.clone();
    corrupt.truncate(bytes.len() / 2);
    assert!(matches!(
        parse(&corrupt, Path::new("c.bz2")),
        Err(Error::Parse { .. })
    ));
}

#[test]
fn errors_name_the_line() {
    // Header problems.
    let (line, msg) = parse_error("2 x 4\n");
    assert_eq!(line, 1);
    assert!(msg.contains("num_points") && msg.contains("`x`"), "{msg}");
    let (line, msg) = parse_error("-2 3 4\n");
    assert_eq!(line, 1);
    assert!(msg.contains("non-negative integer"), "{msg}");
    let (line, msg) = parse_error("\n\n2 3");
    assert_eq!(line, 3);
    assert!(
        msg.contains("file ends before the header's num_observations"),
        "{msg}"
    );
    let (line, msg) = parse_error("1000000 1000000 100000000\n0 0 1 2\n");
    assert_eq!(line, 2);
    assert!(
        msg.contains("file ends before observation 1 of 100000000 (camera_index)"),
        "{msg}"
    );

    // Index out of range: line 4 is the third observation.
    let (line, msg) = parse_error(&SMALL.replacen("0 1 -6.679200e+02", "2 1 -6.679200e+02", 1));
    assert_eq!(line, 4);
    assert!(
        msg.contains("observation 2: camera index 2 is out of range") && msg.contains("2 cameras"),
        "{msg}"
    );
    let (line, msg) = parse_error(&SMALL.replacen("1 2 5.0", "1 3 5.0", 1));
    assert_eq!(line, 5);
    assert!(msg.contains("point index 3 is out of range"), "{msg}");

    // Not a number, NaN, infinity.
    let (line, msg) = parse_error(&SMALL.replacen("5.0 -6.5", "5.0 -6.5q", 1));
    assert_eq!(line, 5);
    assert!(
        msg.contains("observation 3 of 4 (y)") && msg.contains("`-6.5q`"),
        "{msg}"
    );
    let (line, msg) = parse_error(&SMALL.replacen("3.9975152639358436e+02", "nan", 1));
    assert_eq!(line, 12);
    assert!(msg.contains("camera 0 of 2, value 7 (f) is NaN"), "{msg}");
    let (line, msg) = parse_error(&SMALL.replacen("1.7\n", "inf\n", 1));
    assert_eq!(line, 19);
    assert!(msg.contains("point 1 of 3, coordinate X is inf"), "{msg}");
    let (line, _) = parse_error(&SMALL.replacen("1.7\n", "1e999\n", 1));
    assert_eq!(line, 19);

    // Truncated: reported at the last line that has content.
    let truncated: String = SMALL.lines().take(20).collect::<Vec<_>>().join("\n") + "\n\n";
    let (line, msg) = parse_error(&truncated);
    assert_eq!(line, 20);
    assert!(
        msg.contains("file ends before point 1 of 3, coordinate Z"),
        "{msg}"
    );
    let (line, msg) = parse_error("2 3 4\n0 0 1 2\n1 0\n");
    assert_eq!(line, 3);
    assert!(msg.contains("observation 1 of 4 (x)"), "{msg}");

    // Trailing garbage.
    let (line, msg) = parse_error(&format!("{SMALL}\n0.5\n"));
    assert_eq!(line, 24);
    assert!(
        msg.contains("unexpected `0.5` after the last point"),
        "{msg}"
    );
}

#[test]
fn writer_refuses_invalid_problems() {
    let mut p = random_problem(3, 2, 3, 5);
    p.observations[4].camera = 2;
    assert!(matches!(to_text(&p), Err(Error::Invalid(m)) if m.contains("observation 4")));
    let mut p = random_problem(3, 2, 3, 5);
    p.cameras[1][7] = f64::NAN;
    assert!(matches!(to_text(&p), Err(Error::Invalid(m)) if m.contains("camera 1 value k1")));
}

#[test]
fn empty_problem_round_trips() {
    let p = BalProblem::default();
    assert_eq!(parse(&to_text(&p).unwrap(), Path::new("e")).unwrap(), p);
}

/// Timing check for the 1 M-observation requirement; meaningful only in release:
/// `cargo test --release -p ba-core bal_parses_a_million -- --ignored --nocapture`.
#[test]
#[ignore = "timing; run in release with --ignored"]
fn bal_parses_a_million_observations_quickly() {
    let p = random_problem(5, 2000, 200_000, 1_000_000);
    let text = to_text(&p).unwrap();
    let start = std::time::Instant::now();
    let back = parse(&text, Path::new("big.txt")).unwrap();
    let elapsed = start.elapsed().as_secs_f64();
    println!(
        "parsed {} MB, 1M observations in {elapsed:.3} s",
        text.len() / 1_000_000
    );
    assert_eq!(back, p);
    assert!(elapsed < 0.5, "{elapsed} s");
}

#[test]
fn structural_rank_names_points_seen_once_and_cameras_with_few_observations() {
    // Two cameras seeing six points twice each: determined.
    let mut p = BalProblem {
        cameras: vec![[0.0; 9]; 2],
        points: vec![[0.0; 3]; 6],
        observations: Vec::new(),
    };
    for point in 0..6u32 {
        for camera in 0..2u32 {
            p.observations.push(BalObservation {
                camera,
                point,
                uv: [0.0, 0.0],
            });
        }
    }
    p.check_structure().unwrap();
    // Point 4 seen twice by the same camera, point 5 not at all.
    p.observations
        .retain(|o| !(o.point == 4 && o.camera == 1) && o.point != 5);
    p.observations.push(BalObservation {
        camera: 0,
        point: 4,
        uv: [1.0, 0.0],
    });
    let Err(e @ Error::RankDeficient { .. }) = p.check_structure() else {
        panic!("not reported");
    };
    let m = e.to_string();
    assert!(m.contains("2 point(s)"), "{m}");
    assert!(m.contains("point 4 (1 camera(s))"), "{m}");
    assert!(m.contains("point 5 (0 camera(s))"), "{m}");
    assert!(m.contains("1 camera(s) with fewer than 5"), "{m}");
    assert!(m.contains("camera 1 (4 observation(s))"), "{m}");
    assert!(!m.contains("camera 0 ("), "{m}");
}
