//! The buffers of the damped linear system at one Jacobian ([`System`]), the damping that
//! produced them ([`Damping`]) and a parallel task's slices of them ([`TaskOut`]). The algebra
//! that fills them is in [`super::schur`] (generic loops) and [`super::uniform`] (fixed-size
//! kernels); the layout of `S` is that of [`super::structure`].

use super::small::lm_diagonal;
use super::structure::Structure;

/// Damping parameters: `μ` and Ceres's clamp of the scaled diagonal.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Damping {
    pub mu: f64,
    pub min: f64,
    pub max: f64,
}

impl Damping {
    pub(crate) const NONE: Damping = Damping {
        mu: 0.0,
        min: 0.0,
        max: 0.0,
    };

    #[inline]
    pub(crate) fn of(&self, h: f64) -> f64 {
        if self.mu == 0.0 {
            0.0
        } else {
            self.mu * lm_diagonal(h, self.min, self.max)
        }
    }
}

/// The buffers of the linear system at one Jacobian.
#[derive(Default)]
pub(crate) struct System {
    /// Undamped `V_j`, row-major, at `e_moff[j]`.
    pub v: Vec<f64>,
    /// Damped `V_j⁻¹`.
    pub vinv: Vec<f64>,
    pub ge: Vec<f64>,
    pub ye: Vec<f64>,
    /// `S` storage (see [`super::structure`]); diagonal blocks only for PCG.
    pub s: Vec<f64>,
    pub gc: Vec<f64>,
    pub rhs: Vec<f64>,
    /// Undamped `diag(U)`.
    pub diag_c: Vec<f64>,
    /// `μ D_c` as applied.
    pub damp_c: Vec<f64>,
}

impl System {
    pub(crate) fn new(st: &Structure) -> System {
        let nes = st.ne_scalar();
        let ncs = st.nc_scalar();
        let nm = st.e_moff[st.ne];
        System {
            v: vec![0.0; nm],
            vinv: vec![0.0; nm],
            ge: vec![0.0; nes],
            ye: vec![0.0; nes],
            s: vec![0.0; st.s_len],
            gc: vec![0.0; ncs],
            rhs: vec![0.0; ncs],
            diag_c: vec![0.0; ncs],
            damp_c: vec![0.0; ncs],
        }
    }

    /// `max |g|` over all free coordinates (after [`System::build`]).
    pub(crate) fn gradient_max_norm(&self) -> f64 {
        self.gc
            .iter()
            .chain(&self.ge)
            .fold(0.0f64, |m, v| m.max(v.abs()))
    }
}

/// A task's slices of the reduced system; `s_base`/`c_base` are the storage offsets of their
/// first entries.
pub(crate) struct TaskOut<'a> {
    pub s: &'a mut [f64],
    pub gc: &'a mut [f64],
    pub rhs: &'a mut [f64],
    pub diag: &'a mut [f64],
    pub s_base: usize,
    pub c_base: usize,
}
