//! One wrapper over faer's sparse Cholesky K = P L Lᵀ Pᵀ: the symbolic
//! phase ([`Symbolic`]: permutation, elimination tree, supernodes; depends
//! on the pattern only) apart from the numeric one ([`Factor`]), and the
//! scratch memory both need in a caller-supplied [`Workspace`].
//!
//! Determinism: with `parallel = false` the factorisation and the solves run
//! sequentially (`Par::Seq`) and are bit-reproducible on any machine; with
//! `true` the numeric factorisation uses rayon threads.

use super::LowerCsc;
use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::llt::factor::{LltError, LltRegularization};
use faer::perm::PermRef;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, supernodal::SupernodalLltRef, CholeskySymbolicParams, LltRef,
    SymbolicCholesky, SymbolicCholeskyRaw, SymmetricOrdering,
};
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::SparseColMatRef;
use faer::{Conj, MatMut, Par, Side};

/// The fill-reducing permutation of the symbolic phase.
#[derive(Debug, Clone, Copy)]
pub enum Ordering<'a> {
    /// faer's approximate minimum degree.
    Amd,
    /// A given permutation: `forward[new]` = old index, `inverse[old]` = new.
    Custom {
        forward: &'a [usize],
        inverse: &'a [usize],
    },
}

/// Whether the factor is supernodal.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Supernodal {
    /// faer decides from the flop count (simplicial for very sparse factors).
    Auto,
    /// Always supernodal (the pivots can then be read back, [`Factor::pivots`]).
    Force,
}

/// Why a factorisation failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CholeskyError {
    /// The pivot at elimination position `index` was ≤ 0: K is not positive
    /// definite (`forward[index]` is the original row).
    #[error("not positive definite (pivot {index})")]
    NonPositivePivot { index: usize },
    /// The symbolic analysis or the scratch allocation failed.
    #[error("{0}")]
    Solver(String),
}

/// Scratch memory of the factorisations and solves, grown on demand and
/// reused across calls.
pub struct Workspace {
    buf: Option<(MemBuffer, StackReq)>,
}

impl std::fmt::Debug for Workspace {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let bytes = self.buf.as_ref().map_or(0, |b| b.1.size_bytes());
        f.debug_struct("Workspace").field("bytes", &bytes).finish()
    }
}

impl Default for Workspace {
    fn default() -> Self {
        Self::new()
    }
}

impl Workspace {
    pub fn new() -> Self {
        Workspace { buf: None }
    }

    /// A stack of at least `need`.
    fn stack(&mut self, need: StackReq) -> Result<&mut MemStack, CholeskyError> {
        let have = self.buf.as_ref().map_or(StackReq::EMPTY, |b| b.1);
        let want = StackReq::any_of(&[have, need]);
        if self.buf.is_none() || want != have {
            let mem = MemBuffer::try_new(want)
                .map_err(|e| CholeskyError::Solver(format!("scratch allocation: {e:?}")))?;
            self.buf = Some((mem, want));
        }
        Ok(MemStack::new(&mut self.buf.as_mut().expect("allocated").0))
    }
}

/// The symbolic analysis of a pattern, reusable for every matrix with it.
#[derive(Debug)]
pub struct Symbolic {
    inner: SymbolicCholesky<usize>,
}

impl Symbolic {
    /// Analyses the pattern of `k` under `ordering`.
    pub fn new(
        k: &LowerCsc,
        ordering: Ordering,
        supernodal: Supernodal,
    ) -> Result<Self, CholeskyError> {
        let ord = match ordering {
            Ordering::Amd => SymmetricOrdering::Amd,
            Ordering::Custom { forward, inverse } => {
                SymmetricOrdering::Custom(PermRef::new_checked(forward, inverse, k.n))
            }
        };
        let params = match supernodal {
            Supernodal::Auto => Default::default(),
            Supernodal::Force => CholeskySymbolicParams {
                supernodal_flop_ratio_threshold: SupernodalThreshold::FORCE_SUPERNODAL,
                ..Default::default()
            },
        };
        let inner = factorize_symbolic_cholesky(k.pattern(), Side::Lower, ord, params)
            .map_err(|e| CholeskyError::Solver(format!("{e:?}")))?;
        Ok(Symbolic { inner })
    }

    /// Stored entries of the factor L.
    pub fn factor_entries(&self) -> usize {
        self.inner.len_val()
    }

    /// "supernodal" or "simplicial".
    pub fn kind(&self) -> &'static str {
        match self.inner.raw() {
            SymbolicCholeskyRaw::Supernodal(_) => "supernodal",
            SymbolicCholeskyRaw::Simplicial(_) => "simplicial",
        }
    }
}

/// The numeric factor L of one matrix.
#[derive(Debug)]
pub struct Factor<'a> {
    symbolic: &'a Symbolic,
    values: Vec<f64>,
    par: Par,
}

impl<'a> Factor<'a> {
    /// Factorises `k` (the pattern `symbolic` analysed). `parallel` selects
    /// rayon threads; `false` is bit-reproducible on any thread count.
    pub fn new(
        symbolic: &'a Symbolic,
        k: &LowerCsc,
        parallel: bool,
        ws: &mut Workspace,
    ) -> Result<Self, CholeskyError> {
        let par = if parallel { Par::rayon(0) } else { Par::Seq };
        let mut f = Factor {
            symbolic,
            values: vec![0.0; symbolic.inner.len_val()],
            par,
        };
        f.refactor(k, ws)?;
        Ok(f)
    }

    /// Factorises another matrix of the same pattern into this factor.
    pub fn refactor(&mut self, k: &LowerCsc, ws: &mut Workspace) -> Result<(), CholeskyError> {
        let sym = &self.symbolic.inner;
        let stack =
            ws.stack(sym.factorize_numeric_llt_scratch::<f64>(self.par, Default::default()))?;
        sym.factorize_numeric_llt(
            &mut self.values,
            SparseColMatRef::new(k.pattern(), &k.val),
            Side::Lower,
            LltRegularization::default(),
            self.par,
            stack,
            Default::default(),
        )
        .map_err(|e| {
            let LltError::NonPositivePivot { index } = e;
            CholeskyError::NonPositivePivot { index }
        })?;
        Ok(())
    }

    /// Solves K u = f in place (`rhs` holds f on entry, u on exit).
    pub fn solve_in_place(&self, rhs: &mut [f64], ws: &mut Workspace) {
        let sym = &self.symbolic.inner;
        let stack = ws
            .stack(sym.solve_in_place_scratch::<f64>(1, self.par))
            .expect("solve scratch is small");
        let n = rhs.len();
        LltRef::new(sym, &self.values).solve_in_place_with_conj(
            Conj::No,
            MatMut::from_column_major_slice_mut(rhs, n, 1),
            self.par,
            stack,
        );
    }

    /// The diagonal of L in elimination order, (position, L_kk), when the
    /// factor is supernodal ([`Supernodal::Force`]); `None` when simplicial.
    pub fn pivots(&self) -> Option<Vec<(usize, f64)>> {
        let SymbolicCholeskyRaw::Supernodal(sn) = self.symbolic.inner.raw() else {
            return None;
        };
        let l = SupernodalLltRef::new(sn, &self.values);
        let mut out = Vec::with_capacity(self.symbolic.inner.nrows());
        for s in 0..sn.n_supernodes() {
            let sup = l.supernode(s);
            let v = sup.val();
            for k in 0..v.ncols() {
                out.push((sup.start() + k, v[(k, k)]));
            }
        }
        Some(out)
    }
}
