//! A minimal equidistant fisheye projection for the renderer (`r = f·θ`).
//!
//! ```text
//! project:    p = (X, Y, Z),  θ = atan2(√(X² + Y²), Z),  φ = atan2(Y, X)
//!             u = cx + fx·θ·cos φ,   v = cy + fy·θ·sin φ
//! unproject:  (a, b) = ((u − cx)/fx, (v − cy)/fy),  θ = √(a² + b²)
//!             ray = (sin θ · a/θ, sin θ · b/θ, cos θ)        (θ < π)
//! ```
//! This is the `k = 0` case of the Kannala–Brandt model (OpenCV's `fisheye` with all `kᵢ = 0`);
//! it sees beyond 180° (θ up to π). ba-core has no fisheye camera model yet, so this lives here,
//! for rendering test images only: it is not a calibration model (no Jacobians, no parameters
//! in files).

use nalgebra::{Vector2, Vector3};

/// An equidistant fisheye camera `[fx, fy, cx, cy]`: image radius proportional to the angle
/// from the optical axis. See the [module documentation](self).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Equidistant {
    /// Focal lengths (pixels per radian).
    pub fx: f64,
    /// See `fx`.
    pub fy: f64,
    /// Principal point (pixels).
    pub cx: f64,
    /// See `cx`.
    pub cy: f64,
}

impl Equidistant {
    /// The pixel of camera-frame point `p`; `None` at the origin or straight behind the camera.
    pub fn project(&self, p: &Vector3<f64>) -> Option<Vector2<f64>> {
        let rho = p.x.hypot(p.y);
        let theta = rho.atan2(p.z);
        if !(theta.is_finite() && theta < std::f64::consts::PI) || p.norm() == 0.0 {
            return None;
        }
        // θ/ρ → 1/Z on the axis.
        let scale = if rho > 1e-12 * p.z.abs() {
            theta / rho
        } else {
            1.0 / p.z
        };
        Some(Vector2::new(
            self.cx + self.fx * scale * p.x,
            self.cy + self.fy * scale * p.y,
        ))
    }

    /// The unit ray of pixel `uv`; `None` beyond θ = π (outside the image circle of 360°).
    pub fn unproject(&self, uv: &Vector2<f64>) -> Option<Vector3<f64>> {
        let a = (uv.x - self.cx) / self.fx;
        let b = (uv.y - self.cy) / self.fy;
        let theta = a.hypot(b);
        if !(theta.is_finite() && theta < std::f64::consts::PI) {
            return None;
        }
        // sin θ / θ → 1 on the axis.
        let s = if theta > 1e-12 {
            theta.sin() / theta
        } else {
            1.0
        };
        Some(Vector3::new(s * a, s * b, theta.cos()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn equidistant_round_trips_and_puts_the_angle_on_the_radius() {
        let cam = Equidistant {
            fx: 300.0,
            fy: 310.0,
            cx: 320.0,
            cy: 240.0,
        };
        for p in [
            Vector3::new(0.0, 0.0, 2.0),
            Vector3::new(0.3, -0.2, 1.0),
            Vector3::new(1.0, 0.5, 0.0),
            Vector3::new(-1.0, 0.2, -0.5),
        ] {
            let uv = cam.project(&p).unwrap();
            let ray = cam.unproject(&uv).unwrap();
            assert!((ray - p.normalize()).norm() < 1e-12, "{p:?}");
        }
        // 90° off axis along x: u = cx + fx·π/2.
        let uv = cam.project(&Vector3::new(1.0, 0.0, 0.0)).unwrap();
        assert!((uv.x - (320.0 + 300.0 * std::f64::consts::FRAC_PI_2)).abs() < 1e-9);
    }
}
