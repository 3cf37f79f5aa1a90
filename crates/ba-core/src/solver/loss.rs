//! Robust losses `ρ(s)` of the squared whitened residual norm `s = ‖r/σ‖²`, and the Triggs
//! correction that turns them into a reweighted least-squares problem (as Ceres's `Corrector`).
//!
//! With scale `a` and `b = a²` (Ceres's definitions, so costs compare one to one):
//! ```text
//! trivial   ρ = s
//! huber     ρ = s                 if s ≤ b,   2a√s − b            otherwise
//! soft-L1   ρ = 2b(√(1 + s/b) − 1)
//! cauchy    ρ = b·ln(1 + s/b)
//! tukey     ρ = b/3·(1 − (1 − s/b)³)  if s ≤ b,   b/3              otherwise
//! ```
//! The cost is `½ Σ ρ(s_i)`. For the Gauss–Newton model the engine replaces the residual and
//! Jacobian by
//! ```text
//! r̃ = √ρ' / (1 − α) · r,     J̃ = √ρ' · (I − α rrᵀ/s) · J,     α = 1 − √(1 + 2sρ''/ρ')
//! ```
//! when `ρ'' > 0` and `s > 0`, else `r̃ = √ρ' r`, `J̃ = √ρ' J` (Ceres's choice: for the
//! non-convex branch the correction could make the model indefinite). Then `J̃ᵀr̃ = ρ' Jᵀr`, the
//! true gradient, and `J̃ᵀJ̃` is the Triggs et al. (2000) approximation of the Hessian.
//!
//! An observation counts as *down-weighted* when `s > b`: outside the quadratic core of the
//! loss (for Tukey: rejected entirely).

// Index loops over small dense blocks read like the formulas they implement.
#![allow(clippy::needless_range_loop)]

use crate::{Error, Result};

/// The shape of a robust loss.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum LossKind {
    /// `ρ(s) = s`: plain least squares.
    Trivial,
    /// Quadratic core, linear tails.
    Huber,
    /// Smooth approximation of the L1 norm.
    SoftL1,
    /// Logarithmic tails.
    Cauchy,
    /// Redescending: residuals beyond the scale have no influence.
    Tukey,
}

impl LossKind {
    /// The name used on the command line and in JSON summaries.
    pub fn name(self) -> &'static str {
        match self {
            LossKind::Trivial => "trivial",
            LossKind::Huber => "huber",
            LossKind::SoftL1 => "soft_l1",
            LossKind::Cauchy => "cauchy",
            LossKind::Tukey => "tukey",
        }
    }
}

/// A robust loss with its scale `a` (in units of σ: a residual of `a·σ` is where it bends).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Loss {
    /// Its shape.
    pub kind: LossKind,
    /// The scale `a > 0`; ignored by [`LossKind::Trivial`].
    pub scale: f64,
}

impl Default for Loss {
    fn default() -> Self {
        Loss::TRIVIAL
    }
}

impl Loss {
    /// Plain least squares.
    pub const TRIVIAL: Loss = Loss {
        kind: LossKind::Trivial,
        scale: 1.0,
    };

    /// The default scale of `tukey`: Tukey's biweight constant (95 % efficiency on Gaussian
    /// residuals). With a scale of 1 a redescending loss gives no weight to 61 % of Gaussian
    /// 2-D residuals (`P(χ²₂ > 1) = e^{−1/2}`).
    pub const TUKEY_SCALE: f64 = 4.685;

    /// A loss of `kind` with scale `scale`; the scale must be finite and positive.
    pub fn try_new(kind: LossKind, scale: f64) -> Result<Self> {
        if !(scale.is_finite() && scale > 0.0) {
            return Err(Error::Invalid(format!(
                "loss scale must be finite and positive, got {scale}"
            )));
        }
        Ok(Loss { kind, scale })
    }

    /// Parses `name` or `name:scale` (`huber:1`, `cauchy:2.5`, `trivial`); the scale defaults
    /// to 1, and to [`Loss::TUKEY_SCALE`] for `tukey`.
    pub fn parse(text: &str) -> Result<Self> {
        let (name, scale) = match text.split_once(':') {
            Some((n, s)) => {
                let scale = s.trim().parse::<f64>().map_err(|_| {
                    Error::invalid_argument(
                        format!("loss `{text}`"),
                        format!("scale `{s}` is not a number"),
                    )
                })?;
                (n.trim(), Some(scale))
            }
            None => (text.trim(), None),
        };
        let kind = match name.to_ascii_lowercase().replace('-', "_").as_str() {
            "trivial" | "none" | "l2" => LossKind::Trivial,
            "huber" => LossKind::Huber,
            "soft_l1" | "softl1" => LossKind::SoftL1,
            "cauchy" => LossKind::Cauchy,
            "tukey" => LossKind::Tukey,
            _ => {
                return Err(Error::Invalid(format!(
                    "unknown loss `{name}` (expected trivial, huber, soft_l1, cauchy or tukey)"
                )));
            }
        };
        let scale = match (scale, kind) {
            (Some(scale), _) => scale,
            (None, LossKind::Tukey) => Loss::TUKEY_SCALE,
            (None, _) => 1.0,
        };
        Loss::try_new(kind, scale)
    }

    /// `[ρ(s), ρ'(s), ρ''(s)]`.
    pub fn evaluate(&self, s: f64) -> [f64; 3] {
        let b = self.scale * self.scale;
        match self.kind {
            LossKind::Trivial => [s, 1.0, 0.0],
            LossKind::Huber => {
                if s > b {
                    let r = s.sqrt();
                    let rho1 = self.scale / r;
                    [2.0 * self.scale * r - b, rho1, -rho1 / (2.0 * s)]
                } else {
                    [s, 1.0, 0.0]
                }
            }
            LossKind::SoftL1 => {
                let sum = 1.0 + s / b;
                let tmp = sum.sqrt();
                [2.0 * b * (tmp - 1.0), 1.0 / tmp, -0.5 / (b * sum * tmp)]
            }
            LossKind::Cauchy => {
                let sum = 1.0 + s / b;
                let inv = 1.0 / sum;
                [b * sum.ln(), inv, -inv * inv / b]
            }
            LossKind::Tukey => {
                if s <= b {
                    let v = 1.0 - s / b;
                    [b / 3.0 * (1.0 - v * v * v), v * v, -2.0 * v / b]
                } else {
                    [b / 3.0, 0.0, 0.0]
                }
            }
        }
    }

    /// Whether `s` lies outside the quadratic core (see the module doc).
    pub fn downweights(&self, s: f64) -> bool {
        self.kind != LossKind::Trivial && s > self.scale * self.scale
    }
}

/// The Triggs correction for one residual (module doc).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Corrector {
    sqrt_rho1: f64,
    residual_scaling: f64,
    alpha_sq_norm: f64,
}

impl Corrector {
    /// The correction at squared norm `s` with `rho = [ρ, ρ', ρ'']`.
    pub(crate) fn new(s: f64, rho: &[f64; 3]) -> Self {
        let sqrt_rho1 = rho[1].sqrt();
        if s == 0.0 || rho[2] <= 0.0 {
            return Corrector {
                sqrt_rho1,
                residual_scaling: sqrt_rho1,
                alpha_sq_norm: 0.0,
            };
        }
        let d = 1.0 + 2.0 * s * rho[2] / rho[1];
        let alpha = 1.0 - d.sqrt();
        Corrector {
            sqrt_rho1,
            residual_scaling: sqrt_rho1 / (1.0 - alpha),
            alpha_sq_norm: alpha / s,
        }
    }

    /// Whether the correction is the identity (trivial loss in its quadratic region).
    pub(crate) fn is_identity(&self) -> bool {
        self.sqrt_rho1 == 1.0 && self.alpha_sq_norm == 0.0
    }

    /// Corrects the Jacobian columns `jac` (row-major `r.len() × cols`) in place, using the
    /// *uncorrected* residual `r`.
    pub(crate) fn correct_jacobian(&self, r: &[f64], jac: &mut [f64], cols: usize) {
        let m = r.len();
        if self.alpha_sq_norm == 0.0 {
            for v in jac.iter_mut() {
                *v *= self.sqrt_rho1;
            }
            return;
        }
        for c in 0..cols {
            let mut rtj = 0.0;
            for i in 0..m {
                rtj += r[i] * jac[i * cols + c];
            }
            for i in 0..m {
                let v = &mut jac[i * cols + c];
                *v = self.sqrt_rho1 * (*v - self.alpha_sq_norm * r[i] * rtj);
            }
        }
    }

    /// Corrects the residual in place.
    pub(crate) fn correct_residual(&self, r: &mut [f64]) {
        for v in r.iter_mut() {
            *v *= self.residual_scaling;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::{assert_jacobian_close, numeric_jacobian};
    use nalgebra::{SMatrix, SVector, Vector1};

    const KINDS: [LossKind; 5] = [
        LossKind::Trivial,
        LossKind::Huber,
        LossKind::SoftL1,
        LossKind::Cauchy,
        LossKind::Tukey,
    ];

    #[test]
    fn derivatives_match_finite_differences() {
        for kind in KINDS {
            let loss = Loss::try_new(kind, 1.7).unwrap();
            // Avoid the kinks of Huber and Tukey at s = b.
            for s in [0.01, 0.5, 2.0, 2.8, 3.0, 10.0, 100.0] {
                let x = Vector1::new(s);
                let d1 =
                    numeric_jacobian(|x: &Vector1<f64>| Vector1::new(loss.evaluate(x[0])[0]), &x);
                let d2 =
                    numeric_jacobian(|x: &Vector1<f64>| Vector1::new(loss.evaluate(x[0])[1]), &x);
                let rho = loss.evaluate(s);
                assert_jacobian_close(&Vector1::new(rho[1]), &d1, 1e-6, 1e-9, kind.name());
                assert_jacobian_close(&Vector1::new(rho[2]), &d2, 1e-6, 1e-9, kind.name());
            }
        }
    }

    #[test]
    fn losses_are_quadratic_near_zero() {
        for kind in KINDS {
            let loss = Loss::try_new(kind, 2.0).unwrap();
            let rho = loss.evaluate(1e-8);
            assert!((rho[0] - 1e-8).abs() < 1e-14, "{}", kind.name());
            assert!((rho[1] - 1.0).abs() < 1e-8, "{}", kind.name());
        }
    }

    #[test]
    fn corrected_gradient_is_the_true_gradient() {
        // J̃ᵀ r̃ = ρ' Jᵀ r for any residual and Jacobian.
        let r = [1.3, -2.1];
        let jac = SMatrix::<f64, 2, 3>::new(0.3, -1.0, 2.0, 0.7, 0.1, -0.4);
        for kind in KINDS {
            let loss = Loss::try_new(kind, 1.0).unwrap();
            let s = r[0] * r[0] + r[1] * r[1];
            let rho = loss.evaluate(s);
            let c = Corrector::new(s, &rho);
            let mut j_rm: Vec<f64> = (0..6).map(|k| jac[(k / 3, k % 3)]).collect();
            c.correct_jacobian(&r, &mut j_rm, 3);
            let mut rc = r;
            c.correct_residual(&mut rc);
            for col in 0..3 {
                let g: f64 = (0..2).map(|i| j_rm[i * 3 + col] * rc[i]).sum();
                let expect: f64 = rho[1] * (0..2).map(|i| jac[(i, col)] * r[i]).sum::<f64>();
                assert!((g - expect).abs() < 1e-12, "{} {g} {expect}", kind.name());
            }
        }
    }

    #[test]
    fn corrected_model_has_the_true_hessian_along_r() {
        // For ρ'' > 0 (never here) or the identity case the check is trivial; the Triggs
        // matrix must equal ρ' JᵀJ + 2ρ'' JᵀrrᵀJ projected along r when α is real. Use a
        // convex synthetic ρ to exercise the α ≠ 0 branch.
        let r = SVector::<f64, 2>::new(0.8, -0.6);
        let s = r.norm_squared();
        let rho = [0.0, 0.5, 0.2];
        let c = Corrector::new(s, &rho);
        let jac = SMatrix::<f64, 2, 2>::identity();
        let mut j_rm = vec![1.0, 0.0, 0.0, 1.0];
        c.correct_jacobian(r.as_slice(), &mut j_rm, 2);
        let jt = SMatrix::<f64, 2, 2>::from_row_slice(&j_rm);
        let h = jt.transpose() * jt;
        let expect = jac.transpose()
            * (rho[1] * SMatrix::<f64, 2, 2>::identity() + 2.0 * rho[2] * r * r.transpose())
            * jac;
        assert!((h - expect).norm() < 1e-12, "{h} {expect}");
    }

    #[test]
    fn parse_names_and_scales() {
        assert_eq!(Loss::parse("huber:1").unwrap().kind, LossKind::Huber);
        assert_eq!(Loss::parse("cauchy:2.5").unwrap().scale, 2.5);
        assert_eq!(Loss::parse("huber").unwrap().scale, 1.0);
        assert_eq!(Loss::parse("tukey").unwrap().scale, Loss::TUKEY_SCALE);
        assert_eq!(Loss::parse("tukey:2").unwrap().scale, 2.0);
        assert!(Loss::parse("tukey:nan").is_err());
        assert_eq!(Loss::parse("soft-l1").unwrap().kind, LossKind::SoftL1);
        assert!(Loss::parse("huber:-1").is_err());
        assert!(Loss::parse("bogus").is_err());
        assert!(Loss::parse("huber:x").is_err());
    }
}
