//! The seed's model (Tordable 2009, §4.2–4.4 and §5): natural cubic splines through the camera
//! parameters at equally spaced frames, with the spline coefficients as the unknowns.
//!
//! This is bacal's *faithful reference* for that model. It is exact and small, and it does not
//! scale: use [`crate::BSplineTrajectory`] for real sequences. The pose layer on top of this
//! algebra is [`crate::NaturalSplineTrajectory`].
//!
//! # The model
//!
//! Frames are equally spaced; the seed numbers them `1..M` and places frame `j` at abscissa
//! `x = j`. In code frames are 0-based: frame `k` is the seed's frame `j = k + 1`, at *frame
//! coordinate* `s = k = x − 1`. Every camera parameter ("channel") is interpolated by its own
//! natural cubic spline with the same knots. On segment `j` (`x ∈ [j, j+1)`, `1 ≤ j ≤ M − 1`):
//!
//! ```text
//! S_j(x) = a_j + b_j (x − j) + c_j (x − j)² + d_j (x − j)³
//! ```
//!
//! The seed does not take the values at the frames as unknowns. It takes the first segment's
//! value and slope and the cubic coefficient of every segment but the last, and derives the
//! rest by *shooting* forward:
//!
//! ```text
//! unknowns per channel   a = a_1, b = b_1, d_1, …, d_{M−2}             (M numbers)
//! natural start          c_1 = 0                                         (S''(1) = 0)
//! C⁰, C¹, C² at x = j+1  a_{j+1} = a_j + b_j + c_j + d_j
//!                        b_{j+1} = b_j + 2c_j + 3d_j
//!                        c_{j+1} = c_j + 3d_j
//! natural end            d_{M−1} = −c_{M−1} / 3                          (S''(M) = 0)
//! frame values           p_j = a_j  (j ≤ M − 1),    p_M = a_{M−1} + b_{M−1} + c_{M−1} + d_{M−1}
//! ```
//!
//! (The seed's count in §4.3 garbles the conditions; its conclusion, M unknowns
//! `{a_1, b_1, d_1, …, d_{M−2}}` per channel, is right: the natural cubic splines on M knots
//! form an M-dimensional space, and this is a basis of it. §5.1 has two typos: the slope of the
//! second segment is `S'_{i,1}(2)`, not `S''`, and its linear term is `(x − 2)`, not `(x − 3)`.)
//! The frame values are linear in the coefficients, `p = W x` with a constant `M × M` matrix
//! `W` ([`NaturalSplineLayout::frame_weights`]); it is invertible, so the model can represent
//! any sequence of frame values exactly ([`NaturalSplineLayout::fit_channel`]).
//!
//! # Parameter count and coefficient layout
//!
//! With `C` channels the model has `C · M` coefficients. bacal's pose model
//! ([`crate::NaturalSplineTrajectory`]) uses `C = 7` channels, the `cam_from_world` array
//! `[qw, qx, qy, qz, tx, ty, tz]`. The seed uses `C = 8`: its translation is homogeneous,
//! `t = [t_1, t_2, t_3, t_4]`, normalised to `t_4 = 1` after every step, so the eighth spline
//! carries no degree of freedom and bacal drops it. Coefficients are stored
//! *coefficient-major*, as the seed's state vector in §5:
//!
//! ```text
//! [a^1 … a^C,  b^1 … b^C,  d_1^1 … d_1^C,  …,  d_{M−2}^1 … d_{M−2}^C]
//! index of (coefficient m, channel c) = m·C + c,   m = 0 (a), 1 (b), j + 1 (d_j)
//! ```
//!
//! The seed's §5 example, one point and three frames with 8 channels, has 3 coefficients
//! (`a, b, d_1`) per channel, `8 · 3 = 24` coefficients, and the state vector of §5 has
//! `4 + 24 = 28` entries (a homogeneous point); bacal's version has `3 + 7 · 3 = 24`.
//!
//! # Which coefficients each frame depends on
//!
//! Frame `k` (the seed's frame `k + 1`) depends on exactly this *prefix* of the coefficients
//! of each channel ([`NaturalSplineLayout::dependencies`]):
//!
//! ```text
//! frame 0               a                                   (1 coefficient per channel)
//! frame k, 1 ≤ k ≤ M−3  a, b, d_1, …, d_k                   (k + 2)
//! frames M−2 and M−1    a, b, d_1, …, d_{M−2}  — all of them (M)
//! ```
//!
//! The last two frames depend on every coefficient because the natural end condition
//! `d_{M−1} = −c_{M−1}/3` carries every `d_j` into the last segment. For the seed's three
//! frames: frame 1 depends on `a` only; frames 2 and 3 on `a, b, d_1`
//! (`p_1 = a`, `p_2 = a + b + d_1`, `p_3 = a + 2b + 6d_1`).
//!
//! # Cost: why this model is refused beyond a small size
//!
//! * **Density.** Coefficient `d_j` reaches every later frame. An observation in frame `k`
//!   has a Jacobian row with `C · dependency_count(k)` non-zero camera entries (`C·(k + 2)`
//!   in the middle of the sequence), and because the last two frames depend on everything the reduced camera system (after eliminating the points) is a
//!   *completely dense* `CM × CM` matrix: `8·(CM)²` bytes and `(CM)³/3` flops per
//!   factorisation, against a block-banded system for a spline with local support.
//! * **Conditioning.** The weight of `d_j` on a frame `r` frames later is
//!   `r³ − (r − 1)³ ≈ 3r²` (the shooting accumulates), so `W` is ill-conditioned. Measured
//!   2-norm condition numbers of `W`: 14 for `M = 3`, 1.7·10³ for `M = 10`, 2.6·10⁵ for
//!   `M = 50`, 2.1·10⁶ for `M = 100`, 1.7·10⁷ for `M = 200`, growing as `≈ 2.1·M³`. The normal
//!   equations square it: at `M = 100` about 5·10¹², leaving three or four significant digits
//!   in double precision; at `M = 200` about 3·10¹⁴, leaving one or two.
//!
//! So the layout refuses more than [`MAX_FRAMES`] frames or more than [`MAX_COEFFICIENTS`]
//! coefficients (frames × channels) with an [`Error::Invalid`] that says why.

use std::ops::Range;

use ba_core::{Error, Result};
use nalgebra::{DMatrix, DVector};

/// Largest number of frames of the reference model (conditioning; see the module doc).
pub const MAX_FRAMES: usize = 100;

/// Largest number of coefficients, frames × channels, of the reference model: the dense
/// reduced camera system is then at most 800 × 800 (5 MB, 1.7·10⁸ flops per factorisation).
pub const MAX_COEFFICIENTS: usize = 800;

/// One unknown of one channel's natural spline, named as in the seed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Coefficient {
    /// `a = a_1`, the value at the first frame.
    A,
    /// `b = b_1`, the slope at the first frame (per frame).
    B,
    /// `d_j`, the cubic coefficient of segment `j` (1-based as in the seed, `1 ≤ j ≤ M − 2`).
    D(usize),
}

impl Coefficient {
    /// Position `m` of this coefficient within a channel: `a` → 0, `b` → 1, `d_j` → `j + 1`.
    pub fn position(self) -> usize {
        match self {
            Coefficient::A => 0,
            Coefficient::B => 1,
            Coefficient::D(j) => j + 1,
        }
    }

    /// The coefficient at position `m` within a channel (inverse of [`Coefficient::position`]).
    pub fn at_position(m: usize) -> Coefficient {
        match m {
            0 => Coefficient::A,
            1 => Coefficient::B,
            m => Coefficient::D(m - 1),
        }
    }
}

/// The polynomial of one segment, `S_j(x) = a + b (x − j) + c (x − j)² + d (x − j)³`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SegmentPolynomial {
    /// Value at the segment start.
    pub a: f64,
    /// First derivative at the segment start.
    pub b: f64,
    /// Half the second derivative at the segment start.
    pub c: f64,
    /// One sixth of the (constant) third derivative.
    pub d: f64,
}

impl SegmentPolynomial {
    /// Value at local abscissa `h = x − j`.
    pub fn value(&self, h: f64) -> f64 {
        self.a + h * (self.b + h * (self.c + h * self.d))
    }

    /// First derivative at `h`.
    pub fn first_derivative(&self, h: f64) -> f64 {
        self.b + h * (2.0 * self.c + 3.0 * h * self.d)
    }

    /// Second derivative at `h`.
    pub fn second_derivative(&self, h: f64) -> f64 {
        2.0 * self.c + 6.0 * h * self.d
    }
}

/// The seed's natural-spline parametrisation for `M` frames and `C` channels: coefficient
/// layout, the frame weights `W`, and which coefficients each frame depends on.
#[derive(Debug, Clone, PartialEq)]
pub struct NaturalSplineLayout {
    frames: usize,
    channels: usize,
    /// Row-major `M × M`: `weights[k·M + m]` = ∂(value at frame k)/∂(coefficient m).
    weights: Vec<f64>,
}

impl NaturalSplineLayout {
    /// The layout for `frames` frames and `channels` channels.
    ///
    /// Errors for fewer than 2 frames, no channels, more than [`MAX_FRAMES`] frames or more
    /// than [`MAX_COEFFICIENTS`] coefficients.
    pub fn new(frames: usize, channels: usize) -> Result<Self> {
        if frames < 2 {
            return Err(Error::Invalid(format!(
                "a natural cubic spline needs at least 2 frames, got {frames}"
            )));
        }
        if channels == 0 {
            return Err(Error::Invalid(
                "a natural-spline trajectory needs at least one channel".into(),
            ));
        }
        let n = frames.saturating_mul(channels);
        if frames > MAX_FRAMES || n > MAX_COEFFICIENTS {
            return Err(Error::Invalid(format!(
                "the natural-spline reference model (seed 000 §4) is limited to {MAX_FRAMES} \
                 frames and {MAX_COEFFICIENTS} coefficients; {frames} frames × {channels} \
                 channels = {n} coefficients. Each coefficient reaches every later frame, so \
                 the reduced system is a dense {n} × {n} matrix, and its conditioning grows \
                 as M³ (≈ {:.1e} here, squared in the normal equations). Use the B-spline \
                 trajectory (local support, 4 control rotations and centres per time) instead",
                2.1 * (frames as f64).powi(3)
            )));
        }
        let m = frames;
        let mut weights = vec![0.0; m * m];
        let mut unit = vec![0.0; m];
        for col in 0..m {
            unit.fill(0.0);
            unit[col] = 1.0;
            let values = shoot_frame_values(&unit);
            for (k, v) in values.iter().enumerate() {
                weights[k * m + col] = *v;
            }
        }
        Ok(NaturalSplineLayout {
            frames,
            channels,
            weights,
        })
    }

    /// Number of frames `M`.
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// Number of channels `C`.
    pub fn channels(&self) -> usize {
        self.channels
    }

    /// Number of coefficients, `C · M`.
    pub fn n_coefficients(&self) -> usize {
        self.channels * self.frames
    }

    /// Index of `(coefficient, channel)` in the coefficient-major layout, `m·C + c`, or `None`
    /// when either is out of range.
    pub fn index(&self, coefficient: Coefficient, channel: usize) -> Option<usize> {
        let m = coefficient.position();
        let valid_d = !matches!(coefficient, Coefficient::D(j) if j == 0 || j + 2 > self.frames);
        (valid_d && m < self.frames && channel < self.channels)
            .then_some(m * self.channels + channel)
    }

    /// The `(coefficient, channel)` at `index` in the layout, or `None` past the end.
    pub fn coefficient_at(&self, index: usize) -> Option<(Coefficient, usize)> {
        (index < self.n_coefficients()).then(|| {
            (
                Coefficient::at_position(index / self.channels),
                index % self.channels,
            )
        })
    }

    /// Number of coefficients per channel that frame `k` depends on: 1 for frame 0, `k + 2`
    /// for `1 ≤ k ≤ M − 3`, `M` for the last two frames.
    pub fn dependency_count(&self, k: usize) -> Result<usize> {
        self.check_frame(k)?;
        Ok(if k == 0 { 1 } else { (k + 2).min(self.frames) })
    }

    /// The coefficients frame `k` depends on: the prefix `0 .. C · dependency_count(k)` of the
    /// coefficient-major layout.
    pub fn dependencies(&self, k: usize) -> Result<Range<usize>> {
        Ok(0..self.channels * self.dependency_count(k)?)
    }

    /// Row `k` of `W`: `∂ p_k / ∂ x_m` for the `M` coefficients `x` of one channel (the same
    /// for every channel). Entries past [`NaturalSplineLayout::dependency_count`] are zero.
    pub fn frame_weights(&self, k: usize) -> Result<&[f64]> {
        self.check_frame(k)?;
        Ok(&self.weights[k * self.frames..(k + 1) * self.frames])
    }

    /// The `M × M` matrix `W` (frame values = `W` · one channel's coefficients).
    pub fn weight_matrix(&self) -> DMatrix<f64> {
        DMatrix::from_row_slice(self.frames, self.frames, &self.weights)
    }

    /// One channel's coefficients `[a, b, d_1, …, d_{M−2}]` gathered from the
    /// coefficient-major vector `all`.
    pub fn channel(&self, all: &[f64], channel: usize) -> Result<Vec<f64>> {
        self.check_len(all)?;
        if channel >= self.channels {
            return Err(Error::Invalid(format!(
                "channel {channel} out of range (the layout has {})",
                self.channels
            )));
        }
        Ok((0..self.frames)
            .map(|m| all[m * self.channels + channel])
            .collect())
    }

    /// The value of every channel at frame `k`: `p_k^c = Σ_m W[k, m] · x[m·C + c]`.
    pub fn frame_values(&self, all: &[f64], k: usize) -> Result<Vec<f64>> {
        self.check_len(all)?;
        let w = self.frame_weights(k)?;
        let c = self.channels;
        let mut out = vec![0.0; c];
        for (m, wm) in w.iter().enumerate().take(self.dependency_count(k)?) {
            for (ch, o) in out.iter_mut().enumerate() {
                *o += wm * all[m * c + ch];
            }
        }
        Ok(out)
    }

    /// The `M − 1` segment polynomials of one channel with coefficients
    /// `[a, b, d_1, …, d_{M−2}]`, by the forward recursion of the module doc.
    pub fn segments(&self, channel_coefficients: &[f64]) -> Result<Vec<SegmentPolynomial>> {
        if channel_coefficients.len() != self.frames {
            return Err(Error::Invalid(format!(
                "a channel of a {}-frame natural spline has {} coefficients, got {}",
                self.frames,
                self.frames,
                channel_coefficients.len()
            )));
        }
        Ok(shoot_segments(channel_coefficients))
    }

    /// One channel's value at frame coordinate `s ∈ [0, M − 1]` (the seed's `x = s + 1`).
    pub fn value(&self, channel_coefficients: &[f64], s: f64) -> Result<f64> {
        let segments = self.segments(channel_coefficients)?;
        let last = (self.frames - 1) as f64;
        if !(0.0..=last).contains(&s) {
            return Err(Error::Invalid(format!(
                "frame coordinate {s} is outside [0, {last}]"
            )));
        }
        let j = (s.floor() as usize).min(segments.len() - 1);
        Ok(segments[j].value(s - j as f64))
    }

    /// The coefficients `x` of one channel whose spline passes through `values` at the frames
    /// (solves `W x = values`; the natural interpolating spline).
    pub fn fit_channel(&self, values: &[f64]) -> Result<Vec<f64>> {
        if values.len() != self.frames {
            return Err(Error::Invalid(format!(
                "{} frame values given for a {}-frame natural spline",
                values.len(),
                self.frames
            )));
        }
        let lu = self.weight_matrix().lu();
        let x = lu
            .solve(&DVector::from_column_slice(values))
            .ok_or_else(|| Error::Numerical("natural-spline weight matrix is singular".into()))?;
        Ok(x.iter().copied().collect())
    }

    fn check_frame(&self, k: usize) -> Result<()> {
        if k < self.frames {
            Ok(())
        } else {
            Err(Error::Invalid(format!(
                "frame {k} out of range (the natural spline has {} frames, 0-based)",
                self.frames
            )))
        }
    }

    fn check_len(&self, all: &[f64]) -> Result<()> {
        if all.len() == self.n_coefficients() {
            Ok(())
        } else {
            Err(Error::Invalid(format!(
                "{} coefficients given; {} frames × {} channels need {}",
                all.len(),
                self.frames,
                self.channels,
                self.n_coefficients()
            )))
        }
    }
}

/// Segment polynomials of one channel from `[a, b, d_1, …, d_{M−2}]` (`M = x.len() ≥ 2`).
fn shoot_segments(x: &[f64]) -> Vec<SegmentPolynomial> {
    let m = x.len();
    let mut out = Vec::with_capacity(m - 1);
    let (mut a, mut b, mut c) = (x[0], x[1], 0.0);
    for j in 1..m {
        // Segment j (1-based) is free up to j = M − 2; the last one is fixed by S''(M) = 0.
        let d = if j + 2 <= m { x[j + 1] } else { -c / 3.0 };
        out.push(SegmentPolynomial { a, b, c, d });
        (a, b, c) = (a + b + c + d, b + 2.0 * c + 3.0 * d, c + 3.0 * d);
    }
    out
}

/// Frame values `p_1..p_M` of one channel.
fn shoot_frame_values(x: &[f64]) -> Vec<f64> {
    let segments = shoot_segments(x);
    let mut values: Vec<f64> = segments.iter().map(|s| s.a).collect();
    if let Some(last) = segments.last() {
        values.push(last.value(1.0));
    }
    values
}

#[cfg(test)]
mod tests {
    use super::*;
    use ba_core::testing::{assert_dyn_jacobian_close, numeric_jacobian_dyn, rng};
    use rand::Rng;

    fn random_coefficients(r: &mut impl Rng, n: usize) -> Vec<f64> {
        (0..n).map(|_| r.random_range(-2.0..2.0)).collect()
    }

    #[test]
    fn seed_section_5_example() {
        // One point, three frames, the seed's 8 channels.
        let seed = NaturalSplineLayout::new(3, 8).unwrap();
        assert_eq!(seed.n_coefficients(), 24);
        assert_eq!(4 + seed.n_coefficients(), 28, "the seed's s has 28 entries");
        // The seed's state vector order: a_1..a_8, b_1..b_8, d_1..d_8.
        assert_eq!(seed.index(Coefficient::A, 0), Some(0));
        assert_eq!(seed.index(Coefficient::B, 0), Some(8));
        assert_eq!(seed.index(Coefficient::D(1), 7), Some(23));
        assert_eq!(
            seed.index(Coefficient::D(2), 0),
            None,
            "d_2 is not free for M = 3"
        );
        assert_eq!(seed.coefficient_at(17), Some((Coefficient::D(1), 1)));
        // Frame 1 depends on a only; frames 2 and 3 on a, b, d_1.
        assert_eq!(seed.dependencies(0).unwrap(), 0..8);
        assert_eq!(seed.dependencies(1).unwrap(), 0..24);
        assert_eq!(seed.dependencies(2).unwrap(), 0..24);
        // p_1 = a, p_2 = a + b + d, p_3 = a + 2b + 6d (§5.2, with its typo in the first block
        // corrected by §5.4, which uses P^1 = a).
        assert_eq!(seed.frame_weights(0).unwrap(), &[1.0, 0.0, 0.0]);
        assert_eq!(seed.frame_weights(1).unwrap(), &[1.0, 1.0, 1.0]);
        assert_eq!(seed.frame_weights(2).unwrap(), &[1.0, 2.0, 6.0]);
        // §5.1: the second segment is (a+b+d) + (b+3d)(x−2) + 3d(x−2)² − d(x−2)³.
        let (a, b, d) = (0.3, -1.2, 0.7);
        let s = seed.segments(&[a, b, d]).unwrap();
        assert_eq!(s[0], SegmentPolynomial { a, b, c: 0.0, d });
        let expect = [a + b + d, b + 3.0 * d, 3.0 * d, -d];
        for (got, want) in [s[1].a, s[1].b, s[1].c, s[1].d].iter().zip(expect) {
            assert!((got - want).abs() < 1e-15);
        }
        // bacal's 7 channels: 21 coefficients, a state of 3 + 21.
        let bacal = NaturalSplineLayout::new(3, 7).unwrap();
        assert_eq!(3 + bacal.n_coefficients(), 24);
    }

    #[test]
    fn dependencies_are_exactly_the_nonzero_weights() {
        for m in 2..=40 {
            let layout = NaturalSplineLayout::new(m, 7).unwrap();
            for k in 0..m {
                let w = layout.frame_weights(k).unwrap();
                let count = layout.dependency_count(k).unwrap();
                let expect = if k == 0 {
                    1
                } else if k + 2 >= m {
                    m
                } else {
                    k + 2
                };
                assert_eq!(count, expect, "M = {m}, frame {k}");
                for (j, wj) in w.iter().enumerate() {
                    assert_eq!(*wj != 0.0, j < count, "M = {m}, frame {k}, coefficient {j}");
                }
                assert_eq!(layout.dependencies(k).unwrap(), 0..7 * count);
            }
        }
    }

    #[test]
    fn splines_are_natural_and_c2() {
        let mut r = rng(21);
        for _ in 0..1000 {
            let m = r.random_range(2..30);
            let layout = NaturalSplineLayout::new(m, 1).unwrap();
            let x = random_coefficients(&mut r, m);
            let s = layout.segments(&x).unwrap();
            let scale = 1.0 + s.iter().map(|p| p.a.abs() + p.b.abs()).fold(0.0, f64::max);
            let tol = 1e-12 * scale;
            assert!(s[0].second_derivative(0.0).abs() <= tol);
            assert!(s[m - 2].second_derivative(1.0).abs() <= tol);
            for w in s.windows(2) {
                assert!((w[0].value(1.0) - w[1].value(0.0)).abs() <= tol);
                assert!((w[0].first_derivative(1.0) - w[1].first_derivative(0.0)).abs() <= tol);
                assert!((w[0].second_derivative(1.0) - w[1].second_derivative(0.0)).abs() <= tol);
            }
            for (k, v) in shoot_frame_values(&x).iter().enumerate() {
                let at = layout.value(&x, k as f64).unwrap();
                assert!((v - at).abs() <= tol, "frame {k}");
            }
        }
    }

    #[test]
    fn fit_channel_interpolates_and_round_trips() {
        let mut r = rng(22);
        for _ in 0..200 {
            let m = r.random_range(2..60);
            let layout = NaturalSplineLayout::new(m, 1).unwrap();
            let values = random_coefficients(&mut r, m);
            let x = layout.fit_channel(&values).unwrap();
            let back = shoot_frame_values(&x);
            for (a, b) in values.iter().zip(&back) {
                assert!((a - b).abs() < 1e-9, "M = {m}: {a} vs {b}");
            }
        }
    }

    #[test]
    fn frame_values_jacobian_is_the_weight_row() {
        let mut r = rng(23);
        for _ in 0..1000 {
            let m = r.random_range(2..20);
            let c = r.random_range(1..9);
            let layout = NaturalSplineLayout::new(m, c).unwrap();
            let k = r.random_range(0..m);
            let x = DVector::from_vec(random_coefficients(&mut r, m * c));
            let f =
                |x: &DVector<f64>| DVector::from_vec(layout.frame_values(x.as_slice(), k).unwrap());
            let w = layout.frame_weights(k).unwrap();
            let analytic =
                DMatrix::from_fn(c, m * c, |ch, i| if i % c == ch { w[i / c] } else { 0.0 });
            let numeric = numeric_jacobian_dyn(f, &x);
            assert_dyn_jacobian_close(&analytic, &numeric, 1e-6, 1e-9, "frame values");
        }
    }

    #[test]
    fn conditioning_grows_as_stated() {
        // The module doc quotes these condition numbers; keep them honest.
        for (m, low, high) in [
            (3, 13.0, 15.0),
            (10, 1.6e3, 1.8e3),
            (50, 2.5e5, 2.7e5),
            (100, 2.0e6, 2.2e6),
        ] {
            let layout = NaturalSplineLayout::new(m, 1).unwrap();
            let sv = layout.weight_matrix().singular_values();
            let cond = sv.max() / sv.min();
            assert!((low..high).contains(&cond), "M = {m}: cond = {cond:e}");
        }
    }

    #[test]
    fn oversized_models_are_refused_with_a_reason() {
        let err = NaturalSplineLayout::new(MAX_FRAMES + 1, 1)
            .unwrap_err()
            .to_string();
        assert!(err.contains("dense") && err.contains("B-spline"), "{err}");
        let err = NaturalSplineLayout::new(MAX_FRAMES, 9)
            .unwrap_err()
            .to_string();
        assert!(err.contains("900 coefficients"), "{err}");
        assert!(NaturalSplineLayout::new(MAX_FRAMES, 8).is_ok());
        assert!(NaturalSplineLayout::new(1, 7).is_err());
        assert!(NaturalSplineLayout::new(3, 0).is_err());
    }

    #[test]
    fn out_of_range_requests_are_errors() {
        let layout = NaturalSplineLayout::new(4, 7).unwrap();
        assert!(layout.frame_weights(4).is_err());
        assert!(layout.dependencies(4).is_err());
        assert!(layout.frame_values(&[0.0; 27], 0).is_err());
        assert!(layout.channel(&[0.0; 28], 7).is_err());
        assert!(layout.value(&[0.0; 4], 3.5).is_err());
        assert!(layout.value(&[0.0; 4], -0.1).is_err());
        assert!(layout.fit_channel(&[0.0; 3]).is_err());
        assert_eq!(layout.coefficient_at(28), None);
    }
}
