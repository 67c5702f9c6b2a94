//! Global assembly: degree-of-freedom numbering with the Dirichlet
//! conditions eliminated, the lower-triangle CSC pattern of K, its values
//! K = Σ_e K_e (eq K), and the consistent load vector of the top pressure
//! (eq f).
//!
//! Determinism: the values of K are computed column-group by column-group
//! (one group per node), each entry summed over the node's incident
//! elements in increasing element order by a single task. The result is
//! bit-identical for any rayon thread count.

use rayon::prelude::*;

use super::element::{self, DMatrix, Triangle};
use super::mesh::{Mesh, Region};
use super::params::{Bottom, ElementKind, FemParams};

/// Equation numbers of the two displacement components (0 = x, 1 = y) of
/// every node, [`FIXED`] where constrained; free DOFs are numbered in node
/// order, x before y.
pub type Dofs = crate::sparse::Dofs<2>;
use crate::sparse::LowerCsc;
pub use crate::sparse::FIXED;

/// Applies the bottom condition: Fixed → u = 0 on y = y_min; Roller →
/// u_y = 0 on y = y_min and u_x = 0 at the bottom-left corner (node 0).
pub fn dofs(mesh: &Mesh, bottom: Bottom) -> Dofs {
    let y0 = mesh.y_min();
    let mut map = vec![[0u32; 2]; mesh.nodes()];
    for (n, &y) in mesh.y.iter().enumerate() {
        if y == y0 {
            map[n][1] = FIXED;
            if bottom == Bottom::Fixed || n == 0 {
                map[n][0] = FIXED;
            }
        }
    }
    let mut free = 0u32;
    for m in map.iter_mut().flatten().filter(|m| **m != FIXED) {
        *m = free;
        free += 1;
    }
    Dofs {
        map,
        free: free as usize,
    }
}

/// Node → incident elements, in increasing element order (CSR).
#[derive(Debug, Clone)]
pub struct Incidence {
    /// Offsets into `elem`, one per node plus one.
    pub ptr: Vec<usize>,
    /// Element ids.
    pub elem: Vec<u32>,
}

/// Builds the node → element incidence by a counting sort.
pub fn incidence(mesh: &Mesh) -> Incidence {
    let mut ptr = vec![0usize; mesh.nodes() + 1];
    for &n in &mesh.conn {
        ptr[n as usize + 1] += 1;
    }
    for i in 0..mesh.nodes() {
        ptr[i + 1] += ptr[i];
    }
    let mut next = ptr.clone();
    let mut elem = vec![0u32; mesh.conn.len()];
    let npe = mesh.nodes_per_element();
    for (k, &n) in mesh.conn.iter().enumerate() {
        elem[next[n as usize]] = (k / npe) as u32;
        next[n as usize] += 1;
    }
    Incidence { ptr, elem }
}

/// Free DOFs of node `n` (0, 1 or 2 of them), in x, y order.
fn node_dofs(dofs: &Dofs, n: usize) -> impl Iterator<Item = usize> + '_ {
    dofs.of_node(n)
}

/// Sorted neighbour nodes b > a of node a (through shared elements).
fn upper_neighbours(mesh: &Mesh, inc: &Incidence, a: usize) -> Vec<u32> {
    let mut nb: Vec<u32> = inc.elem[inc.ptr[a]..inc.ptr[a + 1]]
        .iter()
        .flat_map(|&e| mesh.element(e as usize).iter().copied())
        .filter(|&b| b as usize > a)
        .collect();
    nb.sort_unstable();
    nb.dedup();
    nb
}

/// The symbolic structure (values zero) of the lower triangle of K: the
/// columns of node a's free DOFs d hold rows d' ≥ d of a itself, then all
/// free DOFs of the neighbours b > a (sorted, as DOFs follow node order).
pub fn pattern(mesh: &Mesh, inc: &Incidence, dofs: &Dofs) -> LowerCsc {
    let nb: Vec<Vec<u32>> = (0..mesh.nodes())
        .into_par_iter()
        .map(|a| upper_neighbours(mesh, inc, a))
        .collect();
    let mut col_ptr = Vec::with_capacity(dofs.free + 1);
    col_ptr.push(0);
    let mut row_idx = Vec::new();
    for (a, nb) in nb.iter().enumerate() {
        let own: Vec<usize> = node_dofs(dofs, a).collect();
        for c in 0..own.len() {
            row_idx.extend_from_slice(&own[c..]);
            for &b in nb {
                row_idx.extend(node_dofs(dofs, b as usize));
            }
            col_ptr.push(row_idx.len());
        }
    }
    let nnz = row_idx.len();
    LowerCsc {
        n: dofs.free,
        col_ptr,
        row_idx,
        val: vec![0.0; nnz],
    }
}

/// Per-element data needed by assembly and post-processing.
pub struct Materials {
    /// D of the specimen.
    pub sample: DMatrix,
    /// D of the plates.
    pub plate: DMatrix,
    /// Out-of-plane thickness t (m).
    pub thickness: f64,
}

impl Materials {
    /// D matrices of both regions for the problem's plane condition.
    pub fn new(p: &FemParams) -> Self {
        Materials {
            sample: element::d_matrix(p.plane, p.e, p.nu),
            plate: element::d_matrix(p.plane, p.plate_e, p.plate_nu),
            thickness: p.thickness,
        }
    }
    /// D of a region.
    pub fn d(&self, r: Region) -> &DMatrix {
        match r {
            Region::Sample => &self.sample,
            Region::BottomPlate | Region::TopPlate => &self.plate,
        }
    }
}

/// Corner geometry of element e.
pub fn triangle(mesh: &Mesh, e: usize) -> Triangle {
    let t = mesh.element(e);
    let c = |k: usize| t[k] as usize;
    Triangle::new(
        [mesh.x[c(0)], mesh.x[c(1)], mesh.x[c(2)]],
        [mesh.y[c(0)], mesh.y[c(1)], mesh.y[c(2)]],
    )
}

/// Free (component, equation) pairs of node `n`, in x, y order.
fn free_components(dofs: &Dofs, n: usize) -> ([(usize, usize); 2], usize) {
    let mut out = [(0, 0); 2];
    let mut len = 0;
    for c in 0..2 {
        let d = dofs.map[n][c];
        if d != FIXED {
            out[len] = (c, d as usize);
            len += 1;
        }
    }
    (out, len)
}

/// Values of the columns of node `a`, written into its slice of K.
///
/// Column `ci` of node a holds the rows of column 0 without its first `ci`
/// entries, and the free DOFs of a node are consecutive rows, so one binary
/// search per (element, node b) locates all four entries of the 2 × 2 block.
fn fill_node(
    mesh: &Mesh,
    inc: &Incidence,
    dofs: &Dofs,
    mat: &Materials,
    a: usize,
    k: &LowerCsc,
    vals: &mut [f64],
) {
    let (own, n_own) = free_components(dofs, a);
    if n_own == 0 {
        return;
    }
    let first = own[0].1;
    let base = k.col_ptr[first];
    let rows0 = &k.row_idx[base..k.col_ptr[first + 1]];
    let mut block = [0.0; 24];
    for &e in &inc.elem[inc.ptr[a]..inc.ptr[a + 1]] {
        let e = e as usize;
        let nodes = mesh.element(e);
        let la = nodes.iter().position(|&n| n as usize == a).unwrap_or(0);
        let tri = triangle(mesh, e);
        let d = mat.d(mesh.region[e]);
        element::stiffness_columns(mesh.kind, &tri, d, mat.thickness, la, &mut block);
        for (lb, &b) in nodes.iter().enumerate() {
            let (rb, n_rb) = free_components(dofs, b as usize);
            if n_rb == 0 || rb[0].1 < first {
                continue;
            }
            let p0 = rows0
                .binary_search(&rb[0].1)
                .expect("the pattern holds every element coupling");
            for (ci, &(c, col)) in own[..n_own].iter().enumerate() {
                let start = k.col_ptr[col] - base;
                for (kk, &(cb, row)) in rb[..n_rb].iter().enumerate() {
                    if row >= col {
                        vals[start + p0 + kk - ci] += block[(2 * lb + cb) * 2 + c];
                    }
                }
            }
        }
    }
}

/// Nodes per parallel task in [`values`].
const NODE_CHUNK: usize = 512;

/// Fills the values of K (pattern from [`pattern`]), in parallel over
/// chunks of nodes; each chunk owns a contiguous slice of `k.val`.
pub fn values(mesh: &Mesh, inc: &Incidence, dofs: &Dofs, mat: &Materials, k: &mut LowerCsc) {
    let nn = mesh.nodes();
    // start of each node's values: the first column of the first node with a free DOF at or after it
    let mut start = vec![k.val.len(); nn + 1];
    for a in (0..nn).rev() {
        start[a] = node_dofs(dofs, a)
            .next()
            .map_or(start[a + 1], |d| k.col_ptr[d]);
    }
    let mut val = std::mem::take(&mut k.val);
    let mut slices = Vec::with_capacity(nn.div_ceil(NODE_CHUNK));
    let mut rest: &mut [f64] = &mut val;
    for c0 in (0..nn).step_by(NODE_CHUNK) {
        let c1 = (c0 + NODE_CHUNK).min(nn);
        let (head, tail) = rest.split_at_mut(start[c1] - start[c0]);
        slices.push((c0, c1, head));
        rest = tail;
    }
    let kr = &*k;
    slices.into_par_iter().for_each(|(c0, c1, s)| {
        for a in c0..c1 {
            let off = start[a] - start[c0];
            let len = start[a + 1] - start[a];
            fill_node(mesh, inc, dofs, mat, a, kr, &mut s[off..off + len]);
        }
    });
    k.val = val;
}

/// Consistent nodal forces of the pressure p on the top edges, traction
/// (0, −p) (eq f): T3 edge of length L gives −p t L (1/2, 1/2); T6 gives
/// −p t L (1/6, 1/6, 2/3) at (a, b, mid).
pub fn load(mesh: &Mesh, dofs: &Dofs, pressure: f64, thickness: f64) -> Vec<f64> {
    let mut f = vec![0.0; dofs.free];
    let per_edge = mesh.nodes_per_edge();
    let weights: &[f64] = match mesh.kind {
        ElementKind::Linear => &[0.5, 0.5],
        ElementKind::Quadratic => &[1.0 / 6.0, 1.0 / 6.0, 2.0 / 3.0],
    };
    for edge in mesh.top_edges.chunks_exact(per_edge) {
        let (a, b) = (edge[0] as usize, edge[1] as usize);
        let len = (mesh.x[b] - mesh.x[a]).hypot(mesh.y[b] - mesh.y[a]);
        for (&n, &w) in edge.iter().zip(weights) {
            let d = dofs.map[n as usize][1];
            if d != FIXED {
                f[d as usize] -= pressure * thickness * len * w;
            }
        }
    }
    f
}
