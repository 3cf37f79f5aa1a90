//! Board specs: what `--board` names, parsed, checked against the image size, and turned into a
//! `bacal.observations/1` target.
//!
//! ```text
//! chessboard:COLSxROWS[:SQUARE[UNIT]]   COLS × ROWS inner corners, SQUARE the side of a square
//!                                       (omitted: 1, lengths in squares, no units)
//! aprilgrid:COLSxROWS:TAG[UNIT]:SPACING COLS × ROWS tags of side TAG, gaps of SPACING·TAG
//!                                       (Kalibr's tagCols, tagRows, tagSize, tagSpacing)
//! UNIT                                  mm, cm, m, um, in or ft (carried as the file's "units")
//! ```
//!
//! # AprilGrid numbering (Kalibr's `GridCalibrationTargetAprilgrid`)
//! Tag `k` sits in tag row `k / COLS` and tag column `k % COLS`; tag row 0 is the *bottom* row
//! of the printed board and the target frame has `x` along the tag columns and `y` up the tag
//! rows (z = 0 on the board). The corners form a `2·ROWS × 2·COLS` grid; the corner in corner
//! row `r`, corner column `c` has id `r·2·COLS + c` and coordinates
//! `x = ⌊c/2⌋·(1 + SPACING)·TAG + (c mod 2)·TAG`, `y = ⌊r/2⌋·(1 + SPACING)·TAG + (r mod 2)·TAG`.
//! The four corners of tag `k` ([`AprilGrid::tag_corner_ids`]) are, counter-clockwise in the
//! target frame from its bottom-left: `b`, `b + 1`, `b + 2·COLS + 1`, `b + 2·COLS` with
//! `b = ⌊k/COLS⌋·4·COLS + (k mod COLS)·2`; [`AprilGrid::point`] gives the coordinates (the
//! renderer's `crate::sim::render::target` and the detector share them).

use indexmap::IndexMap;
use nalgebra::Vector3;
use serde_json::{Map, Value, json};

use super::{AprilGrid, ChessboardOptions, DetectedPoint, GrayImage, NotFound};
use crate::io::observations::{PointId, Target, TargetKind};

/// Smallest chessboard square, in pixels, that a detector can resolve: a board whose squares
/// would be smaller than this even filling the whole image fits no image.
pub const MIN_SQUARE_PX: f64 = 4.0;

/// Smallest AprilGrid tag, in pixels: a Kalibr tag is 10 bits across (6 data bits and a 2-bit
/// black border on each side), at 2 px per bit.
pub const MIN_TAG_PX: f64 = 20.0;

/// Number of distinct codes of the tag family 36h11: an AprilGrid has at most this many tags.
pub const TAG36H11_CODES: usize = 587;

/// Length units a board spec accepts.
pub const UNITS: [&str; 6] = ["mm", "cm", "m", "um", "in", "ft"];

/// The geometry of a board.
#[derive(Debug, Clone, PartialEq)]
pub enum BoardKind {
    /// A chessboard of `cols × rows` inner corners (ids `r·cols + c`, see
    /// [`super::chessboard`]).
    Chessboard {
        /// Inner corners per row.
        cols: usize,
        /// Rows of inner corners.
        rows: usize,
        /// Side of one square, in the board's units.
        square: f64,
    },
    /// Kalibr's AprilGrid.
    AprilGrid(AprilGrid),
}

/// A calibration board as `--board` describes it.
#[derive(Debug, Clone, PartialEq)]
pub struct Board {
    /// Its geometry.
    pub kind: BoardKind,
    /// The length unit of its sizes, if the spec gave one.
    pub units: Option<String>,
    /// The spec as written.
    pub spec: String,
}

/// A board spec that does not parse: the spec, the bad part and what was expected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("board \"{spec}\": {part}: {msg}")]
pub struct BoardSpecError {
    /// The whole spec.
    pub spec: String,
    /// The part that is wrong (quoted), or `type` / `layout`.
    pub part: String,
    /// What was wrong and what was expected.
    pub msg: String,
}

const FORMS: &str = "expected chessboard:COLSxROWS:SQUARE[UNIT] (e.g. chessboard:9x6:25mm) or \
                     aprilgrid:COLSxROWS:TAG[UNIT]:SPACING (e.g. aprilgrid:6x6:88mm:0.3)";

impl Board {
    /// Parses a board spec (see the [module docs](self)).
    pub fn parse(spec: &str) -> Result<Board, BoardSpecError> {
        let err = |part: &str, msg: String| BoardSpecError {
            spec: spec.to_string(),
            part: part.to_string(),
            msg,
        };
        let parts: Vec<&str> = spec.trim().split(':').collect();
        let kind = match parts.as_slice() {
            ["chessboard", size, rest @ ..] if rest.len() <= 1 => {
                let (cols, rows) = parse_size(size).map_err(|m| err(&quote(size), m))?;
                if cols < 2 || rows < 2 {
                    return Err(err(
                        &quote(size),
                        "a chessboard needs at least 2×2 inner corners (COLS and ROWS count \
                         inner corners, where four squares meet)"
                            .into(),
                    ));
                }
                let (square, units) = match rest.first() {
                    Some(s) => parse_length(s).map_err(|m| err(&quote(s), m))?,
                    None => (1.0, None),
                };
                (BoardKind::Chessboard { cols, rows, square }, units)
            }
            ["aprilgrid", size, tag, spacing] => {
                let (cols, rows) = parse_size(size).map_err(|m| err(&quote(size), m))?;
                if cols * rows > TAG36H11_CODES {
                    return Err(err(
                        &quote(size),
                        format!(
                            "{} tags, but the tag family 36h11 has only {TAG36H11_CODES} codes",
                            cols * rows
                        ),
                    ));
                }
                let (tag_size, units) = parse_length(tag).map_err(|m| err(&quote(tag), m))?;
                let spacing = parse_positive(spacing)
                    .filter(|s| *s <= 10.0)
                    .ok_or_else(|| {
                        err(
                            &quote(spacing),
                            "SPACING is the gap between tags as a fraction of the tag size \
                             (Kalibr's tagSpacing, e.g. 0.3): a number in (0, 10]"
                                .into(),
                        )
                    })?;
                (
                    BoardKind::AprilGrid(AprilGrid {
                        cols,
                        rows,
                        tag_size,
                        spacing,
                    }),
                    units,
                )
            }
            ["chessboard" | "aprilgrid", ..] => {
                return Err(err("layout", format!("{} parts; {FORMS}", parts.len())));
            }
            [kind, ..] => {
                return Err(err(
                    "type",
                    format!("unknown board type {}; {FORMS}", quote(kind)),
                ));
            }
            [] => return Err(err("type", format!("empty; {FORMS}"))),
        };
        Ok(Board {
            kind: kind.0,
            units: kind.1,
            spec: spec.trim().to_string(),
        })
    }

    /// A short description, e.g. `9×6 chessboard` or `6×6 AprilGrid`.
    pub fn describe(&self) -> String {
        match &self.kind {
            BoardKind::Chessboard { cols, rows, .. } => format!("{cols}×{rows} chessboard"),
            BoardKind::AprilGrid(g) => format!("{}×{} AprilGrid", g.cols, g.rows),
        }
    }

    /// Number of target points (chessboard inner corners, or four per AprilGrid tag).
    pub fn len(&self) -> usize {
        match &self.kind {
            BoardKind::Chessboard { cols, rows, .. } => cols * rows,
            BoardKind::AprilGrid(g) => 4 * g.cols * g.rows,
        }
    }

    /// Whether the board has no points (never, for a parsed board).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Checks that the board could appear in a `width × height` image at all.
    ///
    /// A chessboard must be seen whole (partial boards are rejected), so its `(cols+1) × (rows+1)`
    /// squares must fit the image, in either orientation, at [`MIN_SQUARE_PX`] per square.
    /// AprilGrids are often seen in part, so only one tag of [`MIN_TAG_PX`] must fit. On failure
    /// the message says what the board needs.
    pub fn check_fits(&self, width: u32, height: u32) -> Result<(), String> {
        let (w, h) = (f64::from(width), f64::from(height));
        let fits = |a: f64, b: f64| (a <= w && b <= h) || (a <= h && b <= w);
        match &self.kind {
            BoardKind::Chessboard { cols, rows, .. } => {
                let (a, b) = (
                    (*cols + 1) as f64 * MIN_SQUARE_PX,
                    (*rows + 1) as f64 * MIN_SQUARE_PX,
                );
                if fits(a, b) {
                    Ok(())
                } else {
                    Err(format!(
                        "a {} has {}×{} squares: even at {MIN_SQUARE_PX} px per square it needs \
                         {a}×{b} px, more than a {width}×{height} image holds (is COLSxROWS the \
                         count of inner corners?)",
                        self.describe(),
                        cols + 1,
                        rows + 1
                    ))
                }
            }
            BoardKind::AprilGrid(_) => {
                if fits(MIN_TAG_PX, MIN_TAG_PX) {
                    Ok(())
                } else {
                    Err(format!(
                        "one AprilGrid tag needs at least {MIN_TAG_PX}×{MIN_TAG_PX} px, more \
                         than a {width}×{height} image holds"
                    ))
                }
            }
        }
    }

    /// Finds the board in `image` with the default detector settings.
    pub fn detect(&self, image: &GrayImage) -> Result<Vec<DetectedPoint>, NotFound> {
        match &self.kind {
            BoardKind::Chessboard { cols, rows, .. } => {
                super::find_chessboard(image, *cols, *rows, &ChessboardOptions::default())
            }
            BoardKind::AprilGrid(grid) => super::find_aprilgrid(image, grid),
        }
    }

    /// The board as a `bacal.observations/1` target called `name`: a `chessboard` target, or
    /// for an AprilGrid a `points` target with every corner (see the [module docs](self)).
    pub fn target(&self, name: &str) -> Target {
        let kind = match &self.kind {
            BoardKind::Chessboard { cols, rows, square } => TargetKind::Chessboard {
                rows: *rows as u32,
                cols: *cols as u32,
                spacing: *square,
            },
            BoardKind::AprilGrid(grid) => {
                let points: IndexMap<PointId, Vector3<f64>> = (0..grid.point_count())
                    .filter_map(|id| Some((PointId(id as u32), grid.point(id)?)))
                    .collect();
                TargetKind::Points(points)
            }
        };
        Target {
            name: name.to_string(),
            kind,
        }
    }

    /// Fields added to the target's JSON object beside those of [`Board::target`], describing
    /// the board (documented in `docs/FORMATS.md`): for an AprilGrid `layout`, `tag_family`,
    /// `tag_cols`, `tag_rows`, `tag_size`, `tag_spacing`; for both `board` (the spec).
    pub fn descriptive_fields(&self) -> Map<String, Value> {
        let mut m = Map::new();
        m.insert("board".into(), self.spec.as_str().into());
        if let BoardKind::AprilGrid(g) = &self.kind {
            m.insert("layout".into(), "aprilgrid".into());
            m.insert("tag_family".into(), "36h11".into());
            m.insert("tag_cols".into(), json!(g.cols));
            m.insert("tag_rows".into(), json!(g.rows));
            m.insert("tag_size".into(), json!(g.tag_size));
            m.insert("tag_spacing".into(), json!(g.spacing));
        }
        m
    }
}

fn quote(s: &str) -> String {
    format!("\"{s}\"")
}

/// `COLSxROWS` (also `×` or `X`), both positive.
fn parse_size(s: &str) -> Result<(usize, usize), String> {
    let bad = || "expected COLSxROWS with positive whole numbers, e.g. 9x6".to_string();
    let (a, b) = s.split_once(['x', 'X', '×']).ok_or_else(bad)?;
    let num = |t: &str| {
        t.trim()
            .parse::<usize>()
            .ok()
            .filter(|n| (1..=10_000).contains(n))
    };
    match (num(a), num(b)) {
        (Some(cols), Some(rows)) => Ok((cols, rows)),
        _ => Err(bad()),
    }
}

/// A positive length with an optional unit suffix: `25mm`, `0.025m`, `1.5in`, `30`.
fn parse_length(s: &str) -> Result<(f64, Option<String>), String> {
    let s = s.trim();
    let split = s
        .find(|ch: char| ch.is_ascii_alphabetic() || ch == 'µ')
        .unwrap_or(s.len());
    let (number, unit) = s.split_at(split);
    let value = parse_positive(number).ok_or_else(|| {
        format!(
            "expected a positive length with an optional unit ({}), e.g. 25mm",
            UNITS.join(", ")
        )
    })?;
    let unit = match unit.trim() {
        "" => None,
        "µm" => Some("um".to_string()),
        u if UNITS.contains(&u) => Some(u.to_string()),
        u => {
            return Err(format!(
                "unknown unit \"{u}\"; expected one of {}",
                UNITS.join(", ")
            ));
        }
    };
    Ok((value, unit))
}

fn parse_positive(s: &str) -> Option<f64> {
    s.trim()
        .parse::<f64>()
        .ok()
        .filter(|v| v.is_finite() && *v > 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_chessboard_specs() {
        let b = Board::parse("chessboard:9x6:25mm").unwrap();
        assert_eq!(
            b.kind,
            BoardKind::Chessboard {
                cols: 9,
                rows: 6,
                square: 25.0
            }
        );
        assert_eq!(b.units.as_deref(), Some("mm"));
        let b = Board::parse("chessboard:4×6:0.03m").unwrap();
        assert_eq!(b.units.as_deref(), Some("m"));
        assert_eq!(b.len(), 24);
        let b = Board::parse("chessboard:9x6").unwrap();
        assert_eq!(b.units, None);
        assert_eq!(
            b.kind,
            BoardKind::Chessboard {
                cols: 9,
                rows: 6,
                square: 1.0
            }
        );
        let b = Board::parse("chessboard:9x6:2.5").unwrap();
        assert_eq!(b.units, None);
    }

    #[test]
    fn parses_aprilgrid_specs() {
        let b = Board::parse("aprilgrid:6x6:88mm:0.3").unwrap();
        assert_eq!(
            b.kind,
            BoardKind::AprilGrid(AprilGrid {
                cols: 6,
                rows: 6,
                tag_size: 88.0,
                spacing: 0.3
            })
        );
        assert_eq!(b.units.as_deref(), Some("mm"));
        assert_eq!(b.len(), 144);
    }

    #[test]
    fn bad_specs_name_the_bad_part() {
        let cases = [
            ("chessboard:9y6:25mm", "\"9y6\""),
            ("chessboard:9x6:25furlong", "unknown unit \"furlong\""),
            ("chessboard:9x6:-3mm", "\"-3mm\""),
            ("chessboard:1x6:3mm", "at least 2×2"),
            ("chessboard:9x6:3mm:4", "layout"),
            (
                "checkerboard:9x6:3mm",
                "unknown board type \"checkerboard\"",
            ),
            ("aprilgrid:6x6:88mm", "layout"),
            ("aprilgrid:6x6:88mm:zero", "\"zero\""),
            ("aprilgrid:6x6:88mm:0", "\"0\""),
            ("aprilgrid:30x30:88mm:0.3", "only 587 codes"),
            ("", "type"),
        ];
        for (spec, fragment) in cases {
            let e = Board::parse(spec).unwrap_err().to_string();
            assert!(e.contains(fragment), "{spec}: {e}");
            assert!(e.starts_with(&format!("board \"{spec}\"")), "{spec}: {e}");
        }
    }

    #[test]
    fn fit_check_counts_squares() {
        let b = Board::parse("chessboard:9x6:25mm").unwrap();
        assert!(b.check_fits(640, 480).is_ok());
        assert!(b.check_fits(480, 640).is_ok());
        // 10 squares of 4 px need 40 px.
        assert!(b.check_fits(40, 28).is_ok());
        assert!(b.check_fits(39, 28).is_err());
        let huge = Board::parse("chessboard:200x150:1mm").unwrap();
        let e = huge.check_fits(640, 480).unwrap_err();
        assert!(e.contains("201×151 squares"), "{e}");
        let grid = Board::parse("aprilgrid:6x6:88mm:0.3").unwrap();
        assert!(grid.check_fits(640, 480).is_ok());
        assert!(grid.check_fits(19, 480).is_err());
    }

    #[test]
    fn aprilgrid_ids_follow_kalibr() {
        // Kalibr's 2×2 example: tag 0 has corners 0, 1, 5, 4; tag 3 has 10, 11, 15, 14.
        let g = AprilGrid {
            cols: 2,
            rows: 2,
            tag_size: 1.0,
            spacing: 0.5,
        };
        let ids = |tag| g.tag_corner_ids(tag);
        assert_eq!(ids(0), [0, 1, 5, 4]);
        assert_eq!(ids(1), [2, 3, 7, 6]);
        assert_eq!(ids(2), [8, 9, 13, 12]);
        assert_eq!(ids(3), [10, 11, 15, 14]);
        let at = |id| <[f64; 3]>::from(g.point(id).unwrap());
        assert_eq!(at(0), [0.0, 0.0, 0.0]);
        assert_eq!(at(1), [1.0, 0.0, 0.0]);
        assert_eq!(at(2), [1.5, 0.0, 0.0]);
        assert_eq!(at(15), [2.5, 2.5, 0.0]);
        // Every tag's corners span a square of side tag_size, counter-clockwise (y up).
        for tag in 0..4 {
            let p: Vec<_> = g.tag_corner_ids(tag).iter().map(|&id| at(id)).collect();
            assert_eq!([p[1][0] - p[0][0], p[1][1] - p[0][1]], [1.0, 0.0]);
            assert_eq!([p[2][0] - p[1][0], p[2][1] - p[1][1]], [0.0, 1.0]);
            assert_eq!([p[3][0] - p[2][0], p[3][1] - p[2][1]], [-1.0, 0.0]);
        }
        let b = Board::parse("aprilgrid:3x2:10mm:0.25").unwrap();
        let t = b.target("grid");
        assert_eq!(t.len(), 24);
        // Corner row 3, column 5: x = 2·12.5 + 10, y = 1·12.5 + 10.
        assert_eq!(
            t.point(PointId(3 * 6 + 5)),
            Some(Vector3::new(35.0, 22.5, 0.0))
        );
    }

    #[test]
    fn chessboard_target_is_the_standard_one() {
        let b = Board::parse("chessboard:9x6:25mm").unwrap();
        let t = b.target("board");
        assert_eq!(
            t.kind,
            TargetKind::Chessboard {
                rows: 6,
                cols: 9,
                spacing: 25.0
            }
        );
        assert!(!b.descriptive_fields().contains_key("layout"));
    }
}
