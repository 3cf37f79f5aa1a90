//! The numbering rule: which grid corner is `(c, r) = (0, 0)`, and which way `c` and `r` run.
//!
//! A found grid is an `n_i × n_j` array of corners; a numbering maps board corner `(c, r)`
//! (`c` in `0..cols` along a row, `r` in `0..rows`) onto it. Of the eight symmetries of the
//! array, the rule keeps the one that satisfies, in this order:
//!
//! 1. **Size.** `c` runs along the array's direction that has `cols` corners (so the 90°
//!    ambiguity is gone unless `cols = rows`).
//! 2. **Handedness.** The board is seen from its front, where board `x` (along `c`) turns to
//!    board `y` (along `r`) clockwise in the image (`u` right, `v` down):
//!    `Σ (x_{c+1,r} − x_{c,r}) × (x_{c,r+1} − x_{c,r}) > 0`. This leaves the board's 180°
//!    rotation (and, for a square board, its 90° rotations).
//! 3. **Colour** (decides whenever the remaining candidates differ in it, e.g. always when
//!    `cols + rows` is odd): the square diagonally outside corner 0 — the board's corner
//!    square at `(c, r) = (0, 0)` — is **dark**. The colour is read from every corner at once:
//!    the polarity `P(c, r)` (the grey level of the quadrants along `±(x̂_c + x̂_r)` minus that
//!    along `±(x̂_c − x̂_r)`) times `(−1)^(c+r)`, summed, is negative. A 180° rotation of a board
//!    with `cols + rows` odd swaps this colour, so the rule holds on every view of the board,
//!    whatever the camera. This agrees with OpenCV's `findChessboardCorners` on all 26 images
//!    of OpenCV's stereo sample (9×6), and with
//!    the renderer of `undistort::render`, whose square `(−1, −1)` is dark.
//! 4. **Image direction** (only when colour cannot decide: `cols + rows` even, e.g. 4×6, the
//!    board then looks the same rotated by 180°): the diagonal from corner `(0, 0)` to corner
//!    `(k, k)`, `k = min(cols, rows) − 1`, points to the right in the image (of the remaining
//!    candidates, the one whose diagonal has the largest `u` component). Views that see the
//!    board the same way up agree, and so do the two cameras of a stereo pair; the rule flips
//!    between views where that diagonal passes through vertical in the image (the board's
//!    rows turned about ±45° in-plane), so a board of even `cols + rows` turned through
//!    that angle between views is numbered from the other end. Prefer boards with
//!    `cols + rows` odd.

use nalgebra::Vector2;

use super::grid::polarity;
use super::plane::Plane;

/// A map from board corner `(c, r)` to array cell `(i, j)` of an `n_i × n_j` array.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Symmetry {
    transpose: bool,
    flip_i: bool,
    flip_j: bool,
}

impl Symmetry {
    fn cell(&self, c: usize, r: usize, ni: usize, nj: usize) -> (usize, usize) {
        let (i, j) = if self.transpose { (r, c) } else { (c, r) };
        (
            if self.flip_i { ni - 1 - i } else { i },
            if self.flip_j { nj - 1 - j } else { j },
        )
    }
}

/// Why no numbering was chosen.
#[derive(Debug, Clone, PartialEq)]
pub(super) enum Ambiguity {
    /// The array's size is not `cols × rows` either way round.
    Size,
    /// The handedness or colour could not be read (degenerate geometry, no contrast).
    Unreadable(&'static str),
}

/// The array index (into `positions`, row-major over `(i, j)`: `i + j·n_i`) of every board
/// corner in id order `r·cols + c`, by the rule of the [module documentation](self).
pub(super) fn number(
    positions: &[Vector2<f64>],
    ni: usize,
    nj: usize,
    cols: usize,
    rows: usize,
    blurred: &Plane,
) -> Result<Vec<usize>, Ambiguity> {
    let at = |s: &Symmetry, c: usize, r: usize| {
        let (i, j) = s.cell(c, r, ni, nj);
        positions[i + j * ni]
    };
    let mut candidates = Vec::new();
    for transpose in [false, true] {
        let (ci, rj) = if transpose {
            (rows, cols)
        } else {
            (cols, rows)
        };
        if (ci, rj) != (ni, nj) {
            continue;
        }
        for flip_i in [false, true] {
            for flip_j in [false, true] {
                candidates.push(Symmetry {
                    transpose,
                    flip_i,
                    flip_j,
                });
            }
        }
    }
    if candidates.is_empty() {
        return Err(Ambiguity::Size);
    }
    // Handedness.
    candidates.retain(|s| {
        let mut sum = 0.0;
        for r in 0..rows - 1 {
            for c in 0..cols - 1 {
                let p = at(s, c, r);
                let (ec, er) = (at(s, c + 1, r) - p, at(s, c, r + 1) - p);
                sum += ec.x * er.y - ec.y * er.x;
            }
        }
        sum > 0.0
    });
    if candidates.is_empty() {
        return Err(Ambiguity::Unreadable("the grid folds over itself"));
    }
    // Colour of the corner square at corner 0.
    let mut dark = Vec::new();
    for s in &candidates {
        let mut vote = 0.0;
        for r in 0..rows {
            for c in 0..cols {
                let p = at(s, c, r);
                let ec = if c + 1 < cols {
                    at(s, c + 1, r) - p
                } else {
                    p - at(s, c - 1, r)
                };
                let er = if r + 1 < rows {
                    at(s, c, r + 1) - p
                } else {
                    p - at(s, c, r - 1)
                };
                let rho = (0.3 * ec.norm().min(er.norm())).clamp(1.5, 8.0);
                if let Some(v) = polarity(blurred, p, ec, er, rho) {
                    vote += if (c + r) % 2 == 0 { v } else { -v };
                }
            }
        }
        if vote == 0.0 {
            return Err(Ambiguity::Unreadable("no contrast at the corners"));
        }
        dark.push(vote < 0.0);
    }
    if dark.iter().any(|&l| l) && dark.iter().any(|&l| !l) {
        candidates = candidates
            .into_iter()
            .zip(dark)
            .filter_map(|(s, l)| l.then_some(s))
            .collect();
    }
    // Image direction.
    let k = cols.min(rows) - 1;
    let best = candidates
        .iter()
        .max_by(|a, b| {
            let ua = (at(a, k, k) - at(a, 0, 0)).x;
            let ub = (at(b, k, k) - at(b, 0, 0)).x;
            ua.total_cmp(&ub)
        })
        .copied()
        .ok_or(Ambiguity::Unreadable("no numbering left"))?;
    let mut order = Vec::with_capacity(cols * rows);
    for r in 0..rows {
        for c in 0..cols {
            let (i, j) = best.cell(c, r, ni, nj);
            order.push(i + j * ni);
        }
    }
    Ok(order)
}
