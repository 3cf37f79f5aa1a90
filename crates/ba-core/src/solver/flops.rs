//! Operation counts of sparse Cholesky factorisations, for the cost models that choose the
//! eliminated blocks ([`super::elimination`]) and the linear solver ([`super::linear`]).

use faer::Side;
use faer::sparse::SymbolicSparseColMatRef;
use faer::sparse::linalg::cholesky::{
    CholeskySymbolicParams, SymbolicCholesky, SymmetricOrdering, factorize_symbolic_cholesky,
};

/// Floating-point operations of a numeric factorisation with `symbolic` (supernode `s` of `w`
/// columns and `h` rows below them: `w³/3 + w²h + wh²`).
pub(crate) fn factor_flops(symbolic: &SymbolicCholesky<u32>) -> f64 {
    match symbolic.raw() {
        faer::sparse::linalg::cholesky::SymbolicCholeskyRaw::Supernodal(sn) => {
            let (b, e, p) = (
                sn.supernode_begin(),
                sn.supernode_end(),
                sn.col_ptr_for_row_idx(),
            );
            (0..sn.n_supernodes())
                .map(|s| {
                    let w = (e[s] - b[s]) as f64;
                    let h = (p[s + 1] - p[s]) as f64;
                    w * w * w / 3.0 + w * w * h + w * h * h
                })
                .sum()
        }
        faer::sparse::linalg::cholesky::SymbolicCholeskyRaw::Simplicial(_) => {
            let n = symbolic.nrows() as f64;
            symbolic.len_val() as f64 * symbolic.len_val() as f64 / n.max(1.0)
        }
    }
}

/// [`factor_flops`] of the AMD-ordered symbolic Cholesky of the symmetric `n × n` pattern
/// given by its upper triangle (CSC, rows sorted), or `None` when faer refuses it.
pub(crate) fn block_factor_flops(n: usize, col_ptr: &[u32], row_idx: &[u32]) -> Option<f64> {
    let pattern = SymbolicSparseColMatRef::new_checked(n, n, col_ptr, None, row_idx);
    factorize_symbolic_cholesky(
        pattern,
        Side::Upper,
        SymmetricOrdering::Amd,
        CholeskySymbolicParams::default(),
    )
    .ok()
    .map(|s| factor_flops(&s))
}
