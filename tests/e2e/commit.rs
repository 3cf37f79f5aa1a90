//! Outputs committed only on success (issue 15, point 1): a failed job, an output that cannot
//! be written, an output that is an input, a link, a FIFO, an interrupt or a kill never change
//! a destination and never leave a temporary file behind the next run.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use serde_json::json;

use crate::reconstruct::{calibration_from_truth, simulate_stereo};
use crate::util::{bacal, read_json, run, stderr};

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The names in `dir`, sorted.
fn names_in(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

fn temporaries(dir: &Path) -> Vec<String> {
    names_in(dir)
        .into_iter()
        .filter(|n| n.starts_with('.') && n.contains(".tmp"))
        .collect()
}

/// A stereo scene and its calibration in `dir`; returns (observations, calibration).
fn stereo(dir: &Path) -> (PathBuf, PathBuf) {
    simulate_stereo(dir, 4, 0.3, 5);
    let cal = calibration_from_truth(&dir.join("truth.json"), &dir.join("cal.json"));
    (dir.join("observations.json"), cal)
}

fn old(path: &Path) {
    std::fs::write(path, b"old").unwrap();
}

fn assert_old(path: &Path) {
    assert_eq!(
        std::fs::read(path).unwrap(),
        b"old",
        "{} changed",
        path.display()
    );
}

fn reconstruct(obs: &Path, cal: &Path, flags: &[&str]) -> Output {
    let mut args = vec!["reconstruct", s(obs), "--calibration", s(cal)];
    args.extend_from_slice(flags);
    run(&args)
}

#[test]
fn a_failed_reconstruct_keeps_the_existing_output() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (obs, _) = stereo(d);
    // Zero baseline: the right camera at the left one's centre, every point fails.
    let mut cal = read_json(&d.join("truth.json"));
    cal["format"] = json!("bacal.calibration/1");
    cal["cameras"]["right"]["rig_from_camera"]["translation"] = json!([0.0, 0.0, 0.0]);
    let zero = d.join("zero.json");
    std::fs::write(&zero, serde_json::to_string(&cal).unwrap()).unwrap();
    let (out, ply) = (d.join("points.json"), d.join("points.ply"));
    old(&out);
    let r = reconstruct(&obs, &zero, &["--output", s(&out), "--ply", s(&ply)]);
    assert_eq!(r.status.code(), Some(1), "{}", stderr(&r));
    assert_old(&out);
    assert!(!ply.exists());
    assert!(temporaries(d).is_empty(), "{:?}", names_in(d));
}

#[test]
fn a_secondary_output_that_cannot_be_written_is_refused_before_the_work() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (obs, cal) = stereo(d);
    let out = d.join("points.json");
    old(&out);
    let missing = d.join("no/such/dir/points.ply");
    let r = reconstruct(&obs, &cal, &["--output", s(&out), "--ply", s(&missing)]);
    assert_eq!(r.status.code(), Some(2), "{}", stderr(&r));
    assert!(stderr(&r).contains("--ply: "), "{}", stderr(&r));
    assert!(stderr(&r).contains("does not exist"), "{}", stderr(&r));
    assert_old(&out);

    // calibrate --opencv-yaml into a missing folder: the calibration file stays.
    let cal_out = d.join("calibrated.json");
    old(&cal_out);
    let r = run(&[
        "calibrate",
        s(&obs),
        "-q",
        "--model",
        "pinhole",
        "--output",
        s(&cal_out),
        "--opencv-yaml",
        s(&d.join("missing/cal.yaml")),
    ]);
    assert_eq!(r.status.code(), Some(2), "{}", stderr(&r));
    assert!(stderr(&r).contains("--opencv-yaml"), "{}", stderr(&r));
    assert_old(&cal_out);
    assert!(temporaries(d).is_empty(), "{:?}", names_in(d));
}

/// A vehicle scene in `dir`; returns (observations, initial).
fn vehicle(dir: &Path) -> (PathBuf, PathBuf) {
    let r = run(&[
        "simulate",
        "--preset",
        "vehicle",
        "--frames",
        "12",
        "--points",
        "80",
        "--out",
        s(dir),
    ]);
    assert!(r.status.success(), "{}", stderr(&r));
    (dir.join("observations.json"), dir.join("initial.json"))
}

#[test]
fn a_failed_trajectory_solve_and_a_bad_tum_path_change_no_output() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (obs, initial) = vehicle(d);
    let (out, tum, points) = (d.join("t.json"), d.join("t.tum"), d.join("p.json"));
    for p in [&out, &tum, &points] {
        old(p);
    }
    // A focal length of 1e-9 px: every step of the solve is invalid, it terminates as failed.
    let mut start = read_json(&initial);
    start["cameras"]["cam"]["intrinsics"]["fx"] = json!(1e-9);
    start["cameras"]["cam"]["intrinsics"]["fy"] = json!(1e-9);
    let bad = d.join("bad_initial.json");
    std::fs::write(&bad, serde_json::to_string(&start).unwrap()).unwrap();
    let adjust = |start: &Path, tum: &Path| {
        run(&[
            "adjust",
            s(&obs),
            "--initial",
            s(start),
            "-q",
            "--trajectory",
            "per-frame",
            "--output",
            s(&out),
            "--tum",
            s(tum),
            "--points",
            s(&points),
        ])
    };
    let r = adjust(&bad, &tum);
    assert_eq!(r.status.code(), Some(1), "{}", stderr(&r));
    assert!(stderr(&r).contains("solve failed"), "{}", stderr(&r));
    for p in [&out, &tum, &points] {
        assert_old(p);
    }
    let r = adjust(&initial, &d.join("missing/t.tum"));
    assert_eq!(r.status.code(), Some(2), "{}", stderr(&r));
    assert!(stderr(&r).contains("--tum: "), "{}", stderr(&r));
    for p in [&out, &tum, &points] {
        assert_old(p);
    }
    // The same solve with good paths writes all three.
    let r = adjust(&initial, &tum);
    assert!(r.status.success(), "{}", stderr(&r));
    assert_eq!(read_json(&out)["format"], "bacal.trajectory/1");
    assert!(
        std::fs::read_to_string(&tum)
            .unwrap()
            .starts_with("# bacal")
    );
    assert_eq!(read_json(&points)["format"], "bacal.points/1");
    assert!(temporaries(d).is_empty(), "{:?}", names_in(d));
}

#[test]
fn an_output_that_is_an_input_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (obs, cal) = stereo(d);
    let before = std::fs::read(&obs).unwrap();
    let r = reconstruct(&obs, &cal, &["--output", s(&obs)]);
    assert_eq!(r.status.code(), Some(2), "{}", stderr(&r));
    assert!(stderr(&r).contains("is an input"), "{}", stderr(&r));
    // Through another spelling of the path too.
    let other = d.join(".").join("cal.json");
    let r = reconstruct(&obs, &cal, &["--ply", s(&other)]);
    assert_eq!(r.status.code(), Some(2), "{}", stderr(&r));
    let r = run(&["calibrate", s(&obs), "-q", "--output", s(&obs)]);
    assert_eq!(r.status.code(), Some(2), "{}", stderr(&r));
    assert_eq!(std::fs::read(&obs).unwrap(), before);
    assert!(temporaries(d).is_empty(), "{:?}", names_in(d));
}

#[cfg(unix)]
#[test]
fn a_link_is_kept_and_its_target_replaced_and_a_fifo_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (obs, cal) = stereo(d);
    let target = d.join("real.json");
    old(&target);
    let link = d.join("link.json");
    std::os::unix::fs::symlink("real.json", &link).unwrap();
    let r = reconstruct(&obs, &cal, &["--output", s(&link)]);
    assert!(r.status.success(), "{}", stderr(&r));
    let meta = std::fs::symlink_metadata(&link).unwrap();
    assert!(meta.file_type().is_symlink(), "the link was replaced");
    assert_eq!(read_json(&target)["format"], "bacal.points/1");

    // A FIFO (like /dev/full, a special file): refused, left as it is, nothing blocks.
    let fifo = d.join("fifo");
    let made = Command::new("mkfifo").arg(&fifo).status().unwrap();
    assert!(made.success());
    let r = reconstruct(&obs, &cal, &["--output", s(&fifo)]);
    assert_eq!(r.status.code(), Some(2), "{}", stderr(&r));
    assert!(
        stderr(&r).contains("a FIFO, not a regular file"),
        "{}",
        stderr(&r)
    );
    use std::os::unix::fs::FileTypeExt;
    assert!(
        std::fs::symlink_metadata(&fifo)
            .unwrap()
            .file_type()
            .is_fifo()
    );
    assert!(temporaries(d).is_empty(), "{:?}", names_in(d));
}

/// Starts `reconstruct --output out` paused before its commit and waits until its temporary
/// file exists.
fn paused_reconstruct(obs: &Path, cal: &Path, out: &Path) -> std::process::Child {
    let child = bacal()
        .args([
            "reconstruct",
            s(obs),
            "--calibration",
            s(cal),
            "--output",
            s(out),
        ])
        .env("BACAL_TEST_PAUSE_BEFORE_COMMIT_MS", "60000")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let dir = out.parent().unwrap();
    let start = Instant::now();
    while temporaries(dir).is_empty() || !staged(dir) {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "no temporary file"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    child
}

/// Whether the temporary file holds the staged output (it is created empty at declaration).
fn staged(dir: &Path) -> bool {
    temporaries(dir)
        .iter()
        .any(|n| std::fs::metadata(dir.join(n)).is_ok_and(|m| m.len() > 0))
}

#[cfg(unix)]
#[test]
fn sigint_and_sigkill_during_a_write_leave_the_old_output_and_no_temporary() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (obs, cal) = stereo(d);
    let work = d.join("out");
    std::fs::create_dir(&work).unwrap();
    let out = work.join("points.json");
    old(&out);

    // SIGINT: the handler removes the temporary file and says so.
    let child = paused_reconstruct(&obs, &cal, &out);
    let killed = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let r = child.wait_with_output().unwrap();
    assert_eq!(r.status.code(), Some(130), "{}", stderr(&r));
    assert!(
        stderr(&r).contains("bacal reconstruct: interrupted by SIGINT; nothing was written"),
        "{}",
        stderr(&r)
    );
    assert_old(&out);
    assert_eq!(names_in(&work), vec!["points.json"]);

    // SIGKILL: the temporary file stays until the next run removes it.
    let mut child = paused_reconstruct(&obs, &cal, &out);
    child.kill().unwrap();
    child.wait().unwrap();
    assert_old(&out);
    assert_eq!(temporaries(&work).len(), 1);
    let r = reconstruct(&obs, &cal, &["--output", s(&out)]);
    assert!(r.status.success(), "{}", stderr(&r));
    assert!(
        stderr(&r).contains("a temporary file left by an interrupted run"),
        "{}",
        stderr(&r)
    );
    assert_eq!(names_in(&work), vec!["points.json"]);
    assert_eq!(read_json(&out)["format"], "bacal.points/1");
}

#[test]
fn detect_refuses_outputs_that_are_input_images_before_reading_them() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // Not even images: the refusal comes before any image is read.
    let cam = d.join("dbg/cam0");
    std::fs::create_dir_all(&cam).unwrap();
    let img = cam.join("a.png");
    old(&img);
    let board = ["--board", "chessboard:9x6:25mm"];
    let r = run(&["detect", s(&img), board[0], board[1], "--output", s(&img)]);
    assert_eq!(r.status.code(), Some(2), "{}", stderr(&r));
    assert!(stderr(&r).contains("--output: "), "{}", stderr(&r));
    assert!(stderr(&r).contains("is an input"), "{}", stderr(&r));
    // --debug-images DIR would write DIR/cam0/a.png over the input.
    let out = d.join("obs.json");
    let r = run(&[
        "detect",
        s(&img),
        board[0],
        board[1],
        "--output",
        s(&out),
        "--debug-images",
        s(&d.join("dbg")),
    ]);
    assert_eq!(r.status.code(), Some(2), "{}", stderr(&r));
    assert!(stderr(&r).contains("--debug-images: "), "{}", stderr(&r));
    assert_old(&img);
    assert!(!out.exists());
    assert!(temporaries(d).is_empty() && temporaries(&cam).is_empty());
}
