//! `bacal adjust` on moving cameras: the vehicle simulation, libmv tracks, outputs, bad input.

use std::path::Path;

use crate::util::{read_json, run, stderr};

/// Simulates the vehicle preset into `dir` with extra flags.
fn simulate(dir: &Path, flags: &[&str]) {
    let mut args = vec![
        "simulate",
        "--preset",
        "vehicle",
        "--out",
        dir.to_str().unwrap(),
    ];
    args.extend_from_slice(flags);
    let out = run(&args);
    assert!(out.status.success(), "{}", stderr(&out));
}

fn path(dir: &Path, name: &str) -> String {
    dir.join(name).to_str().unwrap().to_owned()
}

/// `bacal adjust` on a simulated directory with `flags`, returning the output.
fn adjust(dir: &Path, flags: &[&str]) -> std::process::Output {
    let obs = path(dir, "observations.json");
    let initial = path(dir, "initial.json");
    let mut args = vec!["adjust", obs.as_str(), "--initial", initial.as_str(), "-q"];
    args.extend_from_slice(flags);
    run(&args)
}

fn summary(out: &std::process::Output) -> serde_json::Value {
    assert!(out.status.success(), "{}", stderr(out));
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn sparse_vehicle_bspline_beats_per_frame_and_estimates_the_starved_frames() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    simulate(d, &["--sparse"]);
    let truth = path(d, "truth.json");
    let per_frame = adjust(
        d,
        &["--trajectory", "per-frame", "--truth", &truth, "--json"],
    );
    let err = stderr(&per_frame);
    // Frames 3 (2 points) and 5 (1 point) of the sparse tracker are named as rank deficient.
    assert!(
        err.contains("rank deficient") && err.contains("`0003` (2 points)"),
        "{err}"
    );
    assert!(err.contains("`0005` (1 point)"), "{err}");
    let pf = summary(&per_frame);
    assert_eq!(pf["format"], "bacal.solve-summary/1");
    let excluded = pf["excluded_frames"].as_array().unwrap();
    assert!(excluded.iter().any(|f| f == "0003"));
    let spline = summary(&adjust(
        d,
        &[
            "--trajectory",
            "bspline",
            "--knot-spacing",
            "0.5",
            "--truth",
            &truth,
            "--json",
        ],
    ));
    assert_eq!(spline["frames_estimated"], 120);
    assert_eq!(spline["excluded_frames"].as_array().unwrap().len(), 0);
    assert!(spline["pose_parameters"].as_u64().unwrap() < pf["pose_parameters"].as_u64().unwrap());
    // Compared on the frames per-frame BA estimates, in a separate run with --compare.
    let compare = summary(&adjust(
        d,
        &[
            "--trajectory",
            "bspline",
            "--knot-spacing",
            "0.5",
            "--compare",
            "--truth",
            &truth,
            "--json",
        ],
    ));
    let rows = compare["comparison"].as_array().unwrap();
    let row = |name: &str| rows.iter().find(|r| r["model"] == name).unwrap().clone();
    let pf_row = row("per-frame");
    let bs_row = row("bspline");
    assert!(
        row("natural-spline")["error"]
            .as_str()
            .unwrap()
            .contains("limited to 100 frames")
    );
    let pf_err = &pf_row["pose_errors"];
    let bs_common = &bs_row["pose_errors_common_frames"];
    assert_eq!(bs_common["frames"], pf_err["frames"]);
    for key in ["position_rms", "angle_rms_deg"] {
        let (a, b) = (
            bs_common[key].as_f64().unwrap(),
            pf_err[key].as_f64().unwrap(),
        );
        assert!(a < 0.7 * b, "{key}: bspline {a} vs per-frame {b}");
    }
}

#[test]
fn sparse_vehicle_automatic_spacings_meet_the_issue_6_target() {
    // Issue #6's acceptance on the default scene (seed 1): with the position spacing chosen
    // by held-out frames, the B-spline's position and angle errors on the frames both models
    // estimate are at least 30 % below per-frame BA's (measured −68 % / −57 %). The rotation
    // spacing is the 0.4 s that `--knot-spacing auto` chooses here (its search takes a
    // minute in a debug build).
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    simulate(d, &["--sparse"]);
    let truth = path(d, "truth.json");
    let out = adjust(
        d,
        &[
            "--knot-spacing",
            "0.4",
            "--position-knot-spacing",
            "auto",
            "--compare",
            "--truth",
            &truth,
            "--json",
        ],
    );
    let err = stderr(&out);
    assert!(
        err.contains("position knot spacing by held-out frames"),
        "{err}"
    );
    let s = summary(&out);
    let (rot, pos) = (
        s["knot_spacing_s"].as_f64().unwrap(),
        s["position_knot_spacing_s"].as_f64().unwrap(),
    );
    assert!(pos > rot, "positions {pos} s, rotations {rot} s");
    let curve = s["position_knot_spacing_curve"].as_array().unwrap();
    assert!(curve.len() >= 2);
    assert_eq!(curve[0]["knot_spacing_s"].as_f64().unwrap(), rot);
    let rows = s["comparison"].as_array().unwrap();
    let row = |name: &str| rows.iter().find(|r| r["model"] == name).unwrap().clone();
    let pf = row("per-frame")["pose_errors"].clone();
    let bs = row("bspline")["pose_errors_common_frames"].clone();
    assert_eq!(bs["frames"], pf["frames"]);
    for key in ["position_rms", "angle_rms_deg"] {
        let (a, b) = (bs[key].as_f64().unwrap(), pf[key].as_f64().unwrap());
        assert!(a <= 0.7 * b, "{key}: bspline {a} vs per-frame {b}");
    }
    assert_eq!(row("bspline")["frames_estimated"], 120);
}

#[test]
fn position_knot_spacing_is_written_and_bad_values_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    simulate(d, &["--frames", "25", "--points", "150"]);
    let traj = path(d, "traj.json");
    let out = adjust(
        d,
        &[
            "--knot-spacing",
            "0.3",
            "--position-knot-spacing",
            "0.6",
            "--output",
            &traj,
            "--json",
        ],
    );
    let s = summary(&out);
    assert_eq!(s["knot_spacing_s"], 0.3);
    assert_eq!(s["position_knot_spacing_s"], 0.6);
    let doc = read_json(Path::new(&traj));
    assert_eq!(doc["position_knot_spacing_s"], 0.6);
    // 2.4 s: 3 + ⌈2.4 / 0.3⌉ = 11 rotations, 3 + ⌈2.4 / 0.6⌉ = 7 centres; no common control
    // poses.
    assert_eq!(doc["rotation_controls"].as_array().unwrap().len(), 11);
    assert_eq!(doc["position_controls"].as_array().unwrap().len(), 7);
    assert!(doc.get("controls").is_none());
    assert_eq!(s["pose_parameters"], 3 * (11 + 7) - 7);
    // A fixed --knot-spacing keeps the positions on the same knots unless asked otherwise.
    let same = summary(&adjust(d, &["--knot-spacing", "0.3", "--json"]));
    assert_eq!(same["position_knot_spacing_s"], 0.3);

    let bad = adjust(d, &["--position-knot-spacing", "fast"]);
    assert_eq!(bad.status.code(), Some(2));
    let err = stderr(&bad);
    assert!(
        err.contains("--position-knot-spacing") && err.contains("`fast`"),
        "{err}"
    );
    let neg = adjust(d, &["--position-knot-spacing", "-1"]);
    assert_eq!(neg.status.code(), Some(2), "{}", stderr(&neg));
}

#[test]
fn outputs_are_json_tum_and_points_at_frames_and_at_a_rate() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    simulate(d, &["--frames", "25", "--points", "150"]);
    let (traj, tum, points) = (
        path(d, "traj.json"),
        path(d, "traj.tum"),
        path(d, "points.json"),
    );
    let out = adjust(
        d,
        &[
            "--knot-spacing",
            "0.3",
            "--rate",
            "20",
            "--output",
            &traj,
            "--tum",
            &tum,
            "--points",
            &points,
        ],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let doc = read_json(Path::new(&traj));
    assert_eq!(doc["format"], "bacal.trajectory/1");
    assert_eq!(doc["model"], "bspline");
    assert_eq!(doc["frames"].as_array().unwrap().len(), 25);
    assert_eq!(doc["summary"]["format"], "bacal.solve-summary/1");
    // 25 frames at 10 fps span 2.4 s: 49 samples at 20 Hz.
    let samples = doc["samples"]["poses"].as_array().unwrap();
    assert_eq!(samples.len(), 49);
    let text = std::fs::read_to_string(&tum).unwrap();
    let lines: Vec<&str> = text.lines().filter(|l| !l.starts_with('#')).collect();
    assert_eq!(lines.len(), 49);
    // The TUM pose is world_from_camera: its position is the camera centre −Rᵀt of the
    // JSON's cam_from_world, and its quaternion (x, y, z, w) the inverse rotation.
    let first: Vec<f64> = lines[0].split(' ').map(|x| x.parse().unwrap()).collect();
    let q: Vec<f64> = samples[0]["cam_from_world"]["rotation"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    let t: Vec<f64> = samples[0]["cam_from_world"]["translation"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    let rot = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
        q[0], q[1], q[2], q[3],
    ));
    let centre = -(rot.inverse() * nalgebra::Vector3::new(t[0], t[1], t[2]));
    let inv = rot.inverse();
    assert!((first[0] - samples[0]["time"].as_f64().unwrap()).abs() < 1e-9);
    assert!((nalgebra::Vector3::new(first[1], first[2], first[3]) - centre).amax() < 1e-6);
    let sign = if inv.w * first[7] < 0.0 { -1.0 } else { 1.0 };
    for (a, b) in [inv.i, inv.j, inv.k, inv.w].iter().zip(&first[4..8]) {
        assert!((a - sign * b).abs() < 1e-9);
    }
    let pts = read_json(Path::new(&points));
    assert_eq!(pts["format"], "bacal.points/1");
    assert_eq!(pts["frame"], "world");
    assert!(!pts["points"].as_array().unwrap().is_empty());
    // A trajectory document is also a start.
    let again = run(&[
        "adjust",
        &path(d, "observations.json"),
        "--initial",
        &traj,
        "--trajectory",
        "per-frame",
        "-q",
        "--json",
    ]);
    assert!(summary(&again)["final_rms_px"].as_f64().unwrap() < 0.8);
}

#[test]
fn natural_spline_solves_a_small_problem_like_per_frame_ba() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    simulate(d, &["--frames", "15", "--points", "120"]);
    // The seed's parametrisation is ill-conditioned (its weights grow as r² along the
    // sequence): it needs tens of iterations where per-frame BA needs a few.
    let natural = summary(&adjust(
        d,
        &[
            "--trajectory",
            "natural-spline",
            "--max-iterations",
            "200",
            "--json",
        ],
    ));
    let per_frame = summary(&adjust(d, &["--trajectory", "per-frame", "--json"]));
    assert_eq!(natural["termination"], "converged");
    // The natural splines interpolate every frame: the same fit as per-frame poses.
    let (a, b) = (
        natural["final_rms_px"].as_f64().unwrap(),
        per_frame["final_rms_px"].as_f64().unwrap(),
    );
    assert!((a - b).abs() < 1e-3 * b, "natural {a} vs per-frame {b}");
    // 7 coefficients per frame, 8 held by the gauge, against 6 per frame minus 7.
    assert_eq!(natural["pose_parameters"], 7 * 15 - 8);
    assert_eq!(per_frame["pose_parameters"], 6 * 15 - 7);
}

#[test]
fn assembled_jacobians_pass_the_finite_difference_check() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    simulate(d, &["--frames", "10", "--points", "60"]);
    for model in ["per-frame", "natural-spline", "bspline"] {
        let out = adjust(
            d,
            &[
                "--trajectory",
                model,
                "--knot-spacing",
                "0.25",
                "--refine-intrinsics",
                "--check-jacobian",
            ],
        );
        let err = stderr(&out);
        assert!(out.status.success(), "{model}: {err}");
        assert!(
            err.contains("Jacobian check") && err.contains("0 failing blocks"),
            "{err}"
        );
    }
}

/// Rewrites the observations of `dir` through `edit` into `bad.json`.
fn edited(dir: &Path, edit: impl Fn(&mut serde_json::Value)) -> String {
    let mut obs = read_json(&dir.join("observations.json"));
    edit(&mut obs);
    let out = path(dir, "bad.json");
    std::fs::write(&out, serde_json::to_string(&obs).unwrap()).unwrap();
    out
}

fn adjust_file(dir: &Path, obs: &str, flags: &[&str]) -> std::process::Output {
    let initial = path(dir, "initial.json");
    let mut args = vec!["adjust", obs, "--initial", initial.as_str(), "-q"];
    args.extend_from_slice(flags);
    run(&args)
}

fn assert_input_error(out: &std::process::Output, needle: &str) {
    let err = stderr(out);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains(needle), "expected `{needle}` in: {err}");
}

#[test]
fn bad_input_is_refused_with_exit_code_2() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    simulate(d, &["--frames", "12", "--points", "80"]);
    let no_times = edited(d, |o| {
        for f in o["frames"].as_array_mut().unwrap().iter_mut().skip(3) {
            f.as_object_mut().unwrap().remove("time");
        }
    });
    let out = adjust_file(
        d,
        &no_times,
        &["--trajectory", "bspline", "--knot-spacing", "0.3"],
    );
    assert_input_error(
        &out,
        "needs a time for every frame, but 9 of 12 frames have none",
    );
    // Per-frame BA needs no times.
    assert!(
        adjust_file(d, &no_times, &["--trajectory", "per-frame"])
            .status
            .success()
    );

    let backwards = edited(d, |o| {
        o["frames"][5]["time"] = serde_json::json!(0.2);
    });
    let out = adjust_file(d, &backwards, &["--trajectory", "natural-spline"]);
    assert_input_error(&out, "frame times must increase strictly");
    let out = adjust_file(
        d,
        &backwards,
        &["--trajectory", "bspline", "--knot-spacing", "0.3"],
    );
    assert_input_error(&out, "follows frame `0004` at 0.4 s");

    let out = adjust(d, &["--trajectory", "bspline", "--knot-spacing", "0.05"]);
    assert_input_error(&out, "fewer frames than control points");

    let uneven = edited(d, |o| {
        o["frames"][5]["time"] = serde_json::json!(0.55);
    });
    let out = adjust_file(d, &uneven, &["--trajectory", "natural-spline"]);
    assert_input_error(&out, "equally spaced frames");

    let big = tempfile::tempdir().unwrap();
    simulate(big.path(), &["--frames", "101", "--points", "80"]);
    let out = adjust(big.path(), &["--trajectory", "natural-spline"]);
    assert_input_error(&out, "limited to 100 frames");

    let no_start = run(&["adjust", &path(d, "observations.json"), "-q"]);
    assert_input_error(&no_start, "--initial");
}

#[test]
fn tears_of_steel_per_frame_reaches_the_stored_solution() {
    let bin = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../ba-core/src/io/testdata/libmv_problem_01.bin"
    );
    let out = run(&["adjust", bin, "--trajectory", "per-frame", "-q", "--json"]);
    let s = summary(&out);
    // The stored solution reprojects at 1.3038 px; per-frame BA starts there.
    let start = s["initial_rms_px"].as_f64().unwrap();
    assert!((start - 1.3038).abs() < 1e-3, "{start}");
    assert!(s["final_rms_px"].as_f64().unwrap() <= start);
    assert_eq!(s["observations"], 5421);
    let spline = summary(&run(&[
        "adjust",
        bin,
        "--trajectory",
        "bspline",
        "--knot-spacing",
        "0.25",
        "-q",
        "--json",
    ]));
    let pose = |v: &serde_json::Value| v["pose_parameters"].as_f64().unwrap();
    assert!(pose(&spline) * 3.0 <= pose(&s));
    assert!(spline["final_rms_px"].as_f64().unwrap() <= 1.1 * s["final_rms_px"].as_f64().unwrap());
}

#[test]
fn a_bal_file_has_no_trajectory() {
    let dir = tempfile::tempdir().unwrap();
    let bal = dir.path().join("p.txt");
    std::fs::write(&bal, "1 1 1\n0 0 1.0 2.0\n0 0 0 0 0 0 500 0 0\n0 0 -5\n").unwrap();
    let out = run(&["adjust", bal.to_str().unwrap(), "--trajectory", "bspline"]);
    assert_input_error(&out, "a BAL file has no frame times");
}
