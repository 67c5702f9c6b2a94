//! Fill-reducing orders: nested dissection and the DOF permutation of a
//! node order.
//!
//! Nested dissection splits a node set by a vertex separator into two parts
//! with no edge between them, orders each part recursively and the
//! separator last; on a planar mesh or network with separators of O(√n)
//! nodes this gives O(n log n) fill. The driver here does the recursion
//! (with an explicit stack, so depth is never a problem); the caller gives
//! the rule that cuts one set, since a good separator is geometric: a grid
//! line of the structured FEM mesh, the particles next to a median cut of a
//! packing.

use super::{Dofs, FIXED};

/// What the separator rule does with one set.
pub enum Split<S> {
    /// Too small to cut: its nodes, in this order.
    Leaf(Vec<u32>),
    /// Two parts with no edge between them, and the separator.
    Cut {
        low: S,
        high: S,
        separator: Vec<u32>,
    },
}

/// The nested dissection order of `root` under the separator rule `split`:
/// `low`'s order, then `high`'s, then the separator, recursively.
pub fn nested_dissection<S>(root: S, mut split: impl FnMut(S) -> Split<S>) -> Vec<u32> {
    enum Task<S> {
        Split(S),
        Emit(Vec<u32>),
    }
    let mut out = Vec::new();
    let mut stack = vec![Task::Split(root)];
    while let Some(task) = stack.pop() {
        match task {
            Task::Emit(v) => out.extend(v),
            Task::Split(set) => match split(set) {
                Split::Leaf(v) => out.extend(v),
                Split::Cut {
                    low,
                    high,
                    separator,
                } => {
                    // popped in reverse: low, high, then the separator
                    stack.push(Task::Emit(separator));
                    stack.push(Task::Split(high));
                    stack.push(Task::Split(low));
                }
            },
        }
    }
    out
}

/// The permutation of the equations that follows a node order:
/// (forward: new → old, inverse: old → new). Each node's own equations come
/// together in component order; equations several nodes share (a rigid
/// platen) come last, in equation order. `active` renumbers the equations
/// (`usize::MAX`: left out of the system); `None` keeps them all.
pub fn dof_permutation<const C: usize>(
    order: &[u32],
    dofs: &Dofs<C>,
    active: Option<&[usize]>,
) -> (Vec<usize>, Vec<usize>) {
    let act = |g: usize| active.map_or(g, |a| a[g]);
    let mut users = vec![0u32; dofs.free];
    for d in &dofs.map {
        for &g in d {
            if g != FIXED {
                users[g as usize] += 1;
            }
        }
    }
    let mut fwd = Vec::with_capacity(dofs.free);
    for &n in order {
        for &g in &dofs.map[n as usize] {
            if g != FIXED && users[g as usize] == 1 && act(g as usize) != usize::MAX {
                fwd.push(act(g as usize));
            }
        }
    }
    for (g, &u) in users.iter().enumerate() {
        if u > 1 && act(g) != usize::MAX {
            fwd.push(act(g));
        }
    }
    let mut inv = vec![0usize; fwd.len()];
    for (new, &old) in fwd.iter().enumerate() {
        inv[old] = new;
    }
    (fwd, inv)
}
