//! FEM reference energy L_e of the specimen (docs/method.md, section 1.5; paper
//! eqs 2–4): 2D linear elasticity on a structured triangle
//! mesh, optionally with bonded steel plates on top and bottom.
//!
//! # Mathematics
//!
//! Find u ∈ V = {u ∈ H¹(Ω)², u = 0 on the constrained part of the bottom}
//! such that for all v ∈ V (weak form, eq W)
//!
//! ```text
//!   t ∫_Ω ε(v)ᵀ D ε(u) dA = t ∫_top v · (0, −p) ds,
//! ```
//!
//! with Voigt strain ε = (∂x u_x, ∂y u_y, ∂y u_x + ∂x u_y) and thickness t.
//! The constitutive matrix D is (eq D1, plane strain)
//!
//! ```text
//!   D = E / ((1+ν)(1−2ν)) [[1−ν, ν, 0], [ν, 1−ν, 0], [0, 0, (1−2ν)/2]]
//! ```
//!
//! or (eq D2, plane stress) D = E/(1−ν²) [[1, ν, 0], [ν, 1, 0], [0, 0, (1−ν)/2]].
//! With u_h = Σ_a N_a u_a, the strain is ε = B u_e, B = [B_1 … B_n] with
//! (eq B) B_a = [[∂x N_a, 0], [0, ∂y N_a], [∂y N_a, ∂x N_a]], and
//! (eq K) K_e = t ∫_e Bᵀ D B dA, K = Σ_e K_e, (eq f) f = t ∫_top Nᵀ (0, −p) ds.
//! Shape functions in area coordinates L_i (eq N): T3 N_i = L_i (B constant),
//! T6 N_i = L_i(2L_i − 1), N_ij = 4 L_i L_j (B linear; 3-point rule exact).
//!
//! Energies (eq 3, L_e = ∫ ½ σ:ε dΩ): `energy_total` = ½ fᵀu (Clapeyron,
//! = ½ uᵀKu) over specimen and plates; `energy_sample` = Σ_{e ∈ specimen}
//! ½ u_eᵀ K_e u_e. Without plates the two agree.
//!
//! For a laterally free specimen under uniform pressure on a roller bottom the
//! exact solution is linear, reproduced exactly by T3 and T6 (patch test):
//! L_e = σ²(1−ν²)A/(2E) t (plane strain), σ² A/(2E) t (plane stress).
//!
//! # Algorithm
//! [`mesh`] structured grid → [`assemble`] DOF numbering, lower-CSC pattern,
//! values (parallel, bit-identical for any thread count), load →
//! [`order`] nested dissection → [`crate::sparse`] faer Cholesky (symbolic analysis
//! reusable) → post-processing (energies, centroid stresses) →
//! [`richardson`](mod@richardson) for the a-posteriori error estimate across meshes.
//!
//! # Mesh pattern and reference values
//! The independent FEM reference table (docs/method.md, section 1.5) (fixed bottom: 0.1478491 at 1 250 triangles, 0.1480025 at
//! 20 000, 0.1480164 at 91 592) is reproduced to all 7 digits by n × n
//! squares with checkerboard-alternating diagonals ([`Pattern::Alternating`],
//! the default); the same diagonal everywhere gives 0.1478259 at 25².
//! Linear and uniform-mesh quadratic elements both converge at h^1.4–1.6
//! (corner singularities at the fixed bottom corners); a power-graded grid
//! (`grading` 2.5) restores fast convergence for T6. The graded-T6
//! extrapolations are in [`table`]: 0.148023863 (fixed bottom; the method's
//! 0.14802), 0.14577451 / 0.15133210 with 1 cm plates (the method's 0.14577 /
//! 0.15133).
//!
//! # Time against error (fixed bottom, plane strain; 2-core machine shared
//! with other jobs, so times are indicative)
//!
//! | elements | cells | triangles | DOFs | rel. error | time (s) |
//! |---|---|---|---|---|---|
//! | T3 | 50 | 5 000 | 5 100 | 3.75e-4 | 0.02 |
//! | T3 | 100 | 20 000 | 20 200 | 1.44e-4 | 0.07 |
//! | T3 | 214 | 91 592 | 92 020 | 5.01e-5 | 0.28–0.45 |
//! | T3 | 450 | 405 000 | 405 900 | 1.77e-5 | 2.9–3.1 |
//! | T6 | 50 | 5 000 | 20 200 | 5.41e-5 | 0.07 |
//! | T6 | 100 | 20 000 | 80 400 | 2.01e-5 | 0.37 |
//! | T6 | 300 | 180 000 | 721 200 | 4.21e-6 | 6.6 |
//! | T6 graded 2.5 | 16 | 512 | 2 112 | 1.43e-5 | 0.009 |
//! | T6 graded 2.5 | 32 | 2 048 | 8 320 | 1.47e-6 | 0.02–0.04 |
//! | T6 graded 2.5 | 64 | 8 192 | 33 024 | 1.41e-7 | 0.12 |
//! | T6 graded 2.5 | 128 | 32 768 | 131 584 | 1.27e-8 | 0.84 |

pub mod assemble;
pub mod element;
mod error;
pub mod mesh;
pub mod order;
mod params;
pub mod richardson;
pub mod table;
#[cfg(test)]
mod tests;

use std::time::Instant;

use rayon::prelude::*;

pub use error::FemError;
pub use mesh::Region;
pub use params::{Bottom, ElementKind, FemParams, MeshSize, Ordering, Pattern, Plane};
pub use richardson::{estimate_error, richardson, ErrorEstimate, Extrapolation};

use crate::sparse::{self, order::dof_permutation};
use assemble::{Dofs, Materials, FIXED};
use mesh::Mesh;

/// Nodal results (structure of arrays, one entry per node).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct NodeField {
    /// x (m).
    pub x: Vec<f64>,
    /// y (m); the specimen occupies [0, height].
    pub y: Vec<f64>,
    /// Displacement u_x (m).
    pub ux: Vec<f64>,
    /// Displacement u_y (m).
    pub uy: Vec<f64>,
}

/// Element results at the centroid (one entry per triangle).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ElementField {
    /// Centroid x (m).
    pub cx: Vec<f64>,
    /// Centroid y (m).
    pub cy: Vec<f64>,
    /// σ_xx (Pa), tension positive.
    pub sxx: Vec<f64>,
    /// σ_yy (Pa).
    pub syy: Vec<f64>,
    /// σ_xy (Pa).
    pub sxy: Vec<f64>,
    /// Material region.
    pub region: Vec<Region>,
}

/// Wall-clock time of each phase (s).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Timings {
    /// Mesh generation.
    pub mesh_s: f64,
    /// DOF numbering, pattern, values and load.
    pub assembly_s: f64,
    /// Ordering and symbolic factorisation.
    pub symbolic_s: f64,
    /// Numeric factorisation.
    pub factor_s: f64,
    /// Triangular solves.
    pub solve_s: f64,
    /// Residual, energies and stresses.
    pub post_s: f64,
    /// Everything.
    pub total_s: f64,
}

/// Result of [`run`].
#[derive(Debug, Clone, PartialEq)]
pub struct FemResult {
    /// Strain energy of the specimen alone, Σ_sample ½ u_eᵀK_e u_e (J per
    /// thickness t; J/m for t = 1).
    pub energy_sample: f64,
    /// Strain energy of specimen plus plates, ½ fᵀu (J per thickness t).
    pub energy_total: f64,
    /// Triangles (specimen plus plates).
    pub triangles: usize,
    /// Free degrees of freedom.
    pub dofs: usize,
    /// Divisions along the longer specimen side actually used.
    pub cells: usize,
    /// Nominal element size h = max(W, H)/cells (m).
    pub h: f64,
    /// Nodal coordinates and displacements.
    pub nodes: NodeField,
    /// Centroid stresses and regions.
    pub elements: ElementField,
    /// Solver description, e.g. "faer sparse Cholesky (supernodal, nested dissection)".
    pub solver: String,
    /// Stored entries of the lower triangle of K.
    pub matrix_entries: usize,
    /// Stored entries of the Cholesky factor.
    pub factor_entries: usize,
    /// ‖K u − f‖₂ / ‖f‖₂.
    pub residual: f64,
    /// Phase timings.
    pub timings: Timings,
}

fn seconds(t: Instant) -> f64 {
    t.elapsed().as_secs_f64()
}

/// Solves the FEM reference problem.
pub fn run(p: &FemParams) -> Result<FemResult, FemError> {
    let t0 = Instant::now();
    p.validate()?;
    let mesh = mesh::build(p)?;
    let mut tm = Timings {
        mesh_s: seconds(t0),
        ..Timings::default()
    };

    let t = Instant::now();
    let dofs = assemble::dofs(&mesh, p.bottom);
    let inc = assemble::incidence(&mesh);
    let mat = Materials::new(p);
    let mut k = assemble::pattern(&mesh, &inc, &dofs);
    assemble::values(&mesh, &inc, &dofs, &mat, &mut k);
    let f = assemble::load(&mesh, &dofs, p.pressure, p.thickness);
    tm.assembly_s = seconds(t);

    let t = Instant::now();
    let perm;
    let ordering = match p.ordering {
        Ordering::Amd => sparse::Ordering::Amd,
        Ordering::NestedDissection => {
            perm = dof_permutation(&order::nested_dissection(&mesh), &dofs, None);
            sparse::Ordering::Custom {
                forward: &perm.0,
                inverse: &perm.1,
            }
        }
    };
    let sym = sparse::Symbolic::new(&k, ordering, sparse::Supernodal::Auto)?;
    tm.symbolic_s = seconds(t);

    let t = Instant::now();
    let mut ws = sparse::Workspace::new();
    let fac = sparse::Factor::new(&sym, &k, p.parallel_factor, &mut ws)?;
    tm.factor_s = seconds(t);

    let t = Instant::now();
    let mut u = f.clone();
    fac.solve_in_place(&mut u, &mut ws);
    tm.solve_s = seconds(t);

    let t = Instant::now();
    let residual = k.relative_residual(&u, &f);
    let energy_total = 0.5 * f.iter().zip(&u).map(|(a, b)| a * b).sum::<f64>();
    let nodes = node_field(&mesh, &dofs, &u);
    let (elements, energy) = element_field(&mesh, &mat, &nodes);
    let energy_sample = energy
        .iter()
        .zip(&elements.region)
        .filter(|(_, r)| **r == Region::Sample)
        .map(|(e, _)| e)
        .sum();
    tm.post_s = seconds(t);
    tm.total_s = seconds(t0);

    let ord = match p.ordering {
        Ordering::Amd => "AMD",
        Ordering::NestedDissection => "nested dissection",
    };
    Ok(FemResult {
        energy_sample,
        energy_total,
        triangles: mesh.triangles(),
        dofs: dofs.free,
        cells: mesh.grid.cells,
        h: mesh.grid.h,
        nodes,
        elements,
        solver: format!("faer sparse Cholesky ({}, {ord})", sym.kind()),
        matrix_entries: k.val.len(),
        factor_entries: sym.factor_entries(),
        residual,
        timings: tm,
    })
}

/// Scatters the free-DOF solution to nodal displacements (0 where fixed).
fn node_field(mesh: &Mesh, dofs: &Dofs, u: &[f64]) -> NodeField {
    let get = |d: u32| if d == FIXED { 0.0 } else { u[d as usize] };
    NodeField {
        x: mesh.x.clone(),
        y: mesh.y.clone(),
        ux: (0..mesh.nodes()).map(|n| get(dofs.map[n][0])).collect(),
        uy: (0..mesh.nodes()).map(|n| get(dofs.map[n][1])).collect(),
    }
}

/// Centroid stresses and per-element energies (parallel, order-preserving).
fn element_field(mesh: &Mesh, mat: &Materials, nodes: &NodeField) -> (ElementField, Vec<f64>) {
    let per: Vec<([f64; 5], f64)> = (0..mesh.triangles())
        .into_par_iter()
        .map(|e| element_result(mesh, mat, nodes, e))
        .collect();
    let col = |k: usize| per.iter().map(|(v, _)| v[k]).collect::<Vec<f64>>();
    let field = ElementField {
        cx: col(0),
        cy: col(1),
        sxx: col(2),
        syy: col(3),
        sxy: col(4),
        region: mesh.region.clone(),
    };
    (field, per.iter().map(|(_, w)| *w).collect())
}

/// ([cx, cy, σxx, σyy, σxy], ½ u_eᵀK_e u_e) of element e.
fn element_result(mesh: &Mesh, mat: &Materials, nodes: &NodeField, e: usize) -> ([f64; 5], f64) {
    let ids = mesh.element(e);
    let mut ue = [[0.0; 2]; 6];
    for (u, &n) in ue.iter_mut().zip(ids) {
        *u = [nodes.ux[n as usize], nodes.uy[n as usize]];
    }
    let ue = &ue[..ids.len()];
    let tri = assemble::triangle(mesh, e);
    let d = mat.d(mesh.region[e]);
    let c = [1.0 / 3.0; 3];
    let s = element::stress(d, element::strain(mesh.kind, &tri, c, ue));
    let (cx, cy) = (0..3).fold((0.0, 0.0), |(x, y), k| {
        let n = ids[k] as usize;
        (x + mesh.x[n] / 3.0, y + mesh.y[n] / 3.0)
    });
    let w = element::energy(mesh.kind, &tri, d, mat.thickness, ue);
    ([cx, cy, s[0], s[1], s[2]], w)
}
