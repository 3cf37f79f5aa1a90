//! Whether a fitted camera model can represent its lens where it matters: the radial mapping
//! must stay monotonic over the image and up to 10 % beyond the farthest observed corner, and
//! how far the corners reach is reported.
//!
//! ```text
//! pp = the principal point (the model's pinhole part, registry)
//! r_obs = the largest |uv − pp| of the observed corners
//! per azimuth φ (32 of them): R_φ = max(the image border along φ, 1.1 r_obs)
//!   walk the angle off the axis θ = 0.25°, 0.5°, … < 180°: r(θ) = |project(sin θ cos φ,
//!   sin θ sin φ, cos θ) − pp|; the mapping folds at the first θ where r decreases or the
//!   model stops projecting before r reaches R_φ
//! reach = r_obs / (the distance from pp to the farthest image corner)
//! ```
//! Checked on every calibration; a fold is a warning, the reach a note.

use nalgebra::{Vector2, Vector3};

use crate::camera::Camera;

/// Azimuths checked.
const AZIMUTHS: usize = 32;
/// Angle step, degrees.
const STEP_DEG: f64 = 0.25;
/// Below this reach the image corners count as not covered.
pub const COVERED: f64 = 0.9;

/// Where a mapping folds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fold {
    /// The angle off the optical axis, degrees.
    pub angle_deg: f64,
    /// Its distance from the principal point, pixels.
    pub radius_px: f64,
    /// Whether it lies inside the image (else within 10 % beyond the farthest corner).
    pub inside_image: bool,
}

/// The result of the check of one camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Validity {
    /// The first fold found (smallest radius), if any.
    pub fold: Option<Fold>,
    /// The farthest observed corner from the principal point, pixels.
    pub farthest_px: f64,
    /// The distance from the principal point to the farthest image corner, pixels.
    pub image_corner_px: f64,
}

impl Validity {
    /// `farthest_px / image_corner_px`.
    pub fn reach(&self) -> f64 {
        self.farthest_px / self.image_corner_px
    }
}

/// The distance from `pp` to the border of the `width × height` image along `dir`.
fn border_along(pp: &Vector2<f64>, dir: &Vector2<f64>, width: u32, height: u32) -> f64 {
    let (w, h) = (f64::from(width) - 1.0, f64::from(height) - 1.0);
    let mut t = f64::INFINITY;
    for (d, p, lo, hi) in [(dir.x, pp.x, 0.0, w), (dir.y, pp.y, 0.0, h)] {
        if d > 0.0 {
            t = t.min((hi - p) / d);
        } else if d < 0.0 {
            t = t.min((lo - p) / d);
        }
    }
    t.max(0.0)
}

/// Checks `camera` of a `width × height` image whose observed corners are `pixels`
/// (`None` when the model has no principal point to check from, e.g. `bal`).
pub fn check<'a>(
    camera: &Camera,
    width: u32,
    height: u32,
    pixels: impl Iterator<Item = &'a Vector2<f64>>,
) -> Option<Validity> {
    let part = camera.entry().pinhole_part?;
    let p = part(&camera.params(), &camera.constants());
    let pp = Vector2::new(p[2], p[3]);
    let farthest_px = pixels.map(|uv| (uv - pp).norm()).fold(0.0, f64::max);
    let (w, h) = (f64::from(width) - 1.0, f64::from(height) - 1.0);
    let image_corner_px = [(0.0, 0.0), (w, 0.0), (0.0, h), (w, h)]
        .iter()
        .map(|&(u, v)| (Vector2::new(u, v) - pp).norm())
        .fold(0.0, f64::max);
    let mut fold: Option<Fold> = None;
    for k in 0..AZIMUTHS {
        let phi = std::f64::consts::TAU * k as f64 / AZIMUTHS as f64;
        let dir = Vector2::new(phi.cos(), phi.sin());
        let border = border_along(&pp, &dir, width, height);
        let required = border.max(1.1 * farthest_px);
        let mut previous = (0.0_f64, 0.0_f64);
        let mut theta_deg = STEP_DEG;
        while theta_deg < 180.0 {
            let t = theta_deg.to_radians();
            let ray = Vector3::new(t.sin() * phi.cos(), t.sin() * phi.sin(), t.cos());
            let r = camera.project(&ray).map(|uv| (uv - pp).norm());
            match r {
                Some(r) if r > previous.1 => {
                    if r >= required {
                        break;
                    }
                    previous = (theta_deg, r);
                }
                _ => {
                    let here = Fold {
                        angle_deg: previous.0,
                        radius_px: previous.1,
                        inside_image: previous.1 < border,
                    };
                    if fold.is_none_or(|f| here.radius_px < f.radius_px) {
                        fold = Some(here);
                    }
                    break;
                }
            }
            theta_deg += STEP_DEG;
        }
    }
    Some(Validity {
        fold,
        farthest_px,
        image_corner_px,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_barrel_brown_folds_and_a_mild_one_does_not() {
        // k1 = −0.5, f = 900: x_d = x(1 − 0.5 x²) peaks at x = 0.816, 490 px from the centre.
        let folding = Camera::from_name_and_params(
            "brown",
            &[900.0, 900.0, 639.5, 479.5, -0.5, 0.0, 0.0, 0.0, 0.0],
            1280,
            960,
            None,
        )
        .unwrap();
        let corners = [Vector2::new(639.5 + 300.0, 479.5)];
        let v = check(&folding, 1280, 960, corners.iter()).unwrap();
        let fold = v.fold.unwrap();
        assert!(
            fold.inside_image && (fold.radius_px - 490.0).abs() < 5.0,
            "{fold:?}"
        );
        assert!((fold.angle_deg - 39.2).abs() < 0.5, "{fold:?}");
        assert!((v.farthest_px - 300.0).abs() < 1e-9);
        assert!((v.reach() - 300.0 / 639.5f64.hypot(479.5)).abs() < 1e-9);

        let mild = Camera::from_name_and_params(
            "brown",
            &[900.0, 900.0, 639.5, 479.5, -0.05, 0.0, 0.0, 0.0, 0.0],
            1280,
            960,
            None,
        )
        .unwrap();
        assert!(
            check(&mild, 1280, 960, corners.iter())
                .unwrap()
                .fold
                .is_none()
        );
        let kb4 = Camera::from_name_and_params(
            "kb4",
            &[190.0, 190.0, 319.5, 359.5, 0.0, 0.0, 0.0, 0.0],
            640,
            720,
            None,
        )
        .unwrap();
        let inside = [Vector2::new(600.0, 359.5)];
        assert!(check(&kb4, 640, 720, inside.iter()).unwrap().fold.is_none());
    }
}
