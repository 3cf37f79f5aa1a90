//! The fixed structure of a solve, computed once: which blocks are eliminated (`E`) and which
//! form the reduced system (`C`), residuals ordered by their eliminated block, contiguous
//! Jacobian storage, the block pattern of the reduced matrix `S` and the partition of its
//! columns into parallel tasks.
//!
//! Layout:
//! - residuals are stored in *evaluation order*: grouped by eliminated block (`e_res[j]..
//!   e_res[j+1]`), then the residuals that touch no eliminated block;
//! - residual `k`'s rows are `rows[k]..rows[k] + dim`, its Jacobian occupies
//!   `jac[k]..jac[k+1]`: one row-major `dim × rdim` matrix per non-fixed block, in the
//!   residual's own block order (`rdim` = free tangent coordinates of the block);
//! - `S` keeps the upper block triangle `a ≤ b`, stored by block column `b` with rows sorted;
//!   block `(a, b)` is `dim_a × dim_b` column-major at `s_off`;
//! - task `t` owns the columns `tasks[t].cols` of `S` (contiguous in storage), lists the
//!   eliminated blocks and the residuals without one that touch those columns, so tasks write
//!   disjoint memory and the sum order (hence the result) does not depend on thread count.

// Index loops over small dense blocks read like the formulas they implement.
#![allow(clippy::needless_range_loop)]

use super::loss::Loss;
use super::options::{Elimination, SolveOptions};
use super::problem::{BlockKind, Problem};
use crate::{Error, Result};
use std::ops::Range;

/// No index.
pub(crate) const NONE: u32 = u32::MAX;

/// Where a problem block goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Role {
    Fixed,
    C(u32),
    E(u32),
}

/// One block slot of a residual.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Slot {
    /// Problem block index.
    pub block: u32,
    /// `C` index, or [`NONE`].
    pub c: u32,
    /// Position of `c` in the eliminated block's camera list ([`NONE`] without one).
    pub epos: u32,
    /// Offset of this slot's reduced Jacobian in the Jacobian storage ([`NONE`]-like
    /// `usize::MAX` for fixed blocks).
    pub jac: usize,
    /// Free tangent coordinates (0 for fixed blocks).
    pub rdim: u32,
}

/// One residual in evaluation order.
#[derive(Debug, Clone, Copy)]
pub(crate) struct ResEntry {
    /// Index of the residual in the problem.
    pub index: u32,
    pub dim: u32,
    /// First row in the residual vector.
    pub row: usize,
    /// Slots `slots.start..slots.end` of [`Structure::slots`].
    pub slots: (u32, u32),
    /// Eliminated block, or [`NONE`].
    pub e: u32,
    /// Jacobian offset of the eliminated slot.
    pub e_jac: usize,
    /// Index into [`Structure::losses`].
    pub loss: u32,
    pub inv_sigma: f64,
}

/// A parallel task of the reduced-system build.
#[derive(Debug, Clone)]
pub(crate) struct Task {
    pub cols: Range<usize>,
    pub points: Vec<u32>,
    pub free_res: Vec<u32>,
}

pub(crate) struct Structure {
    pub role: Vec<Role>,
    /// Per problem block: reduced tangent map (`None` = identity).
    pub maps: Vec<Option<Vec<f64>>>,
    pub blk_off: Vec<usize>,
    pub blk_len: Vec<u32>,
    pub blk_tangent: Vec<u32>,
    pub blk_rdim: Vec<u32>,

    pub c_block: Vec<u32>,
    pub c_dim: Vec<usize>,
    pub c_off: Vec<usize>,
    /// Offsets of the `c_dim²` matrices of each reduced block (preconditioner storage).
    pub c_moff: Vec<usize>,
    pub nc: usize,
    pub e_block: Vec<u32>,
    pub e_dim: Vec<usize>,
    pub e_off: Vec<usize>,
    /// Offsets of the `e_dim²` matrices of each eliminated block.
    pub e_moff: Vec<usize>,
    pub ne: usize,

    pub res: Vec<ResEntry>,
    pub slots: Vec<Slot>,
    /// Offsets of each residual's Jacobian (len = residuals + 1).
    pub jac: Vec<usize>,
    /// `e_res[j]..e_res[j + 1]` are eliminated block `j`'s residuals; `e_res[ne]..` have none.
    pub e_res: Vec<usize>,
    pub n_rows: usize,
    pub losses: Vec<Loss>,

    pub e_cams_start: Vec<usize>,
    pub e_cams: Vec<u32>,

    /// Whether `S` holds off-diagonal blocks (explicit solvers) or only diagonal blocks (PCG).
    pub explicit: bool,
    pub s_col_start: Vec<usize>,
    pub s_rows: Vec<u32>,
    pub s_off: Vec<usize>,
    pub s_len: usize,
    /// Per block row `a`: the stored blocks `(a, b)` with `b > a` as `(b, offset)` pairs, at
    /// `s_row_start[a]..s_row_start[a + 1]` (the transpose of the column index, for products
    /// that write each output block once).
    pub s_row_start: Vec<usize>,
    pub s_row_blocks: Vec<(u32, usize)>,
    pub tasks: Vec<Task>,

    /// Residual chunks for parallel evaluation, aligned on eliminated-block boundaries:
    /// `(residual range, eliminated block range)`.
    pub chunks: Vec<(Range<usize>, Range<usize>)>,
    /// Per `C` block: `(residual, slot)` pairs touching it (PCG products only).
    pub c_res_start: Vec<usize>,
    pub c_res: Vec<(u32, u32)>,
    /// The common residual shape, when the fixed-size kernels of [`super::uniform`] apply.
    pub uniform: Option<Shape>,
    /// No block has fixed or tied coordinates: reduced Jacobians are the natural ones.
    pub identity_maps: bool,
}

/// The common shape of every residual of a uniform structure (the fixed-size kernels of
/// [`super::uniform`] exist for the [`SUPPORTED`] shapes).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Shape {
    /// Residual rows.
    pub r: usize,
    /// Free coordinates of the reduced (camera) block.
    pub cd: usize,
    /// Free coordinates of the eliminated (point) block.
    pub ed: usize,
}

/// The shapes with compiled kernels.
const SUPPORTED: [Shape; 3] = [
    Shape { r: 2, cd: 9, ed: 3 },
    Shape { r: 2, cd: 6, ed: 3 },
    Shape { r: 2, cd: 7, ed: 3 },
];

impl Shape {
    /// The shape of `st` when it qualifies for the fixed-size kernels.
    pub(crate) fn detect(st: &Structure) -> Option<Shape> {
        if st.ne == 0 || st.e_res[st.ne] != st.res.len() {
            return None;
        }
        let first = st.res.first()?;
        let r = first.dim as usize;
        let ed = st.e_dim[0];
        let cd = st.c_dim.first().copied().unwrap_or(0);
        let shape = Shape { r, cd, ed };
        if !SUPPORTED.contains(&shape)
            || st.e_dim.iter().any(|&d| d != ed)
            || st.c_dim.iter().any(|&d| d != cd)
        {
            return None;
        }
        for j in 0..st.ne {
            let mut with_camera = 0;
            for k in st.e_res[j]..st.e_res[j + 1] {
                let e = &st.res[k];
                if e.dim as usize != r {
                    return None;
                }
                let mut reduced = 0;
                let mut eliminated = 0;
                for s in st.slots_of(k) {
                    if s.rdim == 0 {
                        continue;
                    }
                    if s.c != NONE {
                        reduced += 1;
                    } else {
                        eliminated += 1;
                    }
                }
                if reduced > 1 || eliminated != 1 {
                    return None;
                }
                with_camera += reduced;
            }
            // Each camera of the block once (a repeated observation would need summing W).
            if with_camera != st.cams_of(j).len() {
                return None;
            }
        }
        Some(shape)
    }
}

/// Decides the eliminated kind (see [`Elimination`]).
pub(crate) fn eliminated_kind(
    problem: &Problem,
    options: &SolveOptions,
) -> Result<Option<BlockKind>> {
    let candidates: Vec<BlockKind> = match &options.elimination {
        Elimination::None => return Ok(None),
        Elimination::Kind(k) => vec![*k],
        Elimination::Auto => return Ok(super::elimination::auto(problem, options)),
    };
    let elimination = &options.elimination;
    for kind in candidates {
        let is_free_kind = |b: usize| {
            let info = &problem.blocks[b];
            info.kind == kind && info.tangent_map().0 > 0
        };
        if !(0..problem.blocks.len()).any(is_free_kind) {
            continue;
        }
        let ok = problem.residuals.iter().all(|r| {
            problem.residual_blocks[r.blocks.clone()]
                .iter()
                .filter(|b| is_free_kind(b.0 as usize))
                .count()
                <= 1
        });
        if ok {
            return Ok(Some(kind));
        }
        if matches!(elimination, Elimination::Kind(_)) {
            return Err(Error::Invalid(format!(
                "cannot eliminate {kind:?} blocks: a residual touches more than one"
            )));
        }
    }
    Ok(None)
}

/// Numbers the eliminated blocks in the lexicographic order of their sorted `C` block lists
/// (then by block index). Blocks seen by the same cameras update the same blocks of `S`, so
/// visiting them one after another keeps those in cache, while the Jacobian, `V⁻¹` and the
/// residuals are still read in storage order.
fn renumber_eliminated(
    problem: &Problem,
    role: &mut [Role],
    e_block: &mut Vec<u32>,
    e_dim: &mut Vec<usize>,
) {
    let ne = e_block.len();
    if ne < 2 {
        return;
    }
    // C blocks of each eliminated block, CSR.
    let mut count = vec![0usize; ne + 1];
    let parts = |r: &super::problem::ResidualBlock| {
        let blocks = &problem.residual_blocks[r.blocks.clone()];
        let e = blocks.iter().find_map(|b| match role[b.0 as usize] {
            Role::E(j) => Some(j as usize),
            _ => None,
        });
        (e, blocks)
    };
    for r in &problem.residuals {
        if let (Some(j), blocks) = parts(r) {
            count[j] += blocks
                .iter()
                .filter(|b| matches!(role[b.0 as usize], Role::C(_)))
                .count();
        }
    }
    let mut start = vec![0usize; ne + 1];
    for j in 0..ne {
        start[j + 1] = start[j] + count[j];
    }
    let mut cams = vec![0u32; start[ne]];
    let mut cursor = start.clone();
    for r in &problem.residuals {
        if let (Some(j), blocks) = parts(r) {
            for b in blocks {
                if let Role::C(c) = role[b.0 as usize] {
                    cams[cursor[j]] = c;
                    cursor[j] += 1;
                }
            }
        }
    }
    for j in 0..ne {
        let seg = &mut cams[start[j]..start[j + 1]];
        seg.sort_unstable();
    }
    let mut order: Vec<u32> = (0..ne as u32).collect();
    order.sort_by(|&a, &b| {
        let (a, b) = (a as usize, b as usize);
        cams[start[a]..start[a + 1]]
            .cmp(&cams[start[b]..start[b + 1]])
            .then(a.cmp(&b))
    });
    let (old_block, old_dim) = (std::mem::take(e_block), std::mem::take(e_dim));
    for (new, &old) in order.iter().enumerate() {
        let old = old as usize;
        e_block.push(old_block[old]);
        e_dim.push(old_dim[old]);
        role[old_block[old] as usize] = Role::E(new as u32);
    }
}

/// Where each problem block goes and the reduced tangent maps (the first stage of
/// [`Structure::build`]).
struct Roles {
    role: Vec<Role>,
    maps: Vec<Option<Vec<f64>>>,
    blk_rdim: Vec<u32>,
    c_block: Vec<u32>,
    c_dim: Vec<usize>,
    e_block: Vec<u32>,
    e_dim: Vec<usize>,
}

impl Roles {
    /// Blocks of kind `elim` with free coordinates are eliminated, the other free blocks form
    /// the reduced system, in problem order; then the eliminated blocks are renumbered
    /// ([`renumber_eliminated`]).
    fn assign(problem: &Problem, elim: Option<BlockKind>) -> Roles {
        let nb = problem.blocks.len();
        let mut role = vec![Role::Fixed; nb];
        let mut maps = Vec::with_capacity(nb);
        let mut blk_rdim = Vec::with_capacity(nb);
        let (mut c_block, mut c_dim, mut e_block, mut e_dim) = (vec![], vec![], vec![], vec![]);
        for (i, b) in problem.blocks.iter().enumerate() {
            let (k, map) = b.tangent_map();
            maps.push(map);
            blk_rdim.push(k as u32);
            if k == 0 {
                continue;
            }
            if Some(b.kind) == elim {
                role[i] = Role::E(e_block.len() as u32);
                e_block.push(i as u32);
                e_dim.push(k);
            } else {
                role[i] = Role::C(c_block.len() as u32);
                c_block.push(i as u32);
                c_dim.push(k);
            }
        }
        renumber_eliminated(problem, &mut role, &mut e_block, &mut e_dim);
        Roles {
            role,
            maps,
            blk_rdim,
            c_block,
            c_dim,
            e_block,
            e_dim,
        }
    }
}

/// `[0, d₀, d₀ + d₁, …]`.
fn prefix_sums(d: &[usize]) -> Vec<usize> {
    let mut o = Vec::with_capacity(d.len() + 1);
    let mut s = 0;
    o.push(0);
    for x in d {
        s += x;
        o.push(s);
    }
    o
}

/// The distinct losses in order of first use, and each residual's index among them.
fn loss_groups(problem: &Problem) -> (Vec<Loss>, Vec<u32>) {
    let mut losses: Vec<Loss> = Vec::new();
    let mut loss_of = Vec::with_capacity(problem.residuals.len());
    for r in &problem.residuals {
        let l = r.options.loss;
        let idx = match losses.iter().position(|x| *x == l) {
            Some(i) => i,
            None => {
                losses.push(l);
                losses.len() - 1
            }
        };
        loss_of.push(idx as u32);
    }
    (losses, loss_of)
}

/// The evaluation order of the residuals: by eliminated block, then the rest.
struct ResidualOrder {
    /// Per problem residual: its eliminated block, or [`NONE`].
    e_of_res: Vec<u32>,
    /// `e_res[j]..e_res[j + 1]`: eliminated block `j`'s positions in `order`.
    e_res: Vec<usize>,
    /// Problem residual indices in evaluation order.
    order: Vec<u32>,
}

impl ResidualOrder {
    fn new(problem: &Problem, role: &[Role], ne: usize) -> ResidualOrder {
        let mut e_of_res = Vec::with_capacity(problem.residuals.len());
        for r in &problem.residuals {
            let e = problem.residual_blocks[r.blocks.clone()]
                .iter()
                .find_map(|b| match role[b.0 as usize] {
                    Role::E(j) => Some(j),
                    _ => None,
                })
                .unwrap_or(NONE);
            e_of_res.push(e);
        }
        let mut counts = vec![0usize; ne + 1];
        for &e in &e_of_res {
            counts[if e == NONE { ne } else { e as usize }] += 1;
        }
        let mut e_res = Vec::with_capacity(ne + 2);
        let mut s = 0;
        for c in &counts {
            e_res.push(s);
            s += c;
        }
        let mut cursor = e_res.clone();
        let mut order = vec![0u32; problem.residuals.len()];
        for (i, &e) in e_of_res.iter().enumerate() {
            let g = if e == NONE { ne } else { e as usize };
            order[cursor[g]] = i as u32;
            cursor[g] += 1;
        }
        e_res.truncate(ne + 1);
        ResidualOrder {
            e_of_res,
            e_res,
            order,
        }
    }

    /// The distinct `C` blocks of each eliminated block, sorted, as CSR `(start, cams)`.
    fn cameras(&self, problem: &Problem, role: &[Role], ne: usize) -> (Vec<usize>, Vec<u32>) {
        let mut e_cams_start = Vec::with_capacity(ne + 1);
        let mut e_cams: Vec<u32> = Vec::new();
        let mut scratch: Vec<u32> = Vec::new();
        for j in 0..ne {
            e_cams_start.push(e_cams.len());
            scratch.clear();
            for &ri in &self.order[self.e_res[j]..self.e_res[j + 1]] {
                let r = &problem.residuals[ri as usize];
                for b in &problem.residual_blocks[r.blocks.clone()] {
                    if let Role::C(c) = role[b.0 as usize] {
                        scratch.push(c);
                    }
                }
            }
            scratch.sort_unstable();
            scratch.dedup();
            e_cams.extend_from_slice(&scratch);
        }
        e_cams_start.push(e_cams.len());
        (e_cams_start, e_cams)
    }
}

/// The residual entries, their slots and Jacobian offsets, and the number of rows.
struct ResidualLayout {
    res: Vec<ResEntry>,
    slots: Vec<Slot>,
    jac: Vec<usize>,
    n_rows: usize,
}

impl ResidualLayout {
    fn new(
        problem: &Problem,
        roles: &Roles,
        order: &ResidualOrder,
        (e_cams_start, e_cams): (&[usize], &[u32]),
        loss_of: &[u32],
    ) -> ResidualLayout {
        let (role, blk_rdim) = (&roles.role, &roles.blk_rdim);
        let mut res = Vec::with_capacity(order.order.len());
        let mut slots = Vec::with_capacity(problem.residual_blocks.len());
        let mut jac = Vec::with_capacity(order.order.len() + 1);
        let (mut row, mut joff) = (0usize, 0usize);
        for &ri in &order.order {
            let r = &problem.residuals[ri as usize];
            let dim = r.dim;
            let e = order.e_of_res[ri as usize];
            let cams = if e == NONE {
                &e_cams[0..0]
            } else {
                &e_cams[e_cams_start[e as usize]..e_cams_start[e as usize + 1]]
            };
            let start = slots.len() as u32;
            jac.push(joff);
            let mut e_jac = usize::MAX;
            for b in &problem.residual_blocks[r.blocks.clone()] {
                let bi = b.0 as usize;
                let rdim = blk_rdim[bi] as usize;
                let (c, epos) = match role[bi] {
                    Role::C(c) => {
                        let epos = cams.binary_search(&c).map_or(NONE, |p| p as u32);
                        (c, epos)
                    }
                    _ => (NONE, NONE),
                };
                let j = if rdim > 0 { joff } else { usize::MAX };
                if let Role::E(_) = role[bi] {
                    e_jac = joff;
                }
                slots.push(Slot {
                    block: bi as u32,
                    c,
                    epos,
                    jac: j,
                    rdim: rdim as u32,
                });
                joff += dim * rdim;
            }
            res.push(ResEntry {
                index: ri,
                dim: dim as u32,
                row,
                slots: (start, slots.len() as u32),
                e,
                e_jac,
                loss: loss_of[ri as usize],
                inv_sigma: 1.0 / r.options.sigma,
            });
            row += dim;
        }
        jac.push(joff);
        ResidualLayout {
            res,
            slots,
            jac,
            n_rows: row,
        }
    }
}

impl Structure {
    /// Analyses `problem`. `explicit`: build the full block pattern of `S`.
    pub(crate) fn build(
        problem: &Problem,
        elim: Option<BlockKind>,
        explicit: bool,
        threads: usize,
    ) -> Result<Structure> {
        let roles = Roles::assign(problem, elim);
        let (nc, ne) = (roles.c_block.len(), roles.e_block.len());
        let squares = |d: &[usize]| d.iter().map(|d| d * d).collect::<Vec<usize>>();
        let (losses, loss_of) = loss_groups(problem);
        let order = ResidualOrder::new(problem, &roles.role, ne);
        let (e_cams_start, e_cams) = order.cameras(problem, &roles.role, ne);
        let layout =
            ResidualLayout::new(problem, &roles, &order, (&e_cams_start, &e_cams), &loss_of);
        let Roles {
            role,
            maps,
            blk_rdim,
            c_block,
            c_dim,
            e_block,
            e_dim,
        } = roles;
        let mut st = Structure {
            role,
            maps,
            blk_off: problem.blocks.iter().map(|b| b.offset).collect(),
            blk_len: problem.blocks.iter().map(|b| b.ambient as u32).collect(),
            blk_tangent: problem.blocks.iter().map(|b| b.tangent as u32).collect(),
            blk_rdim,
            c_off: prefix_sums(&c_dim),
            c_moff: prefix_sums(&squares(&c_dim)),
            c_block,
            c_dim,
            nc,
            e_off: prefix_sums(&e_dim),
            e_moff: prefix_sums(&squares(&e_dim)),
            e_block,
            e_dim,
            ne,
            res: layout.res,
            slots: layout.slots,
            jac: layout.jac,
            e_res: order.e_res,
            n_rows: layout.n_rows,
            losses,
            e_cams_start,
            e_cams,
            explicit,
            s_col_start: vec![],
            s_rows: vec![],
            s_off: vec![],
            s_len: 0,
            s_row_start: vec![],
            s_row_blocks: vec![],
            tasks: vec![],
            chunks: vec![],
            c_res_start: vec![],
            c_res: vec![],
            uniform: None,
            identity_maps: false,
        };
        st.identity_maps = st.maps.iter().all(|m| m.is_none());
        st.build_pattern();
        st.build_tasks(threads.max(1));
        st.build_chunks(threads.max(1));
        if !explicit {
            st.build_c_res();
        }
        st.uniform = Shape::detect(&st);
        Ok(st)
    }

    /// Residual `k`'s slots.
    #[inline]
    pub(crate) fn slots_of(&self, k: usize) -> &[Slot] {
        let (a, b) = self.res[k].slots;
        &self.slots[a as usize..b as usize]
    }

    /// Cameras of eliminated block `j`.
    #[inline]
    pub(crate) fn cams_of(&self, j: usize) -> &[u32] {
        &self.e_cams[self.e_cams_start[j]..self.e_cams_start[j + 1]]
    }

    /// Scalar dimension of the reduced system.
    pub(crate) fn nc_scalar(&self) -> usize {
        self.c_off[self.nc]
    }

    /// Scalar dimension of the eliminated blocks.
    pub(crate) fn ne_scalar(&self) -> usize {
        self.e_off[self.ne]
    }

    /// Offset of block `(a, b)`, `a ≤ b`, in `S` storage.
    #[inline]
    pub(crate) fn s_block(&self, a: u32, b: usize) -> Option<usize> {
        let rows = &self.s_rows[self.s_col_start[b]..self.s_col_start[b + 1]];
        rows.binary_search(&a)
            .ok()
            .map(|p| self.s_off[self.s_col_start[b] + p])
    }

    /// The stored rows of block column `b` of `S` (increasing) and their offsets.
    #[inline]
    pub(crate) fn s_column(&self, b: usize) -> (&[u32], &[usize]) {
        let range = self.s_col_start[b]..self.s_col_start[b + 1];
        (&self.s_rows[range.clone()], &self.s_off[range])
    }

    fn build_pattern(&mut self) {
        let nc = self.nc;
        let mut cols: Vec<Vec<u32>> = (0..nc).map(|b| vec![b as u32]).collect();
        if self.explicit {
            for j in 0..self.ne {
                let cams = self.cams_of(j).to_vec();
                for (q, &b) in cams.iter().enumerate() {
                    cols[b as usize].extend_from_slice(&cams[..q]);
                }
            }
            for k in self.e_res[self.ne]..self.res.len() {
                let cs: Vec<u32> = self
                    .slots_of(k)
                    .iter()
                    .filter(|s| s.c != NONE)
                    .map(|s| s.c)
                    .collect();
                for &a in &cs {
                    for &b in &cs {
                        if a < b {
                            cols[b as usize].push(a);
                        }
                    }
                }
            }
        }
        let mut off = 0;
        self.s_col_start.clear();
        for (b, col) in cols.iter_mut().enumerate() {
            col.sort_unstable();
            col.dedup();
            self.s_col_start.push(self.s_rows.len());
            for &a in col.iter() {
                self.s_rows.push(a);
                self.s_off.push(off);
                off += self.c_dim[a as usize] * self.c_dim[b];
            }
        }
        self.s_col_start.push(self.s_rows.len());
        self.s_len = off;
        // Row index of the off-diagonal blocks.
        let mut count = vec![0usize; nc + 1];
        for b in 0..nc {
            for &a in &self.s_rows[self.s_col_start[b]..self.s_col_start[b + 1]] {
                if a as usize != b {
                    count[a as usize] += 1;
                }
            }
        }
        let mut start = vec![0usize; nc + 1];
        for a in 0..nc {
            start[a + 1] = start[a] + count[a];
        }
        let mut cursor = start.clone();
        let mut blocks = vec![(0u32, 0usize); start[nc]];
        for b in 0..nc {
            for p in self.s_col_start[b]..self.s_col_start[b + 1] {
                let a = self.s_rows[p] as usize;
                if a != b {
                    blocks[cursor[a]] = (b as u32, self.s_off[p]);
                    cursor[a] += 1;
                }
            }
        }
        self.s_row_start = start;
        self.s_row_blocks = blocks;
    }

    fn build_tasks(&mut self, threads: usize) {
        let nc = self.nc;
        // Work per column: pair updates from eliminated blocks plus residual touches.
        let mut work = vec![1usize; nc];
        for j in 0..self.ne {
            let cams = self.cams_of(j);
            for (q, &b) in cams.iter().enumerate() {
                work[b as usize] += if self.explicit { q + 1 } else { 1 };
            }
        }
        for k in 0..self.res.len() {
            for s in self.slots_of(k) {
                if s.c != NONE {
                    work[s.c as usize] += 1;
                }
            }
        }
        let total: usize = work.iter().sum();
        let n_tasks = if nc == 0 {
            0
        } else {
            (4 * threads).min(nc).max(1)
        };
        let mut bounds = vec![0usize];
        let mut acc = 0usize;
        for (b, w) in work.iter().enumerate() {
            acc += w;
            let t = bounds.len();
            if t < n_tasks && acc * n_tasks >= total * t && b + 1 < nc {
                bounds.push(b + 1);
            }
        }
        if nc > 0 {
            bounds.push(nc);
        }
        let mut task_of_col = vec![0u32; nc];
        let mut tasks: Vec<Task> = bounds
            .windows(2)
            .enumerate()
            .map(|(t, w)| {
                for c in &mut task_of_col[w[0]..w[1]] {
                    *c = t as u32;
                }
                Task {
                    cols: w[0]..w[1],
                    points: vec![],
                    free_res: vec![],
                }
            })
            .collect();
        let mut seen: Vec<u32> = Vec::new();
        for j in 0..self.ne {
            seen.clear();
            seen.extend(self.cams_of(j).iter().map(|&c| task_of_col[c as usize]));
            seen.dedup();
            for &t in &seen {
                tasks[t as usize].points.push(j as u32);
            }
        }
        for k in self.e_res[self.ne]..self.res.len() {
            seen.clear();
            let slots = self.slots_of(k);
            seen.extend(
                slots
                    .iter()
                    .filter(|s| s.c != NONE)
                    .map(|s| task_of_col[s.c as usize]),
            );
            seen.sort_unstable();
            seen.dedup();
            for &t in &seen {
                tasks[t as usize].free_res.push(k as u32);
            }
        }
        self.tasks = tasks;
    }

    fn build_chunks(&mut self, threads: usize) {
        let n = self.res.len();
        let target = (n / (16 * threads)).max(256);
        let mut chunks = Vec::new();
        let (mut start, mut j0) = (0usize, 0usize);
        for j in 0..self.ne {
            let end = self.e_res[j + 1];
            if end - start >= target {
                chunks.push((start..end, j0..j + 1));
                start = end;
                j0 = j + 1;
            }
        }
        if self.e_res[self.ne] > start {
            chunks.push((start..self.e_res[self.ne], j0..self.ne));
            start = self.e_res[self.ne];
        }
        while start < n {
            let end = (start + target).min(n);
            chunks.push((start..end, self.ne..self.ne));
            start = end;
        }
        self.chunks = chunks;
    }

    fn build_c_res(&mut self) {
        let mut count = vec![0usize; self.nc + 1];
        for s in &self.slots {
            if s.c != NONE {
                count[s.c as usize] += 1;
            }
        }
        let mut start = Vec::with_capacity(self.nc + 1);
        let mut acc = 0;
        for c in &count[..self.nc] {
            start.push(acc);
            acc += c;
        }
        start.push(acc);
        let mut cursor = start.clone();
        let mut c_res = vec![(0u32, 0u32); acc];
        for k in 0..self.res.len() {
            let (a, b) = self.res[k].slots;
            for si in a..b {
                let s = &self.slots[si as usize];
                if s.c != NONE {
                    c_res[cursor[s.c as usize]] = (k as u32, si);
                    cursor[s.c as usize] += 1;
                }
            }
        }
        self.c_res_start = start;
        self.c_res = c_res;
    }

    /// Splits `buf` (laid out by `C` block scalar offsets, `per` values per coordinate) into one
    /// mutable slice per task.
    pub(crate) fn split_by_tasks<'a>(
        &self,
        buf: &'a mut [f64],
        s_storage: bool,
    ) -> Vec<&'a mut [f64]> {
        let mut out = Vec::with_capacity(self.tasks.len());
        let mut rest = buf;
        let mut consumed = 0;
        for t in &self.tasks {
            let end = if s_storage {
                if t.cols.end == self.nc {
                    self.s_len
                } else {
                    self.s_off[self.s_col_start[t.cols.end]]
                }
            } else {
                self.c_off[t.cols.end]
            };
            let (head, tail) = std::mem::take(&mut rest).split_at_mut(end - consumed);
            out.push(head);
            rest = tail;
            consumed = end;
        }
        out
    }
}
