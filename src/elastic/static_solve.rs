//! Direct static solve K u = f by sparse Cholesky (faer, supernodal, AMD).
//!
//! K is assembled bond by bond from the 6×6 blocks kn bn bnᵀ + ks bs bsᵀ
//! (see [`super::network`]) into the lower triangle of a CSC matrix and
//! scaled to unit diagonal, K̂ = D^{-1/2} K D^{-1/2}. DOFs with zero diagonal
//! (e.g. rotations when ks = 0) are pinned outright. The factorisation
//! replaces any pivot ≤ ε = 1e-10 of K̂ by δ = 1e14, which pins that DOF:
//! such a pivot means the eliminated DOF moves in a zero-energy mode. A
//! pinned DOF of an *unloaded* mode carries no reaction (φ·f = 0), so the
//! bond-by-bond residual ‖K u − f‖/‖f‖ stays at round-off; a loaded mode
//! leaves an out-of-balance force there and the solve fails with
//! [`ElasticError::Singular`]. One step of iterative refinement follows the
//! first solve. Everything runs sequentially (`Par::Seq`), so the result is
//! bit-identical for any thread count.

use super::network::{norm, Dofs, Network, FIXED};
use super::ElasticError;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, supernodal::SupernodalLltRef, CholeskySymbolicParams, LltRef,
    SymbolicCholesky, SymbolicCholeskyRaw, SymmetricOrdering,
};
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, MatMut, Par, Side};

/// Relative pivot below which a DOF is taken to move in a zero mode.
const PIVOT_EPS: f64 = 1e-10;
/// Replacement pivot (pins the DOF).
const PIVOT_DELTA: f64 = 1e14;
/// Residual above which the system is declared singular (loaded mechanism).
const SINGULAR_RESIDUAL: f64 = 1e-8;

/// Solution of the static problem.
#[derive(Debug, Clone, PartialEq)]
pub struct StaticSolution {
    /// Unknowns (per DOF of the [`Dofs`] map).
    pub u: Vec<f64>,
    /// ‖K u − f‖ / ‖f‖, K u from the bond forces.
    pub residual: f64,
    /// Number of triangular solves (1 + refinement).
    pub solves: usize,
    /// Pinned unloaded zero modes (zero diagonals + vanishing pivots).
    pub zero_modes: usize,
}

/// Lower triangle of the scaled stiffness in CSC form.
struct Lower {
    col_ptr: Vec<usize>,
    row_idx: Vec<usize>,
    val: Vec<f64>,
}

/// Assembles the lower triangle of D^{-1/2} K D^{-1/2} over the active DOFs
/// (`map[g]` = active index or `usize::MAX`).
fn assemble(net: &Network, dofs: &Dofs, map: &[usize], scale: &[f64], m: usize) -> Lower {
    let act = |g: u32| if g == FIXED { usize::MAX } else { map[g as usize] };
    // pass 1: counts per column
    let mut count = vec![0usize; m + 1];
    for b in &net.bonds {
        let g = dofs.of_bond(b).map(act);
        for a in 0..6 {
            for c in 0..6 {
                if g[a] != usize::MAX && g[c] != usize::MAX && g[a] >= g[c] {
                    count[g[c] + 1] += 1;
                }
            }
        }
    }
    for k in 1..=m {
        count[k] += count[k - 1];
    }
    let nnz = count[m];
    let mut fill = count.clone();
    let mut trip: Vec<(usize, f64)> = vec![(0, 0.0); nnz];
    for b in &net.bonds {
        let g = dofs.of_bond(b).map(act);
        let k = b.stiffness();
        for a in 0..6 {
            for c in 0..6 {
                if g[a] != usize::MAX && g[c] != usize::MAX && g[a] >= g[c] {
                    trip[fill[g[c]]] = (g[a], k[a][c] * scale[g[a]] * scale[g[c]]);
                    fill[g[c]] += 1;
                }
            }
        }
    }
    // per column: stable sort by row, merge duplicates
    let mut col_ptr = Vec::with_capacity(m + 1);
    let mut row_idx = Vec::with_capacity(nnz / 2);
    let mut val = Vec::with_capacity(nnz / 2);
    col_ptr.push(0);
    for c in 0..m {
        let seg = &mut trip[count[c]..count[c + 1]];
        seg.sort_by_key(|t| t.0);
        let mut k = 0;
        while k < seg.len() {
            let r = seg[k].0;
            let mut s = 0.0;
            while k < seg.len() && seg[k].0 == r {
                s += seg[k].1;
                k += 1;
            }
            row_idx.push(r);
            val.push(s);
        }
        col_ptr.push(row_idx.len());
    }
    Lower { col_ptr, row_idx, val }
}

/// Residual r = K u − f (bond forces) and the owner particle of each DOF.
fn residual(net: &Network, dofs: &Dofs, u: &[f64], f: &[f64], r: &mut [f64]) {
    net.internal_force(dofs, u, r);
    for (ri, fi) in r.iter_mut().zip(f) {
        *ri -= fi;
    }
}

fn owner(dofs: &Dofs, g: usize) -> usize {
    dofs.dof.iter().position(|d| d.iter().any(|&x| x as usize == g)).unwrap_or(0)
}

/// Factorised scaled system.
struct Factor {
    symbolic: SymbolicCholesky<usize>,
    lval: Vec<f64>,
}

impl Factor {
    fn new(a: &Lower, m: usize) -> Result<(Self, usize), ElasticError> {
        let err = |e: String| ElasticError::Factorisation(e);
        let sym = SymbolicSparseColMatRef::new_checked(m, m, &a.col_ptr, None, &a.row_idx);
        let mat = SparseColMatRef::new(sym, &a.val);
        let symbolic = factorize_symbolic_cholesky(
            sym,
            Side::Lower,
            SymmetricOrdering::Amd,
            CholeskySymbolicParams {
                supernodal_flop_ratio_threshold: SupernodalThreshold::FORCE_SUPERNODAL,
                ..Default::default()
            },
        )
        .map_err(|e| err(format!("{e:?}")))?;
        let mut lval = vec![0.0f64; symbolic.len_val()];
        let par = Par::Seq;
        let mut buf =
            MemBuffer::new(symbolic.factorize_numeric_llt_scratch::<f64>(par, Default::default()));
        symbolic
            .factorize_numeric_llt(
                &mut lval,
                mat,
                Side::Lower,
                LltRegularization {
                    dynamic_regularization_delta: PIVOT_DELTA,
                    dynamic_regularization_epsilon: PIVOT_EPS,
                },
                par,
                MemStack::new(&mut buf),
                Default::default(),
            )
            .map_err(|e| err(format!("{e:?}")))?;
        // count the pinned pivots: L_kk = √δ
        let mut pinned = 0;
        if let SymbolicCholeskyRaw::Supernodal(sn) = symbolic.raw() {
            let l = SupernodalLltRef::new(sn, &lval);
            for s in 0..sn.n_supernodes() {
                let mat = l.supernode(s).val();
                for k in 0..mat.ncols() {
                    if mat[(k, k)] > 0.5 * PIVOT_DELTA.sqrt() {
                        pinned += 1;
                    }
                }
            }
        }
        Ok((Self { symbolic, lval }, pinned))
    }

    fn solve_in_place(&self, y: &mut [f64]) {
        let par = Par::Seq;
        let llt = LltRef::new(&self.symbolic, &self.lval);
        let mut buf = MemBuffer::new(self.symbolic.solve_in_place_scratch::<f64>(1, par));
        let n = y.len();
        let rhs = MatMut::from_column_major_slice_mut(y, n, 1);
        llt.solve_in_place_with_conj(Conj::No, rhs, par, MemStack::new(&mut buf));
    }
}

/// Solves K u = f for the network with DOF map `dofs`.
pub fn solve(net: &Network, dofs: &Dofs, f: &[f64]) -> Result<StaticSolution, ElasticError> {
    let nd = dofs.ndof;
    let fnorm = norm(f);
    let (diag, _) = net.diagonal_and_abs_rows(dofs);
    let dmax = diag.iter().cloned().fold(0.0, f64::max);
    let mut map = vec![usize::MAX; nd];
    let mut scale = Vec::with_capacity(nd);
    let mut zero_modes = 0;
    for g in 0..nd {
        if diag[g] > 1e-14 * dmax {
            map[g] = scale.len();
            scale.push(1.0 / diag[g].sqrt());
        } else {
            // a DOF without stiffness: unloaded → pinned, loaded → singular
            if f[g] != 0.0 {
                return Err(ElasticError::Singular { index: owner(dofs, g) });
            }
            zero_modes += 1;
        }
    }
    let m = scale.len();
    let lower = assemble(net, dofs, &map, &scale, m);
    let (factor, pinned) = Factor::new(&lower, m)?;
    zero_modes += pinned;

    let mut u = vec![0.0; nd];
    let mut y = vec![0.0; m];
    let mut r = vec![0.0; nd];
    let mut solves = 0;
    // first solve (from r = −f at u = 0), then one refinement step
    residual(net, dofs, &u, f, &mut r);
    for _ in 0..2 {
        for g in 0..nd {
            if map[g] != usize::MAX {
                y[map[g]] = -r[g] * scale[map[g]];
            }
        }
        factor.solve_in_place(&mut y);
        solves += 1;
        for g in 0..nd {
            if map[g] != usize::MAX {
                u[g] += y[map[g]] * scale[map[g]];
            }
        }
        residual(net, dofs, &u, f, &mut r);
    }
    let rel = norm(&r) / fnorm;
    if !rel.is_finite() || rel > SINGULAR_RESIDUAL || u.iter().any(|v| !v.is_finite()) {
        let g = (0..nd)
            .max_by(|&a, &b| r[a].abs().total_cmp(&r[b].abs()))
            .unwrap_or(0);
        return Err(ElasticError::Singular { index: owner(dofs, g) });
    }
    Ok(StaticSolution { u, residual: rel, solves, zero_modes })
}
