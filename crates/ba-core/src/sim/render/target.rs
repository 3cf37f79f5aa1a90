//! Printed targets as the renderer sees them: a reflectance at every point of the target plane
//! and the target's points with their ids.
//!
//! ```text
//! chessboard  rows × cols inner corners `spacing` apart; corner r·cols + c at (c·s, r·s, 0);
//!             square (i, j) (i along x from −1) dark when i + j is even; one white square of
//!             margin around the board, beyond it the background
//! aprilgrid   Kalibr's layout, target frame x right, y up on the printed sheet, origin at the
//!             bottom-left corner of tag 0; tag t at column t mod cols, row t div cols, its
//!             lower-left corner at ((1 + spacing)·size·(col, row)); each tag is 10 × 10 cells:
//!             a 2-cell black border around 6 × 6 data cells, cell (row from the top, col) black
//!             when bit (5 − row)·6 + (5 − col) of its 36h11 code is 0 (Kalibr's
//!             `np.rot90(code, 2)`); black squares of side spacing·size fill the gaps at every
//!             tag corner (Kalibr's "symmetric corners"), so every tag corner is an X-junction;
//!             half a tag of white margin around the outer squares
//! ```
//! AprilGrid point ids are Kalibr's: `r·(2·cols) + c` for the corner rows `r < 2·rows` and
//! corner columns `c < 2·cols`, at `(⌊c/2⌋·(1 + spacing)·size + (c mod 2)·size,
//! ⌊r/2⌋·(1 + spacing)·size + (r mod 2)·size, 0)` ([`AprilGrid::point`]); tag `t`'s corners are
//! (lower-left, lower-right, upper-right, upper-left) = `b, b + 1, b + 2·cols + 1, b + 2·cols`
//! with `b = 4·cols·⌊t/cols⌋ + 2·(t mod cols)`.

use nalgebra::Vector3;

use crate::detect::AprilGrid;

/// The 36h11 code of tag `id` ([`crate::detect::aprilgrid::tag36h11`]).
pub fn tag36h11_code(id: usize) -> Option<u64> {
    crate::detect::aprilgrid::tag36h11::TAG36H11
        .get(id)
        .copied()
}

/// A chessboard: `rows × cols` inner corners `spacing` apart.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Board {
    /// Inner-corner rows.
    pub rows: u32,
    /// Inner-corner columns.
    pub cols: u32,
    /// Corner spacing (length units).
    pub spacing: f64,
}

impl Board {
    /// The board-frame coordinates of inner corner `(r, c)`.
    pub fn corner(&self, r: u32, c: u32) -> Vector3<f64> {
        Vector3::new(
            f64::from(c) * self.spacing,
            f64::from(r) * self.spacing,
            0.0,
        )
    }

    /// Reflectance at board coordinates `(x, y)`: 0 dark, 1 white, `None` off the board.
    fn reflectance(&self, x: f64, y: f64) -> Option<f64> {
        let (i, j) = ((x / self.spacing).floor(), (y / self.spacing).floor());
        let (cols, rows) = (f64::from(self.cols), f64::from(self.rows));
        // Squares i ∈ [−1, cols − 1], j ∈ [−1, rows − 1]; one more ring is the margin.
        if i < -2.0 || j < -2.0 || i > cols || j > rows {
            None
        } else if i < -1.0 || j < -1.0 || i > cols - 1.0 || j > rows - 1.0 {
            Some(1.0)
        } else if (i + j).rem_euclid(2.0) == 0.0 {
            Some(0.0)
        } else {
            Some(1.0)
        }
    }
}

impl AprilGrid {
    /// Number of corner points, `4·rows·cols` (ids `0 .. 4·rows·cols`).
    pub fn point_count(&self) -> usize {
        4 * self.rows * self.cols
    }

    /// Kalibr's target coordinates of corner point `id` (see the [module documentation](self));
    /// `None` beyond [`AprilGrid::point_count`].
    pub fn point(&self, id: usize) -> Option<Vector3<f64>> {
        if id >= self.point_count() {
            return None;
        }
        let (r, c) = (id / (2 * self.cols), id % (2 * self.cols));
        let pitch = (1.0 + self.spacing) * self.tag_size;
        Some(Vector3::new(
            (c / 2) as f64 * pitch + (c % 2) as f64 * self.tag_size,
            (r / 2) as f64 * pitch + (r % 2) as f64 * self.tag_size,
            0.0,
        ))
    }

    /// The ids of tag `tag`'s corners (lower-left, lower-right, upper-right, upper-left in the
    /// target frame), Kalibr's order.
    pub fn tag_corner_ids(&self, tag: usize) -> [usize; 4] {
        let b = 4 * self.cols * (tag / self.cols) + 2 * (tag % self.cols);
        let w = 2 * self.cols;
        [b, b + 1, b + w + 1, b + w]
    }

    /// Reflectance at target coordinates `(x, y)`: 0 black, 1 white, `None` off the sheet.
    fn reflectance(&self, x: f64, y: f64) -> Option<f64> {
        let size = self.tag_size;
        let gap = self.spacing * size;
        let pitch = size + gap;
        let (cols, rows) = (self.cols as f64, self.rows as f64);
        let margin = gap + 0.5 * size;
        let far = 0.5 * size;
        if x < -margin || y < -margin || x > cols * pitch + far || y > rows * pitch + far {
            return None;
        }
        let (tc, tr) = ((x / pitch).floor(), (y / pitch).floor());
        let (lx, ly) = (x - tc * pitch, y - tr * pitch);
        let inside = |t: f64, n: f64| t >= 0.0 && t < n;
        let (in_gap_x, in_gap_y) = (lx >= size, ly >= size);
        // The black squares at the tag corners fill the gap crossings next to a tag.
        if in_gap_x && in_gap_y && (-1.0..cols).contains(&tc) && (-1.0..rows).contains(&tr) {
            return Some(0.0);
        }
        if in_gap_x || in_gap_y || !inside(tc, cols) || !inside(tr, rows) {
            return Some(1.0);
        }
        let cell = size / 10.0;
        let (j, k) = (
            ((lx / cell).floor() as i64).clamp(0, 9),
            ((ly / cell).floor() as i64).clamp(0, 9),
        );
        if !(2..8).contains(&j) || !(2..8).contains(&k) {
            return Some(0.0);
        }
        let (row, col) = (7 - k, j - 2);
        let tag = tr as usize * self.cols + tc as usize;
        let code = tag36h11_code(tag)?;
        let bit = (5 - row) * 6 + (5 - col);
        Some(if code >> bit & 1 == 1 { 1.0 } else { 0.0 })
    }
}

/// A printed target the renderer can image.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Target {
    /// A chessboard (inner corners `r·cols + c`).
    Chessboard(Board),
    /// Kalibr's AprilGrid (corner ids of [`AprilGrid::point`]).
    AprilGrid(AprilGrid),
}

impl Target {
    /// Reflectance at target coordinates `(x, y)` (0 black, 1 white), `None` off the target.
    pub fn reflectance(&self, x: f64, y: f64) -> Option<f64> {
        match self {
            Target::Chessboard(b) => b.reflectance(x, y),
            Target::AprilGrid(g) => g.reflectance(x, y),
        }
    }

    /// Every point of the target with its id, in id order.
    pub fn points(&self) -> Vec<(usize, Vector3<f64>)> {
        match self {
            Target::Chessboard(b) => (0..b.rows)
                .flat_map(|r| (0..b.cols).map(move |c| (r, c)))
                .map(|(r, c)| ((r * b.cols + c) as usize, b.corner(r, c)))
                .collect(),
            Target::AprilGrid(g) => (0..g.point_count())
                .filter_map(|id| Some((id, g.point(id)?)))
                .collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid() -> AprilGrid {
        AprilGrid {
            cols: 3,
            rows: 2,
            tag_size: 10.0,
            spacing: 0.3,
        }
    }

    #[test]
    fn aprilgrid_points_follow_kalibr_numbering() {
        let g = grid();
        assert_eq!(g.point_count(), 24);
        // Tag 4 (row 1, column 1): lower-left corner at (13, 13).
        let ids = g.tag_corner_ids(4);
        assert_eq!(ids, [14, 15, 21, 20]);
        let p = ids.map(|i| g.point(i).unwrap());
        assert_eq!(p[0], Vector3::new(13.0, 13.0, 0.0));
        assert_eq!(p[1], Vector3::new(23.0, 13.0, 0.0));
        assert_eq!(p[2], Vector3::new(23.0, 23.0, 0.0));
        assert_eq!(p[3], Vector3::new(13.0, 23.0, 0.0));
        assert!(g.point(24).is_none());
    }

    #[test]
    fn aprilgrid_texture_has_black_borders_corner_squares_and_the_code() {
        let g = grid();
        let t = Target::AprilGrid(g);
        // Border of tag 0, the gap, a corner square, off the sheet.
        assert_eq!(t.reflectance(0.5, 5.0), Some(0.0));
        assert_eq!(t.reflectance(11.5, 5.0), Some(1.0));
        assert_eq!(t.reflectance(11.5, 11.5), Some(0.0));
        assert_eq!(t.reflectance(-1.5, -1.5), Some(0.0));
        assert_eq!(t.reflectance(-1.5, 5.0), Some(1.0));
        assert_eq!(t.reflectance(-20.0, 5.0), None);
        // The data cells of tag 0 reproduce its code (cell size 1).
        let code = tag36h11_code(0).unwrap();
        let mut read = 0u64;
        for row in 0..6 {
            for col in 0..6 {
                let (x, y) = (2.5 + col as f64, 7.5 - row as f64);
                if t.reflectance(x, y) == Some(1.0) {
                    read |= 1 << ((5 - row) * 6 + (5 - col));
                }
            }
        }
        assert_eq!(read, code);
    }
}
