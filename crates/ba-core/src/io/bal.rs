//! "Bundle Adjustment in the Large" (BAL) text problems, plain or bzip2-compressed.
//!
//! ```text
//! num_cameras num_points num_observations
//! camera_index point_index x y          ← num_observations lines
//! r0 r1 r2 t0 t1 t2 f k1 k2             ← 9 values per camera (angle-axis, translation, BAL model)
//! X Y Z                                 ← 3 values per point
//! ```
//! The file is a stream of whitespace-separated tokens: the authors' files put one camera or
//! point value per line, and any other layout is accepted too. Camera parameters follow the
//! `bal` model (`f, k1, k2`; the camera looks down `−z`; see [`crate::conventions`]).
//!
//! Errors name the 1-based line of the offending token: wrong or negative counts, tokens that
//! are not numbers, indices out of range, NaN or infinite values, a truncated file, or trailing
//! content after the last point. A compressed file is recognised by its `.bz2` extension or
//! by the bzip2 magic bytes `BZh`.
//!
//! The reader is a byte-level tokenizer over a stream (no per-line `String`s, and the file or
//! its decompressed text is never held in memory as a whole): a 1 M-observation file (~70 MB)
//! parses in well under a second in a release build. The header's counts are checked against
//! the memory budget ([`crate::limits`]) before anything is reserved, so a small bzip2 file
//! that inflates to gigabytes, or a header declaring billions of entries, is an error naming
//! the numbers, in bounded memory.

use std::io::{BufRead, Read, Write};
use std::path::Path;

use super::atomic::write_atomic;
use crate::{Error, Result};

/// One BAL problem, in the file's order.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BalProblem {
    /// Per camera: angle-axis `r[3]`, translation `t[3]`, `f`, `k1`, `k2`.
    pub cameras: Vec<[f64; 9]>,
    /// Per point: `X, Y, Z`.
    pub points: Vec<[f64; 3]>,
    /// The measurements.
    pub observations: Vec<BalObservation>,
}

/// One measurement: camera `camera` saw point `point` at `uv`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BalObservation {
    /// Index into [`BalProblem::cameras`].
    pub camera: u32,
    /// Index into [`BalProblem::points`].
    pub point: u32,
    /// The image measurement `(x, y)` as written in the file (BAL's centred image coordinates).
    pub uv: [f64; 2],
}

/// Names of the 9 camera values, for messages.
pub const CAMERA_PARAM_NAMES: [&str; 9] = ["r0", "r1", "r2", "t0", "t1", "t2", "f", "k1", "k2"];

/// The bzip2 magic bytes.
const BZIP2_MAGIC: &[u8] = b"BZh";

/// The longest token kept (a BAL number is at most ~25 characters); a longer token is reported
/// by its start without reading the rest of it.
const MAX_TOKEN: usize = 256;

/// Bytes a parsed observation, camera and point hold (the budget check of the header's counts,
/// [`crate::limits`]).
const OBSERVATION_BYTES: u64 = std::mem::size_of::<BalObservation>() as u64;
const CAMERA_BYTES: u64 = std::mem::size_of::<[f64; 9]>() as u64;
const POINT_BYTES: u64 = std::mem::size_of::<[f64; 3]>() as u64;

/// Reads a BAL file, decompressing it if it is bzip2. The file is streamed (never held in
/// memory as a whole, compressed or not); the header's counts are checked against the memory
/// budget ([`crate::limits`]) before anything is reserved.
pub fn read_file(path: &Path) -> Result<BalProblem> {
    let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let mut reader = std::io::BufReader::with_capacity(1 << 16, file);
    let head = reader.fill_buf().map_err(|e| Error::io(path, e))?;
    if head.starts_with(BZIP2_MAGIC) {
        parse_stream(bzip2::read::MultiBzDecoder::new(reader), path, true)
    } else if has_bz2_extension(path) {
        Err(not_bzip2(path))
    } else {
        parse_stream(reader, path, false)
    }
}

/// Whether `path` names a bzip2 file by its extension.
fn has_bz2_extension(path: &Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("bz2"))
}

fn not_bzip2(path: &Path) -> Error {
    Error::Parse {
        path: path.to_path_buf(),
        line: 1,
        msg: "the name ends in .bz2 but the file does not start with the bzip2 magic `BZh`"
            .to_owned(),
    }
}

/// Parses BAL bytes (plain or bzip2); `path` names the file in errors.
pub fn parse(bytes: &[u8], path: &Path) -> Result<BalProblem> {
    if bytes.starts_with(BZIP2_MAGIC) {
        parse_stream(bzip2::read::MultiBzDecoder::new(bytes), path, true)
    } else if has_bz2_extension(path) {
        Err(not_bzip2(path))
    } else {
        parse_text(bytes, path)
    }
}

/// A whitespace tokenizer over a byte stream that tracks the line of each token. The current
/// token is kept in `token` (at most [`MAX_TOKEN`] bytes).
struct Tokens<'a, R: Read> {
    source: R,
    buf: Box<[u8]>,
    pos: usize,
    end: usize,
    /// The source is exhausted (or failed: `failure`).
    done: bool,
    /// A read or decompression error, reported where the text stops.
    failure: Option<std::io::Error>,
    compressed: bool,
    line: usize,
    /// Line of the last token returned (where a truncated file is reported).
    last_line: usize,
    token: Vec<u8>,
    path: &'a Path,
}

impl<'a, R: Read> Tokens<'a, R> {
    fn new(source: R, path: &'a Path, compressed: bool) -> Self {
        Tokens {
            source,
            buf: vec![0; 1 << 16].into_boxed_slice(),
            pos: 0,
            end: 0,
            done: false,
            failure: None,
            compressed,
            line: 1,
            last_line: 1,
            token: Vec::with_capacity(MAX_TOKEN),
            path,
        }
    }

    /// The next byte, or `None` at the end of the stream.
    #[inline]
    fn peek(&mut self) -> Option<u8> {
        if self.pos == self.end {
            if self.done {
                return None;
            }
            loop {
                match self.source.read(&mut self.buf) {
                    Ok(0) => {
                        self.done = true;
                        return None;
                    }
                    Ok(n) => {
                        self.pos = 0;
                        self.end = n;
                        break;
                    }
                    Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                    Err(e) => {
                        self.done = true;
                        self.failure = Some(e);
                        return None;
                    }
                }
            }
        }
        Some(self.buf[self.pos])
    }

    /// Reads the next token into `self.token`; returns its line, or `None` at the end.
    #[inline]
    fn next(&mut self) -> Result<Option<usize>> {
        self.token.clear();
        while let Some(b) = self.peek() {
            if !b.is_ascii_whitespace() {
                break;
            }
            if b == b'\n' {
                self.line += 1;
            }
            self.pos += 1;
        }
        while let Some(b) = self.peek() {
            if b.is_ascii_whitespace() || self.token.len() > MAX_TOKEN {
                break;
            }
            self.token.push(b);
            self.pos += 1;
        }
        if let Some(e) = self.failure.take() {
            let msg = if self.compressed {
                format!("corrupt bzip2 data: {e}")
            } else {
                format!("read error: {e}")
            };
            let line = if self.compressed { 0 } else { self.line };
            return Err(self.error(line, msg));
        }
        if self.token.is_empty() {
            return Ok(None);
        }
        self.last_line = self.line;
        Ok(Some(self.line))
    }

    fn error(&self, line: usize, msg: String) -> Error {
        Error::Parse {
            path: self.path.to_path_buf(),
            line,
            msg,
        }
    }

    /// The next token (in `self.token`) and its line, or a "file ends" error describing
    /// `what` was expected.
    #[inline]
    fn expect(&mut self, what: &dyn Fn() -> String) -> Result<usize> {
        match self.next()? {
            Some(line) => Ok(line),
            None => Err(self.error(self.last_line, format!("file ends before {}", what()))),
        }
    }

    /// The next token as a non-negative integer.
    #[inline]
    fn integer(&mut self, what: &dyn Fn() -> String) -> Result<(u64, usize)> {
        let line = self.expect(what)?;
        parse_u64(&self.token).map(|n| (n, line)).ok_or_else(|| {
            self.error(
                line,
                format!(
                    "expected {} (a non-negative integer), found `{}`",
                    what(),
                    show(&self.token)
                ),
            )
        })
    }

    /// The next token as a finite number.
    #[inline]
    fn number(&mut self, what: &dyn Fn() -> String) -> Result<f64> {
        let line = self.expect(what)?;
        let parsed = std::str::from_utf8(&self.token)
            .ok()
            .and_then(|s| s.parse::<f64>().ok());
        match parsed {
            Some(x) if x.is_finite() => Ok(x),
            Some(x) => {
                Err(self.error(line, format!("{} is {x}; expected a finite number", what())))
            }
            None => Err(self.error(
                line,
                format!(
                    "expected {} (a number), found `{}`",
                    what(),
                    show(&self.token)
                ),
            )),
        }
    }
}

/// Parses a plain decimal integer (digits only) without overflow.
#[inline]
fn parse_u64(tok: &[u8]) -> Option<u64> {
    if tok.is_empty() || tok.len() > 19 {
        return None;
    }
    let mut n: u64 = 0;
    for &b in tok {
        if !b.is_ascii_digit() {
            return None;
        }
        n = n * 10 + u64::from(b - b'0');
    }
    Some(n)
}

/// A token for an error message, shortened and made printable.
fn show(tok: &[u8]) -> String {
    let s = String::from_utf8_lossy(&tok[..tok.len().min(40)]).into_owned();
    let s: String = s
        .chars()
        .map(|c| if c.is_control() { '\u{fffd}' } else { c })
        .collect();
    if tok.len() > 40 { format!("{s}…") } else { s }
}

/// Parses uncompressed BAL text.
pub fn parse_text(text: &[u8], path: &Path) -> Result<BalProblem> {
    parse_stream(text, path, false)
}

/// Parses BAL text from a stream (`compressed`: it is decompressed bzip2, whose errors are
/// reported as corrupt data).
fn parse_stream<R: Read>(source: R, path: &Path, compressed: bool) -> Result<BalProblem> {
    let mut tok = Tokens::new(source, path, compressed);
    let header = |name: &'static str| move || format!("the header's {name}");
    let (num_cameras, _) = tok.integer(&header("num_cameras"))?;
    let (num_points, _) = tok.integer(&header("num_points"))?;
    let (num_observations, header_line) = tok.integer(&header("num_observations"))?;
    let limit = u64::from(u32::MAX);
    if num_cameras > limit || num_points > limit {
        return Err(tok.error(
            header_line,
            format!("{num_cameras} cameras or {num_points} points exceed the supported {limit}"),
        ));
    }
    let total = num_observations
        .checked_mul(OBSERVATION_BYTES)
        .zip(num_cameras.checked_mul(CAMERA_BYTES))
        .zip(num_points.checked_mul(POINT_BYTES))
        .and_then(|((o, c), p)| o.checked_add(c)?.checked_add(p));
    let declared = format!(
        "cameras, points and observations declared by the header ({num_cameras} cameras, \
         {num_points} points, {num_observations} observations)"
    );
    match total {
        Some(bytes) => crate::limits::check(declared, bytes, 1),
        None => crate::limits::check(declared, u64::MAX, 2),
    }
    .map_err(|e| tok.error(header_line, e.to_string()))?;
    // Reserve at most a million entries up front: a header whose counts fit the budget but not
    // the file is then reported where the file ends, before much is allocated.
    let cap = |n: u64| n.min(1 << 20) as usize;
    let mut observations = Vec::with_capacity(cap(num_observations));
    for i in 0..num_observations {
        let what = |field: &'static str| {
            move || format!("observation {i} of {num_observations} ({field})")
        };
        let (camera, line) = tok.integer(&what("camera_index"))?;
        if camera >= num_cameras {
            return Err(tok.error(
                line,
                format!(
                    "observation {i}: camera index {camera} is out of range (the header declares \
                     {num_cameras} cameras)"
                ),
            ));
        }
        let (point, line) = tok.integer(&what("point_index"))?;
        if point >= num_points {
            return Err(tok.error(
                line,
                format!(
                    "observation {i}: point index {point} is out of range (the header declares \
                     {num_points} points)"
                ),
            ));
        }
        let x = tok.number(&what("x"))?;
        let y = tok.number(&what("y"))?;
        observations.push(BalObservation {
            camera: camera as u32,
            point: point as u32,
            uv: [x, y],
        });
    }

    let mut cameras = Vec::with_capacity(cap(num_cameras));
    for c in 0..num_cameras {
        let mut values = [0.0; 9];
        for (k, slot) in values.iter_mut().enumerate() {
            *slot = tok.number(&|| {
                format!(
                    "camera {c} of {num_cameras}, value {} ({})",
                    k + 1,
                    CAMERA_PARAM_NAMES[k]
                )
            })?;
        }
        cameras.push(values);
    }

    let mut points = Vec::with_capacity(cap(num_points));
    for p in 0..num_points {
        let mut xyz = [0.0; 3];
        for (k, slot) in xyz.iter_mut().enumerate() {
            *slot = tok.number(&|| {
                format!(
                    "point {p} of {num_points}, coordinate {}",
                    ["X", "Y", "Z"][k]
                )
            })?;
        }
        points.push(xyz);
    }

    if let Some(line) = tok.next()? {
        return Err(tok.error(
            line,
            format!(
                "unexpected `{}` after the last point (the header declares {num_cameras} \
                 cameras, {num_points} points, {num_observations} observations)",
                show(&tok.token)
            ),
        ));
    }
    Ok(BalProblem {
        cameras,
        points,
        observations,
    })
}

impl BalProblem {
    /// Checks indices and finiteness, naming the first offending entry.
    pub fn validate(&self) -> Result<()> {
        for (i, o) in self.observations.iter().enumerate() {
            if o.camera as usize >= self.cameras.len() || o.point as usize >= self.points.len() {
                return Err(Error::Invalid(format!(
                    "BAL observation {i} refers to camera {} and point {}, but there are {} \
                     cameras and {} points",
                    o.camera,
                    o.point,
                    self.cameras.len(),
                    self.points.len()
                )));
            }
            if !o.uv.iter().all(|x| x.is_finite()) {
                return Err(Error::Invalid(format!(
                    "BAL observation {i} is not finite: {:?}",
                    o.uv
                )));
            }
        }
        for (c, cam) in self.cameras.iter().enumerate() {
            if let Some(k) = cam.iter().position(|x| !x.is_finite()) {
                return Err(Error::Invalid(format!(
                    "BAL camera {c} value {} is {}",
                    CAMERA_PARAM_NAMES[k], cam[k]
                )));
            }
        }
        for (p, xyz) in self.points.iter().enumerate() {
            if !xyz.iter().all(|x| x.is_finite()) {
                return Err(Error::Invalid(format!(
                    "BAL point {p} is not finite: {xyz:?}"
                )));
            }
        }
        Ok(())
    }

    /// The structural rank check of a BAL problem: blocks that the observations cannot
    /// determine whatever their values, so that a solve would return arbitrary numbers for
    /// them (the damping of Levenberg–Marquardt hides the free directions, it does not fix
    /// them). Returns [`Error::RankDeficient`] naming them (the first few of each kind):
    /// - a point seen by fewer than 2 distinct cameras: its depth along the ray is free;
    /// - a camera with fewer than 5 observations: 2 rows each cannot determine its 9 values.
    ///
    /// The 7-dof similarity gauge common to every BAL problem is not a deficiency here: it is
    /// left to the damping, as Ceres does.
    pub fn check_structure(&self) -> Result<()> {
        const SHOWN: usize = 8;
        let mut per_camera = vec![0usize; self.cameras.len()];
        // Per point: the first camera seen and whether a second, distinct one was.
        let mut first: Vec<Option<u32>> = vec![None; self.points.len()];
        let mut two = vec![false; self.points.len()];
        for o in &self.observations {
            let (c, p) = (o.camera as usize, o.point as usize);
            if c >= per_camera.len() || p >= first.len() {
                continue; // `validate` reports these
            }
            per_camera[c] += 1;
            match first[p] {
                None => first[p] = Some(o.camera),
                Some(f) if f != o.camera => two[p] = true,
                Some(_) => {}
            }
        }
        let weak_points: Vec<(usize, usize)> = (0..first.len())
            .filter(|&p| !two[p])
            .map(|p| (p, usize::from(first[p].is_some())))
            .collect();
        let weak_cameras: Vec<(usize, usize)> = per_camera
            .iter()
            .enumerate()
            .filter(|&(_, &n)| n < 5)
            .map(|(c, &n)| (c, n))
            .collect();
        if weak_points.is_empty() && weak_cameras.is_empty() {
            return Ok(());
        }
        let list = |v: &[(usize, usize)], what: &str, unit: &str| {
            let mut s: Vec<String> = v
                .iter()
                .take(SHOWN)
                .map(|(i, n)| format!("{what} {i} ({n} {unit})"))
                .collect();
            if v.len() > SHOWN {
                s.push(format!("and {} more", v.len() - SHOWN));
            }
            s.join(", ")
        };
        let mut parts = Vec::new();
        if !weak_points.is_empty() {
            parts.push(format!(
                "{} point(s) seen by fewer than 2 cameras, whose depth along the ray is \
                 undetermined: {}",
                weak_points.len(),
                list(&weak_points, "point", "camera(s)")
            ));
        }
        if !weak_cameras.is_empty() {
            parts.push(format!(
                "{} camera(s) with fewer than 5 observations for their 9 parameters: {}",
                weak_cameras.len(),
                list(&weak_cameras, "camera", "observation(s)")
            ));
        }
        Err(Error::rank_deficient(format!(
            "{} (remove them from the problem, or give them more observations)",
            parts.join("; ")
        )))
    }
}

/// The problem as BAL text, in the authors' layout (one camera or point value per line).
/// Numbers are written in the shortest form that reads back exactly.
pub fn to_text(problem: &BalProblem) -> Result<Vec<u8>> {
    problem.validate()?;
    let mut out = Vec::with_capacity(
        32 + problem.observations.len() * 40
            + (problem.cameras.len() * 9 + problem.points.len() * 3) * 24,
    );
    write_text(&mut out, problem).map_err(|e| Error::Invalid(format!("writing BAL text: {e}")))?;
    Ok(out)
}

fn write_text(out: &mut Vec<u8>, problem: &BalProblem) -> std::io::Result<()> {
    writeln!(
        out,
        "{} {} {}",
        problem.cameras.len(),
        problem.points.len(),
        problem.observations.len()
    )?;
    for o in &problem.observations {
        writeln!(out, "{} {} {:e} {:e}", o.camera, o.point, o.uv[0], o.uv[1])?;
    }
    for value in problem.cameras.iter().flatten() {
        writeln!(out, "{value:e}")?;
    }
    for value in problem.points.iter().flatten() {
        writeln!(out, "{value:e}")?;
    }
    Ok(())
}

/// Writes `problem` to `path` atomically, bzip2-compressed when the name ends in `.bz2`.
pub fn write_file(path: &Path, problem: &BalProblem) -> Result<()> {
    write_atomic(path, &to_file_bytes(path, problem)?)
}

/// The bytes [`write_file`] writes to `path`: BAL text, bzip2-compressed when the name ends in
/// `.bz2`.
pub fn to_file_bytes(path: &Path, problem: &BalProblem) -> Result<Vec<u8>> {
    let text = to_text(problem)?;
    if has_bz2_extension(path) {
        let mut encoder = bzip2::write::BzEncoder::new(
            Vec::with_capacity(text.len() / 4),
            bzip2::Compression::default(),
        );
        encoder
            .write_all(&text)
            .and_then(|()| encoder.finish())
            .map_err(|e| Error::io(path, e))
    } else {
        Ok(text)
    }
}

#[cfg(test)]
mod tests;
