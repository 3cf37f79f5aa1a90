//! Non-linear refinement of a triangulated point: Levenberg–Marquardt on its 3 rig-frame
//! coordinates, minimising the squared reprojection error in pixels weighted by `1/σ²`.
//!
//! ```text
//! cost(X) = ½ Σ_i |r_i(X)|²,    r_i = (π_i(R_i X + t_i) − uv_i)/σ_i,   J_i = dr_i/dX = duv_dp R_i / σ_i
//! H = Σ J_iᵀ J_i,   g = Σ J_iᵀ r_i,   (H + λ diag(H)) δ = −g,   X ← X + δ   if the cost drops
//! ```
//! A rejected step (higher cost, or a point some camera cannot project) multiplies `λ` by 10
//! and an accepted one divides it by 10. The iteration stops when `|g|_∞ ≤ gradient_tolerance`
//! (gradient of the dimensionless cost, in units of 1/length), when an accepted step satisfies
//! `|δ| ≤ step_tolerance · (|X| + step_tolerance)`, or after `max_iterations` Jacobian
//! evaluations. Not converging is reported in [`Refinement::termination`], not as an error.
//! The Jacobians are the camera model's analytic ones (see [`super::observation`]).

use nalgebra::{Matrix3, Vector3};

use super::observation::{Observation, TriangulationCamera};
use crate::{Error, Result};

/// Options of [`refine`]; [`RefineOptions::validate`] checks them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RefineOptions {
    /// Largest number of iterations (Jacobian evaluations); at least 1.
    pub max_iterations: usize,
    /// Stop when an accepted step has `|δ| ≤ step_tolerance · (|X| + step_tolerance)`;
    /// finite and ≥ 0.
    pub step_tolerance: f64,
    /// Stop when the largest gradient entry `|Σ J_iᵀ r_i|_∞ ≤ gradient_tolerance`; finite, ≥ 0.
    pub gradient_tolerance: f64,
    /// Initial damping `λ` (relative to `diag(H)`); finite and > 0.
    pub initial_lambda: f64,
}

impl Default for RefineOptions {
    fn default() -> Self {
        RefineOptions {
            max_iterations: 20,
            step_tolerance: 1e-12,
            gradient_tolerance: 1e-14,
            initial_lambda: 1e-4,
        }
    }
}

impl RefineOptions {
    /// Checks every field against the test its documentation states.
    pub fn validate(&self) -> Result<()> {
        if self.max_iterations == 0 {
            return Err(Error::invalid_argument(
                "refine",
                "max_iterations must be ≥ 1",
            ));
        }
        let nonneg = |name: &str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(Error::invalid_argument(
                    "refine",
                    format!("{name} = {v} must be finite and ≥ 0"),
                ))
            }
        };
        nonneg("step_tolerance", self.step_tolerance)?;
        nonneg("gradient_tolerance", self.gradient_tolerance)?;
        if !(self.initial_lambda.is_finite() && self.initial_lambda > 0.0) {
            return Err(Error::invalid_argument(
                "refine",
                format!(
                    "initial_lambda = {} must be finite and > 0",
                    self.initial_lambda
                ),
            ));
        }
        Ok(())
    }
}

/// Why the refinement stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Termination {
    /// An accepted step was below the step tolerance.
    StepTolerance,
    /// The gradient was below the gradient tolerance.
    GradientTolerance,
    /// The predicted decrease of a Gauss–Newton step fell below the rounding noise of the
    /// cost; that last step was taken (the point is a minimum to machine precision).
    RoundingFloor,
    /// No step lowered the cost any more (`λ` grew past 1e16): the cost is at a minimum to
    /// machine precision.
    NoImprovement,
    /// `max_iterations` was reached first.
    MaxIterations,
}

impl Termination {
    /// Whether the refinement reached a minimum (every variant but `MaxIterations`).
    pub fn converged(&self) -> bool {
        !matches!(self, Termination::MaxIterations)
    }
}

/// The refined point and how the refinement went.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Refinement {
    /// The refined point in the rig frame.
    pub point: Vector3<f64>,
    /// Iterations (Jacobian evaluations) used.
    pub iterations: usize,
    /// Why it stopped.
    pub termination: Termination,
    /// RMS reprojection error at the start, `sqrt(Σ|uv − π|² / n_views)`, pixels.
    pub initial_rms_px: f64,
    /// RMS reprojection error at the end, pixels.
    pub final_rms_px: f64,
}

/// The normal equations of the refinement at one point.
#[derive(Clone, Copy, Debug)]
pub(crate) struct NormalEquations {
    /// `½ Σ |r_i|²`.
    pub cost: f64,
    /// `H = Σ J_iᵀ J_i`.
    pub h: Matrix3<f64>,
    /// `g = Σ J_iᵀ r_i`.
    pub g: Vector3<f64>,
    /// `Σ |π_i(X) − uv_i|²` in px².
    pub sq_px: f64,
    /// Rounding noise of `cost`: each residual is a difference of pixel values of size
    /// `|uv|`, so it carries an error of about `8 ε |uv| / σ`, and the cost `Σ |r| · δr`.
    pub cost_noise: f64,
}

/// The [`NormalEquations`] at `x`, or `None` when a camera cannot project `x`.
pub(crate) fn normal_equations<C: TriangulationCamera>(
    observations: &[Observation<C>],
    x: &Vector3<f64>,
) -> Option<NormalEquations> {
    let mut ne = NormalEquations {
        cost: 0.0,
        h: Matrix3::zeros(),
        g: Vector3::zeros(),
        sq_px: 0.0,
        cost_noise: 0.0,
    };
    for obs in observations {
        let (r, j) = obs.whitened_residual(x)?;
        ne.cost += 0.5 * r.norm_squared();
        ne.sq_px += r.norm_squared() * obs.sigma_px * obs.sigma_px;
        ne.h += j.transpose() * j;
        ne.g += j.transpose() * r;
        let dr = 8.0 * f64::EPSILON * (2.0 * obs.uv_px.amax() + r.amax() * obs.sigma_px + 1.0)
            / obs.sigma_px;
        ne.cost_noise += (r.abs().sum() + dr) * dr;
    }
    Some(ne)
}

/// The RMS reprojection error `sqrt(Σ|π_i(X) − uv_i|² / n)` in pixels, or `None` when a
/// camera cannot project `x`.
pub fn rms_reprojection_px<C: TriangulationCamera>(
    observations: &[Observation<C>],
    x: &Vector3<f64>,
) -> Option<f64> {
    let ne = normal_equations(observations, x)?;
    Some((ne.sq_px / observations.len().max(1) as f64).sqrt())
}

/// Refines `initial` (rig frame) by Levenberg–Marquardt, see the [module documentation](self).
///
/// Errors: invalid options or observations, fewer than two observations, or an initial point
/// that some camera cannot project ([`Error::Invalid`]).
pub fn refine<C: TriangulationCamera>(
    observations: &[Observation<C>],
    initial: &Vector3<f64>,
    options: &RefineOptions,
) -> Result<Refinement> {
    options.validate()?;
    if observations.len() < 2 {
        return Err(Error::Invalid(format!(
            "refinement needs at least 2 observations, got {}",
            observations.len()
        )));
    }
    for obs in observations {
        obs.validate()?;
    }
    if !initial.iter().all(|v| v.is_finite()) {
        return Err(Error::Invalid(format!(
            "initial point {initial:?} is not finite"
        )));
    }
    let n = observations.len() as f64;
    let Some(mut ne) = normal_equations(observations, initial) else {
        return Err(Error::Invalid(format!(
            "initial point {initial:?} cannot be projected into every camera (behind a camera?)"
        )));
    };
    let initial_rms_px = (ne.sq_px / n).sqrt();
    let mut x = *initial;
    let mut lambda = options.initial_lambda;
    let mut termination = Termination::MaxIterations;
    let mut iterations = 0;
    while iterations < options.max_iterations {
        if ne.g.amax() <= options.gradient_tolerance {
            termination = Termination::GradientTolerance;
            break;
        }
        iterations += 1;
        // At the rounding floor the cost cannot rank candidates any more, but the gradient
        // still points to the minimum: take the undamped Gauss–Newton step and stop.
        if let Some(gn) = ne.h.cholesky().map(|c| c.solve(&(-ne.g))) {
            let predicted = -0.5 * ne.g.dot(&gn);
            if predicted <= ne.cost_noise {
                if let Some(next) = normal_equations(observations, &(x + gn)) {
                    if next.cost <= ne.cost + 2.0 * ne.cost_noise {
                        x += gn;
                        ne = next;
                    }
                }
                termination = Termination::RoundingFloor;
                break;
            }
        }
        // Try damped steps until one lowers the cost (each retry re-uses H and g).
        let mut accepted = None;
        while lambda <= 1e16 {
            let mut damped = ne.h;
            let floor = 1e-12 * ne.h.trace().max(f64::MIN_POSITIVE);
            for k in 0..3 {
                damped[(k, k)] += lambda * ne.h[(k, k)].max(floor);
            }
            let step = damped.cholesky().map(|c| c.solve(&(-ne.g)));
            if let Some(step) = step.filter(|s| s.iter().all(|v| v.is_finite())) {
                let candidate = x + step;
                if let Some(next) = normal_equations(observations, &candidate) {
                    if next.cost <= ne.cost {
                        accepted = Some((step, candidate, next));
                        break;
                    }
                }
            }
            lambda *= 10.0;
        }
        let Some((step, candidate, next)) = accepted else {
            termination = Termination::NoImprovement;
            break;
        };
        lambda = (lambda / 10.0).max(1e-12);
        let small = step.norm() <= options.step_tolerance * (x.norm() + options.step_tolerance);
        x = candidate;
        ne = next;
        if small {
            termination = Termination::StepTolerance;
            break;
        }
    }
    Ok(Refinement {
        point: x,
        iterations,
        termination,
        initial_rms_px,
        final_rms_px: (ne.sq_px / n).sqrt(),
    })
}
