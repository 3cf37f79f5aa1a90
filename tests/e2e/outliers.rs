//! `bacal calibrate`'s gross-outlier screening (issue #12): outliers named by frame, camera
//! and id in the log, the `--json` summary and the calibration file; rejected by default.

use std::path::Path;

use serde_json::Value;

use crate::util::{read_json, run, stderr};

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The simulated chessboard fixture (648 corners, σ = 0.5 px) with corner `(frame, point)`
/// moved by `(du, dv)` pixels for every entry of `moves`, written to `path`.
fn corrupted(path: &Path, moves: &[(usize, usize, f64, f64)]) -> Vec<(String, u64)> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/calibration");
    let mut doc = read_json(&root.join("chessboard/observations.json"));
    let mut named = Vec::new();
    for &(f, p, du, dv) in moves {
        let frame = &mut doc["frames"][f];
        let id = frame["id"].as_str().unwrap().to_string();
        let point = &mut frame["views"][0]["points"][p];
        point[1] = Value::from(point[1].as_f64().unwrap() + du);
        point[2] = Value::from(point[2].as_f64().unwrap() + dv);
        named.push((id, point[0].as_u64().unwrap()));
    }
    std::fs::write(path, serde_json::to_string(&doc).unwrap()).unwrap();
    named
}

fn calibrate(obs: &Path, extra: &[&str]) -> (Value, String) {
    let mut args = vec!["calibrate", s(obs), "--model", "brown", "--json"];
    args.extend_from_slice(extra);
    let out = run(&args);
    assert!(out.status.success(), "{}", stderr(&out));
    (
        serde_json::from_slice::<Value>(&out.stdout).unwrap()["calibration"].clone(),
        stderr(&out),
    )
}

fn fx(cal: &Value) -> (f64, f64) {
    let c = &cal["cameras"]["left"];
    (
        c["intrinsics"]["fx"].as_f64().unwrap(),
        c["std"]["fx"].as_f64().unwrap(),
    )
}

#[test]
fn gross_outliers_are_named_everywhere_and_rejected_by_default() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let clean_obs = d.join("clean.json");
    corrupted(&clean_obs, &[]);
    let (clean, log) = calibrate(&clean_obs, &["--outliers", "keep"]);
    assert!(!log.contains("outlier observation"), "{log}");
    assert_eq!(clean["outliers"]["policy"], "keep");
    assert_eq!(clean["outliers"]["count"], 0);

    // One corner 700 px off, three more 40–80 px off.
    let obs = d.join("gross.json");
    let moved = corrupted(
        &obs,
        &[
            (2, 10, 500.0, -490.0),
            (0, 3, 40.0, 0.0),
            (5, 20, 0.0, -60.0),
            (9, 33, 56.0, 56.0),
        ],
    );
    let cal_path = d.join("cal.json");
    let (cal, log) = calibrate(&obs, &["--output", s(&cal_path)]);
    let (f_clean, sd) = fx(&clean);
    let (f, _) = fx(&cal);
    assert!(
        (f - f_clean).abs() < 0.5 * sd,
        "fx {f} vs clean {f_clean} ± {sd}"
    );
    for doc in [&cal["outliers"], &read_json(&cal_path)["outliers"]] {
        assert_eq!(doc["policy"], "reject");
        assert_eq!(doc["count"], 4, "{doc}");
        for (frame, id) in &moved {
            assert!(
                doc["list"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .any(|o| o["frame"] == *frame && o["id"] == *id && o["camera"] == "left"),
                "frame {frame} id {id} not named: {doc}"
            );
        }
    }
    assert!(log.contains("4 outlier observations"), "{log}");
    for (frame, id) in &moved {
        assert!(
            log.contains(&format!("frame \"{frame}\" camera \"left\" id {id} ")),
            "{log}"
        );
    }
    // The fit is the inliers': 644 points.
    assert_eq!(cal["cameras"]["left"]["points"], 644);

    // `report` names them and keeps them in the fit; `keep` does neither: fx moves by many σ.
    let (reported, _) = calibrate(&obs, &["--outliers", "report"]);
    assert_eq!(reported["outliers"]["count"], 4);
    assert_eq!(reported["cameras"]["left"]["points"], 648);
    let (kept, _) = calibrate(&obs, &["--outliers", "keep"]);
    assert_eq!(kept["outliers"]["count"], 0);
    let (f_kept, _) = fx(&kept);
    assert!(
        (f_kept - f_clean).abs() > 10.0 * sd,
        "fx {f_kept} vs {f_clean}"
    );
    assert_eq!(fx(&reported).0, f_kept);
}

#[test]
fn tukey_converges_on_clean_data_and_bad_policies_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let obs = dir.path().join("clean.json");
    corrupted(&obs, &[]);
    let (plain, _) = calibrate(&obs, &[]);
    let (tukey, _) = calibrate(&obs, &["--loss", "tukey"]);
    let (f, sd) = fx(&plain);
    assert!(
        (fx(&tukey).0 - f).abs() < 0.5 * sd,
        "{} vs {f} ± {sd}",
        fx(&tukey).0
    );

    let out = run(&["calibrate", s(&obs), "--outliers", "drop"]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(stderr(&out).contains("--outliers"), "{}", stderr(&out));
}
