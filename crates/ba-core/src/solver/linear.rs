//! Solving the reduced system `S δc = rhs` with faer: dense Cholesky, sparse Cholesky (AMD
//! ordering; the symbolic factorisation is computed once per solve and reused by every
//! iteration), or PCG with a block-Jacobi preconditioner on the implicit `S`.
//!
//! faer is confined to this file and to `stats/covariance.rs` (the style guide's `schur.rs`
//! holds only the block algebra, so the faer-facing code lives here, one concept per file).

// Index loops over small dense blocks read like the formulas they implement.
#![allow(clippy::needless_range_loop)]

use super::flops::factor_flops;
use super::schur::apply_s;
use super::small::spd_inverse;
use super::structure::Structure;
use super::system::System;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::{
    LltParams, LltRegularization, cholesky_in_place, cholesky_in_place_scratch,
};
use faer::linalg::cholesky::llt::solve::solve_in_place_with_conj;
use faer::sparse::linalg::cholesky::{
    CholeskySymbolicParams, LltRef, SymbolicCholesky, SymmetricOrdering,
    factorize_symbolic_cholesky,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, Mat, MatMut, Par, Side};
use rayon::prelude::*;

/// A direct factorisation of the explicit `S` (one per solve, so the variant sizes do not
/// matter).
#[allow(clippy::large_enum_variant)]
pub(crate) enum Direct {
    Dense {
        a: Mat<f64>,
        par: Par,
    },
    Sparse {
        col_ptr: Vec<u32>,
        row_idx: Vec<u32>,
        /// CSC value `k` is `S` storage entry `map[k]`.
        map: Vec<u32>,
        values: Vec<f64>,
        symbolic: SymbolicCholesky<u32>,
        l_values: Vec<f64>,
        par: Par,
    },
}

/// Parallelism for faer.
pub(crate) fn par(threads: usize) -> Par {
    if threads > 1 {
        Par::rayon(threads)
    } else {
        Par::Seq
    }
}

impl Direct {
    pub(crate) fn dense(st: &Structure, threads: usize) -> Direct {
        let n = st.nc_scalar();
        Direct::Dense {
            a: Mat::zeros(n, n),
            // Below ~1000 coordinates a factorisation takes milliseconds: splitting it costs
            // more than it saves.
            par: if n >= 1000 { par(threads) } else { Par::Seq },
        }
    }

    /// Builds the scalar upper-triangular CSC pattern of `S` and its symbolic factorisation.
    pub(crate) fn sparse(st: &Structure, threads: usize) -> Result<Direct, String> {
        let n = st.nc_scalar();
        let mut col_ptr = Vec::with_capacity(n + 1);
        let mut row_idx = Vec::new();
        let mut map = Vec::new();
        col_ptr.push(0u32);
        for b in 0..st.nc {
            let db = st.c_dim[b];
            let rows = &st.s_rows[st.s_col_start[b]..st.s_col_start[b + 1]];
            let offs = &st.s_off[st.s_col_start[b]..st.s_col_start[b + 1]];
            for l in 0..db {
                for (&a, &off) in rows.iter().zip(offs) {
                    let da = st.c_dim[a as usize];
                    let top = if a as usize == b { l + 1 } else { da };
                    for r in 0..top {
                        row_idx.push((st.c_off[a as usize] + r) as u32);
                        map.push((off + l * da + r) as u32);
                    }
                }
                col_ptr.push(row_idx.len() as u32);
            }
        }
        if row_idx.len() >= u32::MAX as usize {
            return Err("reduced system too large for 32-bit sparse indices".into());
        }
        let symbolic = {
            let pattern = SymbolicSparseColMatRef::new_checked(n, n, &col_ptr, None, &row_idx);
            factorize_symbolic_cholesky(
                pattern,
                Side::Upper,
                SymmetricOrdering::Amd,
                CholeskySymbolicParams::default(),
            )
            .map_err(|e| format!("symbolic factorisation failed: {e:?}"))?
        };
        let nnz = map.len();
        let l_len = symbolic.len_val();

        Ok(Direct::Sparse {
            col_ptr,
            row_idx,
            map,
            values: vec![0.0; nnz],
            symbolic,
            l_values: vec![0.0; l_len],
            par: par(threads),
        })
    }

    /// For a sparse factorisation: its operation count ([`factor_flops`]) and the number of
    /// values of its factor.
    pub(crate) fn sparse_cost(&self) -> Option<(f64, usize)> {
        match self {
            Direct::Sparse {
                symbolic, l_values, ..
            } => Some((factor_flops(symbolic), l_values.len())),
            Direct::Dense { .. } => None,
        }
    }

    /// Factorises `S` (from `sys.s`). With `regularize = Some(eps)`, pivots below `eps` (of
    /// the unit-diagonal scaling, applied by the caller) are replaced by `eps` instead of
    /// failing. Returns `false` on a non-positive pivot.
    pub(crate) fn factor(&mut self, st: &Structure, s: &[f64], regularize: Option<f64>) -> bool {
        let reg = match regularize {
            Some(eps) => LltRegularization {
                dynamic_regularization_delta: eps,
                dynamic_regularization_epsilon: eps,
            },
            None => LltRegularization::default(),
        };
        match self {
            Direct::Dense { a, par } => {
                fill_dense(st, s, a.as_mut());
                let n = a.nrows();
                let mut mem = MemBuffer::new(cholesky_in_place_scratch::<f64>(
                    n,
                    *par,
                    Default::default(),
                ));
                let stack = MemStack::new(&mut mem);
                let params: LltParams = faer::Auto::<f64>::auto();
                cholesky_in_place(a.as_mut(), reg, *par, stack, params.into()).is_ok()
            }
            Direct::Sparse {
                col_ptr,
                row_idx,
                map,
                values,
                symbolic,
                l_values,
                par,
            } => {
                for (v, &m) in values.iter_mut().zip(map.iter()) {
                    *v = s[m as usize];
                }
                let n = st.nc_scalar();
                let pattern = SymbolicSparseColMatRef::new_checked(n, n, col_ptr, None, row_idx);
                let mat = SparseColMatRef::new(pattern, values);
                let mut mem = MemBuffer::new(
                    symbolic.factorize_numeric_llt_scratch::<f64>(*par, Default::default()),
                );
                let stack = MemStack::new(&mut mem);
                symbolic
                    .factorize_numeric_llt(
                        l_values,
                        mat,
                        Side::Upper,
                        reg,
                        *par,
                        stack,
                        Default::default(),
                    )
                    .is_ok()
            }
        }
    }

    /// Solves with the last factorisation, in place.
    pub(crate) fn solve(&self, x: &mut [f64]) {
        let n = x.len();
        let mut rhs = faer::MatMut::from_column_major_slice_mut(x, n, 1);
        match self {
            Direct::Dense { a, par } => {
                let mut mem = MemBuffer::new(faer::dyn_stack::StackReq::EMPTY);
                solve_in_place_with_conj(
                    a.as_ref(),
                    Conj::No,
                    rhs.as_mut(),
                    *par,
                    MemStack::new(&mut mem),
                );
            }
            Direct::Sparse {
                symbolic,
                l_values,
                par,
                ..
            } => {
                let llt = LltRef::new(symbolic, l_values);
                let mut mem = MemBuffer::new(symbolic.solve_in_place_scratch::<f64>(1, *par));
                llt.solve_in_place_with_conj(Conj::No, rhs.as_mut(), *par, MemStack::new(&mut mem));
            }
        }
    }
}

/// Writes the lower triangle of `S` into `a`. The previous factorisation overwrote `a` in place
/// (its fill-in lies in the zero blocks of `S`), so every entry is rewritten: zeros first.
fn fill_dense(st: &Structure, s: &[f64], mut a: MatMut<'_, f64>) {
    a.fill(0.0);
    for b in 0..st.nc {
        let db = st.c_dim[b];
        let cb = st.c_off[b];
        for p in st.s_col_start[b]..st.s_col_start[b + 1] {
            let ai = st.s_rows[p] as usize;
            let da = st.c_dim[ai];
            let ca = st.c_off[ai];
            let off = st.s_off[p];
            for l in 0..db {
                for r in 0..da {
                    let v = s[off + l * da + r];
                    // Lower triangle: row ≥ column.
                    if cb + l >= ca + r {
                        a[(cb + l, ca + r)] = v;
                    }
                }
            }
        }
    }
}

/// `out = S x` with the explicit block storage `s` (symmetric, upper blocks stored).
pub(crate) fn explicit_times(st: &Structure, s: &[f64], x: &[f64], out: &mut [f64]) {
    out.fill(0.0);
    for b in 0..st.nc {
        let db = st.c_dim[b];
        let cb = st.c_off[b];
        for p in st.s_col_start[b]..st.s_col_start[b + 1] {
            let a = st.s_rows[p] as usize;
            let da = st.c_dim[a];
            let ca = st.c_off[a];
            let off = st.s_off[p];
            for l in 0..db {
                for r in 0..da {
                    let v = s[off + l * da + r];
                    out[ca + r] += v * x[cb + l];
                    if a != b {
                        out[cb + l] += v * x[ca + r];
                    }
                }
            }
        }
    }
}

/// Result of a PCG solve.
pub(crate) struct PcgOutcome {
    pub iterations: usize,
    pub ok: bool,
}

/// Block-Jacobi preconditioner: inverses of the diagonal blocks of `S`, block `b` at
/// `st.c_moff[b]`. Returns `None` when a block is not positive definite.
pub(crate) fn block_jacobi(st: &Structure, sys: &System) -> Option<Vec<f64>> {
    let mut inv = vec![0.0; st.c_moff[st.nc]];
    let mut work = vec![0.0; 256];
    for b in 0..st.nc {
        let d = st.c_dim[b];
        if work.len() < d * d {
            work.resize(d * d, 0.0);
        }
        let off = st.s_block(b as u32, b)?;
        let m = &mut inv[st.c_moff[b]..st.c_moff[b + 1]];
        m.copy_from_slice(&sys.s[off..off + d * d]);
        if !spd_inverse(m, d, &mut work) {
            return None;
        }
    }
    Some(inv)
}

/// Preconditioned CG on `S x = rhs`: with the explicit `S` when the structure holds it (a block
/// product), else the implicit product. `x` receives the solution.
///
/// Stops with Ceres's criterion on the quadratic model `Q(x) = ½xᵀSx − bᵀx` (Nash & Sofer):
/// after iteration `i`, when `i·(Q_i − Q_{i−1})/Q_i < eta`, i.e. the last iteration improved the
/// model by less than `eta/i` of its value; or when the residual vanishes, or after
/// `max_iterations`. A residual-norm test would stop far too early on BAL-like systems, whose
/// residual is dominated by a few stiff coordinates (focal lengths).
pub(crate) fn pcg(
    st: &Structure,
    jac: &[f64],
    sys: &System,
    precond: &[f64],
    x: &mut [f64],
    eta: f64,
    max_iterations: usize,
) -> PcgOutcome {
    let n = st.nc_scalar();
    let b = &sys.rhs;
    let mut q = if st.explicit {
        Vec::new()
    } else {
        vec![0.0; st.n_rows]
    };
    let mut r = b.clone();
    x.fill(0.0);
    let b_norm = norm(b);
    if b_norm == 0.0 {
        return PcgOutcome {
            iterations: 0,
            ok: true,
        };
    }
    let mut z = vec![0.0; n];
    apply_precond(st, precond, &r, &mut z);
    let mut p = z.clone();
    let mut rz = dot(&r, &z);
    let mut ap = vec![0.0; n];
    let mut it = 0;
    let mut q_model = 0.0;
    while it < max_iterations {
        it += 1;
        if st.explicit {
            explicit_times_par(st, &sys.s, &p, &mut ap);
        } else {
            apply_s(st, jac, sys, &p, &mut ap, &mut q);
        }
        let pap = dot(&p, &ap);
        if pap.is_nan() || pap <= 0.0 || !pap.is_finite() {
            return PcgOutcome {
                iterations: it,
                ok: it > 1,
            };
        }
        let alpha = rz / pap;
        for i in 0..n {
            x[i] += alpha * p[i];
            r[i] -= alpha * ap[i];
        }
        // Q(x) = ½xᵀSx − bᵀx = −½ xᵀ(b + r) with r = b − Sx.
        let q_new = -0.5 * (dot(x, b) + dot(x, &r));
        let zeta = it as f64 * (q_new - q_model) / q_new;
        q_model = q_new;
        if zeta < eta || norm(&r) <= 1e-15 * b_norm {
            break;
        }
        apply_precond(st, precond, &r, &mut z);
        let rz_new = dot(&r, &z);
        let beta = rz_new / rz;
        rz = rz_new;
        for i in 0..n {
            p[i] = z[i] + beta * p[i];
        }
    }
    PcgOutcome {
        iterations: it,
        ok: x.iter().all(|v| v.is_finite()),
    }
}

/// `out = S x` from the explicit block storage, in parallel over the tasks' block ranges. Each
/// output block is summed by one task in a fixed order (its column, then its row), so the
/// result does not depend on the thread count.
pub(crate) fn explicit_times_par(st: &Structure, s: &[f64], x: &[f64], out: &mut [f64]) {
    let parts = st.split_by_tasks(out, false);
    parts.into_par_iter().zip(&st.tasks).for_each(|(o, task)| {
        let base = st.c_off[task.cols.start];
        for a in task.cols.clone() {
            let da = st.c_dim[a];
            let oa = &mut o[st.c_off[a] - base..st.c_off[a] - base + da];
            oa.fill(0.0);
            // Blocks (c, a), c ≤ a, of column a: out_a += S_caᵀ x_c.
            for p in st.s_col_start[a]..st.s_col_start[a + 1] {
                let c = st.s_rows[p] as usize;
                let dc = st.c_dim[c];
                let blk = &s[st.s_off[p]..st.s_off[p] + dc * da];
                let xc = &x[st.c_off[c]..st.c_off[c] + dc];
                for (l, col) in blk.chunks_exact(dc).enumerate() {
                    oa[l] += dot(col, xc);
                }
            }
            // Blocks (a, b), b > a, of row a: out_a += S_ab x_b.
            for &(b, off) in &st.s_row_blocks[st.s_row_start[a]..st.s_row_start[a + 1]] {
                let db = st.c_dim[b as usize];
                let blk = &s[off..off + da * db];
                let xb = &x[st.c_off[b as usize]..st.c_off[b as usize] + db];
                for (col, &xl) in blk.chunks_exact(da).zip(xb) {
                    for (o, v) in oa.iter_mut().zip(col) {
                        *o += v * xl;
                    }
                }
            }
        }
    });
}

fn apply_precond(st: &Structure, precond: &[f64], r: &[f64], z: &mut [f64]) {
    for b in 0..st.nc {
        let d = st.c_dim[b];
        let o = st.c_off[b];
        let m = &precond[st.c_moff[b]..st.c_moff[b + 1]];
        for i in 0..d {
            let mut s = 0.0;
            for k in 0..d {
                s += m[k * d + i] * r[o + k];
            }
            z[o + i] = s;
        }
    }
}

pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

pub(crate) fn norm(a: &[f64]) -> f64 {
    dot(a, a).sqrt()
}
