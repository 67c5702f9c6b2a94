//! Sparse direct solve K u = f with faer's Cholesky K = P Lᵀ L Pᵀ
//! (supernodal when it pays). The symbolic analysis (ordering, elimination
//! tree, supernodes) is a separate object that can be reused for any matrix
//! with the same pattern.

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::LltError;
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::perm::PermRef;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, LltRef, SymbolicCholesky, SymbolicCholeskyRaw, SymmetricOrdering,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, MatMut, Par, Side};

use super::assemble::SparseLower;
use super::error::FemError;

/// Reusable symbolic factorisation of a pattern.
#[derive(Debug)]
pub struct Symbolic {
    inner: SymbolicCholesky<usize>,
}

impl Symbolic {
    /// Analyses the pattern of `k` with the given fill-reducing permutation
    /// (forward, inverse), or AMD when `None`.
    pub fn new(k: &SparseLower, perm: Option<(&[usize], &[usize])>) -> Result<Self, FemError> {
        let ord = match perm {
            Some((fwd, inv)) => SymmetricOrdering::Custom(PermRef::new_checked(fwd, inv, k.n)),
            None => SymmetricOrdering::Amd,
        };
        let inner = factorize_symbolic_cholesky(symbolic(k), Side::Lower, ord, Default::default())
            .map_err(|e| FemError::Solver(format!("{e:?}")))?;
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

fn symbolic(k: &SparseLower) -> SymbolicSparseColMatRef<'_, usize> {
    SymbolicSparseColMatRef::new_checked(k.n, k.n, &k.col_ptr, None, &k.row_idx)
}

/// Numeric Cholesky factor L.
#[derive(Debug)]
pub struct Factor<'a> {
    symbolic: &'a Symbolic,
    values: Vec<f64>,
    par: Par,
}

/// Factorises `k` (same pattern as the analysis). `parallel` selects rayon
/// threads; `false` is bit-reproducible on any machine thread count.
pub fn factor<'a>(
    sym: &'a Symbolic,
    k: &SparseLower,
    parallel: bool,
) -> Result<Factor<'a>, FemError> {
    let par = if parallel { Par::rayon(0) } else { Par::Seq };
    let mut values = vec![0.0; sym.inner.len_val()];
    let scratch = sym
        .inner
        .factorize_numeric_llt_scratch::<f64>(par, Default::default());
    let mut mem = MemBuffer::try_new(scratch).map_err(|e| FemError::Solver(format!("{e:?}")))?;
    let a = SparseColMatRef::new(symbolic(k), &k.val);
    sym.inner
        .factorize_numeric_llt(
            &mut values,
            a,
            Side::Lower,
            LltRegularization::default(),
            par,
            MemStack::new(&mut mem),
            Default::default(),
        )
        .map_err(map_llt_error)?;
    Ok(Factor {
        symbolic: sym,
        values,
        par,
    })
}

fn map_llt_error(e: LltError) -> FemError {
    let LltError::NonPositivePivot { index } = e;
    FemError::NotPositiveDefinite { pivot: index }
}

impl Factor<'_> {
    /// Solves K u = f in place (`rhs` holds f on entry, u on exit).
    pub fn solve_in_place(&self, rhs: &mut [f64]) {
        let n = rhs.len();
        let scratch = self
            .symbolic
            .inner
            .solve_in_place_scratch::<f64>(1, self.par);
        let mut mem = MemBuffer::new(scratch);
        LltRef::new(&self.symbolic.inner, &self.values).solve_in_place_with_conj(
            Conj::No,
            MatMut::from_column_major_slice_mut(rhs, n, 1),
            self.par,
            MemStack::new(&mut mem),
        );
    }
}

/// Relative residual ‖K u − f‖₂ / ‖f‖₂ (0 when f = 0 and u = 0).
pub fn residual(k: &SparseLower, u: &[f64], f: &[f64]) -> f64 {
    let ku = k.mul(u);
    let r = ku
        .iter()
        .zip(f)
        .map(|(a, b)| (a - b) * (a - b))
        .sum::<f64>()
        .sqrt();
    let nf = f.iter().map(|v| v * v).sum::<f64>().sqrt();
    if nf > 0.0 {
        r / nf
    } else {
        r
    }
}
