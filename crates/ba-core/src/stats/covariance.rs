//! Covariances of estimated parameters, from the normal equations at the current point.
//!
//! With the whitened (σ-divided, robust-corrected) Jacobian `J` split as in
//! [`crate::solver`] into reduced blocks `C` and eliminated blocks `E`:
//! ```text
//! Cov(c)    = σ0² · S⁻¹                                     S = U − W V⁻¹ Wᵀ
//! Cov(p_j)  = σ0² · (V_j⁻¹ + V_j⁻¹ W_jᵀ S⁻¹ W_j V_j⁻¹)        (eliminated block j)
//! σ0²       = vᵀv / (m − n)                                 v: whitened residuals, vᵀv = 2·cost
//! ```
//! `m` counts scalar residuals and `n` free parameters. Covariances are returned in each
//! block's *natural tangent* coordinates (for a pose `[ω, v]`, radians then length), mapped
//! through the block's tangent map `A` as `A Cov Aᵀ`: fixed coordinates get zero rows, tied
//! ones identical rows. The reduced system is factorised once (dense Cholesky up to
//! `dense_max_dim` reduced coordinates, sparse otherwise); for eliminated blocks, `S⁻¹` is
//! formed densely when the reduced system has at most [`DENSE_INVERSE_MAX`] coordinates,
//! otherwise `S⁻¹ W_j V_j⁻¹` is solved per block.
//!
//! The condition number and rank of the normal matrix `JᵀJ` are computed on its unit-diagonal
//! scaling (a unitless matrix: mixed units would make the unscaled number meaningless), from
//! its eigenvalues; rank counts eigenvalues above `rank_tolerance · λ_max`.

// Index loops over small dense blocks read like the formulas they implement.
#![allow(clippy::needless_range_loop)]

use crate::solver::evaluate::evaluate;
use crate::solver::linear::Direct;
use crate::solver::lm::resolve_threads;
use crate::solver::schur::{Damping, System, build, damp_eliminated, eliminated_blocks};
use crate::solver::structure::{NONE, Role, Structure, eliminated_kind};
use crate::solver::{BlockId, Problem, SolveOptions};
use crate::{Error, Result};
use nalgebra::DMatrix;

/// Largest reduced system whose inverse is formed densely for eliminated-block covariances.
pub const DENSE_INVERSE_MAX: usize = 3000;

/// Covariances of the requested blocks.
#[derive(Debug, Clone)]
pub struct Covariance {
    /// Per requested block, its marginal covariance (natural tangent coordinates, σ0²-scaled).
    pub blocks: Vec<DMatrix<f64>>,
    /// The requested blocks that are not eliminated, in request order.
    pub joint_blocks: Vec<BlockId>,
    /// Offsets of `joint_blocks` in `joint` (one more entry than blocks).
    pub joint_offsets: Vec<usize>,
    /// Joint covariance of `joint_blocks` (natural tangent coordinates, σ0²-scaled).
    pub joint: DMatrix<f64>,
    /// `σ0² = vᵀv/(m − n)`.
    pub sigma0_squared: f64,
    /// Redundancy `m − n`.
    pub redundancy: usize,
}

/// One strongly correlated parameter pair of [`Covariance::correlations`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Correlation {
    /// First block and its tangent coordinate.
    pub a: (BlockId, usize),
    /// Second block and its tangent coordinate.
    pub b: (BlockId, usize),
    /// Correlation coefficient `ρ = C_ab / √(C_aa C_bb)`.
    pub rho: f64,
}

impl Covariance {
    /// Correlation coefficients of the joint covariance with `|ρ| > threshold`, each pair once
    /// (coordinates with zero variance are skipped).
    pub fn correlations(&self, threshold: f64) -> Vec<Correlation> {
        let n = self.joint.nrows();
        let mut owner = Vec::with_capacity(n);
        for (k, b) in self.joint_blocks.iter().enumerate() {
            for c in 0..self.joint_offsets[k + 1] - self.joint_offsets[k] {
                owner.push((*b, c));
            }
        }
        let mut out = Vec::new();
        for i in 0..n {
            for j in i + 1..n {
                let (vi, vj) = (self.joint[(i, i)], self.joint[(j, j)]);
                if vi <= 0.0 || vj <= 0.0 {
                    continue;
                }
                let rho = self.joint[(i, j)] / (vi * vj).sqrt();
                if rho.abs() > threshold {
                    out.push(Correlation {
                        a: owner[i],
                        b: owner[j],
                        rho,
                    });
                }
            }
        }
        out
    }
}

struct Prepared {
    st: Structure,
    sys: System,
    jac: Vec<f64>,
    direct: Option<Direct>,
    sigma0_squared: f64,
    redundancy: usize,
}

fn prepare(problem: &Problem, options: &SolveOptions) -> Result<Prepared> {
    let threads = resolve_threads(options.threads);
    let elim = eliminated_kind(problem, &options.elimination)?;
    let st = Structure::build(problem, elim, true, threads)?;
    let mut r = vec![0.0; st.n_rows];
    let mut jac = vec![0.0; st.jac[st.res.len()]];
    let sums = evaluate(problem, &st, &problem.values, Some((&mut r, &mut jac)));
    if !sums.ok {
        return Err(Error::Numerical(
            "residuals cannot be evaluated at the current point".into(),
        ));
    }
    let n = st.nc_scalar() + st.ne_scalar();
    if st.n_rows <= n {
        return Err(Error::Invalid(format!(
            "no redundancy: {} residuals for {n} free parameters",
            st.n_rows
        )));
    }
    let redundancy = st.n_rows - n;
    let sigma0_squared = 2.0 * sums.cost / redundancy as f64;
    let mut sys = System::new(&st);
    eliminated_blocks(&st, &r, &jac, &mut sys);
    if !damp_eliminated(&st, &mut sys, Damping::NONE) {
        return Err(Error::rank_deficient(
            "an eliminated block is not determined: no covariance",
        ));
    }
    build(&st, &r, &jac, &mut sys, Damping::NONE);
    let direct = if st.nc == 0 {
        None
    } else {
        let mut d = if st.nc_scalar() <= options.dense_max_dim {
            Direct::dense(&st, threads)
        } else {
            Direct::sparse(&st, threads).map_err(Error::Numerical)?
        };
        if !d.factor(&st, &sys.s, None) {
            return Err(Error::rank_deficient(
                "the reduced normal matrix is singular: no covariance",
            ));
        }
        Some(d)
    };
    Ok(Prepared {
        st,
        sys,
        jac,
        direct,
        sigma0_squared,
        redundancy,
    })
}

/// `W_j` (stacked over the block's cameras, `Σ c_dim × e_dim`, row-major per camera).
fn w_blocks(st: &Structure, jac: &[f64], j: usize) -> Vec<f64> {
    let ed = st.e_dim[j];
    let cams = st.cams_of(j);
    let mut woff = Vec::with_capacity(cams.len());
    let mut n = 0;
    for &c in cams {
        woff.push(n);
        n += st.c_dim[c as usize] * ed;
    }
    let mut w = vec![0.0; n];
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
            let o = woff[s.epos as usize];
            for row in 0..dim {
                for p in 0..cd {
                    for m in 0..ed {
                        w[o + p * ed + m] += f[row * cd + p] * ej[row * ed + m];
                    }
                }
            }
        }
    }
    w
}

/// Maps a reduced covariance of block `b` to its natural tangent coordinates.
fn to_natural(st: &Structure, b: usize, red: &DMatrix<f64>) -> DMatrix<f64> {
    match &st.maps[b] {
        None => red.clone(),
        Some(a) => {
            let n = st.blk_tangent[b] as usize;
            let k = red.nrows();
            let a = DMatrix::from_row_slice(n, k, a);
            &a * red * a.transpose()
        }
    }
}

/// Marginal covariances of `blocks` and the joint covariance of those not eliminated, at the
/// problem's current values (call after [`crate::solver::solve`]). Fixed blocks get a zero
/// matrix. Uses `options.elimination`, `dense_max_dim` and `threads`.
pub fn marginals(
    problem: &Problem,
    blocks: &[BlockId],
    options: &SolveOptions,
) -> Result<Covariance> {
    for b in blocks {
        problem.block(*b)?;
    }
    let prep = prepare(problem, options)?;
    let st = &prep.st;
    let jac = &prep.jac;
    let s2 = prep.sigma0_squared;
    let ncs = st.nc_scalar();
    let solve_cols = |cols: &mut DMatrix<f64>| {
        if let Some(d) = &prep.direct {
            for mut c in cols.column_iter_mut() {
                d.solve(c.as_mut_slice());
            }
        }
    };
    // Joint covariance of the C-side blocks.
    let mut joint_blocks = Vec::new();
    let mut joint_offsets = vec![0];
    let mut red_cols = Vec::new();
    for b in blocks {
        if let Role::C(c) = st.role[b.0 as usize] {
            joint_blocks.push(*b);
            let c = c as usize;
            red_cols.push(c);
        }
    }
    let red_n: usize = red_cols.iter().map(|&c| st.c_dim[c]).sum();
    let mut rhs = DMatrix::zeros(ncs, red_n);
    let mut col = 0;
    for &c in &red_cols {
        for q in 0..st.c_dim[c] {
            rhs[(st.c_off[c] + q, col)] = 1.0;
            col += 1;
        }
    }
    solve_cols(&mut rhs);
    let mut red_joint = DMatrix::zeros(red_n, red_n);
    let mut ri = 0;
    for &ci in &red_cols {
        for p in 0..st.c_dim[ci] {
            for (cj_col, v) in red_joint.row_mut(ri).iter_mut().enumerate() {
                *v = rhs[(st.c_off[ci] + p, cj_col)] * s2;
            }
            ri += 1;
        }
    }
    // Natural-coordinate joint: block-diagonal map.
    let nat_dims: Vec<usize> = joint_blocks
        .iter()
        .map(|b| st.blk_tangent[b.0 as usize] as usize)
        .collect();
    let nat_n: usize = nat_dims.iter().sum();
    let mut a_all = DMatrix::zeros(nat_n, red_n);
    let (mut ro, mut co) = (0, 0);
    for (k, b) in joint_blocks.iter().enumerate() {
        let bi = b.0 as usize;
        let kd = st.blk_rdim[bi] as usize;
        let n = nat_dims[k];
        match &st.maps[bi] {
            None => {
                for i in 0..n {
                    a_all[(ro + i, co + i)] = 1.0;
                }
            }
            Some(a) => {
                for i in 0..n {
                    for j in 0..kd {
                        a_all[(ro + i, co + j)] = a[i * kd + j];
                    }
                }
            }
        }
        joint_offsets.push(ro + n);
        ro += n;
        co += kd;
    }
    let joint = &a_all * red_joint * a_all.transpose();

    // Dense S⁻¹ for eliminated blocks when affordable.
    let wants_e = blocks
        .iter()
        .any(|b| matches!(st.role[b.0 as usize], Role::E(_)));
    let s_inv = if wants_e && ncs > 0 && ncs <= DENSE_INVERSE_MAX {
        let mut id = DMatrix::identity(ncs, ncs);
        solve_cols(&mut id);
        Some(id)
    } else {
        None
    };
    let mut out_blocks = Vec::with_capacity(blocks.len());
    let mut jk = 0;
    for b in blocks {
        let bi = b.0 as usize;
        let m = match st.role[bi] {
            Role::Fixed => {
                let n = st.blk_tangent[bi] as usize;
                DMatrix::zeros(n, n)
            }
            Role::C(_) => {
                let (o0, o1) = (joint_offsets[jk], joint_offsets[jk + 1]);
                jk += 1;
                joint.view((o0, o0), (o1 - o0, o1 - o0)).into_owned()
            }
            Role::E(j) => {
                let j = j as usize;
                let ed = st.e_dim[j];
                let vinv = DMatrix::from_row_slice(
                    ed,
                    ed,
                    &prep.sys.vinv[st.e_moff[j]..st.e_moff[j] + ed * ed],
                );
                let cams = st.cams_of(j);
                let w = w_blocks(st, jac, j);
                // Z = W V⁻¹ as an ncs × ed matrix (rows of the block's cameras only).
                let mut z = DMatrix::zeros(ncs, ed);
                let mut o = 0;
                for &c in cams {
                    let cd = st.c_dim[c as usize];
                    let wc = DMatrix::from_row_slice(cd, ed, &w[o..o + cd * ed]);
                    let zc = wc * &vinv;
                    z.view_mut((st.c_off[c as usize], 0), (cd, ed))
                        .copy_from(&zc);
                    o += cd * ed;
                }
                let y = match &s_inv {
                    Some(si) => si * &z,
                    None => {
                        let mut y = z.clone();
                        solve_cols(&mut y);
                        y
                    }
                };
                let red = (&vinv + z.transpose() * y) * s2;
                to_natural(st, bi, &red)
            }
        };
        out_blocks.push(m);
    }
    Ok(Covariance {
        blocks: out_blocks,
        joint_blocks,
        joint_offsets,
        joint,
        sigma0_squared: s2,
        redundancy: prep.redundancy,
    })
}

/// Condition number and rank of the unit-diagonal normal matrix `JᵀJ` over all free
/// parameters (module doc). For problems with at most `limit` free parameters.
pub fn normal_matrix_condition(
    problem: &Problem,
    options: &SolveOptions,
    limit: usize,
) -> Result<(f64, usize)> {
    let st = Structure::build(problem, None, true, resolve_threads(options.threads))?;
    let n = st.nc_scalar();
    if n > limit {
        return Err(Error::Invalid(format!(
            "{n} free parameters exceed the limit of {limit} for a dense eigen-decomposition"
        )));
    }
    let mut r = vec![0.0; st.n_rows];
    let mut jac = vec![0.0; st.jac[st.res.len()]];
    if !evaluate(problem, &st, &problem.values, Some((&mut r, &mut jac))).ok {
        return Err(Error::Numerical(
            "residuals cannot be evaluated at the current point".into(),
        ));
    }
    let mut sys = System::new(&st);
    build(&st, &r, &jac, &mut sys, Damping::NONE);
    let mut h = faer::Mat::<f64>::zeros(n, n);
    for b in 0..st.nc {
        let db = st.c_dim[b];
        for p in st.s_col_start[b]..st.s_col_start[b + 1] {
            let a = st.s_rows[p] as usize;
            let da = st.c_dim[a];
            for l in 0..db {
                for rr in 0..da {
                    let v = sys.s[st.s_off[p] + l * da + rr];
                    h[(st.c_off[a] + rr, st.c_off[b] + l)] = v;
                    h[(st.c_off[b] + l, st.c_off[a] + rr)] = v;
                }
            }
        }
    }
    let d: Vec<f64> = (0..n).map(|i| h[(i, i)]).collect();
    for i in 0..n {
        for j in 0..n {
            let s = (d[i] * d[j]).sqrt();
            h[(i, j)] = if s > 0.0 { h[(i, j)] / s } else { 0.0 };
        }
    }
    let eig = h
        .self_adjoint_eigenvalues(faer::Side::Lower)
        .map_err(|e| Error::Numerical(format!("eigen-decomposition failed: {e:?}")))?;
    let max = eig.iter().fold(0.0f64, |m, v| m.max(*v));
    let min = eig.iter().fold(f64::INFINITY, |m, v| m.min(*v));
    let rank = eig
        .iter()
        .filter(|v| **v > options.rank_tolerance * max)
        .count();
    let cond = if min > 0.0 { max / min } else { f64::INFINITY };
    Ok((cond, rank))
}
