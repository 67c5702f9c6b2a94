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
use crate::sparse::order::{self, dof_permutation, Split};
use crate::sparse::{CholeskyError, Factor, LowerCsc, Ordering, Supernodal, Symbolic, Workspace};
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

/// Assembles the lower triangle of D^{-1/2} K D^{-1/2} over the active DOFs
/// (`map[g]` = active index or `usize::MAX`).
fn assemble(net: &Network, dofs: &Dofs, map: &[usize], scale: &[f64], m: usize) -> LowerCsc {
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
        let g = b.dofs(dofs).map(act);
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
        let g = b.dofs(dofs).map(act);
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
    LowerCsc {
        n: m,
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
    dofs.map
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
    order::nested_dissection(ids, |mut ids| {
        if ids.len() <= 16 {
            return Split::Leaf(ids);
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
        let mut separator = Vec::new();
        let mut high = Vec::new();
        for &v in &ids[mid..] {
            let nb = &adj[start[v as usize]..start[v as usize + 1]];
            if nb.iter().any(|&w| mark[w as usize] == tag) {
                separator.push(v);
            } else {
                high.push(v);
            }
        }
        ids.truncate(mid);
        Split::Cut {
            low: ids,
            high,
            separator,
        }
    })
}

/// Fill-reducing permutation of the active DOFs: particles in nested
/// dissection order, each particle's own DOFs together, shared DOFs (the
/// platen) last. Returns (forward: new → old, inverse: old → new).
fn ordering(net: &Network, dofs: &Dofs, map: &[usize], m: usize) -> (Vec<usize>, Vec<usize>) {
    let alive: Vec<bool> = dofs
        .map
        .iter()
        .map(|d| d.iter().any(|&g| g != FIXED))
        .collect();
    let order = nested_dissection(net, &alive);
    let perm = dof_permutation(&order, dofs, Some(map));
    debug_assert_eq!(perm.0.len(), m);
    perm
}

/// Factorises K̂ (`a`, ordering `perm` = (new → old, old → new)), pinning
/// zero-mode DOFs: a pivot ≤ 0 (faer stops there) or an L_kk² ≤ ε marks the
/// DOF being eliminated as moving in a zero-energy mode; its row and column
/// are replaced by the identity (same sparsity, so the symbolic analysis is
/// reused) and the factorisation repeated. Returns the factor and the pinned
/// active DOFs.
fn factor_pinning_zero_modes<'a>(
    symbolic: &'a Symbolic,
    a: &mut LowerCsc,
    forward: &[usize],
    ws: &mut Workspace,
) -> Result<(Factor<'a>, Vec<bool>), ElasticError> {
    let m = a.n;
    let mut pinned = vec![false; m];
    for _round in 0..MAX_PIN_ROUNDS {
        let mut new_pins = Vec::new();
        let factor = match Factor::new(symbolic, a, false, ws) {
            Ok(f) => {
                for (k, d) in f.pivots().unwrap_or_default() {
                    if d.is_nan() || d * d <= PIVOT_EPS {
                        new_pins.push(forward[k]);
                    }
                }
                Some(f)
            }
            Err(CholeskyError::NonPositivePivot { index }) => {
                new_pins.push(forward[index]);
                None
            }
            Err(CholeskyError::Solver(e)) => return Err(ElasticError::Factorisation(e)),
        };
        if let (true, Some(f)) = (new_pins.is_empty(), factor) {
            return Ok((f, pinned));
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
    Err(ElasticError::Factorisation(format!(
        "the bond network is floppy: zero pivots remained after {MAX_PIN_ROUNDS} rounds of \
         pinning unloaded modes (too few bonds per particle for a rigid network; raise the \
         packing density or the bond tolerance `tol`)"
    )))
}

/// Solves K u = f for the network with DOF map `dofs`.
pub fn solve(net: &Network, dofs: &Dofs, f: &[f64]) -> Result<StaticSolution, ElasticError> {
    let nd = dofs.free;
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
    let mut lower = assemble(net, dofs, &map, &scale, m);
    let (fwd, inv) = ordering(net, dofs, &map, m);
    let ordering = Ordering::Custom {
        forward: &fwd,
        inverse: &inv,
    };
    let symbolic = Symbolic::new(&lower, ordering, Supernodal::Force)
        .map_err(|e| ElasticError::Factorisation(e.to_string()))?;
    let mut ws = Workspace::new();
    let (factor, pinned) = factor_pinning_zero_modes(&symbolic, &mut lower, &fwd, &mut ws)?;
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
        factor.solve_in_place(&mut y, &mut ws);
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
