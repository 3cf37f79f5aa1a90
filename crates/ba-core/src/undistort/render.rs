//! Checking undistortion on images: the chessboard renderer (now [`crate::sim::render`],
//! re-exported here), a sub-pixel corner locator and a line fit.
//!
//! ```text
//! corner:  an X-junction of straight edges is centrally symmetric about the corner, and so
//!          is its blur:  q = argmin Σ_d w_d (I(q + d) − I(q − d))²  over window offsets d,
//!          I the Gaussian-blurred (σ = 1 px) image, interpolated bicubically (Gauss–Newton)
//! line:    total least squares; residual = distance of each point to the line
//! ```
//! The board's layout is documented in [`crate::sim::render::target`].

use crate::detect::chessboard::subpix::catmull_rom;
use nalgebra::{Matrix2, Vector2};

pub use crate::sim::render::{Board, Gray16, gaussian_blur, render_chessboard};

/// Gaussian blur of the corner locator: σ and kernel radius (pixels).
const BLUR_SIGMA: f64 = 1.0;
const BLUR_RADIUS: i64 = 3;

/// Locates the chessboard corner near `guess` (within about a pixel) to sub-pixel precision
/// with a window of `±half_window` pixels; `None` when the window leaves the image or the
/// iteration fails. See the [module documentation](self).
pub fn refine_corner(
    image: &Gray16,
    guess: &Vector2<f64>,
    half_window: u32,
) -> Option<Vector2<f64>> {
    refine_symmetric_corner(
        |x, y| f64::from(image.get_pixel(x, y)[0]),
        image.width(),
        image.height(),
        guess,
        half_window,
    )
    .map(|(q, _)| q)
}

/// [`refine_corner`] on any grey image given by `pixel(x, y)` (`width × height`): the
/// X-junction near `guess` and the standard deviation of its position estimated from the fit
/// (`√(s²·λ_max(H⁻¹))`, `s² = cost/(N − 2)` the residual variance per unit weight, `H` the
/// Gauss–Newton normal matrix), in pixels.
pub fn refine_symmetric_corner(
    pixel: impl Fn(u32, u32) -> f64,
    width: u32,
    height: u32,
    guess: &Vector2<f64>,
    half_window: u32,
) -> Option<(Vector2<f64>, f64)> {
    if !(guess.x.is_finite() && guess.y.is_finite()) {
        return None;
    }
    // A blurred patch around the guess (the blur keeps the central symmetry and smooths the
    // objective); patch pixel (i, j) is image pixel (x0 + i, y0 + j).
    let reach = i64::from(half_window) + 2 * BLUR_RADIUS + 4;
    let (x0, y0) = (
        guess.x.round() as i64 - reach,
        guess.y.round() as i64 - reach,
    );
    let n = (2 * reach + 1) as usize;
    if x0 < 0 || y0 < 0 || x0 + n as i64 > i64::from(width) || y0 + n as i64 > i64::from(height) {
        return None;
    }
    let patch = blurred_patch(
        |i, j| pixel((x0 + i as i64) as u32, (y0 + j as i64) as u32),
        n,
    );
    let r = BLUR_RADIUS as usize;
    let lo = (r + 2) as f64;
    let hi = (n - r - 3) as f64;
    // Catmull–Rom bicubic value and gradient of the blurred patch at patch coordinates (x, y)
    // (bilinear interpolation would bias the corner by about 0.02 px with the sub-pixel phase).
    let sample = |x: f64, y: f64| -> Option<(f64, Vector2<f64>)> {
        if !(x >= lo && y >= lo && x < hi && y < hi) {
            return None;
        }
        let (i, j) = (x.floor() as usize, y.floor() as usize);
        let (wx, dwx) = catmull_rom(x - i as f64);
        let (wy, dwy) = catmull_rom(y - j as f64);
        let (mut value, mut dx, mut dy) = (0.0, 0.0, 0.0);
        for (m, (wym, dwym)) in wy.iter().zip(dwy).enumerate() {
            for (k, (wxk, dwxk)) in wx.iter().zip(dwx).enumerate() {
                let p = patch[(j + m - 1) * n + (i + k - 1)];
                value += wxk * wym * p;
                dx += dwxk * wym * p;
                dy += wxk * dwym * p;
            }
        }
        Some((value, Vector2::new(dx, dy)))
    };
    let offsets = symmetric_offsets(half_window);
    let origin = Vector2::new(x0 as f64, y0 as f64);
    let mut q = guess - origin;
    let mut lambda = 1e-3;
    let cost_at = |q: &Vector2<f64>| -> Option<(f64, Matrix2<f64>, Vector2<f64>)> {
        let (mut cost, mut h, mut g) = (0.0, Matrix2::zeros(), Vector2::zeros());
        for (d, w) in &offsets {
            let (va, ga) = sample(q.x + d.x, q.y + d.y)?;
            let (vb, gb) = sample(q.x - d.x, q.y - d.y)?;
            let res = va - vb;
            let jac = ga - gb;
            cost += w * res * res;
            h += jac * jac.transpose() * *w;
            g += jac * (w * res);
        }
        Some((cost, h, g))
    };
    let (mut cost, mut h, mut g) = cost_at(&q)?;
    for _ in 0..100 {
        let damped = h + Matrix2::from_diagonal(&h.diagonal()) * lambda;
        let step = -(damped.try_inverse()? * g);
        let next = q + step;
        match cost_at(&next) {
            Some((c, hn, gn)) if c <= cost => {
                q = next;
                (cost, h, g) = (c, hn, gn);
                lambda = (lambda * 0.1).max(1e-9);
                if step.norm() < 1e-7 {
                    break;
                }
            }
            _ => {
                lambda *= 10.0;
                if lambda > 1e8 {
                    break;
                }
            }
        }
    }
    let dof = (offsets.len() as f64 - 2.0).max(1.0);
    let cov_max = h.try_inverse()?.symmetric_eigenvalues().max() * cost / dof;
    Some((q + origin, cov_max.max(0.0).sqrt()))
}

/// The `n × n` patch `raw(i, j)` blurred by the Gaussian of [`BLUR_SIGMA`] (separable, radius
/// [`BLUR_RADIUS`]); the border of width `BLUR_RADIUS` is left 0.
fn blurred_patch(raw: impl Fn(usize, usize) -> f64, n: usize) -> Vec<f64> {
    let kernel: Vec<f64> = (-BLUR_RADIUS..=BLUR_RADIUS)
        .map(|k| (-(k * k) as f64 / (2.0 * BLUR_SIGMA * BLUR_SIGMA)).exp())
        .collect();
    let norm: f64 = kernel.iter().sum();
    let r = BLUR_RADIUS as usize;
    let mut rows = vec![0.0; n * n];
    for j in 0..n {
        for i in r..n - r {
            rows[j * n + i] = (0..kernel.len())
                .map(|k| kernel[k] * raw(i + k - r, j))
                .sum::<f64>()
                / norm;
        }
    }
    let mut patch = vec![0.0; n * n];
    for j in r..n - r {
        for i in r..n - r {
            patch[j * n + i] = (0..kernel.len())
                .map(|k| kernel[k] * rows[(j + k - r) * n + i])
                .sum::<f64>()
                / norm;
        }
    }
    patch
}

/// One offset `d` of each pair ±d (no 0) in the `(2·half_window + 1)²` window, with its
/// Gaussian weight (σ = half_window / 2).
fn symmetric_offsets(half_window: u32) -> Vec<(Vector2<f64>, f64)> {
    let hw = i64::from(half_window);
    let sigma = f64::from(half_window) / 2.0;
    let mut offsets = Vec::new();
    for dy in 0..=hw {
        for dx in -hw..=hw {
            // One of each pair ±d, no d = 0.
            if dy == 0 && dx <= 0 {
                continue;
            }
            let d = Vector2::new(dx as f64, dy as f64);
            offsets.push((d, (-d.norm_squared() / (2.0 * sigma * sigma)).exp()));
        }
    }
    offsets
}

/// The residuals (signed distances) of `points` to their total-least-squares line; empty for
/// fewer than two points.
pub fn line_fit_residuals(points: &[Vector2<f64>]) -> Vec<f64> {
    if points.len() < 2 {
        return Vec::new();
    }
    let centroid = points.iter().sum::<Vector2<f64>>() / points.len() as f64;
    let scatter: Matrix2<f64> = points
        .iter()
        .map(|p| (p - centroid) * (p - centroid).transpose())
        .sum();
    let eig = scatter.symmetric_eigen();
    let k = if eig.eigenvalues[0] <= eig.eigenvalues[1] {
        0
    } else {
        1
    };
    let normal: Vector2<f64> = eig.eigenvectors.column(k).into_owned();
    points.iter().map(|p| (p - centroid).dot(&normal)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Camera;
    use crate::geometry::Pose;
    use nalgebra::{UnitQuaternion, Vector3};

    #[test]
    fn corners_of_a_pinhole_render_are_found_to_a_hundredth_of_a_pixel() {
        let cam =
            Camera::from_name_and_params("pinhole", &[500.0, 500.0, 319.5, 239.5], 640, 480, None)
                .unwrap();
        let board = Board {
            rows: 6,
            cols: 8,
            spacing: 30.0,
        };
        let pose = Pose::new(
            UnitQuaternion::from_euler_angles(0.3, -0.25, 0.1),
            Vector3::new(-100.0, -70.0, 650.0),
        );
        let img = render_chessboard(&cam, &pose, &board, 640, 480, 8);
        let mut worst: f64 = 0.0;
        for r in 0..board.rows {
            for c in 0..board.cols {
                let truth = cam
                    .project(&pose.transform_point(&board.corner(r, c)))
                    .unwrap();
                let guess = truth + Vector2::new(0.7, -0.6);
                let found = refine_corner(&img, &guess, 8).unwrap();
                worst = worst.max((found - truth).norm());
            }
        }
        // What is left is the sampling of the render (aliasing), about 0.01 px.
        assert!(worst < 0.015, "worst corner error {worst} px");
    }

    #[test]
    fn line_fit_of_collinear_points_is_exact_and_of_a_bent_set_is_not() {
        let line: Vec<Vector2<f64>> = (0..8)
            .map(|i| Vector2::new(3.0 + 2.0 * f64::from(i), 1.0 - 0.5 * f64::from(i)))
            .collect();
        assert!(line_fit_residuals(&line).iter().all(|r| r.abs() < 1e-12));
        let bent: Vec<Vector2<f64>> = (0..8)
            .map(|i| {
                let x = f64::from(i);
                Vector2::new(x, 0.1 * (x - 3.5) * (x - 3.5))
            })
            .collect();
        let worst = line_fit_residuals(&bent)
            .iter()
            .fold(0.0_f64, |m, r| m.max(r.abs()));
        assert!(worst > 0.3, "{worst}");
    }
}
