//! Bonds, edge flags and per-bond geometry.
//!
//! Bond rule: i and j are bonded when d_ij ≤ (r_i + r_j)(1 + tol).
//! Edge rule: a particle touches the bottom when y − r ≤ ε and the top when
//! y + r ≥ H − ε, with ε = 1e-9·H + tol·r (same tolerance as the bonds, so a
//! lattice row or a wall-pressed random disk counts, a disk one gap away
//! does not).

use rayon::prelude::*;

use crate::model::{Section, Specimen};

use super::grid::CellGrid;

/// Particles per parallel work block. Results are concatenated in block
/// order, so the output does not depend on the thread count.
const BLOCK: usize = 4096;

/// Bonds `[i, j]`, i < j, sorted lexicographically, found on a cell grid in
/// O(N): cell side ≥ 2 r_max (1 + tol), 3 × 3 stencil.
pub fn find_bonds(
    x: &[f64],
    y: &[f64],
    r: &[f64],
    width: f64,
    height: f64,
    tol: f64,
) -> Vec<[u32; 2]> {
    let n = r.len();
    if n == 0 {
        return Vec::new();
    }
    let r_max = r.iter().fold(0.0f64, |a, &b| a.max(b));
    let grid = CellGrid::new(x, y, width, height, 2.0 * r_max * (1.0 + tol));
    let blocks: Vec<Vec<[u32; 2]>> = (0..n.div_ceil(BLOCK))
        .into_par_iter()
        .map(|b| {
            bonds_of_block(
                &grid,
                x,
                y,
                r,
                width,
                height,
                tol,
                b * BLOCK..((b + 1) * BLOCK).min(n),
            )
        })
        .collect();
    blocks.concat()
}

#[allow(clippy::too_many_arguments)]
fn bonds_of_block(
    grid: &CellGrid,
    x: &[f64],
    y: &[f64],
    r: &[f64],
    width: f64,
    height: f64,
    tol: f64,
    range: std::ops::Range<usize>,
) -> Vec<[u32; 2]> {
    let mut out = Vec::new();
    let mut row: Vec<u32> = Vec::new();
    for i in range {
        row.clear();
        let (cx, cy) = grid.cell_xy(x[i], y[i], width, height);
        grid.for_each_near(cx, cy, |j| {
            let j_us = j as usize;
            if j_us > i && bonded(x, y, r, i, j_us, tol) {
                row.push(j);
            }
        });
        row.sort_unstable();
        out.extend(row.iter().map(|&j| [i as u32, j]));
    }
    out
}

/// The bond rule d ≤ (r_i + r_j)(1 + tol), compared squared.
#[inline]
fn bonded(x: &[f64], y: &[f64], r: &[f64], i: usize, j: usize, tol: f64) -> bool {
    let (dx, dy) = (x[j] - x[i], y[j] - y[i]);
    let reach = (r[i] + r[j]) * (1.0 + tol);
    dx * dx + dy * dy <= reach * reach
}

/// O(N²) reference for [`find_bonds`] (tests only; same rule, same order).
pub fn find_bonds_brute_force(x: &[f64], y: &[f64], r: &[f64], tol: f64) -> Vec<[u32; 2]> {
    let n = r.len();
    let mut out = Vec::new();
    for i in 0..n {
        for j in i + 1..n {
            if bonded(x, y, r, i, j, tol) {
                out.push([i as u32, j as u32]);
            }
        }
    }
    out
}

/// Bottom and top flags: y − r ≤ ε, y + r ≥ H − ε, ε = 1e-9·H + tol·r.
pub fn edge_flags(y: &[f64], r: &[f64], height: f64, tol: f64) -> (Vec<bool>, Vec<bool>) {
    let eps = |ri: f64| 1e-9 * height + tol * ri;
    let bottom = y
        .iter()
        .zip(r)
        .map(|(&yi, &ri)| yi - ri <= eps(ri))
        .collect();
    let top = y
        .iter()
        .zip(r)
        .map(|(&yi, &ri)| yi + ri >= height - eps(ri))
        .collect();
    (bottom, top)
}

/// Assembles a [`Specimen`]: bonds with `tol` and edge flags.
pub fn build_specimen(
    width: f64,
    height: f64,
    x: Vec<f64>,
    y: Vec<f64>,
    r: Vec<f64>,
    tol: f64,
) -> Specimen {
    let bonds = find_bonds(&x, &y, &r, width, height, tol);
    let (bottom, top) = edge_flags(&y, &r, height, tol);
    Specimen {
        width,
        height,
        x,
        y,
        r,
        bonds,
        bottom,
        top,
    }
}

/// Geometry of one bond (docs/method.md, section 5).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BondGeometry {
    pub i: u32,
    pub j: u32,
    /// Smaller and larger radius of the pair (m).
    pub r_s: f64,
    pub r_l: f64,
    /// Centre distance d (m).
    pub d: f64,
    /// Unit normal n = (x_j − x_i)/d.
    pub n: [f64; 2],
    /// Contact point x_c = x_i + (r_i + (d − r_i − r_j)/2) n: the middle of
    /// the overlap lens (or of the gap).
    pub xc: [f64; 2],
    /// Contact area a_c: π r_s² (`Paper`) or 2 r_s t (`Slab`).
    pub area: f64,
    /// Overlap δ = r_i + r_j − d (m; negative for a gap within tol).
    pub overlap: f64,
}

impl BondGeometry {
    /// Geometry of bond `[i, j]` of `s` in section mode `section`.
    pub fn of(s: &Specimen, bond: [u32; 2], section: Section) -> Self {
        let [i, j] = bond;
        let (iu, ju) = (i as usize, j as usize);
        let (ri, rj) = (s.r[iu], s.r[ju]);
        let (dx, dy) = (s.x[ju] - s.x[iu], s.y[ju] - s.y[iu]);
        let d = dx.hypot(dy);
        let n = [dx / d, dy / d];
        let reach = ri + 0.5 * (d - ri - rj);
        let xc = [s.x[iu] + reach * n[0], s.y[iu] + reach * n[1]];
        let (r_s, r_l) = if ri <= rj { (ri, rj) } else { (rj, ri) };
        let area = section.contact_area(r_s);
        BondGeometry {
            i,
            j,
            r_s,
            r_l,
            d,
            n,
            xc,
            area,
            overlap: ri + rj - d,
        }
    }
}

/// Geometry of every bond of `s`, in bond order.
pub fn bond_geometry(s: &Specimen, section: Section) -> Vec<BondGeometry> {
    s.bonds
        .iter()
        .map(|&b| BondGeometry::of(s, b, section))
        .collect()
}
