//! Fixed-size kernels for problems whose residuals all have one shape: `R` rows, at most one
//! reduced block of `CD` free coordinates and exactly one eliminated block of `ED` (BAL:
//! `R = 2`, a 9-dim camera, a 3-dim point). The algebra is that of [`super::schur`]; only the
//! loops differ: every small product has compile-time sizes, so it is unrolled and
//! vectorised, and no per-block offsets or dimensions are looked up in the inner loops.
//!
//! [`Shape::detect`](super::structure::Shape::detect) decides whether a structure qualifies (every point sees each of its
//! cameras once, no residual without an eliminated block) and the entry points here return
//! `false` for any other structure, so the callers fall back to the generic loops.
//!
//! Per eliminated block `j` with residuals `i` (camera `c_i`, Jacobians `F_i`, `E_i`):
//! ```text
//! W_i = F_iᵀ E_i (CD × ED),   T_i = W_i V_μ⁻¹
//! S_{c_a c_b} −= W_a T_bᵀ  (a ≤ b),   rhs_{c_b} += W_b y_j,   U_{c_i c_i} += F_iᵀ F_i
//! ```

// Index loops over small dense blocks read like the formulas they implement.
#![allow(clippy::needless_range_loop)]

use super::structure::{NONE, Shape, Structure, Task};
use super::system::{System, TaskOut};
use nalgebra::{SMatrix, SVector};

/// Calls `$f::<R, CD, ED>($args…)` for the structure's shape; `false` when it has none.
macro_rules! dispatch {
    ($st:expr, $f:ident ( $($arg:expr),* )) => {
        match $st.uniform {
            Some(Shape { r: 2, cd: 9, ed: 3 }) => { $f::<2, 9, 3>($($arg),*); true }
            Some(Shape { r: 2, cd: 6, ed: 3 }) => { $f::<2, 6, 3>($($arg),*); true }
            Some(Shape { r: 2, cd: 7, ed: 3 }) => { $f::<2, 7, 3>($($arg),*); true }
            _ => false,
        }
    };
}

/// Row-major `R × C` at the start of `s`.
#[inline(always)]
fn load<const R: usize, const C: usize>(s: &[f64]) -> SMatrix<f64, R, C> {
    SMatrix::from_row_slice(&s[..R * C])
}

/// `(C index, position in the eliminated block's camera list, F offset)` of residual `k`.
#[inline(always)]
fn camera_slot(st: &Structure, k: usize) -> Option<(usize, usize, usize)> {
    st.slots_of(k)
        .iter()
        .find(|s| s.c != NONE)
        .map(|s| (s.c as usize, s.epos as usize, s.jac))
}

/// Undamped `V_j` and `g_e` of eliminated blocks `er` into their chunk's slices.
pub(crate) fn eliminated_chunk(
    st: &Structure,
    r: &[f64],
    jac: &[f64],
    er: std::ops::Range<usize>,
    v: &mut [f64],
    g: &mut [f64],
) -> bool {
    dispatch!(st, eliminated_n(st, r, jac, er.clone(), &mut *v, &mut *g))
}

fn eliminated_n<const R: usize, const CD: usize, const ED: usize>(
    st: &Structure,
    r: &[f64],
    jac: &[f64],
    er: std::ops::Range<usize>,
    v: &mut [f64],
    g: &mut [f64],
) {
    let (m0, g0) = (st.e_moff[er.start], st.e_off[er.start]);
    for j in er {
        let mut vj = SMatrix::<f64, ED, ED>::zeros();
        let mut gj = SVector::<f64, ED>::zeros();
        for k in st.e_res[j]..st.e_res[j + 1] {
            let e = &st.res[k];
            let ej = load::<R, ED>(&jac[e.e_jac..]);
            let rk = SVector::<f64, R>::from_column_slice(&r[e.row..e.row + R]);
            vj += ej.tr_mul(&ej);
            gj += ej.tr_mul(&rk);
        }
        let m = st.e_moff[j] - m0;
        // Symmetric: row-major and column-major agree.
        v[m..m + ED * ED].copy_from_slice(vj.as_slice());
        let o = st.e_off[j] - g0;
        g[o..o + ED].copy_from_slice(gj.as_slice());
    }
}

/// One task of the reduced-system build (see [`super::schur::build`]); `w` is scratch.
pub(crate) fn build_task(
    st: &Structure,
    task: &Task,
    r: &[f64],
    jac: &[f64],
    sys: (&[f64], &[f64]),
    out: &mut TaskOut<'_>,
    w: &mut Vec<f64>,
) -> bool {
    let arch = pulp::Arch::new();
    let fused = !matches!(arch, pulp::Arch::Scalar);
    arch.dispatch(BuildTask {
        st,
        task,
        r,
        jac,
        sys,
        out,
        w,
        fused,
    })
}

/// [`build_task`] as a `pulp` operation, so the kernels are compiled for the detected
/// instruction set (everything below is `#[inline(always)]`).
struct BuildTask<'a, 'b> {
    st: &'a Structure,
    task: &'a Task,
    r: &'a [f64],
    jac: &'a [f64],
    sys: (&'a [f64], &'a [f64]),
    out: &'a mut TaskOut<'b>,
    w: &'a mut Vec<f64>,
    fused: bool,
}

impl pulp::WithSimd for BuildTask<'_, '_> {
    type Output = bool;

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) -> bool {
        let BuildTask {
            st,
            task,
            r,
            jac,
            sys,
            out,
            w,
            fused,
        } = self;
        dispatch!(
            st,
            build_task_n(st, task, r, jac, sys, &mut *out, &mut *w, fused)
        )
    }
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn build_task_n<const R: usize, const CD: usize, const ED: usize>(
    st: &Structure,
    task: &Task,
    r: &[f64],
    jac: &[f64],
    (vinv, ye): (&[f64], &[f64]),
    out: &mut TaskOut<'_>,
    wbuf: &mut Vec<f64>,
    fused: bool,
) {
    out.s.fill(0.0);
    out.gc.fill(0.0);
    out.rhs.fill(0.0);
    out.diag.fill(0.0);
    let (s_base, c_base) = (out.s_base, out.c_base);
    for &j in &task.points {
        let j = j as usize;
        let cams = st.cams_of(j);
        let lo = cams.partition_point(|&c| (c as usize) < task.cols.start);
        let hi = cams.partition_point(|&c| (c as usize) < task.cols.end);
        if lo == hi {
            continue;
        }
        wbuf.clear();
        wbuf.resize(hi * CD * ED, 0.0);
        for k in st.e_res[j]..st.e_res[j + 1] {
            let Some((c, epos, fjac)) = camera_slot(st, k) else {
                continue;
            };
            if epos >= hi {
                continue;
            }
            let e = &st.res[k];
            let f = load::<R, CD>(&jac[fjac..]);
            let ej = load::<R, ED>(&jac[e.e_jac..]);
            let w: SMatrix<f64, CD, ED> = f.tr_mul(&ej);
            wbuf[epos * CD * ED..(epos + 1) * CD * ED].copy_from_slice(w.as_slice());
            if epos >= lo {
                let rk = SVector::<f64, R>::from_column_slice(&r[e.row..e.row + R]);
                let g: SVector<f64, CD> = f.tr_mul(&rk);
                let c0 = st.c_off[c] - c_base;
                let u: SMatrix<f64, CD, CD> = f.tr_mul(&f);
                for q in 0..CD {
                    out.gc[c0 + q] += g[q];
                    out.diag[c0 + q] += u[(q, q)];
                }
                // The diagonal block is the last of its column (rows ascending, a ≤ b).
                let off = st.s_off[st.s_col_start[c + 1] - 1] - s_base;
                let blk = &mut out.s[off..off + CD * CD];
                for (b, a) in blk.iter_mut().zip(u.as_slice()) {
                    *b += a;
                }
            }
        }
        let vi =
            SMatrix::<f64, ED, ED>::from_row_slice(&vinv[st.e_moff[j]..st.e_moff[j] + ED * ED]);
        let y = SVector::<f64, ED>::from_column_slice(&ye[st.e_off[j]..st.e_off[j] + ED]);
        for qb in lo..hi {
            let b = cams[qb] as usize;
            let wb =
                SMatrix::<f64, CD, ED>::from_column_slice(&wbuf[qb * CD * ED..(qb + 1) * CD * ED]);
            let t: SMatrix<f64, CD, ED> = wb * vi;
            let wy: SVector<f64, CD> = wb * y;
            let c0 = st.c_off[b] - c_base;
            for q in 0..CD {
                out.rhs[c0 + q] += wy[q];
            }
            let first = if st.explicit { 0 } else { qb };
            let col = &st.s_rows[st.s_col_start[b]..st.s_col_start[b + 1]];
            let offs = &st.s_off[st.s_col_start[b]..st.s_col_start[b + 1]];
            let mut p = 0;
            for qa in first..=qb {
                let a = cams[qa];
                // Rows of column b and cams are both ascending: search forward only.
                p += col[p..].partition_point(|&x| x < a);
                let off = offs[p] - s_base;
                let wa = &wbuf[qa * CD * ED..(qa + 1) * CD * ED];
                let blk = &mut out.s[off..off + CD * CD];
                if fused {
                    sub_product::<CD, ED, true>(blk, wa, &t);
                } else {
                    sub_product::<CD, ED, false>(blk, wa, &t);
                }
            }
        }
    }
}

/// `blk −= W_a T_bᵀ` with `blk` column-major `CD × CD` and `W_a` column-major `CD × ED`;
/// `FUSED`: with fused multiply-adds (only where the CPU has them: without, `mul_add` is a
/// library call).
#[inline(always)]
fn sub_product<const CD: usize, const ED: usize, const FUSED: bool>(
    blk: &mut [f64],
    wa: &[f64],
    t: &SMatrix<f64, CD, ED>,
) {
    let wa = SMatrix::<f64, CD, ED>::from_column_slice(wa);
    for (q, col) in blk.chunks_exact_mut(CD).enumerate() {
        let mut acc = [0.0; CD];
        acc.copy_from_slice(col);
        for m in 0..ED {
            let tq = -t[(q, m)];
            let wm = &wa.data.0[m];
            for p in 0..CD {
                acc[p] = if FUSED {
                    wm[p].mul_add(tq, acc[p])
                } else {
                    acc[p] + wm[p] * tq
                };
            }
        }
        col.copy_from_slice(&acc);
    }
}

/// Back-substitution `δe_j = −y_j − V_μ⁻¹ Σ E_iᵀ F_i δc` for eliminated blocks `er`.
pub(crate) fn back_substitute_chunk(
    st: &Structure,
    jac: &[f64],
    sys: &System,
    dc: &[f64],
    er: std::ops::Range<usize>,
    d: &mut [f64],
) -> bool {
    dispatch!(st, back_substitute_n(st, jac, sys, dc, er.clone(), &mut *d))
}

fn back_substitute_n<const R: usize, const CD: usize, const ED: usize>(
    st: &Structure,
    jac: &[f64],
    sys: &System,
    dc: &[f64],
    er: std::ops::Range<usize>,
    d: &mut [f64],
) {
    let g0 = st.e_off[er.start];
    for j in er {
        let mut acc = SVector::<f64, ED>::zeros();
        for k in st.e_res[j]..st.e_res[j + 1] {
            let Some((c, _, fjac)) = camera_slot(st, k) else {
                continue;
            };
            let e = &st.res[k];
            let f = load::<R, CD>(&jac[fjac..]);
            let ej = load::<R, ED>(&jac[e.e_jac..]);
            let x = SVector::<f64, CD>::from_column_slice(&dc[st.c_off[c]..st.c_off[c] + CD]);
            acc += ej.tr_mul(&(f * x));
        }
        let o = st.e_off[j];
        let vi =
            SMatrix::<f64, ED, ED>::from_row_slice(&sys.vinv[st.e_moff[j]..st.e_moff[j] + ED * ED]);
        let dj = vi * acc;
        for m in 0..ED {
            d[o - g0 + m] = -sys.ye[o + m] - dj[m];
        }
    }
}

/// `Σ ‖F_i δc + E_i δe‖²` over the residuals of eliminated blocks `er`.
pub(crate) fn jacobian_step_sq_chunk(
    st: &Structure,
    jac: &[f64],
    dc: &[f64],
    de: &[f64],
    er: std::ops::Range<usize>,
    sum: &mut f64,
) -> bool {
    dispatch!(
        st,
        jacobian_step_sq_n(st, jac, dc, de, er.clone(), &mut *sum)
    )
}

fn jacobian_step_sq_n<const R: usize, const CD: usize, const ED: usize>(
    st: &Structure,
    jac: &[f64],
    dc: &[f64],
    de: &[f64],
    er: std::ops::Range<usize>,
    sum: &mut f64,
) {
    for j in er {
        let xe = SVector::<f64, ED>::from_column_slice(&de[st.e_off[j]..st.e_off[j] + ED]);
        for k in st.e_res[j]..st.e_res[j + 1] {
            let e = &st.res[k];
            let mut z: SVector<f64, R> = load::<R, ED>(&jac[e.e_jac..]) * xe;
            if let Some((c, _, fjac)) = camera_slot(st, k) {
                let x = SVector::<f64, CD>::from_column_slice(&dc[st.c_off[c]..st.c_off[c] + CD]);
                z += load::<R, CD>(&jac[fjac..]) * x;
            }
            *sum += z.norm_squared();
        }
    }
}
