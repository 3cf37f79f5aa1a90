//! Finite-difference check of the *assembled* Jacobian (mrcal's `check_gradient` idea): the
//! engine's stored whitened Jacobian, after tangent maps and block placement, against central
//! differences of the whitened residuals through each block's own `⊞`. It catches
//! column-offset and block-placement bugs that per-residual tests cannot see.
//!
//! Block by block: for each free block, `δ ↦ [r_i(x ⊞ Aδ)/σ_i]` over the residuals touching it
//! is differentiated with [`crate::diff::numeric_jacobian_dyn`] (the project's one
//! finite-difference helper) at `δ = 0`, so the cost is linear in the problem size. Robust
//! losses are ignored (the check is about derivatives of the residuals).

// Index loops over small dense blocks read like the formulas they implement.
#![allow(clippy::needless_range_loop)]

use super::evaluate::evaluate;
use super::loss::Loss;
use super::problem::{BlockId, MAX_BLOCKS_PER_RESIDUAL, Problem, ResidualId};
use super::structure::{Role, Structure};
use crate::diff::{numeric_jacobian_dyn_with_spread, worst_jacobian_entry};
use crate::{Error, Result};
use nalgebra::{DMatrix, DVector};

/// One Jacobian entry that violates the tolerance.
#[derive(Debug, Clone, PartialEq)]
pub struct JacobianMismatch {
    /// The residual block.
    pub residual: ResidualId,
    /// Row within the residual.
    pub row: usize,
    /// The parameter block.
    pub block: BlockId,
    /// Free (reduced) tangent coordinate within the block.
    pub coordinate: usize,
    /// Engine value.
    pub analytic: f64,
    /// Central-difference value.
    pub numeric: f64,
}

/// Result of [`jacobian`].
#[derive(Debug, Clone, PartialEq)]
pub struct JacobianCheck {
    /// Entries compared.
    pub entries: usize,
    /// Largest `|analytic − numeric|`.
    pub max_abs_error: f64,
    /// Largest `|analytic − numeric| / max(1, |analytic|, |numeric|)`.
    pub max_rel_error: f64,
    /// Number of blocks whose Jacobian fails the tolerance.
    pub failed_blocks: usize,
    /// The first failing entry of the first failing block, if any.
    pub worst: Option<JacobianMismatch>,
}

impl JacobianCheck {
    /// Whether every entry passed.
    pub fn passed(&self) -> bool {
        self.failed_blocks == 0
    }
}

/// [`jacobian_with`] with `rel = 1e-6`, `abs = 1e-7`.
pub fn jacobian(problem: &Problem) -> Result<JacobianCheck> {
    jacobian_with(problem, 1e-6, 1e-7)
}

/// Checks every free block's Jacobian entries with `|a − n| ≤ abs + rel · max(|a|, |n|)` after
/// dividing each block column by its largest magnitude, or by `noise/abs` when that is larger,
/// with `noise` the larger of `10·ε·max|r|/h` (the rounding bound of central differences:
/// their error is relative to the residuals and the column, not to the entry) and 4× the
/// spread between the differences at steps `h` and `2h` (rounding inside the residual, e.g.
/// through world coordinates much larger than the residuals, which `max|r|` does not see).
pub fn jacobian_with(problem: &Problem, rel: f64, abs: f64) -> Result<JacobianCheck> {
    let mut st = Structure::build(problem, None, false, 1)?;
    for l in st.losses.iter_mut() {
        *l = Loss::TRIVIAL;
    }
    let mut r = vec![0.0; st.n_rows];
    let mut jac = vec![0.0; st.jac[st.res.len()]];
    let sums = evaluate(problem, &st, &problem.values, Some((&mut r, &mut jac)));
    if !sums.ok {
        return Err(Error::Numerical(
            "residuals cannot be evaluated at the current point".into(),
        ));
    }
    let mut out = JacobianCheck {
        entries: 0,
        max_abs_error: 0.0,
        max_rel_error: 0.0,
        failed_blocks: 0,
        worst: None,
    };
    let mut values = problem.values.clone();
    for c in 0..st.nc {
        check_block(problem, &st, &jac, c, &mut values, (rel, abs), &mut out);
    }
    Ok(out)
}

/// Checks reduced block `c`'s columns over the residuals touching it, adding to `out`.
fn check_block(
    problem: &Problem,
    st: &Structure,
    jac: &[f64],
    c: usize,
    values: &mut Vec<f64>,
    (rel, abs): (f64, f64),
    out: &mut JacobianCheck,
) {
    let b = st.c_block[c] as usize;
    debug_assert_eq!(st.role[b], Role::C(c as u32));
    let k = st.c_dim[c];
    let touching: Vec<(usize, usize)> = st.c_res[st.c_res_start[c]..st.c_res_start[c + 1]]
        .iter()
        .map(|&(ri, si)| (ri as usize, si as usize))
        .collect();
    let rows: usize = touching
        .iter()
        .map(|&(ri, _)| st.res[ri].dim as usize)
        .sum();
    let analytic = analytic_block(st, jac, &touching, rows, k);
    let f_max = largest_residual(problem, st, &touching);
    // The spread against twice the step: where the two disagree, rounding inside the
    // residual (e.g. world coordinates far larger than the residuals) is above the bound
    // below; a wrong analytic Jacobian differs from both by the same amount and is still
    // caught.
    let (numeric, spread) = numeric_block(problem, st, b, k, &touching, rows, values);
    out.entries += rows * k;
    for (a, nv) in analytic.iter().zip(numeric.iter()) {
        let e = (a - nv).abs();
        out.max_abs_error = out.max_abs_error.max(e);
        out.max_rel_error = out.max_rel_error.max(e / a.abs().max(nv.abs()).max(1.0));
    }
    // Column scaling: rounding in the differences is relative to the column's magnitude,
    // with a floor at the rounding bound of central differences, 10·ε·max|r|/h (a column
    // far smaller than that is compared on an absolute basis).
    let noise = 10.0 * f64::EPSILON * f_max / crate::diff::FD_STEP;
    let mut scaled_a = analytic.clone();
    let mut scaled_n = numeric.clone();
    for j in 0..k {
        // The spread bounds the step-h differences' own error (with margin 4).
        let spread = spread.column(j).amax();
        let m = analytic
            .column(j)
            .amax()
            .max(numeric.column(j).amax())
            .max(noise / abs)
            .max(4.0 * spread / abs);
        if m > 0.0 {
            scaled_a.column_mut(j).scale_mut(1.0 / m);
            scaled_n.column_mut(j).scale_mut(1.0 / m);
        }
    }
    if let Some((i, j, _, _)) = worst_jacobian_entry(&scaled_a, &scaled_n, rel, abs) {
        out.failed_blocks += 1;
        if out.worst.is_none() {
            let mut acc = 0;
            let mut which = (0, 0);
            for &(ri, _) in &touching {
                let dim = st.res[ri].dim as usize;
                if i < acc + dim {
                    which = (ri, i - acc);
                    break;
                }
                acc += dim;
            }
            out.worst = Some(JacobianMismatch {
                residual: ResidualId(st.res[which.0].index),
                row: which.1,
                block: BlockId(b as u32),
                coordinate: j,
                analytic: analytic[(i, j)],
                numeric: numeric[(i, j)],
            });
        }
    }
}

/// The engine's stored Jacobian columns of one block over the residuals `touching` it
/// (`(residual, slot)` pairs), stacked.
fn analytic_block(
    st: &Structure,
    jac: &[f64],
    touching: &[(usize, usize)],
    rows: usize,
    k: usize,
) -> DMatrix<f64> {
    let mut analytic = DMatrix::zeros(rows, k);
    let mut row = 0;
    for &(ri, si) in touching {
        let dim = st.res[ri].dim as usize;
        let off = st.slots[si].jac;
        for i in 0..dim {
            for j in 0..k {
                analytic[(row + i, j)] = jac[off + i * k + j];
            }
        }
        row += dim;
    }
    analytic
}

/// `max(1, max |r|)` over the whitened residuals `touching` the block, at the current values.
fn largest_residual(problem: &Problem, st: &Structure, touching: &[(usize, usize)]) -> f64 {
    let mut out = [0.0; 16];
    let mut m = 1.0f64;
    for &(ri, _) in touching {
        let dim = st.res[ri].dim as usize;
        residual_at(problem, st, ri, &problem.values, &mut out[..dim]);
        m = out[..dim].iter().fold(m, |a, x| a.max(x.abs()));
    }
    m
}

/// Central differences of `δ ↦ [r_i(x ⊞ Aδ)/σ_i]` over the residuals `touching` block `b`
/// at `δ = 0`, with their spread against twice the step; `values` is the scratch copy of
/// the problem's values, restored on return.
fn numeric_block(
    problem: &Problem,
    st: &Structure,
    b: usize,
    k: usize,
    touching: &[(usize, usize)],
    rows: usize,
    values: &mut Vec<f64>,
) -> (DMatrix<f64>, DMatrix<f64>) {
    let (o, len) = (st.blk_off[b], st.blk_len[b] as usize);
    let x0 = problem.values[o..o + len].to_vec();
    let manifold = problem.blocks[b].manifold;
    let n = st.blk_tangent[b] as usize;
    let map = st.maps[b].clone();
    let cell = std::cell::RefCell::new(values);
    let f = |delta: &DVector<f64>| -> DVector<f64> {
        let mut natural = vec![0.0; n];
        match &map {
            None => natural.copy_from_slice(delta.as_slice()),
            Some(a) => {
                for i in 0..n {
                    natural[i] = (0..k).map(|j| a[i * k + j] * delta[j]).sum();
                }
            }
        }
        let mut v = cell.borrow_mut();
        manifold.plus(&x0, &natural, &mut v[o..o + len]);
        let mut out = DVector::zeros(rows);
        let mut row = 0;
        for &(ri, _) in touching {
            let dim = st.res[ri].dim as usize;
            residual_at(problem, st, ri, &v, &mut out.as_mut_slice()[row..row + dim]);
            row += dim;
        }
        v[o..o + len].copy_from_slice(&x0);
        out
    };
    numeric_jacobian_dyn_with_spread(f, &DVector::zeros(k))
}

/// Whitened residual `ri` (evaluation order) at `values`; NaN when it cannot be evaluated.
fn residual_at(problem: &Problem, st: &Structure, ri: usize, values: &[f64], out: &mut [f64]) {
    let e = &st.res[ri];
    let slots = st.slots_of(ri);
    let mut params: [&[f64]; MAX_BLOCKS_PER_RESIDUAL] = [&[]; MAX_BLOCKS_PER_RESIDUAL];
    for (p, s) in params.iter_mut().zip(slots) {
        let b = s.block as usize;
        *p = &values[st.blk_off[b]..st.blk_off[b] + st.blk_len[b] as usize];
    }
    let mut none: [Option<&mut [f64]>; MAX_BLOCKS_PER_RESIDUAL] = Default::default();
    let ok = problem.residuals[e.index as usize].residual.evaluate(
        &params[..slots.len()],
        out,
        &mut none[..slots.len()],
    );
    for v in out.iter_mut() {
        *v = if ok { *v * e.inv_sigma } else { f64::NAN };
    }
}
