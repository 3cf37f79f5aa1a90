//! Corner candidates: the saddle points of the blurred image.
//!
//! ```text
//! S(x) = I_xy² − I_xx · I_yy          (−det of the Hessian of the σ-blurred image I)
//! ```
//! Near a chessboard corner the blurred image is `I ≈ c (n₁·x)(n₂·x)`, the product of the two
//! edges' signed distances, so its Hessian `c (n₁n₂ᵀ + n₂n₁ᵀ)` is indefinite and `S > 0`;
//! along a straight edge the Hessian has rank one (`S ≈ 0`) and at a blob it is definite
//! (`S < 0`). Candidates are the local maxima of `S` over a 5×5 neighbourhood above a small
//! fraction of the strongest response, located to sub-pixel by a parabola through the peak
//! and its neighbours. They are only candidates: [`super::junction`] checks each one.

use super::plane::Plane;

/// A local maximum of the saddle response.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Peak {
    /// Sub-pixel position `[u, v]`.
    pub uv: [f64; 2],
    /// The saddle response there.
    pub response: f32,
}

/// The saddle response of `blurred` (zero on a 1-pixel border).
pub(super) fn saddle_response(blurred: &Plane) -> Plane {
    let (w, h) = (blurred.w, blurred.h);
    let mut s = vec![0.0_f32; w * h];
    let d = &blurred.data;
    for y in 1..h.saturating_sub(1) {
        let (up, mid, down) = ((y - 1) * w, y * w, (y + 1) * w);
        for x in 1..w - 1 {
            let c = d[mid + x];
            let ixx = d[mid + x + 1] - 2.0 * c + d[mid + x - 1];
            let iyy = d[down + x] - 2.0 * c + d[up + x];
            let ixy = 0.25 * (d[down + x + 1] - d[down + x - 1] - d[up + x + 1] + d[up + x - 1]);
            s[mid + x] = ixy * ixy - ixx * iyy;
        }
    }
    Plane::new(w, h, s)
}

/// The local maxima of `response` (5×5 neighbourhood, ties broken by position) above
/// `relative_threshold` times the strongest and above `absolute_threshold`, at most
/// `max_count` of them, strongest first.
pub(super) fn peaks(
    response: &Plane,
    relative_threshold: f32,
    absolute_threshold: f32,
    max_count: usize,
) -> Vec<Peak> {
    let (w, h) = (response.w, response.h);
    if w < 7 || h < 7 {
        return Vec::new();
    }
    let max = response.data.iter().copied().fold(0.0_f32, f32::max);
    if max <= 0.0 {
        return Vec::new();
    }
    let threshold = (max * relative_threshold).max(absolute_threshold);
    let s = &response.data;
    let mut out = Vec::new();
    for y in 3..h - 3 {
        for x in 3..w - 3 {
            let c = s[y * w + x];
            if c <= threshold
                || c < s[y * w + x - 1]
                || c < s[y * w + x + 1]
                || c < s[(y - 1) * w + x]
                || c < s[(y + 1) * w + x]
            {
                continue;
            }
            let mut is_max = true;
            'window: for dy in 0..5 {
                let row = (y + dy - 2) * w;
                for dx in 0..5 {
                    let (xx, idx) = (x + dx - 2, row + x + dx - 2);
                    if idx == y * w + x {
                        continue;
                    }
                    let v = s[idx];
                    // Strictly greater wins; equal values: the earlier position wins.
                    if v > c || (v == c && (row / w, xx) < (y, x)) {
                        is_max = false;
                        break 'window;
                    }
                }
            }
            if !is_max {
                continue;
            }
            let offset = |a: f32, b: f32| -> f64 {
                let denom = f64::from(a - 2.0 * c + b);
                if denom < 0.0 {
                    (0.5 * f64::from(a - b) / denom).clamp(-0.5, 0.5)
                } else {
                    0.0
                }
            };
            let dx = offset(s[y * w + x - 1], s[y * w + x + 1]);
            let dy = offset(s[(y - 1) * w + x], s[(y + 1) * w + x]);
            out.push(Peak {
                uv: [x as f64 + dx, y as f64 + dy],
                response: c,
            });
        }
    }
    out.sort_by(|a, b| b.response.total_cmp(&a.response));
    out.truncate(max_count);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An ideal X-junction at `(cx, cy)` (edges along the axes) of contrast ±100 about 128.
    fn junction(w: usize, h: usize, cx: f64, cy: f64) -> Plane {
        let mut data = vec![0.0_f32; w * h];
        for y in 0..h {
            for x in 0..w {
                let (a, b) = (x as f64 - cx, y as f64 - cy);
                let s = (a.tanh() * b.tanh()) as f32;
                data[y * w + x] = 128.0 + 100.0 * s;
            }
        }
        Plane::new(w, h, data)
    }

    #[test]
    fn the_saddle_of_an_x_junction_is_the_strongest_peak_and_lies_at_the_junction() {
        let plane = junction(31, 29, 15.3, 13.6).gaussian_blur(1.5);
        let found = peaks(&saddle_response(&plane), 0.01, 0.0, 10);
        let best = found.first().map(|p| p.uv).unwrap_or([f64::NAN; 2]);
        assert!(
            (best[0] - 15.3).abs() < 0.3 && (best[1] - 13.6).abs() < 0.3,
            "{best:?}"
        );
    }

    #[test]
    fn an_edge_or_a_flat_image_gives_no_strong_saddle() {
        let (w, h) = (30, 30);
        let edge: Vec<f32> = (0..w * h)
            .map(|i| if i % w < 15 { 20.0 } else { 220.0 })
            .collect();
        let s = saddle_response(&Plane::new(w, h, edge).gaussian_blur(1.5));
        let max = s.data.iter().copied().fold(0.0_f32, f32::max);
        let corner_max = saddle_response(&junction(w, h, 15.0, 15.0).gaussian_blur(1.5))
            .data
            .iter()
            .copied()
            .fold(0.0_f32, f32::max);
        assert!(max < 1e-3 * corner_max, "edge {max} vs corner {corner_max}");
        assert!(peaks(&Plane::new(w, h, vec![7.0; w * h]), 0.01, 0.0, 10).is_empty());
    }
}
