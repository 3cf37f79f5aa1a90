//! The reduced (Schur) system and its implicit form.
//!
//! With `C` the reduced blocks and `E` the eliminated ones, the damped normal equations are
//! ```text
//! [U + μD_c   W      ] [δc]     [g_c]        U = Σ F_iᵀF_i,  W = Σ F_iᵀE_i,  V = Σ E_iᵀE_i
//! [Wᵀ         V + μD_e] [δe] = − [g_e]        g = Jᵀr,  D = Ceres's clamped Jacobi diagonal
//! ```
//! (`F_i`, `E_i`: residual `i`'s Jacobian with respect to its `C` and `E` blocks; `V` is block
//! diagonal because a residual touches at most one eliminated block). Eliminating `δe`:
//! ```text
//! S δc = −g_c + W y,        S = U + μD_c − W V_μ⁻¹ Wᵀ,   y = V_μ⁻¹ g_e
//! δe   = −y − V_μ⁻¹ Wᵀ δc   (back-substitution, per eliminated block)
//! ```
//! `S` is built block by block: for each eliminated block `j` with cameras `a ≤ b`,
//! `S_ab −= W_aj V_j⁻¹ W_bjᵀ`. Tasks own column ranges of `S` (see [`super::structure`]), so
//! the build is parallel without locks and deterministic.
//!
//! The implicit form (PCG) never forms `S`:
//! `S x = Σ_i F_iᵀ (z_i − E_i w_j) + μD_c x` with `z_i = F_i x` and
//! `w_j = V_j⁻¹ Σ_{i∈j} E_iᵀ z_i`: one pass over eliminated blocks, one over `C` blocks.

// Index loops over small dense blocks read like the formulas they implement.
#![allow(clippy::needless_range_loop)]

use super::small::{mat_vec, spd_inverse};
use super::structure::{NONE, Structure, Task};
use super::system::{Damping, System, TaskOut};
use super::uniform;
use rayon::prelude::*;

/// Splits `buf` at the given ascending `ends` (each chunk `prev..end`).
fn split_at_ends(buf: &mut [f64], ends: impl Iterator<Item = usize>) -> Vec<&mut [f64]> {
    let mut out = Vec::new();
    let mut rest = buf;
    let mut done = 0;
    for end in ends {
        let (h, t) = std::mem::take(&mut rest).split_at_mut(end - done);
        out.push(h);
        rest = t;
        done = end;
    }
    out
}

/// Computes the undamped `V_j` and `g_e` from the stored residuals and Jacobians.
pub(crate) fn eliminated_blocks(st: &Structure, r: &[f64], jac: &[f64], sys: &mut System) {
    let v_parts = split_at_ends(&mut sys.v, st.chunks.iter().map(|(_, e)| st.e_moff[e.end]));
    let g_parts = split_at_ends(&mut sys.ge, st.chunks.iter().map(|(_, e)| st.e_off[e.end]));
    v_parts
        .into_par_iter()
        .zip(g_parts)
        .zip(&st.chunks)
        .for_each(|((v, g), (_, er))| {
            if uniform::eliminated_chunk(st, r, jac, er.clone(), v, g) {
                return;
            }
            let (m0, g0) = (st.e_moff[er.start], st.e_off[er.start]);
            for j in er.clone() {
                let ed = st.e_dim[j];
                let vj = &mut v[st.e_moff[j] - m0..st.e_moff[j] - m0 + ed * ed];
                let gj = &mut g[st.e_off[j] - g0..st.e_off[j] - g0 + ed];
                vj.fill(0.0);
                gj.fill(0.0);
                for k in st.e_res[j]..st.e_res[j + 1] {
                    let e = &st.res[k];
                    let dim = e.dim as usize;
                    let ej = &jac[e.e_jac..e.e_jac + dim * ed];
                    let ri = &r[e.row..e.row + dim];
                    for row in 0..dim {
                        let er_ = &ej[row * ed..row * ed + ed];
                        for p in 0..ed {
                            gj[p] += er_[p] * ri[row];
                            for q in 0..ed {
                                vj[p * ed + q] += er_[p] * er_[q];
                            }
                        }
                    }
                }
            }
        });
}

/// `V_μ⁻¹` and `y = V_μ⁻¹ g_e`; `false` when some damped `V_j` is not positive definite.
pub(crate) fn damp_eliminated(st: &Structure, sys: &mut System, damping: Damping) -> bool {
    let vi_parts = split_at_ends(
        &mut sys.vinv,
        st.chunks.iter().map(|(_, e)| st.e_moff[e.end]),
    );
    let y_parts = split_at_ends(&mut sys.ye, st.chunks.iter().map(|(_, e)| st.e_off[e.end]));
    let (v, ge) = (&sys.v, &sys.ge);
    vi_parts
        .into_par_iter()
        .zip(y_parts)
        .zip(&st.chunks)
        .map(|((vi, y), (_, er))| {
            let (m0, g0) = (st.e_moff[er.start], st.e_off[er.start]);
            let mut work = vec![0.0; 64];
            let mut ok = true;
            for j in er.clone() {
                let ed = st.e_dim[j];
                if work.len() < ed * ed {
                    work.resize(ed * ed, 0.0);
                }
                let m = st.e_moff[j];
                let vij = &mut vi[m - m0..m - m0 + ed * ed];
                vij.copy_from_slice(&v[m..m + ed * ed]);
                for p in 0..ed {
                    vij[p * ed + p] += damping.of(v[m + p * ed + p]);
                }
                if !spd_inverse(vij, ed, &mut work) {
                    ok = false;
                    vij.fill(0.0);
                }
                let o = st.e_off[j];
                mat_vec(vij, &ge[o..o + ed], &mut y[o - g0..o - g0 + ed], ed);
            }
            ok
        })
        .reduce(|| true, |a, b| a && b)
}

/// Builds `S`, `g_c`, `diag(U)` and the right-hand side `−g_c + W y` (needs
/// [`damp_eliminated`] first).
pub(crate) fn build(st: &Structure, r: &[f64], jac: &[f64], sys: &mut System, damping: Damping) {
    let s_parts = st.split_by_tasks(&mut sys.s, true);
    let gc_parts = st.split_by_tasks(&mut sys.gc, false);
    let rhs_parts = st.split_by_tasks(&mut sys.rhs, false);
    let diag_parts = st.split_by_tasks(&mut sys.diag_c, false);
    let damp_parts = st.split_by_tasks(&mut sys.damp_c, false);
    let (vinv, ye) = (&sys.vinv, &sys.ye);
    s_parts
        .into_par_iter()
        .zip(gc_parts)
        .zip(rhs_parts)
        .zip(diag_parts)
        .zip(damp_parts)
        .zip(&st.tasks)
        .for_each(|(((((s, gc), rhs), diag), damp), task)| {
            let mut out = TaskOut {
                s,
                gc,
                rhs,
                diag,
                s_base: st.s_off[st.s_col_start[task.cols.start]],
                c_base: st.c_off[task.cols.start],
            };
            let mut wbuf = Vec::new();
            if !uniform::build_task(st, task, r, jac, (vinv, ye), &mut out, &mut wbuf) {
                build_task(st, task, r, jac, vinv, ye, &mut out);
            }
            // Right-hand side and damping.
            for b in task.cols.clone() {
                let db = st.c_dim[b];
                let c0 = st.c_off[b] - out.c_base;
                let sb = st.s_block(b as u32, b).unwrap_or(0) - out.s_base;
                for q in 0..db {
                    out.rhs[c0 + q] -= out.gc[c0 + q];
                    let d = damping.of(out.diag[c0 + q]);
                    damp[c0 + q] = d;
                    out.s[sb + q * db + q] += d;
                }
            }
        });
}

/// Adds residual `k`'s `U`, `g_c` and `diag(U)` terms for the columns of `task`.
#[inline]
fn add_residual_terms(
    st: &Structure,
    task: &Task,
    k: usize,
    r: &[f64],
    jac: &[f64],
    out: &mut TaskOut<'_>,
) {
    let e = &st.res[k];
    let dim = e.dim as usize;
    let ri = &r[e.row..e.row + dim];
    let slots = st.slots_of(k);
    for sb in slots {
        if sb.c == NONE || !task.cols.contains(&(sb.c as usize)) {
            continue;
        }
        let b = sb.c as usize;
        let db = sb.rdim as usize;
        let fb = &jac[sb.jac..sb.jac + dim * db];
        let c0 = st.c_off[b] - out.c_base;
        for q in 0..db {
            let mut g = 0.0;
            let mut h = 0.0;
            for row in 0..dim {
                let f = fb[row * db + q];
                g += f * ri[row];
                h += f * f;
            }
            out.gc[c0 + q] += g;
            out.diag[c0 + q] += h;
        }
        for sa in slots {
            if sa.c == NONE || sa.c > sb.c {
                continue;
            }
            let da = sa.rdim as usize;
            let fa = &jac[sa.jac..sa.jac + dim * da];
            let Some(off) = st.s_block(sa.c, b) else {
                continue;
            };
            let blk = &mut out.s[off - out.s_base..off - out.s_base + da * db];
            for row in 0..dim {
                let far = &fa[row * da..row * da + da];
                let fbr = &fb[row * db..row * db + db];
                for q in 0..db {
                    let fq = fbr[q];
                    let col = &mut blk[q * da..q * da + da];
                    for p in 0..da {
                        col[p] += far[p] * fq;
                    }
                }
            }
        }
    }
}

fn build_task(
    st: &Structure,
    task: &Task,
    r: &[f64],
    jac: &[f64],
    vinv: &[f64],
    ye: &[f64],
    out: &mut TaskOut<'_>,
) {
    out.s.fill(0.0);
    out.gc.fill(0.0);
    out.rhs.fill(0.0);
    out.diag.fill(0.0);
    let mut wbuf: Vec<f64> = Vec::new();
    let mut woff: Vec<usize> = Vec::new();
    let mut tbuf: Vec<f64> = Vec::new();
    for &j in &task.points {
        let j = j as usize;
        let ed = st.e_dim[j];
        let cams = st.cams_of(j);
        woff.clear();
        let mut n = 0;
        for &c in cams {
            woff.push(n);
            n += st.c_dim[c as usize] * ed;
        }
        wbuf.clear();
        wbuf.resize(n, 0.0);
        for k in st.e_res[j]..st.e_res[j + 1] {
            let e = &st.res[k];
            let dim = e.dim as usize;
            let ej = &jac[e.e_jac..e.e_jac + dim * ed];
            for s in st.slots_of(k) {
                if s.c == NONE {
                    continue;
                }
                let cd = s.rdim as usize;
                let f = &jac[s.jac..s.jac + dim * cd];
                let w = &mut wbuf[woff[s.epos as usize]..woff[s.epos as usize] + cd * ed];
                for row in 0..dim {
                    let fr = &f[row * cd..row * cd + cd];
                    let er = &ej[row * ed..row * ed + ed];
                    for p in 0..cd {
                        let fp = fr[p];
                        let wp = &mut w[p * ed..p * ed + ed];
                        for m in 0..ed {
                            wp[m] += fp * er[m];
                        }
                    }
                }
            }
            add_residual_terms(st, task, k, r, jac, out);
        }
        let vi = &vinv[st.e_moff[j]..st.e_moff[j] + ed * ed];
        let yj = &ye[st.e_off[j]..st.e_off[j] + ed];
        for (qb, &b) in cams.iter().enumerate() {
            let b = b as usize;
            if !task.cols.contains(&b) {
                continue;
            }
            let db = st.c_dim[b];
            let wb = &wbuf[woff[qb]..woff[qb] + db * ed];
            // T = W_b V⁻¹ (db × ed).
            tbuf.clear();
            tbuf.resize(db * ed, 0.0);
            for q in 0..db {
                for m in 0..ed {
                    let mut acc = 0.0;
                    for l in 0..ed {
                        acc += wb[q * ed + l] * vi[l * ed + m];
                    }
                    tbuf[q * ed + m] = acc;
                }
            }
            let c0 = st.c_off[b] - out.c_base;
            for q in 0..db {
                let mut acc = 0.0;
                for m in 0..ed {
                    acc += wb[q * ed + m] * yj[m];
                }
                out.rhs[c0 + q] += acc;
            }
            let first = if st.explicit { 0 } else { qb };
            // Column `b`'s stored rows and `cams` are both increasing: one merge walk finds
            // the blocks `(a, b)` (a binary search per pair dominated long tracks).
            let (rows, offs) = st.s_column(b);
            let mut p = 0;
            for qa in first..=qb {
                let a = cams[qa];
                let da = st.c_dim[a as usize];
                while p < rows.len() && rows[p] < a {
                    p += 1;
                }
                if p == rows.len() || rows[p] != a {
                    continue;
                }
                let off = offs[p];
                let wa = &wbuf[woff[qa]..woff[qa] + da * ed];
                let blk = &mut out.s[off - out.s_base..off - out.s_base + da * db];
                for q in 0..db {
                    let tq = &tbuf[q * ed..q * ed + ed];
                    let col = &mut blk[q * da..q * da + da];
                    for p in 0..da {
                        let wp = &wa[p * ed..p * ed + ed];
                        let mut acc = 0.0;
                        for m in 0..ed {
                            acc += wp[m] * tq[m];
                        }
                        col[p] -= acc;
                    }
                }
            }
        }
    }
    for &k in &task.free_res {
        add_residual_terms(st, task, k as usize, r, jac, out);
    }
}

/// `z = Σ_{C slots} F_s x_c` for residual `k`.
#[inline]
fn f_times(st: &Structure, k: usize, jac: &[f64], x: &[f64], z: &mut [f64]) {
    let dim = st.res[k].dim as usize;
    z.fill(0.0);
    for s in st.slots_of(k) {
        if s.c == NONE {
            continue;
        }
        let cd = s.rdim as usize;
        let f = &jac[s.jac..s.jac + dim * cd];
        let xc = &x[st.c_off[s.c as usize]..st.c_off[s.c as usize] + cd];
        for row in 0..dim {
            let mut acc = 0.0;
            for p in 0..cd {
                acc += f[row * cd + p] * xc[p];
            }
            z[row] += acc;
        }
    }
}

/// Back-substitution `δe = −y − V_μ⁻¹ Wᵀ δc`.
pub(crate) fn back_substitute(
    st: &Structure,
    jac: &[f64],
    sys: &System,
    dc: &[f64],
    de: &mut [f64],
) {
    let parts = split_at_ends(de, st.chunks.iter().map(|(_, e)| st.e_off[e.end]));
    parts
        .into_par_iter()
        .zip(&st.chunks)
        .for_each(|(d, (_, er))| {
            if uniform::back_substitute_chunk(st, jac, sys, dc, er.clone(), d) {
                return;
            }
            let g0 = st.e_off[er.start];
            let mut z = [0.0f64; 16];
            let mut acc = vec![0.0; 16];
            for j in er.clone() {
                let ed = st.e_dim[j];
                acc.clear();
                acc.resize(ed, 0.0);
                for k in st.e_res[j]..st.e_res[j + 1] {
                    let e = &st.res[k];
                    let dim = e.dim as usize;
                    let z = &mut z[..dim];
                    f_times(st, k, jac, dc, z);
                    let ej = &jac[e.e_jac..e.e_jac + dim * ed];
                    for row in 0..dim {
                        for m in 0..ed {
                            acc[m] += ej[row * ed + m] * z[row];
                        }
                    }
                }
                let o = st.e_off[j];
                let vi = &sys.vinv[st.e_moff[j]..st.e_moff[j] + ed * ed];
                let dj = &mut d[o - g0..o - g0 + ed];
                mat_vec(vi, &acc, dj, ed);
                for m in 0..ed {
                    dj[m] = -sys.ye[o + m] - dj[m];
                }
            }
        });
}

/// `‖J δ‖²` for the full step `δ = (δc, δe)`.
pub(crate) fn jacobian_step_sq(st: &Structure, jac: &[f64], dc: &[f64], de: &[f64]) -> f64 {
    st.chunks
        .par_iter()
        .map(|(range, er)| {
            let mut sum = 0.0;
            if uniform::jacobian_step_sq_chunk(st, jac, dc, de, er.clone(), &mut sum) {
                return sum;
            }
            let mut z = [0.0f64; 16];
            for k in range.clone() {
                let e = &st.res[k];
                let dim = e.dim as usize;
                let z = &mut z[..dim];
                f_times(st, k, jac, dc, z);
                if e.e != NONE {
                    let j = e.e as usize;
                    let ed = st.e_dim[j];
                    let ej = &jac[e.e_jac..e.e_jac + dim * ed];
                    let dj = &de[st.e_off[j]..st.e_off[j] + ed];
                    for row in 0..dim {
                        for m in 0..ed {
                            z[row] += ej[row * ed + m] * dj[m];
                        }
                    }
                }
                sum += z.iter().map(|v| v * v).sum::<f64>();
            }
            sum
        })
        .collect::<Vec<_>>()
        .iter()
        .sum()
}

/// The implicit product `out = S x` (module doc). `q` has one entry per residual row.
pub(crate) fn apply_s(
    st: &Structure,
    jac: &[f64],
    sys: &System,
    x: &[f64],
    out: &mut [f64],
    q: &mut [f64],
) {
    let q_parts = split_at_ends(
        q,
        st.chunks
            .iter()
            .map(|(range, _)| st.res.get(range.end).map_or(st.n_rows, |e| e.row)),
    );
    q_parts
        .into_par_iter()
        .zip(&st.chunks)
        .for_each(|(qc, (range, er))| {
            let r0 = st.res.get(range.start).map_or(st.n_rows, |e| e.row);
            let mut acc = vec![0.0; 16];
            let mut w = vec![0.0; 16];
            for j in er.clone() {
                let ed = st.e_dim[j];
                acc.clear();
                acc.resize(ed, 0.0);
                for k in st.e_res[j]..st.e_res[j + 1] {
                    let e = &st.res[k];
                    let dim = e.dim as usize;
                    let z = &mut qc[e.row - r0..e.row - r0 + dim];
                    f_times(st, k, jac, x, z);
                    let ej = &jac[e.e_jac..e.e_jac + dim * ed];
                    for row in 0..dim {
                        for m in 0..ed {
                            acc[m] += ej[row * ed + m] * z[row];
                        }
                    }
                }
                w.clear();
                w.resize(ed, 0.0);
                mat_vec(
                    &sys.vinv[st.e_moff[j]..st.e_moff[j] + ed * ed],
                    &acc,
                    &mut w,
                    ed,
                );
                for k in st.e_res[j]..st.e_res[j + 1] {
                    let e = &st.res[k];
                    let dim = e.dim as usize;
                    let z = &mut qc[e.row - r0..e.row - r0 + dim];
                    let ej = &jac[e.e_jac..e.e_jac + dim * ed];
                    for row in 0..dim {
                        let mut s = 0.0;
                        for m in 0..ed {
                            s += ej[row * ed + m] * w[m];
                        }
                        z[row] -= s;
                    }
                }
            }
            let free_start = range.start.max(st.e_res[st.ne]);
            for k in free_start..range.end {
                let e = &st.res[k];
                let dim = e.dim as usize;
                f_times(st, k, jac, x, &mut qc[e.row - r0..e.row - r0 + dim]);
            }
        });
    let q: &[f64] = q;
    let out_parts = st.split_by_tasks(out, false);
    out_parts
        .into_par_iter()
        .zip(&st.tasks)
        .for_each(|(o, task)| {
            let c_base = st.c_off[task.cols.start];
            o.fill(0.0);
            for c in task.cols.clone() {
                let cd = st.c_dim[c];
                let oc = &mut o[st.c_off[c] - c_base..st.c_off[c] - c_base + cd];
                for &(k, si) in &st.c_res[st.c_res_start[c]..st.c_res_start[c + 1]] {
                    let e = &st.res[k as usize];
                    let dim = e.dim as usize;
                    let s = &st.slots[si as usize];
                    let f = &jac[s.jac..s.jac + dim * cd];
                    let qk = &q[e.row..e.row + dim];
                    for row in 0..dim {
                        let qr = qk[row];
                        for p in 0..cd {
                            oc[p] += f[row * cd + p] * qr;
                        }
                    }
                }
                let xo = st.c_off[c];
                for p in 0..cd {
                    oc[p] += sys.damp_c[xo + p] * x[xo + p];
                }
            }
        });
}
