//! Times `find_chessboard` per image: `cargo run --release -p ba-core --example bench_chessboard
//! -- COLSxROWS IMAGE… [--repeat N] [--json]`.
//!
//! Prints, per image, whether the board was found and the median time of `N` runs (default 5)
//! in milliseconds; with `--json`, one JSON object per image on stdout (what
//! `scripts/bench_detection.py` reads to put bacal beside OpenCV), with the corners as
//! `[id, u, v, sigma_px]` or the reason the board was not found.

use std::time::Instant;

use ba_core::detect::{ChessboardOptions, GrayImage, find_chessboard};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let size = args
        .next()
        .ok_or("usage: bench_chessboard COLSxROWS IMAGE… [--repeat N] [--json]")?;
    let (cols, rows) = size
        .split_once('x')
        .and_then(|(c, r)| Some((c.parse::<usize>().ok()?, r.parse::<usize>().ok()?)))
        .ok_or_else(|| format!("board size {size:?} is not COLSxROWS"))?;
    let (mut repeat, mut json, mut files) = (5usize, false, Vec::new());
    while let Some(a) = args.next() {
        match a.as_str() {
            "--repeat" => repeat = args.next().ok_or("--repeat needs a count")?.parse()?,
            "--json" => json = true,
            _ => files.push(a),
        }
    }
    let options = ChessboardOptions::default();
    let mut total = 0.0;
    for file in &files {
        let grey = image::open(file)?.to_luma32f();
        let scaled: GrayImage = GrayImage::from_fn(grey.width(), grey.height(), |x, y| {
            image::Luma([grey.get_pixel(x, y)[0] * 255.0])
        });
        let mut times = Vec::new();
        let mut result = None;
        for _ in 0..repeat.max(1) {
            let t = Instant::now();
            let r = find_chessboard(&scaled, cols, rows, &options);
            times.push(t.elapsed().as_secs_f64() * 1e3);
            result = Some(r);
        }
        times.sort_by(f64::total_cmp);
        let median = times[times.len() / 2];
        total += median;
        let (found, detail) = match result {
            Some(Ok(points)) if json => (
                true,
                points
                    .iter()
                    .map(|p| format!("[{},{},{},{}]", p.id, p.uv[0], p.uv[1], p.sigma_px))
                    .collect::<Vec<_>>()
                    .join(","),
            ),
            Some(Ok(points)) => (true, format!("{} corners", points.len())),
            Some(Err(e)) => (false, e.to_string()),
            None => (false, String::new()),
        };
        if json {
            println!(
                "{{\"image\": {file:?}, \"found\": {found}, \"ms\": {median:.3}, \"{}\": {}}}",
                if found { "corners" } else { "reason" },
                if found {
                    format!("[{detail}]")
                } else {
                    format!("{detail:?}")
                }
            );
        } else {
            println!(
                "{file}\t{}\t{median:.2} ms\t{detail}",
                if found { "found" } else { "NOT FOUND" }
            );
        }
    }
    if !json && !files.is_empty() {
        println!(
            "mean {:.2} ms per image over {} images",
            total / files.len() as f64,
            files.len()
        );
    }
    Ok(())
}
