//! Model selection (`--model auto`): backward elimination of distortion terms.
//!
//! ```text
//! start: every distortion term of the family free (except those the user fixes)
//! loop:
//!   candidates = free distortion terms not yet kept with
//!       |value| < t_crit · σ                      (not significant), or
//!       |ρ| ≥ ρ_redundant with another parameter   (nearly redundant; default 0.99)
//!   none → stop
//!   try the candidate with the smallest |value|/σ: refit with it held at 0
//!   F = (S₀ − S₁) / (S₁/ν),  ν = m − n₁  (S = vᵀv = 2·cost, 1 = current model, 0 = reduced)
//!   p = P(F(1, ν) ≥ F) < α → keep the term (removing it raises the residual more than the
//!                           noise explains), never try it again
//!   otherwise              → remove it, continue from the reduced fit, and give every
//!                            earlier-removed term that was correlated with it (|ρ| ≥ 0.9
//!                            when it was removed) one chance to re-enter: refit with it
//!                            free, F = (S₁ − S₂)/(S₂/ν₂); p < α → it re-enters, kept for good
//! t_crit = √F_crit(α; 1, ν), so the screen and the F test use the same level α
//! ```
//! The re-entry step makes the elimination stepwise for correlated pairs: of two strongly
//! correlated terms (K2 and K3 of a narrow lens) each may look insignificant while the other
//! is free; once one is gone the other's own significance is tested again.
//! `α` is [`super::CalibrateOptions::significance`] (default 0.01). For one term the F test
//! is the likelihood-ratio test of the nested Gaussian models and, to first order, the square
//! of the t test, so a term screened as insignificant is rarely kept; the F test decides for
//! the redundant ones, whose individual σ are inflated by their correlation. With a robust
//! loss, `S` is twice the robust cost (an approximation).

// Index loops over cameras address several parallel per-camera arrays.
#![allow(clippy::needless_range_loop)]

use std::collections::HashSet;

use super::data::CalibrationData;
use super::fit::{CameraSetup, FitOutcome, FitState, Layout, fit};
use super::ftest::{f_critical, f_p_value};
use crate::Result;
use crate::solver::{BlockId, Loss, SolveOptions};
use crate::stats::covariance::marginals;

/// What model selection did with one distortion term.
#[derive(Debug, Clone, PartialEq)]
pub struct SelectionStep {
    /// Camera index.
    pub camera: usize,
    /// `camera.term`, e.g. `left.k3`.
    pub parameter: String,
    /// Removed (held at 0 from now on) or kept.
    pub removed: bool,
    /// Why, in words.
    pub reason: String,
    /// `|value| / σ` in the model it was tested in.
    pub t: f64,
    /// The parameter it correlated most with, and `ρ`.
    pub max_correlation: Option<(String, f64)>,
    /// The F statistic of the removal (`None` when no refit was needed).
    pub f: Option<f64>,
    /// Its p-value.
    pub p: Option<f64>,
}

/// The thresholds of model selection.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SelectionOptions {
    /// Significance level α of the tests.
    pub significance: f64,
    /// `|ρ|` at which a term counts as nearly redundant.
    pub redundant_correlation: f64,
}

/// `|ρ|` with a later-removed term that gives a removed term a re-entry test.
pub const REENTRY_CORRELATION: f64 = 0.9;

struct Candidate {
    camera: usize,
    term: usize,
    t: f64,
    max_correlation: Option<(String, f64)>,
    /// Parameters with `|ρ| ≥ REENTRY_CORRELATION`.
    partners: Vec<String>,
}

/// A term removed by the selection.
struct Removed {
    camera: usize,
    term: usize,
    parameter: String,
    partners: Vec<String>,
}

/// Tests the free distortion terms of `current` (see the module doc).
#[allow(clippy::too_many_arguments)]
fn candidates(
    data: &CalibrationData,
    setups: &[CameraSetup],
    state: &FitState,
    current: &FitOutcome,
    kept: &HashSet<(usize, usize)>,
    t_crit: f64,
    redundant: f64,
    options: &SolveOptions,
) -> Result<Vec<Candidate>> {
    let b = &current.built;
    let mut request: Vec<BlockId> = b.intrinsics.iter().flatten().copied().collect();
    request.extend(b.extrinsics.iter().flatten().copied());
    let cov = marginals(&b.problem, &request, options)?;
    // Names and the (camera, block index) of every joint coordinate.
    let mut names = Vec::new();
    let mut owner = Vec::new();
    for c in 0..data.cameras.len() {
        if b.intrinsics[c].is_some() {
            for (i, n) in setups[c].family.param_names().iter().enumerate() {
                names.push(format!("{}.{n}", data.cameras[c].name));
                owner.push(Some((c, i)));
            }
        }
    }
    for c in 0..data.cameras.len() {
        if b.extrinsics[c].is_some() {
            for n in super::quality::EXTRINSIC_NAMES {
                names.push(format!("{}.rig_from_camera.{n}", data.cameras[c].name));
                owner.push(None);
            }
        }
    }
    let j = &cov.joint;
    let mut out = Vec::new();
    for (row, o) in owner.iter().enumerate() {
        let Some((c, i)) = *o else { continue };
        let s = &setups[c];
        let Some(term) = s.family.term_of_index(i) else {
            continue;
        };
        if !s.spec.is_free(term) || s.user_fixed.contains(&i) || kept.contains(&(c, term)) {
            continue;
        }
        let var = j[(row, row)];
        if var <= 0.0 {
            continue;
        }
        let t = state.intrinsics[c][i].abs() / var.sqrt();
        let mut max_correlation: Option<(String, f64)> = None;
        let mut partners = Vec::new();
        for other in 0..names.len() {
            let vo = j[(other, other)];
            if other == row || vo <= 0.0 {
                continue;
            }
            let rho = j[(row, other)] / (var * vo).sqrt();
            if rho.abs() >= REENTRY_CORRELATION {
                partners.push(names[other].clone());
            }
            if max_correlation
                .as_ref()
                .is_none_or(|(_, r)| rho.abs() > r.abs())
            {
                max_correlation = Some((names[other].clone(), rho));
            }
        }
        let redundant_now = max_correlation
            .as_ref()
            .is_some_and(|(_, r)| r.abs() >= redundant);
        if t < t_crit || redundant_now {
            out.push(Candidate {
                camera: c,
                term,
                t,
                max_correlation,
                partners,
            });
        }
    }
    Ok(out)
}

/// Runs model selection from the fit `current` of the full models, updating `setups` and
/// `state`; returns the final fit and the steps taken.
#[allow(clippy::too_many_arguments)]
pub fn select(
    data: &CalibrationData,
    setups: &mut Vec<CameraSetup>,
    layout: &Layout,
    state: &mut FitState,
    mut current: FitOutcome,
    loss: Loss,
    solve_options: &SolveOptions,
    options: &SelectionOptions,
) -> Result<(FitOutcome, Vec<SelectionStep>)> {
    let mut selector = Selector {
        data,
        layout,
        loss,
        solve_options,
        options,
        steps: Vec::new(),
        kept: HashSet::new(),
        removed: Vec::new(),
    };
    loop {
        let m = current.report.residual_rows;
        let n = current.report.parameters;
        let nu = m.saturating_sub(n).max(1) as f64;
        let t_crit = f_critical(options.significance, 1.0, nu).sqrt();
        let list = candidates(
            data,
            setups,
            state,
            &current,
            &selector.kept,
            t_crit,
            options.redundant_correlation,
            solve_options,
        )?;
        let Some(best) = list.into_iter().min_by(|a, b| a.t.total_cmp(&b.t)) else {
            break;
        };
        if let Some(just_removed) =
            selector.test_removal(setups, state, &mut current, best, nu, t_crit)?
        {
            selector.reenter_correlated(setups, state, &mut current, &just_removed)?;
        }
    }
    Ok((current, selector.steps))
}

/// The F statistic of one restriction, `(S_restricted − S_full) / (S_full / ν)` (≥ 0; ∞ when
/// the full model fits exactly and the restricted one does not).
fn f_statistic(restricted: f64, full: f64, nu: f64) -> f64 {
    if full > 0.0 {
        ((restricted - full) / (full / nu)).max(0.0)
    } else if restricted > full {
        f64::INFINITY
    } else {
        0.0
    }
}

/// Model selection in progress: the fixed inputs, the steps so far, the terms kept for good
/// and the terms removed (with their correlated partners, for re-entry).
struct Selector<'a> {
    data: &'a CalibrationData,
    layout: &'a Layout,
    loss: Loss,
    solve_options: &'a SolveOptions,
    options: &'a SelectionOptions,
    steps: Vec<SelectionStep>,
    kept: HashSet<(usize, usize)>,
    removed: Vec<Removed>,
}

impl Selector<'_> {
    /// Refits without the candidate `best` and F-tests the removal: kept for good when the
    /// fit gets significantly worse, else removed (updating `setups`, `state`, `current`).
    /// Returns the removed parameter's name.
    fn test_removal(
        &mut self,
        setups: &mut Vec<CameraSetup>,
        state: &mut FitState,
        current: &mut FitOutcome,
        best: Candidate,
        nu: f64,
        t_crit: f64,
    ) -> Result<Option<String>> {
        let options = self.options;
        let c = best.camera;
        let family = setups[c].family;
        let index = family.distortion_index(best.term);
        let parameter = format!(
            "{}.{}",
            self.data.cameras[c].name,
            family.distortion_name(best.term)
        );
        let mut trial_setups = setups.clone();
        trial_setups[c].spec.set_free(best.term, false);
        let mut trial_state = state.clone();
        trial_state.intrinsics[c][index] = 0.0;
        let reduced = fit(
            self.data,
            &trial_setups,
            self.layout,
            &mut trial_state,
            self.loss,
            self.solve_options,
        )?;
        let s1 = 2.0 * current.report.final_cost;
        let s0 = 2.0 * reduced.report.final_cost;
        let f = f_statistic(s0, s1, nu);
        let p = f_p_value(f, 1.0, nu);
        let screen = match &best.max_correlation {
            Some((other, rho)) if rho.abs() >= options.redundant_correlation => format!(
                "nearly redundant: |ρ({parameter}, {other})| = {:.4} ≥ {}",
                rho.abs(),
                options.redundant_correlation
            ),
            _ => format!("not significant: |value| = {:.2} σ < {t_crit:.2} σ", best.t),
        };
        if p < options.significance {
            self.kept.insert((c, best.term));
            self.steps.push(SelectionStep {
                camera: c,
                parameter,
                removed: false,
                reason: format!(
                    "kept although {screen}: removing it raises vᵀv by F = {f:.3} \
                     (p = {p:.2e} < α = {})",
                    options.significance
                ),
                t: best.t,
                max_correlation: best.max_correlation,
                f: Some(f),
                p: Some(p),
            });
            return Ok(None);
        }
        self.steps.push(SelectionStep {
            camera: c,
            parameter: parameter.clone(),
            removed: true,
            reason: format!(
                "removed: {screen}; F test of the removal F = {f:.3}, p = {p:.3} ≥ α = {}",
                options.significance
            ),
            t: best.t,
            max_correlation: best.max_correlation,
            f: Some(f),
            p: Some(p),
        });
        *setups = trial_setups;
        *state = trial_state;
        *current = reduced;
        let just_removed = parameter.clone();
        self.removed.push(Removed {
            camera: c,
            term: best.term,
            parameter,
            partners: best.partners,
        });
        Ok(Some(just_removed))
    }

    /// Re-entry of earlier removals that were correlated with `just_removed`: each is freed
    /// again and kept when that lowers `vᵀv` significantly (F test); either way it is not
    /// tested again.
    fn reenter_correlated(
        &mut self,
        setups: &mut Vec<CameraSetup>,
        state: &mut FitState,
        current: &mut FitOutcome,
        just_removed: &str,
    ) -> Result<()> {
        let options = self.options;
        let mut k = 0;
        while k + 1 < self.removed.len() {
            let r = &self.removed[k];
            if !r.partners.iter().any(|p| p == just_removed)
                || self.kept.contains(&(r.camera, r.term))
            {
                k += 1;
                continue;
            }
            let (rc, rt) = (r.camera, r.term);
            let mut with_setups = setups.clone();
            with_setups[rc].spec.set_free(rt, true);
            let mut with_state = state.clone();
            let with = fit(
                self.data,
                &with_setups,
                self.layout,
                &mut with_state,
                self.loss,
                self.solve_options,
            )?;
            let nu2 = with
                .report
                .residual_rows
                .saturating_sub(with.report.parameters)
                .max(1) as f64;
            let (s1, s2) = (
                2.0 * current.report.final_cost,
                2.0 * with.report.final_cost,
            );
            let f = f_statistic(s1, s2, nu2);
            let p = f_p_value(f, 1.0, nu2);
            self.kept.insert((rc, rt));
            if p < options.significance {
                self.steps.push(SelectionStep {
                    camera: rc,
                    parameter: self.removed[k].parameter.clone(),
                    removed: false,
                    reason: format!(
                        "re-entered: with {just_removed} removed, freeing it again lowers                              vᵀv by F = {f:.3} (p = {p:.2e} < α = {})",
                        options.significance
                    ),
                    t: f64::NAN,
                    max_correlation: None,
                    f: Some(f),
                    p: Some(p),
                });
                *setups = with_setups;
                *state = with_state;
                *current = with;
                self.removed.remove(k);
            } else {
                k += 1;
            }
        }
        Ok(())
    }
}
