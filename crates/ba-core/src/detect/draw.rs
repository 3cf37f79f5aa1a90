//! Debug images: each image with what the detector found drawn on it.
//!
//! A found board: every point a green cross (id 0 a larger red one), consecutive ids of one
//! row joined by yellow lines (so the numbering's direction shows), and each id written beside
//! its point in cyan. No board: the image framed in red. Sizes grow with the image (one step
//! per 240 px of its shorter side).

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use image::{Rgb, RgbImage};
use rayon::prelude::*;

use super::board::BoardKind;
use super::load::read_gray;
use super::set::{DetectedSet, Outcome, Progress};
use super::{DetectedPoint, GrayImage};
use crate::io::atomic::write_atomic;
use crate::{Error, Result};

const GREEN: Rgb<u8> = Rgb([0, 230, 0]);
const RED: Rgb<u8> = Rgb([255, 40, 40]);
const YELLOW: Rgb<u8> = Rgb([255, 220, 0]);
const CYAN: Rgb<u8> = Rgb([0, 220, 255]);

/// 3×5 bitmaps of the digits 0–9, row by row from the top, most significant bit on the left.
const DIGITS: [[u8; 5]; 10] = [
    [0b111, 0b101, 0b101, 0b101, 0b111],
    [0b010, 0b110, 0b010, 0b010, 0b111],
    [0b111, 0b001, 0b111, 0b100, 0b111],
    [0b111, 0b001, 0b111, 0b001, 0b111],
    [0b101, 0b101, 0b111, 0b001, 0b001],
    [0b111, 0b100, 0b111, 0b001, 0b111],
    [0b111, 0b100, 0b111, 0b101, 0b111],
    [0b111, 0b001, 0b001, 0b001, 0b001],
    [0b111, 0b101, 0b111, 0b101, 0b111],
    [0b111, 0b101, 0b111, 0b001, 0b111],
];

/// `image` in colour with `points` drawn (or, for `None`, framed in red: no board).
/// `row_len` is the number of ids in one row of the board (consecutive ids of a row are
/// joined by lines).
pub fn draw_detections(
    image: &GrayImage,
    points: Option<&[DetectedPoint]>,
    row_len: usize,
) -> RgbImage {
    let (w, h) = image.dimensions();
    let mut out = RgbImage::from_fn(w, h, |u, v| {
        let g = image.get_pixel(u, v)[0].round().clamp(0.0, 255.0) as u8;
        Rgb([g, g, g])
    });
    let scale = (w.min(h) / 240).max(1) as i64;
    let Some(points) = points else {
        let t = 3 * scale;
        for v in 0..i64::from(h) {
            for u in 0..i64::from(w) {
                if u < t || v < t || u >= i64::from(w) - t || v >= i64::from(h) - t {
                    put(&mut out, u, v, RED);
                }
            }
        }
        return out;
    };
    let mut sorted: Vec<&DetectedPoint> = points.iter().collect();
    sorted.sort_by_key(|p| p.id);
    for pair in sorted.windows(2) {
        let (a, b) = (pair[0], pair[1]);
        if b.id == a.id + 1 && row_len > 0 && a.id / row_len == b.id / row_len {
            line(&mut out, a.uv, b.uv, YELLOW);
        }
    }
    for p in &sorted {
        let (colour, arm) = if p.id == 0 {
            (RED, 6 * scale)
        } else {
            (GREEN, 4 * scale)
        };
        let (u, v) = (p.uv[0].round() as i64, p.uv[1].round() as i64);
        for d in -arm..=arm {
            put(&mut out, u + d, v, colour);
            put(&mut out, u, v + d, colour);
        }
        text(
            &mut out,
            u + 2 * scale,
            v + 2 * scale,
            &p.id.to_string(),
            scale,
            CYAN,
        );
    }
    out
}

fn put(img: &mut RgbImage, u: i64, v: i64, c: Rgb<u8>) {
    if u >= 0 && v >= 0 && u < i64::from(img.width()) && v < i64::from(img.height()) {
        img.put_pixel(u as u32, v as u32, c);
    }
}

fn line(img: &mut RgbImage, a: [f64; 2], b: [f64; 2], c: Rgb<u8>) {
    let steps = (b[0] - a[0]).abs().max((b[1] - a[1]).abs()).ceil().min(1e5) as i64;
    for k in 0..=steps.max(1) {
        let t = k as f64 / steps.max(1) as f64;
        let u = a[0] + t * (b[0] - a[0]);
        let v = a[1] + t * (b[1] - a[1]);
        put(img, u.round() as i64, v.round() as i64, c);
    }
}

fn text(img: &mut RgbImage, u: i64, v: i64, s: &str, scale: i64, c: Rgb<u8>) {
    for (i, ch) in s.chars().enumerate() {
        let Some(d) = ch.to_digit(10) else { continue };
        let x0 = u + i as i64 * 4 * scale;
        for (row, bits) in DIGITS[d as usize].iter().enumerate() {
            for col in 0..3 {
                if bits & (0b100 >> col) != 0 {
                    for dy in 0..scale {
                        for dx in 0..scale {
                            put(img, x0 + col * scale + dx, v + row as i64 * scale + dy, c);
                        }
                    }
                }
            }
        }
    }
}

/// The debug image path of `image` of camera `camera`: `dir/CAMERA/STEM.png`.
pub fn debug_image_path(dir: &Path, camera: &str, image: &Path) -> PathBuf {
    let stem = image
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "image".into());
    dir.join(camera).join(format!("{stem}.png"))
}

/// Writes a debug image ([`draw_detections`]) of every image of `set` to
/// [`debug_image_path`] (PNG, atomically; folders created), rereading the images; returns the
/// files written. `progress` is called after each.
pub fn write_debug_images(
    set: &DetectedSet,
    dir: &Path,
    progress: &(dyn Fn(Progress<'_>) + Sync),
) -> Result<Vec<PathBuf>> {
    let names: Vec<&str> = set
        .observations
        .cameras
        .iter()
        .map(|c| c.name.as_str())
        .collect();
    for name in &names {
        let sub = dir.join(name);
        std::fs::create_dir_all(&sub).map_err(|e| Error::io(&sub, e))?;
    }
    let sink = |_: usize, out: &Path, bytes: &[u8]| write_atomic(out, bytes);
    render_debug_images(set, dir, &sink, progress)
}

/// Where [`render_debug_images`] hands each debug image: `(index in set.images, path, PNG
/// bytes)`.
pub type DebugSink<'a> = dyn Fn(usize, &Path, &[u8]) -> Result<()> + Sync + 'a;

/// Renders the debug image of every image of `set` (PNG bytes, in parallel) and hands each to
/// `sink(index of the image in set.images, its debug_image_path, bytes)`, which writes it (or
/// stages it, as the CLI does); returns the paths. `progress` is called after each.
pub fn render_debug_images(
    set: &DetectedSet,
    dir: &Path,
    sink: &DebugSink<'_>,
    progress: &(dyn Fn(Progress<'_>) + Sync),
) -> Result<Vec<PathBuf>> {
    let row_len = match &set.board.kind {
        BoardKind::Chessboard { cols, .. } => *cols,
        BoardKind::AprilGrid(g) => 2 * g.cols,
    };
    let names: Vec<&str> = set
        .observations
        .cameras
        .iter()
        .map(|c| c.name.as_str())
        .collect();
    let done = AtomicUsize::new(0);
    let total = set.images.len();
    set.images
        .par_iter()
        .enumerate()
        .map(|(index, r)| {
            let image = read_gray(&r.path).map_err(|e| Error::Invalid(e.to_string()))?;
            let points = match &r.outcome {
                Outcome::Found(p) => Some(p.as_slice()),
                Outcome::NotFound(_) => None,
            };
            let drawn = draw_detections(&image, points, row_len);
            let mut bytes = Vec::new();
            drawn
                .write_to(
                    &mut std::io::Cursor::new(&mut bytes),
                    image::ImageFormat::Png,
                )
                .map_err(|e| Error::Invalid(format!("encoding a debug image: {e}")))?;
            let out = debug_image_path(dir, names[r.camera], &r.path);
            sink(index, &out, &bytes)?;
            progress(Progress {
                done: done.fetch_add(1, Ordering::Relaxed) + 1,
                total,
                path: &r.path,
                found: points.is_some(),
            });
            Ok(out)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_crosses_lines_and_ids() {
        let img = GrayImage::from_pixel(60, 40, image::Luma([100.0]));
        let pts = [
            DetectedPoint {
                id: 0,
                uv: [10.0, 10.0],
                sigma_px: 0.01,
            },
            DetectedPoint {
                id: 1,
                uv: [30.0, 10.0],
                sigma_px: 0.01,
            },
        ];
        let out = draw_detections(&img, Some(&pts), 2);
        assert_eq!(*out.get_pixel(10, 10), RED);
        assert_eq!(*out.get_pixel(30, 14), GREEN);
        assert_eq!(*out.get_pixel(20, 10), YELLOW);
        // "1" at (32, 12): its top row is 010.
        assert_eq!(*out.get_pixel(33, 12), CYAN);
        assert_eq!(*out.get_pixel(50, 30), Rgb([100, 100, 100]));
        let none = draw_detections(&img, None, 2);
        assert_eq!(*none.get_pixel(0, 0), RED);
        assert_eq!(*none.get_pixel(30, 20), Rgb([100, 100, 100]));
    }
}
