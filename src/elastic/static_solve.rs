//! Direct static solve K u = f by sparse Cholesky (faer, supernodal).
//!
//! K is assembled bond by bond from the 6×6 blocks kn bn bnᵀ + ks bs bsᵀ
//! (see [`super::network`]) into the lower triangle of a CSC matrix, scaled
//! to unit diagonal, K̂ = D^{-1/2} K D^{-1/2}, and ordered by geometric nested
//! dissection of the particles. DOFs with zero diagonal (rotations when
//! ks = 0) are pinned outright. A pivot of K̂ that is ≤ 0 or ≤ ε = 1e-10 means
//! the DOF being eliminated moves in a zero-energy mode: it is pinned (row
//! and column replaced by the identity) and K̂ refactorised. A pinned DOF of
//! an *unloaded* mode carries no reaction (φ·f = 0), so the bond-by-bond
//! residual ‖K u − f‖/‖f‖ stays at round-off; a loaded mode leaves an
//! out-of-balance force and the solve fails with [`ElasticError::Singular`].
//! One step of iterative refinement follows the first solve when its
//! residual exceeds 1e-12. The
//! factorisation and solves run with `Par::Seq` and the parallel assembly
//! merges each column in a fixed order, so results are bit-identical for any
//! thread count.

use super::network::{norm, Dofs, Network, FIXED};
use super::ElasticError;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::{LltError as NumericLltError, LltRegularization};
use faer::perm::PermRef;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, supernodal::SupernodalLltRef, CholeskySymbolicParams, LltRef,
    SymbolicCholesky, SymbolicCholeskyRaw, SymmetricOrdering,
};
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, MatMut, Par, Side};
use rayon::prelude::*;

/// Relative pivot below which a DOF is taken to move in a zero mode.
const PIVOT_EPS: f64 = 1e-10;
/// Relative residual below which the refinement step is skipped.
const REFINE_BELOW: f64 = 1e-12;
/// Rounds of pin-and-refactor before giving up.
const MAX_PIN_ROUNDS: usize = 32;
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
    let act = |g: u32| {
        if g == FIXED {
            usize::MAX
        } else {
            map[g as usize]
        }
    };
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
    // per column (in parallel, deterministic): stable sort by row, merge
    // duplicates in place; returns the merged length of each column
    let mut segs: Vec<&mut [(usize, f64)]> = Vec::with_capacity(m);
    let mut rest = &mut trip[..];
    for c in 0..m {
        let (head, tail) = rest.split_at_mut(count[c + 1] - count[c]);
        segs.push(head);
        rest = tail;
    }
    let lens: Vec<usize> = segs
        .into_par_iter()
        .map(|seg| {
            seg.sort_by_key(|t| t.0);
            let mut w = 0;
            let mut k = 0;
            while k < seg.len() {
                let r = seg[k].0;
                let mut s = 0.0;
                while k < seg.len() && seg[k].0 == r {
                    s += seg[k].1;
                    k += 1;
                }
                seg[w] = (r, s);
                w += 1;
            }
            w
        })
        .collect();
    let total: usize = lens.iter().sum();
    let mut col_ptr = Vec::with_capacity(m + 1);
    let mut row_idx = Vec::with_capacity(total);
    let mut val = Vec::with_capacity(total);
    col_ptr.push(0);
    for c in 0..m {
        for &(r, v) in &trip[count[c]..count[c] + lens[c]] {
            row_idx.push(r);
            val.push(v);
        }
        col_ptr.push(row_idx.len());
    }
    Lower {
        col_ptr,
        row_idx,
        val,
    }
}

/// Residual r = K u − f (bond forces) and the owner particle of each DOF.
fn residual(net: &Network, dofs: &Dofs, u: &[f64], f: &[f64], r: &mut [f64]) {
    net.internal_force(dofs, u, r);
    for (ri, fi) in r.iter_mut().zip(f) {
        *ri -= fi;
    }
}

fn owner(dofs: &Dofs, g: usize) -> usize {
    dofs.dof
        .iter()
        .position(|d| d.iter().any(|&x| x as usize == g))
        .unwrap_or(0)
}

/// Geometric nested dissection of the particles: split the set at the
/// median of its longer extent, the separator being the right-hand
/// particles bonded to the left half; order left, right, separator
/// (recursively, leaves of ≤ 16 particles in input order). On a 2D network
/// this gives the O(n log n) fill of a planar nested dissection.
fn nested_dissection(net: &Network, alive: &[bool]) -> Vec<u32> {
    let n = net.n;
    let mut start = vec![0usize; n + 1];
    for b in &net.bonds {
        start[b.i as usize + 1] += 1;
        start[b.j as usize + 1] += 1;
    }
    for k in 0..n {
        start[k + 1] += start[k];
    }
    let mut fill = start.clone();
    let mut adj = vec![0u32; start[n]];
    for b in &net.bonds {
        adj[fill[b.i as usize]] = b.j;
        fill[b.i as usize] += 1;
        adj[fill[b.j as usize]] = b.i;
        fill[b.j as usize] += 1;
    }
    let ids: Vec<u32> = (0..n as u32).filter(|&i| alive[i as usize]).collect();
    let mut mark = vec![0u32; n];
    let mut tag = 0u32;
    let mut out = Vec::with_capacity(ids.len());
    // explicit stack: (set, separator to emit after the set's children)
    enum Task {
        Split(Vec<u32>),
        Emit(Vec<u32>),
    }
    let mut stack = vec![Task::Split(ids)];
    while let Some(task) = stack.pop() {
        let mut ids = match task {
            Task::Emit(v) => {
                out.extend(v);
                continue;
            }
            Task::Split(v) => v,
        };
        if ids.len() <= 16 {
            out.extend(ids);
            continue;
        }
        let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for &i in &ids {
            let (x, y) = (net.x[i as usize], net.y[i as usize]);
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
        let c: &[f64] = if x1 - x0 >= y1 - y0 { &net.x } else { &net.y };
        let mid = ids.len() / 2;
        ids.select_nth_unstable_by(mid, |&a, &b| {
            c[a as usize].total_cmp(&c[b as usize]).then(a.cmp(&b))
        });
        tag += 1;
        for &v in &ids[..mid] {
            mark[v as usize] = tag;
        }
        let mut sep = Vec::new();
        let mut rest = Vec::new();
        for &v in &ids[mid..] {
            let nb = &adj[start[v as usize]..start[v as usize + 1]];
            if nb.iter().any(|&w| mark[w as usize] == tag) {
                sep.push(v);
            } else {
                rest.push(v);
            }
        }
        ids.truncate(mid);
        // popped in reverse: left, right, then the separator
        stack.push(Task::Emit(sep));
        stack.push(Task::Split(rest));
        stack.push(Task::Split(ids));
    }
    out
}

/// Fill-reducing permutation of the active DOFs: particles in nested
/// dissection order, each particle's own DOFs together, shared DOFs (the
/// platen) last. Returns (forward: new → old, inverse: old → new).
fn ordering(net: &Network, dofs: &Dofs, map: &[usize], m: usize) -> (Vec<usize>, Vec<usize>) {
    let mut users = vec![0u32; dofs.ndof];
    let mut alive = vec![false; net.n];
    for (p, d) in dofs.dof.iter().enumerate() {
        for &g in d {
            if g != FIXED {
                users[g as usize] += 1;
                alive[p] = true;
            }
        }
    }
    let order = nested_dissection(net, &alive);
    let mut fwd = Vec::with_capacity(m);
    for &p in &order {
        for &g in &dofs.dof[p as usize] {
            if g != FIXED && users[g as usize] == 1 && map[g as usize] != usize::MAX {
                fwd.push(map[g as usize]);
            }
        }
    }
    for g in 0..dofs.ndof {
        if users[g] > 1 && map[g] != usize::MAX {
            fwd.push(map[g]);
        }
    }
    debug_assert_eq!(fwd.len(), m);
    let mut inv = vec![0usize; m];
    for (k, &o) in fwd.iter().enumerate() {
        inv[o] = k;
    }
    (fwd, inv)
}

/// Factorised scaled system.
struct Factor {
    symbolic: SymbolicCholesky<usize>,
    lval: Vec<f64>,
}

impl Factor {
    /// Factorises K̂ (CSC lower triangle `a`, ordering `perm` = (new → old,
    /// old → new)), pinning zero-mode DOFs: a pivot ≤ 0 (faer stops there) or
    /// an L_kk² ≤ ε marks the DOF being eliminated as moving in a zero-energy
    /// mode; its row and column are replaced by the identity (same sparsity,
    /// so the symbolic analysis is reused) and the factorisation repeated.
    /// Returns the factor and the pinned active DOFs.
    fn new(
        a: &mut Lower,
        m: usize,
        perm: (&[usize], &[usize]),
    ) -> Result<(Self, Vec<bool>), ElasticError> {
        let err = |e: String| ElasticError::Factorisation(e);
        let symbolic = {
            let sym = SymbolicSparseColMatRef::new_checked(m, m, &a.col_ptr, None, &a.row_idx);
            factorize_symbolic_cholesky(
                sym,
                Side::Lower,
                SymmetricOrdering::Custom(PermRef::new_checked(perm.0, perm.1, m)),
                CholeskySymbolicParams {
                    supernodal_flop_ratio_threshold: SupernodalThreshold::FORCE_SUPERNODAL,
                    ..Default::default()
                },
            )
            .map_err(|e| err(format!("{e:?}")))?
        };
        let par = Par::Seq;
        let mut lval = vec![0.0f64; symbolic.len_val()];
        let mut buf =
            MemBuffer::new(symbolic.factorize_numeric_llt_scratch::<f64>(par, Default::default()));
        let mut pinned = vec![false; m];
        for _round in 0..MAX_PIN_ROUNDS {
            let mut new_pins = Vec::new();
            {
                let sym = SymbolicSparseColMatRef::new_checked(m, m, &a.col_ptr, None, &a.row_idx);
                let mat = SparseColMatRef::new(sym, &a.val);
                match symbolic.factorize_numeric_llt(
                    &mut lval,
                    mat,
                    Side::Lower,
                    LltRegularization::default(),
                    par,
                    MemStack::new(&mut buf),
                    Default::default(),
                ) {
                    Ok(_) => {}
                    Err(NumericLltError::NonPositivePivot { index }) => {
                        new_pins.push(perm.0[index]);
                    }
                }
            }
            if new_pins.is_empty() {
                if let SymbolicCholeskyRaw::Supernodal(sn) = symbolic.raw() {
                    let l = SupernodalLltRef::new(sn, &lval);
                    for s in 0..sn.n_supernodes() {
                        let sup = l.supernode(s);
                        let v = sup.val();
                        for k in 0..v.ncols() {
                            let d = v[(k, k)];
                            if d.is_nan() || d * d <= PIVOT_EPS {
                                new_pins.push(perm.0[sup.start() + k]);
                            }
                        }
                    }
                }
            }
            if new_pins.is_empty() {
                return Ok((Self { symbolic, lval }, pinned));
            }
            for c in new_pins {
                pinned[c] = true;
            }
            for c in 0..m {
                for k in a.col_ptr[c]..a.col_ptr[c + 1] {
                    let r = a.row_idx[k];
                    if pinned[r] || pinned[c] {
                        a.val[k] = if r == c { 1.0 } else { 0.0 };
                    }
                }
            }
        }
        // Zero pivots kept appearing: the network is floppy far beyond a few
        // unloaded modes (N_c near 2, most particles in mechanisms).
        Err(err(format!(
            "the bond network is floppy: zero pivots remained after {MAX_PIN_ROUNDS} rounds of \
             pinning unloaded modes (too few bonds per particle for a rigid network; raise the \
             packing density or the bond tolerance `tol`)"
        )))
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
                return Err(ElasticError::Singular {
                    index: owner(dofs, g),
                });
            }
            zero_modes += 1;
        }
    }
    let m = scale.len();
    let lower = assemble(net, dofs, &map, &scale, m);
    let (fwd, inv) = ordering(net, dofs, &map, m);
    let mut lower = lower;
    let (factor, pinned) = Factor::new(&mut lower, m, (&fwd, &inv))?;
    zero_modes += pinned.iter().filter(|&&p| p).count();

    let mut u = vec![0.0; nd];
    let mut y = vec![0.0; m];
    let mut r = vec![0.0; nd];
    let mut solves = 0;
    // first solve (from r = −f at u = 0), then one refinement step unless
    // the residual is already at round-off
    residual(net, dofs, &u, f, &mut r);
    for pass in 0..2 {
        if pass == 1 && norm(&r) <= REFINE_BELOW * fnorm {
            break;
        }
        for g in 0..nd {
            if map[g] != usize::MAX {
                let k = map[g];
                y[k] = if pinned[k] { 0.0 } else { -r[g] * scale[k] };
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
        return Err(ElasticError::Singular {
            index: owner(dofs, g),
        });
    }
    Ok(StaticSolution {
        u,
        residual: rel,
        solves,
        zero_modes,
    })
}
