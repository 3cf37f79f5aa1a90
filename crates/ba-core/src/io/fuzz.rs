//! Seeded mutation tests of every reader: BAL text and bzip2, each JSON format (observations,
//! calibration, points, truth, solve summary), libmv, the control-point text files and PNG/JPEG
//! images. Each case mutates a valid document (bytes flipped, ranges cut or repeated, hostile
//! tokens such as `-1`, `1e308`, `NaN`, `4294967296` or brackets inserted, the file truncated;
//! for JSON also a random field replaced by a hostile value or removed) and reads it: the
//! reader must return a value or an error, never panic, and an error must name the file.
//!
//! The case count per reader and mutation kind is [`CASES`] in CI; a longer run:
//! `BACAL_FUZZ_CASES=20000 cargo test -p ba-core --release --lib io::fuzz` (any seed:
//! `BACAL_FUZZ_SEED=N`). A failure prints the reader, the seed and the case to replay.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{Value, json};

/// Cases per reader and mutation kind in a default (CI) run.
const CASES: usize = 120;

/// Tokens a hostile file might hold.
const TOKENS: &[&str] = &[
    "-1",
    "0",
    "-0",
    "1e308",
    "-1e308",
    "1e-320",
    "NaN",
    "nan",
    "inf",
    "-inf",
    "4294967295",
    "4294967296",
    "18446744073709551616",
    "99999999999999999999",
    "\"",
    "{",
    "}",
    "[",
    "]",
    ",",
    ":",
    "null",
    "true",
    "\"x\"",
    "\u{0}",
    " ",
    "\n",
    "\"format\"",
    "[]",
    "{}",
    "0x10",
    "1.5",
    "\u{fffd}",
    "é",
];

/// Hostile JSON values for a field.
fn hostile(rng: &mut ChaCha8Rng) -> Value {
    match rng.random_range(0..12) {
        0 => Value::Null,
        1 => json!(-1),
        2 => json!(1e308),
        3 => json!(-1e308),
        4 => json!(4_294_967_296u64),
        5 => json!("x"),
        6 => json!([]),
        7 => json!({}),
        8 => json!(0),
        9 => json!([1, 2]),
        10 => json!(true),
        _ => json!(1e-320),
    }
}

fn cases() -> usize {
    std::env::var("BACAL_FUZZ_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(CASES)
}

fn seed() -> u64 {
    std::env::var("BACAL_FUZZ_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(15)
}

fn repo(path: &str) -> Vec<u8> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(path);
    std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// One byte-level mutation of `b`.
fn mutate_bytes(b: &mut Vec<u8>, rng: &mut ChaCha8Rng) {
    if b.is_empty() {
        b.extend_from_slice(TOKENS[rng.random_range(0..TOKENS.len())].as_bytes());
        return;
    }
    let at = rng.random_range(0..b.len());
    match rng.random_range(0..6) {
        0 => b[at] = rng.random(),
        1 => {
            let end = (at + rng.random_range(1..64)).min(b.len());
            b.drain(at..end);
        }
        2 => {
            let end = (at + rng.random_range(1..64)).min(b.len());
            let copy: Vec<u8> = b[at..end].to_vec();
            let to = rng.random_range(0..=b.len());
            b.splice(to..to, copy);
        }
        3 | 4 => {
            let t = TOKENS[rng.random_range(0..TOKENS.len())].as_bytes();
            b.splice(at..at, t.iter().copied());
        }
        _ => b.truncate(at),
    }
}

/// Every JSON path (as a list of keys/indices) below `v`.
fn paths(v: &Value, here: &mut Vec<Value>, out: &mut Vec<Vec<Value>>) {
    out.push(here.clone());
    match v {
        Value::Object(m) => {
            for (k, c) in m {
                here.push(json!(k));
                paths(c, here, out);
                here.pop();
            }
        }
        Value::Array(a) => {
            for (i, c) in a.iter().enumerate() {
                here.push(json!(i));
                paths(c, here, out);
                here.pop();
            }
        }
        _ => {}
    }
}

/// One structural mutation of a JSON document: a field replaced by a hostile value, removed,
/// or its parent's entries duplicated.
fn mutate_json(v: &mut Value, rng: &mut ChaCha8Rng) {
    let mut all = Vec::new();
    paths(v, &mut Vec::new(), &mut all);
    let path = &all[rng.random_range(0..all.len())];
    let Some((last, parent_path)) = path.split_last() else {
        *v = hostile(rng);
        return;
    };
    let mut parent = &mut *v;
    for step in parent_path {
        parent = match step {
            Value::String(k) => &mut parent[k.as_str()],
            _ => &mut parent[step.as_u64().unwrap_or(0) as usize],
        };
    }
    let remove = rng.random_range(0..3) == 0;
    match (parent, last) {
        (Value::Object(m), Value::String(k)) if remove => {
            m.shift_remove(k);
        }
        (Value::Array(a), i) if remove => {
            let i = i.as_u64().unwrap_or(0) as usize;
            if i < a.len() {
                a.remove(i);
            }
        }
        (Value::Object(m), Value::String(k)) => {
            m.insert(k.clone(), hostile(rng));
        }
        (Value::Array(a), i) => {
            let i = i.as_u64().unwrap_or(0) as usize;
            if i < a.len() {
                a[i] = hostile(rng);
            }
        }
        _ => {}
    }
}

type Reader = fn(&[u8], &Path) -> Result<(), String>;

/// Maps a reader's result to "no panic, an error names the file".
fn checked<T>(r: crate::Result<T>, path: &Path) -> Result<(), String> {
    match r {
        Ok(_) => Ok(()),
        Err(e) => {
            let text = e.to_string();
            let name = path.file_name().unwrap_or_default().to_string_lossy();
            if text.contains(name.as_ref()) {
                Ok(())
            } else {
                Err(format!("the error does not name the file: {text}"))
            }
        }
    }
}

fn text(bytes: &[u8]) -> std::borrow::Cow<'_, str> {
    String::from_utf8_lossy(bytes)
}

/// Runs `reader` on `seed_doc` mutated `cases()` times by bytes and, for JSON, by structure.
fn fuzz(name: &str, seed_doc: &[u8], path: &Path, json_doc: bool, reader: Reader) {
    let n = cases();
    let mut failures = Vec::new();
    let kinds = if json_doc { 2 } else { 1 };
    for kind in 0..kinds {
        for case in 0..n {
            let s = seed() ^ ((case as u64) << 8) ^ kind;
            let mut rng = ChaCha8Rng::seed_from_u64(s);
            let bytes = if kind == 0 {
                let mut b = seed_doc.to_vec();
                for _ in 0..rng.random_range(1..=4) {
                    mutate_bytes(&mut b, &mut rng);
                }
                b
            } else {
                let mut v: Value = serde_json::from_slice(seed_doc).unwrap_or(Value::Null);
                for _ in 0..rng.random_range(1..=3) {
                    mutate_json(&mut v, &mut rng);
                }
                serde_json::to_vec_pretty(&v).unwrap_or_default()
            };
            let outcome = catch_unwind(AssertUnwindSafe(|| reader(&bytes, path)));
            match outcome {
                Ok(Ok(())) => {}
                Ok(Err(msg)) => failures.push(format!("{name} kind {kind} seed {s}: {msg}")),
                Err(_) => failures.push(format!("{name} kind {kind} seed {s}: PANIC")),
            }
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} mutated inputs failed:\n{}",
        failures.len(),
        kinds as usize * n,
        failures.join("\n")
    );
}

/// The first `keep` frames of a JSON document (a smaller seed, faster cases).
fn first_frames(doc: &[u8], keep: usize) -> Vec<u8> {
    let mut v: Value = serde_json::from_slice(doc).unwrap_or(Value::Null);
    if let Some(a) = v.get_mut("frames").and_then(Value::as_array_mut) {
        a.truncate(keep);
    }
    serde_json::to_vec_pretty(&v).unwrap_or_default()
}

/// A small valid BAL problem: 2 cameras, 2 points, 4 observations.
const BAL: &[u8] = b"2 2 4\n0 0 1.5 2.5\n1 0 -3 4\n0 1 5 6\n1 1 7e-1 8\n0\n0\n0\n0\n0\n5\n800\n0\n0\n0\n0.1\n0\n0\n0\n5\n800\n0\n0\n1\n2\n3\n4\n5\n6\n";

#[test]
fn bal_text_reader_survives_mutations() {
    assert!(super::bal::parse(BAL, Path::new("p.bal")).is_ok());
    fuzz("bal text", BAL, Path::new("p.bal"), false, |b, p| {
        checked(super::bal::parse(b, p), p)
    });
}

#[test]
fn bal_bzip2_reader_survives_mutations() {
    use std::io::Write;
    let text = BAL;
    let mut enc = bzip2::write::BzEncoder::new(Vec::new(), bzip2::Compression::best());
    enc.write_all(text).unwrap();
    let compressed = enc.finish().unwrap();
    // Mutated compressed bytes (the decoder's errors), and mutated text compressed again.
    fuzz(
        "bal bzip2",
        &compressed,
        Path::new("p.bal.bz2"),
        false,
        |b, p| checked(super::bal::parse(b, p), p),
    );
    fuzz(
        "bal text in bzip2",
        text,
        Path::new("q.bal.bz2"),
        false,
        |b, p| {
            let mut enc = bzip2::write::BzEncoder::new(Vec::new(), bzip2::Compression::fast());
            enc.write_all(b).map_err(|e| e.to_string())?;
            let z = enc.finish().map_err(|e| e.to_string())?;
            checked(super::bal::parse(&z, p), p)
        },
    );
}

#[test]
fn observations_reader_survives_mutations() {
    let doc = first_frames(&repo("fixtures/calibration/stereo/observations.json"), 2);
    fuzz("observations", &doc, Path::new("obs.json"), true, |b, p| {
        checked(super::observations::read_str(&text(b), p), p)
    });
}

#[test]
fn calibration_reader_survives_mutations() {
    let doc = repo("fixtures/reconstruct/opencv-stereo-calibration.json");
    let doc = first_frames(&doc, 2);
    fuzz("calibration", &doc, Path::new("cal.json"), true, |b, p| {
        checked(super::calibration::read_str(&text(b), p), p)
    });
}

#[test]
fn points_reader_survives_mutations() {
    let doc = serde_json::to_vec_pretty(&json!({
      "format": "bacal.points/1", "units": "mm", "frame": "rig",
      "points": [
        {"frame": "01", "id": 0, "xyz": [12.1, -3.4, 905.2],
         "cov": [0.01, 0.0, 0.0, 0.01, 0.0, 0.09], "rms_px": 0.12, "views": 2, "ray_angle_deg": 7.6},
        {"frame": "02", "id": 3, "xyz": [1.0, 2.0, 3.0], "rms_px": 0.5, "views": 3, "ray_angle_deg": 2.0}
      ]
    }))
    .unwrap_or_default();
    fuzz("points", &doc, Path::new("points.json"), true, |b, p| {
        checked(super::points::read_str(&text(b), p), p)
    });
}

#[test]
fn truth_reader_survives_mutations() {
    let doc = first_frames(&repo("fixtures/calibration/stereo/truth.json"), 2);
    fuzz("truth", &doc, Path::new("truth.json"), true, |b, p| {
        checked(super::truth::read_str(&text(b), p), p)
    });
}

#[test]
fn libmv_reader_survives_mutations() {
    for big_endian in [false, true] {
        let doc = super::libmv::tests::tiny(big_endian);
        fuzz("libmv", &doc, Path::new("p.libmv"), false, |b, p| {
            checked(super::libmv::parse(b, p), p)
        });
    }
}

#[test]
fn control_point_text_reader_survives_mutations() {
    let doc = repo("fixtures/calibration/thesis-text/grid.txt");
    let doc: Vec<u8> = text(&doc)
        .lines()
        .take(12)
        .collect::<Vec<_>>()
        .join("\n")
        .into_bytes();
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let file: PathBuf = dir.path().join("grid.txt");
    let reader: Reader = |b, p| {
        std::fs::write(p, b).map_err(|e| e.to_string())?;
        checked(crate::calib::text::read_control(p), p)
    };
    fuzz("control text", &doc, &file, false, reader);
}

#[test]
fn image_readers_survive_mutations() {
    let grey = image::GrayImage::from_fn(24, 16, |u, v| image::Luma([(u * 10 + v * 3) as u8]));
    for format in [image::ImageFormat::Png, image::ImageFormat::Jpeg] {
        let mut doc = Vec::new();
        image::DynamicImage::ImageLuma8(grey.clone())
            .write_to(&mut std::io::Cursor::new(&mut doc), format)
            .unwrap_or_else(|e| panic!("{e}"));
        fuzz("image", &doc, Path::new("view.png"), false, |b, p| {
            checked(
                crate::detect::load::decode_gray(b, p).map_err(crate::Error::from),
                p,
            )
        });
    }
}

#[test]
#[should_panic(expected = "PANIC")]
fn a_reader_that_panics_fails_the_run() {
    fuzz("panicking", BAL, Path::new("p.bal"), false, |b, _| {
        assert!(b.len() > usize::MAX / 2, "boom");
        Ok(())
    });
}

#[test]
#[should_panic(expected = "does not name the file")]
fn an_error_without_the_file_name_fails_the_run() {
    fuzz("anonymous", BAL, Path::new("p.bal"), false, |_, p| {
        checked(
            Err::<(), _>(crate::Error::invalid_argument("x", "no file here")),
            p,
        )
    });
}
