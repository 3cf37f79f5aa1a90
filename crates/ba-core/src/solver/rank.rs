//! Rank check of the undamped normal equations ([`super::Gauge::Fixed`]).
//!
//! Three tests, each naming the blocks it finds:
//! 1. a free block that no residual touches;
//! 2. an eliminated block whose `V_j = Σ E_iᵀE_i` is singular (a point seen by one camera):
//!    smallest Cholesky pivot of the unit-diagonal `V_j` below `rank_tolerance`;
//! 3. the reduced system `S = U − W V⁻¹ Wᵀ`, scaled to unit diagonal, is factorised with
//!    pivots below `rank_tolerance` replaced by `rank_tolerance`; then `x = S̃⁻¹ b` for a
//!    seeded random `b`. A full-rank `S` gives `‖S x − b‖ ≈ 0`; a singular one leaves an O(1)
//!    residual, and `x` is dominated (by a factor ~1/rank_tolerance) by the null directions,
//!    whose blocks are the ones named (an unfixed gauge names every pose block it moves).

// Index loops over small dense blocks read like the formulas they implement.
#![allow(clippy::needless_range_loop)]

use super::linear::{Direct, explicit_times, norm};
use super::options::SolveOptions;
use super::problem::Problem;
use super::schur::{build, damp_eliminated, eliminated_blocks};
use super::small::min_scaled_pivot;
use super::structure::Structure;
use super::system::{Damping, System};
use crate::{Error, Result};
use rand::Rng;

/// Most names listed in one message.
const MAX_NAMES: usize = 8;

/// The error naming `blocks` (the first [`MAX_NAMES`]).
fn deficient(problem: &Problem, blocks: &[usize], what: &str) -> Error {
    Error::RankDeficient {
        blocks: blocks
            .iter()
            .take(MAX_NAMES)
            .map(|&b| problem.blocks[b].name.clone())
            .collect(),
        more: blocks.len().saturating_sub(MAX_NAMES),
        detail: what.to_string(),
    }
}

/// The three tests, with `sys` (laid out for `st`) as work space. Returns the direct solver
/// test 3 analysed (`None` without a reduced system), so that the solve can reuse its symbolic
/// factorisation: it depends on the pattern of `S` only.
pub(crate) fn check(
    problem: &Problem,
    st: &Structure,
    (r, jac): (&[f64], &[f64]),
    options: &SolveOptions,
    threads: usize,
    sys: &mut System,
) -> Result<Option<Direct>> {
    let tol = options.rank_tolerance;
    check_observed(problem, st)?;
    eliminated_blocks(st, r, jac, sys);
    check_eliminated(problem, st, sys, tol)?;
    if st.nc == 0 {
        return Ok(None);
    }
    // 3. Reduced system.
    if !damp_eliminated(st, sys, Damping::NONE) {
        return Err(Error::rank_deficient("an eliminated block is singular"));
    }
    build(st, r, jac, sys, Damping::NONE);
    unit_diagonal(problem, st, &mut sys.s)?;
    check_reduced(problem, st, &sys.s, options, threads).map(Some)
}

/// Test 1: every free block is touched by a residual.
fn check_observed(problem: &Problem, st: &Structure) -> Result<()> {
    let mut touched = vec![false; problem.blocks.len()];
    for s in &st.slots {
        if s.rdim > 0 {
            touched[s.block as usize] = true;
        }
    }
    let unobserved: Vec<usize> = (0..problem.blocks.len())
        .filter(|&b| st.blk_rdim[b] > 0 && !touched[b])
        .collect();
    if !unobserved.is_empty() {
        return Err(deficient(
            problem,
            &unobserved,
            "not touched by any residual (fix them or remove them)",
        ));
    }
    Ok(())
}

/// Test 2: every eliminated block's undamped `V_j` has a scaled pivot of at least `tol`.
fn check_eliminated(problem: &Problem, st: &Structure, sys: &System, tol: f64) -> Result<()> {
    let mut work = vec![0.0; 1024];
    let mut singular = Vec::new();
    for j in 0..st.ne {
        let ed = st.e_dim[j];
        let m = &sys.v[st.e_moff[j]..st.e_moff[j] + ed * ed];
        if min_scaled_pivot(m, ed, &mut work) < tol {
            singular.push(st.e_block[j] as usize);
        }
    }
    if !singular.is_empty() {
        return Err(deficient(
            problem,
            &singular,
            "not determined by their residuals (e.g. a point seen by a single camera)",
        ));
    }
    Ok(())
}

/// Scales `S` (in place) to a unit diagonal; a zero or non-finite diagonal entry names its
/// block.
fn unit_diagonal(problem: &Problem, st: &Structure, s: &mut [f64]) -> Result<()> {
    let n = st.nc_scalar();
    let mut scale = vec![0.0; n];
    let mut zero_diag = Vec::new();
    for b in 0..st.nc {
        let d = st.c_dim[b];
        let off = st.s_block(b as u32, b).unwrap_or(0);
        for q in 0..d {
            let h = s[off + q * d + q];
            if h > 0.0 && h.is_finite() {
                scale[st.c_off[b] + q] = 1.0 / h.sqrt();
            } else {
                zero_diag.push(st.c_block[b] as usize);
            }
        }
    }
    zero_diag.dedup();
    if !zero_diag.is_empty() {
        return Err(deficient(
            problem,
            &zero_diag,
            "have coordinates that no residual depends on",
        ));
    }
    for b in 0..st.nc {
        let db = st.c_dim[b];
        for p in st.s_col_start[b]..st.s_col_start[b + 1] {
            let a = st.s_rows[p] as usize;
            let da = st.c_dim[a];
            let off = st.s_off[p];
            for l in 0..db {
                for rr in 0..da {
                    s[off + l * da + rr] *= scale[st.c_off[a] + rr] * scale[st.c_off[b] + l];
                }
            }
        }
    }
    Ok(())
}

/// Test 3: the unit-diagonal `S` factorises with pivots above `tol` and solves a random
/// right-hand side; otherwise the blocks its solution moves most are named.
fn check_reduced(
    problem: &Problem,
    st: &Structure,
    s: &[f64],
    options: &SolveOptions,
    threads: usize,
) -> Result<Direct> {
    let (n, tol) = (st.nc_scalar(), options.rank_tolerance);
    let mut direct = if n <= options.dense_max_dim {
        Direct::dense(st, threads)
    } else {
        Direct::sparse(st, threads).map_err(Error::Numerical)?
    };
    let mut rng = crate::solver::seeded_rng(0x5eed);
    let b: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
    let mut x = b.clone();
    let factored = direct.factor(st, s, Some(tol));
    if factored {
        direct.solve(&mut x);
    }
    let mut sx = vec![0.0; n];
    explicit_times(st, s, &x, &mut sx);
    let resid: f64 = sx
        .iter()
        .zip(&b)
        .map(|(a, c)| (a - c) * (a - c))
        .sum::<f64>()
        .sqrt();
    if factored && resid <= 1e-6 * norm(&b) && x.iter().all(|v| v.is_finite()) {
        return Ok(direct);
    }
    // Many null directions chain the replaced pivots: the solution can overflow to NaN and
    // would name no block. A larger pivot floor bounds that growth and still lets the null
    // directions dominate `x` (by ~1/floor), so the blocks are found with the first floor
    // whose solution is finite.
    let (mut floor, mut solved) = (tol, factored);
    while !(solved && x.iter().all(|v| v.is_finite())) && floor < 1e-3 {
        floor *= 100.0;
        x.clone_from(&b);
        solved = direct.factor(st, s, Some(floor));
        if solved {
            direct.solve(&mut x);
        }
    }
    // Blocks moved by the null directions.
    let mut per_block: Vec<(f64, usize)> = (0..st.nc)
        .map(|c| {
            (
                norm(&x[st.c_off[c]..st.c_off[c + 1]]),
                st.c_block[c] as usize,
            )
        })
        .collect();
    let max = per_block.iter().fold(0.0f64, |m, v| m.max(v.0));
    // (A coordinate still not finite is moved without bound: named too.)
    per_block.retain(|v| !v.0.is_finite() || v.0 >= 1e-2 * max);
    let blocks: Vec<usize> = per_block.iter().map(|v| v.1).collect();
    Err(deficient(
        problem,
        &blocks,
        "move along a direction the residuals do not determine (an unfixed gauge or a degenerate configuration: fix a pose or a scale, or give more views)",
    ))
}
