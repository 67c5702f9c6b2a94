//! Element kinematics and stiffness: D matrices (eqs D1, D2), shape-function
//! gradients of T3/T6 in area coordinates, the B matrix (eq B) and the
//! column blocks of K_e = t ∫ Bᵀ D B dA (eq K).

use super::params::{ElementKind, Plane};

/// Voigt stress–strain matrix D: σ = D ε with ε = (ε_xx, ε_yy, γ_xy).
pub type DMatrix = [[f64; 3]; 3];

/// D for plane strain (eq D1) or plane stress (eq D2).
///
/// Plane strain: E / ((1+ν)(1−2ν)) · [[1−ν, ν, 0], [ν, 1−ν, 0], [0, 0, (1−2ν)/2]].
/// Plane stress: E / (1−ν²) · [[1, ν, 0], [ν, 1, 0], [0, 0, (1−ν)/2]].
pub fn d_matrix(plane: Plane, e: f64, nu: f64) -> DMatrix {
    let (a, b, g) = match plane {
        Plane::Strain => {
            let f = e / ((1.0 + nu) * (1.0 - 2.0 * nu));
            (f * (1.0 - nu), f * nu, f * 0.5 * (1.0 - 2.0 * nu))
        }
        Plane::Stress => {
            let f = e / (1.0 - nu * nu);
            (f, f * nu, f * 0.5 * (1.0 - nu))
        }
    };
    [[a, b, 0.0], [b, a, 0.0], [0.0, 0.0, g]]
}

/// Quadrature on the triangle: area coordinates and weights (Σ w = 1).
/// T3: the centroid (B is constant). T6: the 3-point rule of degree 2,
/// exact for BᵀDB of a straight-sided T6.
pub fn quadrature(kind: ElementKind) -> &'static [([f64; 3], f64)] {
    const C: f64 = 1.0 / 3.0;
    const A: f64 = 2.0 / 3.0;
    const B: f64 = 1.0 / 6.0;
    match kind {
        ElementKind::Linear => &[([C, C, C], 1.0)],
        ElementKind::Quadratic => &[([A, B, B], C), ([B, A, B], C), ([B, B, A], C)],
    }
}

/// Geometry of a straight-sided triangle: area and ∇L_i of its area
/// coordinates, ∇L_i = (y_j − y_k, x_k − x_j) / (2A) for (i, j, k) cyclic.
#[derive(Debug, Clone, Copy)]
pub struct Triangle {
    /// Area A (m²), positive for counter-clockwise corners.
    pub area: f64,
    /// ∇L_i (1/m).
    pub grad: [[f64; 2]; 3],
}

impl Triangle {
    /// From the corner coordinates (counter-clockwise).
    pub fn new(x: [f64; 3], y: [f64; 3]) -> Self {
        let two_a = (x[1] - x[0]) * (y[2] - y[0]) - (x[2] - x[0]) * (y[1] - y[0]);
        let inv = 1.0 / two_a;
        let g = |j: usize, k: usize| [(y[j] - y[k]) * inv, (x[k] - x[j]) * inv];
        Triangle {
            area: 0.5 * two_a,
            grad: [g(1, 2), g(2, 0), g(0, 1)],
        }
    }

    /// Shape-function gradients ∇N_a at area coordinates `l` (eq N):
    /// T3 N_i = L_i; T6 corners N_i = L_i(2L_i − 1), mid-sides
    /// N_ij = 4 L_i L_j (order 01, 12, 20).
    pub fn shape_gradients(&self, kind: ElementKind, l: [f64; 3], out: &mut [[f64; 2]; 6]) {
        let g = &self.grad;
        match kind {
            ElementKind::Linear => out[..3].copy_from_slice(g),
            ElementKind::Quadratic => {
                for i in 0..3 {
                    let s = 4.0 * l[i] - 1.0;
                    out[i] = [s * g[i][0], s * g[i][1]];
                }
                for (m, (i, j)) in [(0, 1), (1, 2), (2, 0)].into_iter().enumerate() {
                    out[3 + m] = [
                        4.0 * (l[i] * g[j][0] + l[j] * g[i][0]),
                        4.0 * (l[i] * g[j][1] + l[j] * g[i][1]),
                    ];
                }
            }
        }
    }
}

/// D · B_a for node a with gradient (gx, gy); B_a = [[gx, 0], [0, gy], [gy, gx]] (eq B).
#[inline]
fn d_times_b(d: &DMatrix, g: [f64; 2]) -> [[f64; 2]; 3] {
    let mut out = [[0.0; 2]; 3];
    for (r, row) in d.iter().enumerate() {
        out[r] = [row[0] * g[0] + row[2] * g[1], row[1] * g[1] + row[2] * g[0]];
    }
    out
}

/// Adds w · B_bᵀ (D B_a) for every node b into `out` (row-major, 2n × 2).
#[inline]
fn add_column_block(grads: &[[f64; 2]], db: &[[f64; 2]; 3], w: f64, out: &mut [f64]) {
    for (b, g) in grads.iter().enumerate() {
        for c in 0..2 {
            out[4 * b + c] += w * (g[0] * db[0][c] + g[1] * db[2][c]);
            out[4 * b + 2 + c] += w * (g[1] * db[1][c] + g[0] * db[2][c]);
        }
    }
}

/// The two columns of K_e belonging to local node `a` (eq K):
/// out[(2b + i) · 2 + j] = K_e[2b + i, 2a + j], b over all element nodes.
/// Computing all nodes' blocks once costs the same as one full K_e.
pub fn stiffness_columns(
    kind: ElementKind,
    tri: &Triangle,
    d: &DMatrix,
    thickness: f64,
    a: usize,
    out: &mut [f64],
) {
    let n = super::mesh::nodes_per_element(kind);
    out[..4 * n].fill(0.0);
    let mut grads = [[0.0; 2]; 6];
    for &(l, w) in quadrature(kind) {
        tri.shape_gradients(kind, l, &mut grads);
        let db = d_times_b(d, grads[a]);
        add_column_block(&grads[..n], &db, w * thickness * tri.area, out);
    }
}

/// Strain ε = B u_e (Voigt, engineering shear) at area coordinates `l`.
pub fn strain(kind: ElementKind, tri: &Triangle, l: [f64; 3], ue: &[[f64; 2]]) -> [f64; 3] {
    let mut grads = [[0.0; 2]; 6];
    tri.shape_gradients(kind, l, &mut grads);
    let mut eps = [0.0; 3];
    for (g, u) in grads.iter().zip(ue) {
        eps[0] += g[0] * u[0];
        eps[1] += g[1] * u[1];
        eps[2] += g[1] * u[0] + g[0] * u[1];
    }
    eps
}

/// σ = D ε.
pub fn stress(d: &DMatrix, eps: [f64; 3]) -> [f64; 3] {
    let mut s = [0.0; 3];
    for (si, row) in s.iter_mut().zip(d) {
        *si = row[0] * eps[0] + row[1] * eps[1] + row[2] * eps[2];
    }
    s
}

/// Element strain energy ½ u_eᵀ K_e u_e = ½ t ∫ εᵀ D ε dA (eq 3, L_e).
pub fn energy(
    kind: ElementKind,
    tri: &Triangle,
    d: &DMatrix,
    thickness: f64,
    ue: &[[f64; 2]],
) -> f64 {
    let mut sum = 0.0;
    for &(l, w) in quadrature(kind) {
        let eps = strain(kind, tri, l, ue);
        let s = stress(d, eps);
        sum += w * (s[0] * eps[0] + s[1] * eps[1] + s[2] * eps[2]);
    }
    0.5 * thickness * tri.area * sum
}
