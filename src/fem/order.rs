//! Geometric nested dissection of the structured grid.
//!
//! Every grid line is a vertex separator (each element lies in one cell), so
//! the node set is split recursively at the middle grid line of the longer
//! side of the current box: left part, right part, then the separator
//! (eliminated last). For an n × n grid this gives O(n² log n) fill and
//! O(n³) flops and costs no graph search. Measured factor entries (AMD vs
//! this): T3 214² cells 6.72 M vs 8.39 M (same factor time, the symbolic
//! phase 2× faster); T6 100² cells 9.69 M vs 7.35 M (factor 1.5× faster).

use super::mesh::Mesh;
use crate::sparse::order::{self, Split};

/// Boxes with at most this many cells along both sides are not split.
const LEAF_CELLS: u32 = 1;

/// Node elimination order (a permutation of 0..nodes).
pub fn nested_dissection(mesh: &Mesh) -> Vec<u32> {
    let nodes: Vec<u32> = (0..mesh.nodes() as u32).collect();
    let nx = (mesh.grid.xs.len() - 1) as u32;
    let ny = (mesh.grid.rows.len()) as u32;
    order::nested_dissection((nodes, [0, nx, 0, ny]), |(nodes, bx)| {
        grid_line_cut(mesh, nodes, bx)
    })
}

/// The separator rule: `nodes` lie in the cell box [i0, i1] × [j0, j1];
/// cut at the middle grid line of the longer side.
fn grid_line_cut(mesh: &Mesh, nodes: Vec<u32>, bx: [u32; 4]) -> Split<(Vec<u32>, [u32; 4])> {
    let [i0, i1, j0, j1] = bx;
    let (w, h) = (i1 - i0, j1 - j0);
    if (w <= LEAF_CELLS && h <= LEAF_CELLS) || nodes.len() < 8 {
        return Split::Leaf(nodes);
    }
    let axis = usize::from(h > w);
    let cut = if axis == 0 {
        (i0 + i1) / 2
    } else {
        (j0 + j1) / 2
    };
    let line = 4 * cut;
    let (mut lo, mut hi, mut sep) = (Vec::new(), Vec::new(), Vec::new());
    for n in nodes {
        let k = mesh.key[n as usize][axis];
        match k.cmp(&line) {
            std::cmp::Ordering::Less => lo.push(n),
            std::cmp::Ordering::Greater => hi.push(n),
            std::cmp::Ordering::Equal => sep.push(n),
        }
    }
    let (blo, bhi) = if axis == 0 {
        ([i0, cut, j0, j1], [cut, i1, j0, j1])
    } else {
        ([i0, i1, j0, cut], [i0, i1, cut, j1])
    };
    Split::Cut {
        low: (lo, blo),
        high: (hi, bhi),
        separator: sep,
    }
}
