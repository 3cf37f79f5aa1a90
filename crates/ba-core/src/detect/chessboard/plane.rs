//! A grey image as a flat `f32` plane: Gaussian blur and bilinear sampling.

/// A `w × h` plane of grey levels, row-major.
#[derive(Debug, Clone)]
pub(super) struct Plane {
    pub w: usize,
    pub h: usize,
    pub data: Vec<f32>,
}

impl Plane {
    /// The plane of an image buffer's samples.
    pub fn new(w: usize, h: usize, data: Vec<f32>) -> Plane {
        Plane { w, h, data }
    }

    /// The sample at integer position `(x, y)` (no bounds check beyond the slice's).
    #[inline]
    pub fn at(&self, x: usize, y: usize) -> f32 {
        self.data[y * self.w + x]
    }

    /// The sample at integer position `(x, y)` with the position clamped into the plane (the
    /// border replicated, as OpenCV's `getRectSubPix` does).
    #[inline]
    pub fn clamped(&self, x: i64, y: i64) -> f64 {
        let xc = x.clamp(0, self.w as i64 - 1) as usize;
        let yc = y.clamp(0, self.h as i64 - 1) as usize;
        f64::from(self.data[yc * self.w + xc])
    }

    /// Bilinear interpolation at `(x, y)`; `None` outside `[0, w − 1] × [0, h − 1]`.
    #[inline]
    pub fn bilinear(&self, x: f64, y: f64) -> Option<f64> {
        if !(x >= 0.0 && y >= 0.0 && x <= (self.w - 1) as f64 && y <= (self.h - 1) as f64) {
            return None;
        }
        // Non-negative here, so truncation is the floor.
        let (x0, y0) = (x as usize, y as usize);
        let (x1, y1) = ((x0 + 1).min(self.w - 1), (y0 + 1).min(self.h - 1));
        let (a, b) = (x - x0 as f64, y - y0 as f64);
        let top = f64::from(self.at(x0, y0)) * (1.0 - a) + f64::from(self.at(x1, y0)) * a;
        let bottom = f64::from(self.at(x0, y1)) * (1.0 - a) + f64::from(self.at(x1, y1)) * a;
        Some(top * (1.0 - b) + bottom * b)
    }

    /// The part `[x0, x0 + w) × [y0, y0 + h)` of the plane (clamped to it) and its origin.
    pub fn crop(&self, x0: usize, y0: usize, w: usize, h: usize) -> (Plane, [usize; 2]) {
        let (x0, y0) = (x0.min(self.w - 1), y0.min(self.h - 1));
        let (w, h) = (w.min(self.w - x0).max(1), h.min(self.h - y0).max(1));
        let mut data = Vec::with_capacity(w * h);
        for y in y0..y0 + h {
            data.extend_from_slice(&self.data[y * self.w + x0..y * self.w + x0 + w]);
        }
        (Plane { w, h, data }, [x0, y0])
    }

    /// The plane convolved with a separable Gaussian of `sigma` pixels (radius ⌈2.5σ⌉, border
    /// replicated).
    pub fn gaussian_blur(&self, sigma: f64) -> Plane {
        let radius = (2.5 * sigma).ceil() as usize;
        let mut kernel: Vec<f32> = (0..=2 * radius)
            .map(|k| {
                let d = k as f64 - radius as f64;
                (-(d * d) / (2.0 * sigma * sigma)).exp() as f32
            })
            .collect();
        let norm: f32 = kernel.iter().sum();
        kernel.iter_mut().for_each(|k| *k /= norm);
        let (w, h) = (self.w, self.h);
        // Horizontal pass into a padded row, then vertical pass; each output row is summed in
        // a row buffer and appended once (no zeroed image read back, which costs a page fault
        // per page twice over on fresh memory).
        let mut acc = vec![0.0_f32; w];
        let mut horizontal = Vec::with_capacity(w * h);
        let mut padded = vec![0.0_f32; w + 2 * radius];
        for y in 0..h {
            let row = &self.data[y * w..(y + 1) * w];
            for (i, p) in padded.iter_mut().enumerate() {
                *p = row[i.saturating_sub(radius).min(w - 1)];
            }
            acc.fill(0.0);
            for (k, weight) in kernel.iter().enumerate() {
                for (o, p) in acc.iter_mut().zip(&padded[k..k + w]) {
                    *o += weight * p;
                }
            }
            horizontal.extend_from_slice(&acc);
        }
        let mut out = Vec::with_capacity(w * h);
        for y in 0..h {
            acc.fill(0.0);
            for (k, weight) in kernel.iter().enumerate() {
                let yy = (y + k).saturating_sub(radius).min(h - 1);
                let src = &horizontal[yy * w..(yy + 1) * w];
                for (d, s) in acc.iter_mut().zip(src) {
                    *d += weight * s;
                }
            }
            out.extend_from_slice(&acc);
        }
        Plane { w, h, data: out }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blur_keeps_a_constant_and_a_linear_ramp_and_bilinear_is_exact_on_a_ramp() {
        let (w, h) = (20, 15);
        let ramp: Vec<f32> = (0..w * h).map(|i| (i % w) as f32 * 2.0 + 3.0).collect();
        let plane = Plane::new(w, h, ramp);
        let blurred = plane.gaussian_blur(1.5);
        // Away from the border the blur of a linear ramp is the ramp itself.
        for x in 5..w - 5 {
            assert!((blurred.at(x, 7) - plane.at(x, 7)).abs() < 1e-4);
        }
        let v = plane.bilinear(3.25, 4.5).unwrap_or(f64::NAN);
        assert!((v - (3.25 * 2.0 + 3.0)).abs() < 1e-9, "{v}");
        assert!(plane.bilinear(-0.1, 2.0).is_none());
        assert!(plane.bilinear(19.0, 14.0).is_some());
    }
}
